// The compiled fill of a plan (wbc/plan.py): the built-in rows of one tick in one C++ call.
#pragma once

#include <Python.h>

namespace wbc_kernel {

struct PlanFill;

/// Bind a plan: `sources` is the dict that wbc/kernel.py builds of a Plan's records (record name ->
/// object: "plan", "layout", "feat", "tasks", "contact", "dyn", "friction", "force_reg", the kernel's
/// own arrays "kernel", "robot"; plus the joint-limit blocks' arrays "lim<i>_*"), `model`/`data` the
/// robot's Pinocchio objects. Every field of plan_fill.cpp's one field table ("record.field") is read
/// by that table: each array opened once (dtype, shape and contiguity checked) and each index array
/// checked against the extent it indexes, so the per-tick fill does no check but the model's sizes.
/// nullptr with an error set.
PlanFill* bind_plan(PyObject* sources, PyObject* model, PyObject* data);

/// Release the plan's buffers and references.
void release_plan(PlanFill* plan);

/// One tick: gather the frames from the Data that robot.update(q, v) left, then write the rows of
/// the built-in tasks, those of the physics blocks the plan has (field kernel.physics: wbc.plan_records.PhysicsLayout,
/// whatever the contact set), and the rows of the bound joint limits.
/// `tau_limit` (na) is the robot's current torque limit, `dt` the control period (s) of the joint
/// limits' one-step bounds. False with an error set on failure.
bool fill_plan(PlanFill* plan, PyObject* tau_limit, double dt);

/// rows_finite(G, lo, hi, sense, max_row, big) -> bool: every |G_ij| <= max_row, every equality row's
/// target (sense 5: hi) within max_row, every lo >= -big and hi <= big; NaN fails each comparison
/// (wbc/plan.py check_finite: the per-tick check, its exact maxima in one pass; the Python path
/// names the rows when this is False).
PyObject* rows_finite(PyObject*, PyObject* const* args, Py_ssize_t nargs);

}  // namespace wbc_kernel
