// The compiled fill of a plan (wbc/plan.py): the built-in rows of one tick in one C++ call.
#pragma once

#include <Python.h>

namespace wbc_kernel {

struct PlanFill;

/// Bind a plan: `spec` is the dict that wbc/kernel.py builds from a Plan (its buffers and index
/// arrays, by the Plan's field names), `model`/`data` the robot's Pinocchio objects. Every array is
/// opened once (dtype, shape and contiguity checked) and every index checked against the extent it
/// indexes, so the per-tick fill does no check but the model's sizes. nullptr with an error set.
PlanFill* bind_plan(PyObject* spec, PyObject* model, PyObject* data);

/// Release the plan's buffers and references.
void release_plan(PlanFill* plan);

/// One tick: gather the frames from the Data that robot.update(q, v) left, then write the rows of
/// the built-in tasks, those of the physics blocks the plan has (spec `physics`: wbc.plan.PhysicsLayout,
/// whatever the contact set), and the rows of the bound joint limits.
/// `tau_limit` (na) is the robot's current torque limit, `dt` the control period (s) of the joint
/// limits' one-step bounds. False with an error set on failure.
bool fill_plan(PlanFill* plan, PyObject* tau_limit, double dt);

}  // namespace wbc_kernel
