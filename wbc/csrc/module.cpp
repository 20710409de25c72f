// wbc._kernel: the compiled per-tick model pass of wbc, on Pinocchio's own Model and Data.
//
// The functions take the `pinocchio.Model` / `pinocchio.Data` objects that the Python side holds
// (their C++ objects are reached through boost.python's converter registry, shared with
// Pinocchio's bindings) and numpy arrays, checked by views.hpp, that they write in place.
// Use them through wbc/kernel.py, which validates the arguments and raises wbc's InputError.
#include <Python.h>

// Pinocchio first: its headers set up boost.mpl's limits that boost.python's headers then use.
#include "pinocchio/algorithm/compute-all-terms.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/multibody.hpp"

#include <boost/python/extract.hpp>
#include <boost/python/object.hpp>

#include <cmath>
#include <exception>
#include <memory>

#include "certificate.hpp"
#include "hierarchy.hpp"
#include "pinobj.hpp"
#include "plan_fill.hpp"
#include "views.hpp"

namespace bp = boost::python;
using pinocchio::Data;
using pinocchio::Model;

namespace wbc_kernel {

Model* as_model(PyObject* obj) {
  bp::extract<Model&> ex(obj);
  if (!ex.check()) {
    PyErr_SetString(PyExc_TypeError, "model must be a pinocchio.Model");
    return nullptr;
  }
  return &ex();
}

bool data_matches(const Model& model, const Data& d) {
  if (static_cast<int>(d.oMi.size()) != model.njoints || static_cast<int>(d.oMf.size()) != model.nframes ||
      d.M.rows() != model.nv || d.J.cols() != model.nv || d.nle.size() != model.nv) {
    PyErr_SetString(PyExc_ValueError, "data was not created by this model (model.createData())");
    return false;
  }
  return true;
}

Data* as_data(PyObject* obj, const Model& model) {
  bp::extract<Data&> ex(obj);
  if (!ex.check()) {
    PyErr_SetString(PyExc_TypeError, "data must be a pinocchio.Data");
    return nullptr;
  }
  return data_matches(model, ex()) ? &ex() : nullptr;
}

namespace {

/// computeAllTerms(q, v) with M symmetrised from its upper triangle, as the Python binding does,
/// so that the Data the Python side reads afterwards is the same in both paths.
void model_pass(const Model& model, Data& data, const double* q, const double* v) {
  pinocchio::computeAllTerms(model, data, CVecMap(q, model.nq), CVecMap(v, model.nv));
  data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose().triangularView<Eigen::StrictlyLower>();
  pinocchio::updateFramePlacements(model, data);
}

/// Write frame `fid`'s LOCAL_WORLD_ALIGNED Jacobian (6 x nv rows of `J`), its placement
/// (R row-major then p, 12 numbers) and its classical acceleration at zero generalized
/// acceleration [linear; angular] (6 numbers). Needs model_pass first.
void frame_terms(const Model& model, Data& data, int fid, Eigen::Ref<RowMatrix> J,
                 double* pose, double* acc) {
  J.setZero();
  pinocchio::getFrameJacobian(model, data, static_cast<pinocchio::FrameIndex>(fid),
                              pinocchio::LOCAL_WORLD_ALIGNED, J);
  const pinocchio::SE3& oMf = data.oMf[static_cast<std::size_t>(fid)];
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> R(pose);
  Eigen::Map<Eigen::Vector3d> p(pose + 9);
  R = oMf.rotation();
  p = oMf.translation();
  const pinocchio::Motion a = pinocchio::getFrameClassicalAcceleration(
      model, data, static_cast<pinocchio::FrameIndex>(fid), pinocchio::LOCAL_WORLD_ALIGNED);
  Eigen::Map<Eigen::Matrix<double, 6, 1>> out(acc);
  out = a.toVector();
}

const char gather_doc[] =
    "gather(model, data, q, v, frame_ids, J, pose, acc, M, nle, com, Jcom) -> None\n\n"
    "One Pinocchio pass at (q, v) (computeAllTerms, M symmetrised, updateFramePlacements), then for\n"
    "each frame id i: J[6i:6i+6] = LOCAL_WORLD_ALIGNED frame Jacobian, pose[i] = (R row-major, p),\n"
    "acc[i] = classical frame acceleration at zero generalized acceleration [linear; angular];\n"
    "M (nv, nv), nle (nv), com (3) = data.com[0], Jcom (3, nv). Every array is written in place.";

PyObject* gather(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 12) {
    PyErr_Format(PyExc_TypeError,
                 "gather takes 12 arguments (model, data, q, v, frame_ids, J, pose, acc, M, nle, com, "
                 "Jcom), got %zd",
                 nargs);
    return nullptr;
  }
  Model* model = as_model(args[0]);
  if (!model) return nullptr;
  Data* data = as_data(args[1], *model);
  if (!data) return nullptr;
  const Py_ssize_t nq = model->nq, nv = model->nv;
  View q, v, ids, J, pose, acc, M, nle, com, Jcom;
  const Py_ssize_t s_q[] = {nq}, s_v[] = {nv}, s_any[] = {-1};
  if (!q.open(args[2], "q", Kind::f64, 1, s_q, false) || !v.open(args[3], "v", Kind::f64, 1, s_v, false) ||
      !ids.open(args[4], "frame_ids", Kind::i32, 1, s_any, false))
    return nullptr;
  const Py_ssize_t k = ids.extent(0);
  const Py_ssize_t s_J[] = {6 * k, nv}, s_pose[] = {k, 12}, s_acc[] = {k, 6}, s_M[] = {nv, nv},
                   s_com[] = {3}, s_Jcom[] = {3, nv};
  if (!J.open(args[5], "J", Kind::f64, 2, s_J, true) || !pose.open(args[6], "pose", Kind::f64, 2, s_pose, true) ||
      !acc.open(args[7], "acc", Kind::f64, 2, s_acc, true) || !M.open(args[8], "M", Kind::f64, 2, s_M, true) ||
      !nle.open(args[9], "nle", Kind::f64, 1, s_v, true) || !com.open(args[10], "com", Kind::f64, 1, s_com, true) ||
      !Jcom.open(args[11], "Jcom", Kind::f64, 2, s_Jcom, true))
    return nullptr;
  for (Py_ssize_t i = 0; i < k; ++i) {
    const int fid = ids.i32()[i];
    if (fid < 0 || fid >= model->nframes) {
      PyErr_Format(PyExc_ValueError, "frame_ids[%zd] = %d is not a frame of the model (%d frames)", i, fid,
                   model->nframes);
      return nullptr;
    }
  }
  if (!all_finite(q.f64(), nq, "q") || !all_finite(v.f64(), nv, "v")) return nullptr;
  try {
    model_pass(*model, *data, q.f64(), v.f64());
    RowMap Jall = J.rows(6 * k, nv);
    for (Py_ssize_t i = 0; i < k; ++i)
      frame_terms(*model, *data, ids.i32()[i], Jall.middleRows(6 * i, 6), pose.f64() + 12 * i, acc.f64() + 6 * i);
    M.rows(nv, nv) = data->M;
    nle.vec() = data->nle;
    VecMap(com.f64(), 3) = data->com[0];
    Jcom.rows(3, nv) = data->Jcom;
  } catch (const std::exception& e) {
    PyErr_Format(PyExc_RuntimeError, "pinocchio: %s", e.what());
    return nullptr;
  }
  Py_RETURN_NONE;
}

/// RobotModel.update's pass bound to one robot: its Pinocchio model and data and its persistent
/// buffers (q, v, M, nle, g, b, com; the gravity it reads), opened and checked once by bind_model.
struct ModelPass {
  PyObject* model_obj = nullptr;  // strong references: the C++ objects stay alive while bound
  PyObject* data_obj = nullptr;
  Model* model = nullptr;
  Data* data = nullptr;
  double mass = 0.0;
  View qb, vb, M, nle, g, b, com, grav;
  ~ModelPass() {
    Py_XDECREF(model_obj);
    Py_XDECREF(data_obj);
  }
};

const char model_capsule_name[] = "wbc._kernel.ModelPass";

void model_capsule_release(PyObject* capsule) {
  delete static_cast<ModelPass*>(PyCapsule_GetPointer(capsule, model_capsule_name));
}

const char bind_model_doc[] =
    "bind_model(model, data, q_buf, v_buf, M, nle, g, b, com, mass, gravity) -> handle\n\n"
    "Bind RobotModel.update's pass to one robot: its model and data, and its persistent float64 buffers\n"
    "q_buf (nq), v_buf, nle, g, b (nv), M (nv x nv), com (3), written by each update_model; mass (kg)\n"
    "and gravity (3, m/s^2, read at each update).";

PyObject* bind_model(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 11) {
    PyErr_Format(PyExc_TypeError, "bind_model takes 11 arguments, got %zd", nargs);
    return nullptr;
  }
  auto p = std::make_unique<ModelPass>();
  p->model = as_model(args[0]);
  if (!p->model) return nullptr;
  p->data = as_data(args[1], *p->model);
  if (!p->data) return nullptr;
  Py_INCREF(args[0]);
  Py_INCREF(args[1]);
  p->model_obj = args[0];
  p->data_obj = args[1];
  const Py_ssize_t nq = p->model->nq, nv = p->model->nv;
  const Py_ssize_t s_q[] = {nq}, s_v[] = {nv}, s_M[] = {nv, nv}, s_3[] = {3};
  p->mass = PyFloat_AsDouble(args[9]);
  if (PyErr_Occurred()) return nullptr;
  if (!(p->mass > 0.0) || !std::isfinite(p->mass)) {
    PyErr_Format(PyExc_ValueError, "mass must be positive and finite, got %g", p->mass);
    return nullptr;
  }
  if (!p->qb.open(args[2], "q_buf", Kind::f64, 1, s_q, true) || !p->vb.open(args[3], "v_buf", Kind::f64, 1, s_v, true) ||
      !p->M.open(args[4], "M", Kind::f64, 2, s_M, true) || !p->nle.open(args[5], "nle", Kind::f64, 1, s_v, true) ||
      !p->g.open(args[6], "g", Kind::f64, 1, s_v, true) || !p->b.open(args[7], "b", Kind::f64, 1, s_v, true) ||
      !p->com.open(args[8], "com", Kind::f64, 1, s_3, true) ||
      !p->grav.open(args[10], "gravity", Kind::f64, 1, s_3, false))
    return nullptr;
  PyObject* capsule = PyCapsule_New(p.get(), model_capsule_name, model_capsule_release);
  if (capsule) p.release();
  return capsule;
}

const char update_doc[] =
    "update_model(handle, q, v, q_max, v_max, floating) -> int\n\n"
    "RobotModel.update's pass in one call (handle: bind_model's): when q (nq) and v (nv) are float64\n"
    "arrays with |q_i| <= q_max, |v_i| <= v_max (NaN fails) and, if floating, |q[3:7].q[3:7] - 1| <= 2e-6,\n"
    "copy them into q_buf / v_buf, run computeAllTerms, symmetrise M, and write M, nle,\n"
    "g = J_com^T (-mass gravity), b = nle - g and com. Returns 0, 2 when sum(nle) + sum(M) is not finite\n"
    "(the caller names it), or 1 without touching anything when the state fails a check (the caller's\n"
    "checks then name it).";

PyObject* update_model(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 6) {
    PyErr_Format(PyExc_TypeError, "update_model takes 6 arguments (handle, q, v, q_max, v_max, floating), got %zd",
                 nargs);
    return nullptr;
  }
  auto* p = static_cast<ModelPass*>(PyCapsule_GetPointer(args[0], model_capsule_name));
  if (!p) return nullptr;  // not a handle of bind_model
  Model* model = p->model;
  Data* data = p->data;
  if (!data_matches(*model, *data)) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "the model changed since the pass was bound");
    return nullptr;
  }
  const Py_ssize_t nq = model->nq, nv = model->nv;
  const Py_ssize_t s_q[] = {nq}, s_v[] = {nv};
  const double q_max = PyFloat_AsDouble(args[3]), v_max = PyFloat_AsDouble(args[4]);
  const int floating = PyObject_IsTrue(args[5]);
  if (PyErr_Occurred() || floating < 0) return nullptr;
  View q, v;
  if (!q.open(args[1], "q", Kind::f64, 1, s_q, false) || !v.open(args[2], "v", Kind::f64, 1, s_v, false)) {
    PyErr_Clear();  // not float64 arrays of the right size: the caller's checks convert or name them
    return PyLong_FromLong(1);
  }
  const double* qp = q.f64();
  const double* vp = v.f64();
  for (Py_ssize_t i = 0; i < nq; ++i)
    if (!(std::abs(qp[i]) <= q_max)) return PyLong_FromLong(1);
  for (Py_ssize_t i = 0; i < nv; ++i)
    if (!(std::abs(vp[i]) <= v_max)) return PyLong_FromLong(1);
  if (floating && nq >= 7) {
    const double n2 = qp[3] * qp[3] + qp[4] * qp[4] + qp[5] * qp[5] + qp[6] * qp[6];
    if (!(std::abs(n2 - 1.0) <= 2e-6)) return PyLong_FromLong(1);
  }
  bool finite = true;
  try {
    p->qb.vec() = CVecMap(qp, nq);
    p->vb.vec() = CVecMap(vp, nv);
    pinocchio::computeAllTerms(*model, *data, CVecMap(p->qb.f64(), nq), CVecMap(p->vb.f64(), nv));
    data->M.triangularView<Eigen::StrictlyLower>() = data->M.transpose().triangularView<Eigen::StrictlyLower>();
    p->M.rows(nv, nv) = data->M;
    p->nle.vec() = data->nle;
    finite = std::isfinite(data->nle.sum() + data->M.sum());
    const Eigen::Vector3d mg0 = -p->mass * Eigen::Map<const Eigen::Vector3d>(p->grav.f64());
    p->g.vec().noalias() = data->Jcom.transpose() * mg0;
    p->b.vec() = p->nle.vec() - p->g.vec();
    VecMap(p->com.f64(), 3) = data->com[0];
  } catch (const std::exception& e) {
    PyErr_Format(PyExc_RuntimeError, "pinocchio: %s", e.what());
    return nullptr;
  }
  return PyLong_FromLong(finite ? 0 : 2);
}

const char capsule_name[] = "wbc._kernel.PlanFill";

void capsule_release(PyObject* capsule) {
  release_plan(static_cast<PlanFill*>(PyCapsule_GetPointer(capsule, capsule_name)));
}

const char bind_doc[] =
    "bind_plan(sources, model, data) -> handle\n\n"
    "Open the buffers and index arrays of a plan once, by its one field table (\"record.field\" of the\n"
    "sources, a dict of the plan's records built by wbc.kernel.PlanKernel), check every index against\n"
    "what it indexes, and return the handle that fill_plan runs.";

PyObject* bind(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 3) {
    PyErr_Format(PyExc_TypeError, "bind_plan takes 3 arguments (sources, model, data), got %zd", nargs);
    return nullptr;
  }
  PlanFill* plan = bind_plan(args[0], args[1], args[2]);
  if (!plan) return nullptr;
  PyObject* capsule = PyCapsule_New(plan, capsule_name, capsule_release);
  if (!capsule) release_plan(plan);
  return capsule;
}

const char fill_doc[] =
    "fill_plan(handle, tau_limit, dt) -> None\n\n"
    "One tick of the bound plan: gather the frames from the Data of robot.update(q, v), write the\n"
    "built-in task rows, the physics rows the plan has (any contact set) and the joint-limit rows\n"
    "in place; dt (s) is the control period of the joint limits' one-step bounds.";

PyObject* fill(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 3) {
    PyErr_Format(PyExc_TypeError, "fill_plan takes 3 arguments (handle, tau_limit, dt), got %zd", nargs);
    return nullptr;
  }
  auto* plan = static_cast<PlanFill*>(PyCapsule_GetPointer(args[0], capsule_name));
  if (!plan) return nullptr;  // TypeError/ValueError set: not a handle of bind_plan
  const double dt = PyFloat_AsDouble(args[2]);
  if (dt == -1.0 && PyErr_Occurred()) return nullptr;
  if (!fill_plan(plan, args[1], dt)) return nullptr;
  Py_RETURN_NONE;
}

PyMethodDef methods[] = {
    {"bind_model", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(bind_model)), METH_FASTCALL,
     bind_model_doc},
    {"update_model", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(update_model)), METH_FASTCALL,
     update_doc},
    {"bind_plan", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(bind)), METH_FASTCALL, bind_doc},
    {"fill_plan", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(fill)), METH_FASTCALL, fill_doc},
    {"rows_finite", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(rows_finite)), METH_FASTCALL,
     "rows_finite(G, lo, hi, sense, max_row, big) -> bool (wbc/plan.py check_finite's per-tick check)"},
    {"gather", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(gather)), METH_FASTCALL, gather_doc},
    {"bind_certificate", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(bind_certificate)),
     METH_FASTCALL, "bind_certificate(spec, model, data) -> handle (wbc/certificate.py)"},
    {"certify", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(certify)), METH_FASTCALL,
     "certify(handle, x, tau, tau_limit, dt) -> (first failing check, bytes of values and tolerances)"},
    {"bind_hierarchy", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(bind_hierarchy)),
     METH_FASTCALL, "bind_hierarchy(G, lo, hi, A, a_lo, a_hi, d, hard_is_eq, spec, mh, tols) -> handle "
     "(wbc/solvers/lexicographic.py)"},
    {"hierarchy_fill", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(hierarchy_fill)),
     METH_FASTCALL, "hierarchy_fill(handle) -> bool: the plan's rows into the equal-norm layout"},
    {"hierarchy_polish", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(hierarchy_polish)),
     METH_FASTCALL, "hierarchy_polish(handle, x) -> int: x onto the hard rows (0 unchanged, 1 moved, 2 missed)"},
    {nullptr, nullptr, 0, nullptr}};

PyModuleDef module_def = {PyModuleDef_HEAD_INIT, "wbc._kernel",
                          "Compiled per-tick model pass of wbc (use it through wbc.kernel).", -1, methods};

}  // namespace
}  // namespace wbc_kernel

PyMODINIT_FUNC PyInit__kernel() { return PyModule_Create(&wbc_kernel::module_def); }
