// The certificate of a solution (wbc/certificate.py): the model equations a returned answer must
// satisfy, recomputed from the robot's cached M, nle and Pinocchio's Data of this tick (frame
// Jacobians and classical drifts), the contacts' own parameters and the model's limits -- never from
// the plan's rows. The Python class in wbc/certificate.py is the reference; this is its twin, tested
// to agree to 1e-9 (tests/test_certificate.py). Each check writes a value and a tolerance into the
// bound `out` buffer (values first, then tolerances); certify returns the index of the first check
// that fails (-1 when all hold).
#include <Python.h>

#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/multibody.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "certificate.hpp"
#include "pinobj.hpp"
#include "views.hpp"

namespace wbc_kernel {
namespace {

// the check codes of wbc/certificate.py
enum Code { EOM_BASE, EOM_JOINTS, CONTACT_ACC, FRICTION, NORMAL, TORQUE, JOINT_POS, JOINT_VEL, JOINT_POS_V,
            JOINT_VEL_V };

struct ContactPar {
  PyObject* obj = nullptr;  // the Contact (a new reference)
  int fid = 0;
  bool sixd = false;
  double kd = 0.0, kp = 0.0;
  double mu = 0.0, fmin = 0.0, fmax = 0.0;  // a point contact's (constants of its plan rows); a sole's: read per tick
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  Eigen::Matrix<double, 4, 3, Eigen::RowMajor> corners = Eigen::Matrix<double, 4, 3, Eigen::RowMajor>::Zero();
};

}  // namespace

struct CertBind {
  int kind = 0;  // 0 inverse dynamics, 1 IDK
  PyObject* model_obj = nullptr;
  PyObject* data_obj = nullptr;
  pinocchio::Model* model = nullptr;
  pinocchio::Data* data = nullptr;
  Py_ssize_t nv = 0, nb = 0, na = 0, nq = 0, qoff = 0, nF = 0, nrows = 0;
  double atol = 0.0, rtol = 0.0;
  std::vector<int> codes;
  std::vector<ContactPar> contacts;
  std::vector<std::unique_ptr<View>> views;
  double *M = nullptr, *nle = nullptr, *q = nullptr, *v = nullptr, *Jc = nullptr, *Jf = nullptr, *ac = nullptr,
         *out = nullptr;
  std::vector<std::int64_t> jl_q, jl_v, vl_v;
  std::vector<double> jl_lo, jl_hi, jl_vmax, vl_vmax;
  Eigen::VectorXd Mu, JfF, res, Ju;
  PyObject *s_weight = nullptr, *s_mu = nullptr, *s_fmin = nullptr, *s_fmax = nullptr, *s_anchor = nullptr;
};

namespace {

const char capsule_name[] = "wbc._kernel.Certificate";

double* open_f64(CertBind* b, PyObject* spec, const char* key, int ndim, const Py_ssize_t* shape, bool writable) {
  PyObject* obj = PyDict_GetItemString(spec, key);  // borrowed
  if (!obj) {
    PyErr_Format(PyExc_KeyError, "certificate spec has no %s", key);
    return nullptr;
  }
  b->views.emplace_back(new View());
  if (!b->views.back()->open(obj, key, Kind::f64, ndim, shape, writable)) return nullptr;
  return b->views.back()->f64();
}

bool read_ints(PyObject* spec, const char* key, std::vector<std::int64_t>& out) {
  PyObject* obj = PyDict_GetItemString(spec, key);
  if (!obj) {
    PyErr_Format(PyExc_KeyError, "certificate spec has no %s", key);
    return false;
  }
  View w;
  const Py_ssize_t s[] = {-1};
  if (!w.open(obj, key, Kind::i64, 1, s, false)) return false;
  out.assign(w.i64(), w.i64() + w.size());
  return true;
}

bool read_doubles(PyObject* spec, const char* key, std::vector<double>& out, Py_ssize_t n) {
  PyObject* obj = PyDict_GetItemString(spec, key);
  if (!obj) {
    PyErr_Format(PyExc_KeyError, "certificate spec has no %s", key);
    return false;
  }
  View w;
  const Py_ssize_t s[] = {n};
  if (!w.open(obj, key, Kind::f64, 1, s, false)) return false;
  out.assign(w.f64(), w.f64() + w.size());
  return true;
}

bool get_double(PyObject* spec, const char* key, double& out) {
  PyObject* obj = PyDict_GetItemString(spec, key);
  if (!obj) {
    PyErr_Format(PyExc_KeyError, "certificate spec has no %s", key);
    return false;
  }
  out = PyFloat_AsDouble(obj);
  return !(out == -1.0 && PyErr_Occurred());
}

bool attr_double(PyObject* obj, PyObject* name, double& out) {
  PyObject* a = PyObject_GetAttr(obj, name);
  if (!a) return false;
  out = PyFloat_AsDouble(a);
  Py_DECREF(a);
  return !(out == -1.0 && PyErr_Occurred());
}

bool attr_vec(PyObject* obj, const char* name, double* dst, Py_ssize_t n) {
  PyObject* a = PyObject_GetAttrString(obj, name);
  if (!a) return false;
  View w;
  const Py_ssize_t s[] = {n};
  const bool ok = w.open(a, name, Kind::f64, 1, s, false);
  if (ok) std::copy(w.f64(), w.f64() + n, dst);
  Py_DECREF(a);
  return ok;
}

void release(CertBind* b) {
  if (!b) return;
  for (auto& c : b->contacts) Py_XDECREF(c.obj);
  Py_XDECREF(b->model_obj);
  Py_XDECREF(b->data_obj);
  Py_XDECREF(b->s_weight);
  Py_XDECREF(b->s_mu);
  Py_XDECREF(b->s_fmin);
  Py_XDECREF(b->s_fmax);
  Py_XDECREF(b->s_anchor);
  delete b;
}

void capsule_release(PyObject* capsule) {
  release(static_cast<CertBind*>(PyCapsule_GetPointer(capsule, capsule_name)));
}

bool bind_contacts(CertBind* b, PyObject* spec) {
  PyObject* list = PyDict_GetItemString(spec, "contacts");
  if (!list || !PyList_Check(list)) {
    PyErr_SetString(PyExc_KeyError, "certificate spec has no contacts list");
    return false;
  }
  std::vector<std::int64_t> fids, sixd;
  if (!read_ints(spec, "frame_ids", fids) || !read_ints(spec, "sixd", sixd)) return false;
  const Py_ssize_t n = PyList_GET_SIZE(list);
  if (static_cast<Py_ssize_t>(fids.size()) != n || static_cast<Py_ssize_t>(sixd.size()) != n) {
    PyErr_SetString(PyExc_ValueError, "frame_ids / sixd do not match the contacts");
    return false;
  }
  for (Py_ssize_t i = 0; i < n; ++i) {
    ContactPar c;
    c.obj = PyList_GET_ITEM(list, i);
    Py_INCREF(c.obj);
    b->contacts.push_back(c);
    ContactPar& p = b->contacts.back();
    if (fids[i] < 0 || fids[i] >= b->model->nframes) {
      PyErr_Format(PyExc_ValueError, "frame_ids[%zd] = %lld is not a frame of the model", i,
                   static_cast<long long>(fids[i]));
      return false;
    }
    p.fid = static_cast<int>(fids[i]);
    p.sixd = sixd[i] != 0;
    PyObject* kd = PyUnicode_InternFromString("kd");
    PyObject* kp = PyUnicode_InternFromString("kp");
    const bool ok = attr_double(p.obj, kd, p.kd) && attr_double(p.obj, kp, p.kp);
    Py_XDECREF(kd);
    Py_XDECREF(kp);
    if (!ok) return false;
    if (p.sixd) {
      PyObject* a = PyObject_GetAttrString(p.obj, "corners");
      if (!a) return false;
      View w;
      const Py_ssize_t s[] = {4, 3};
      const bool okc = w.open(a, "corners", Kind::f64, 2, s, false);
      if (okc) p.corners = Eigen::Map<const Eigen::Matrix<double, 4, 3, Eigen::RowMajor>>(w.f64());
      Py_DECREF(a);
      if (!okc) return false;
    } else if (!attr_vec(p.obj, "normal", p.normal.data(), 3) || !attr_double(p.obj, b->s_mu, p.mu) ||
               !attr_double(p.obj, b->s_fmin, p.fmin) || !attr_double(p.obj, b->s_fmax, p.fmax)) {
      return false;
    }
    b->nrows += 6;
    b->nF += p.sixd ? 12 : 3;
  }
  return true;
}

CertBind* bind(PyObject* spec, PyObject* model_obj, PyObject* data_obj) {
  if (!PyDict_Check(spec)) {
    PyErr_SetString(PyExc_TypeError, "certificate spec must be a dict");
    return nullptr;
  }
  std::unique_ptr<CertBind, void (*)(CertBind*)> b(new CertBind(), release);
  b->model = as_model(model_obj);
  if (!b->model) return nullptr;
  b->data = as_data(data_obj, *b->model);
  if (!b->data) return nullptr;
  b->model_obj = model_obj;
  b->data_obj = data_obj;
  Py_INCREF(model_obj);
  Py_INCREF(data_obj);
  b->nv = b->model->nv;
  b->nq = b->model->nq;
  b->s_weight = PyUnicode_InternFromString("weight");
  b->s_mu = PyUnicode_InternFromString("mu");
  b->s_fmin = PyUnicode_InternFromString("f_min");
  b->s_fmax = PyUnicode_InternFromString("f_max");
  b->s_anchor = PyUnicode_InternFromString("anchor");
  if (!b->s_weight || !b->s_mu || !b->s_fmin || !b->s_fmax || !b->s_anchor) return nullptr;
  double kind = 0, nb = 0, qoff = 0;
  if (!get_double(spec, "kind", kind) || !get_double(spec, "nb", nb) || !get_double(spec, "qoff", qoff) ||
      !get_double(spec, "atol", b->atol) || !get_double(spec, "rtol", b->rtol))
    return nullptr;
  b->kind = static_cast<int>(kind);
  b->nb = static_cast<Py_ssize_t>(nb);
  b->qoff = static_cast<Py_ssize_t>(qoff);
  b->na = b->nv - b->nb;
  std::vector<std::int64_t> codes;
  if (!read_ints(spec, "codes", codes)) return nullptr;
  for (auto c : codes) {
    if (c < 0 || c > JOINT_VEL_V) {
      PyErr_Format(PyExc_ValueError, "unknown certificate check code %lld", static_cast<long long>(c));
      return nullptr;
    }
    b->codes.push_back(static_cast<int>(c));
  }
  const Py_ssize_t s_q[] = {b->nq}, s_v[] = {b->nv}, s_M[] = {b->nv, b->nv},
                   s_out[] = {2 * static_cast<Py_ssize_t>(codes.size())};
  if (!(b->q = open_f64(b.get(), spec, "q", 1, s_q, false)) || !(b->v = open_f64(b.get(), spec, "v", 1, s_v, false)) ||
      !(b->out = open_f64(b.get(), spec, "out", 1, s_out, true)))
    return nullptr;
  if (!read_ints(spec, "jl_q", b->jl_q) || !read_ints(spec, "jl_v", b->jl_v)) return nullptr;
  const Py_ssize_t nj = static_cast<Py_ssize_t>(b->jl_q.size());
  if (static_cast<Py_ssize_t>(b->jl_v.size()) != nj || !read_doubles(spec, "jl_lo", b->jl_lo, nj) ||
      !read_doubles(spec, "jl_hi", b->jl_hi, nj))
    return nullptr;
  for (Py_ssize_t i = 0; i < nj; ++i) {
    if (b->jl_q[i] < 0 || b->qoff + b->jl_q[i] >= b->nq || b->jl_v[i] < 0 || b->nb + b->jl_v[i] >= b->nv) {
      PyErr_SetString(PyExc_ValueError, "joint-limit index out of range");
      return nullptr;
    }
  }
  if (b->kind == 0) {
    if (!read_doubles(spec, "jl_vmax", b->jl_vmax, nj)) return nullptr;
    if (!(b->M = open_f64(b.get(), spec, "M", 2, s_M, false)) ||
        !(b->nle = open_f64(b.get(), spec, "nle", 1, s_v, false)) || !bind_contacts(b.get(), spec))
      return nullptr;
    const Py_ssize_t s_Jc[] = {b->nrows, b->nv}, s_Jf[] = {b->nF, b->nv}, s_ac[] = {b->nrows};
    if (!(b->Jc = open_f64(b.get(), spec, "Jc", 2, s_Jc, true)) ||
        !(b->Jf = open_f64(b.get(), spec, "Jf", 2, s_Jf, true)) ||
        !(b->ac = open_f64(b.get(), spec, "ac", 1, s_ac, true)))
      return nullptr;
    b->Mu.resize(b->nv);
    b->JfF.resize(b->nv);
    b->res.resize(b->nv);
    b->Ju.resize(b->nrows);
  } else {
    if (!read_ints(spec, "vl_v", b->vl_v) ||
        !read_doubles(spec, "vl_vmax", b->vl_vmax, static_cast<Py_ssize_t>(b->vl_v.size())))
      return nullptr;
    for (auto i : b->vl_v) {
      if (i < 0 || b->nb + i >= b->nv) {
        PyErr_SetString(PyExc_ValueError, "velocity-limit index out of range");
        return nullptr;
      }
    }
  }
  return b.release();
}

double inf_norm(const Eigen::Ref<const Eigen::VectorXd>& a) { return a.size() ? a.cwiseAbs().maxCoeff() : 0.0; }

Eigen::Matrix3d skew(const Eigen::Vector3d& p) {
  Eigen::Matrix3d S;
  S << 0.0, -p[2], p[1], p[2], 0.0, -p[0], -p[1], p[0], 0.0;
  return S;
}

/// J_c, J_f and J-dot_c v + Kd J_c v + Kp e of every contact, from the Data of this tick. Each
/// contact owns 6 rows of J_c (a point contact uses its 3 linear ones), written in place by
/// getFrameJacobian: it writes the frame's supporting columns only, the others stay the zeros of
/// the bound buffer (a frame's support does not change), so no per-tick clearing.
bool contact_terms(CertBind* b) {
  const pinocchio::Model& model = *b->model;
  pinocchio::Data& data = *b->data;
  const Py_ssize_t nv = b->nv;
  RowMap Jc(b->Jc, b->nrows, nv), Jf(b->Jf, b->nF, nv);
  VecMap ac(b->ac, b->nrows);
  CVecMap v(b->v, nv);
  Py_ssize_t i = 0, f = 0;
  for (ContactPar& c : b->contacts) {
    const int d = c.sixd ? 6 : 3;
    auto J6 = Jc.middleRows(i, 6);
    pinocchio::getFrameJacobian(model, data, static_cast<pinocchio::FrameIndex>(c.fid), pinocchio::LOCAL_WORLD_ALIGNED,
                                J6);
    const Eigen::Matrix<double, 6, 1> a = pinocchio::getFrameClassicalAcceleration(
        model, data, static_cast<pinocchio::FrameIndex>(c.fid), pinocchio::LOCAL_WORLD_ALIGNED).toVector();
    ac.segment(i, d) = a.head(d);
    if (c.kd != 0.0) ac.segment(i, d).noalias() += c.kd * (J6.topRows(d) * v);
    const pinocchio::SE3& oMf = data.oMf[static_cast<std::size_t>(c.fid)];
    if (c.kp != 0.0) {
      Eigen::Vector3d anchor;
      if (!attr_vec(c.obj, "anchor", anchor.data(), 3)) return false;
      ac.segment(i, 3) += c.kp * (oMf.translation() - anchor);
    }
    if (c.sixd) {
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector3d p = oMf.rotation() * c.corners.row(k).transpose();
        Jf.middleRows(f + 3 * k, 3) = J6.topRows(3) - skew(p) * J6.bottomRows(3);
      }
    } else {
      Jf.middleRows(f, 3) = J6.topRows(3);
    }
    i += 6;
    f += c.sixd ? 12 : 3;
  }
  return true;
}

/// (friction margin, normal-force margin, max |n.f|) over the force points; false on an attribute error.
bool force_margins(CertBind* b, const double* F, double& fr, double& nm, double& fn_max) {
  fr = nm = std::numeric_limits<double>::infinity();
  fn_max = 0.0;
  Py_ssize_t f0 = 0;
  for (ContactPar& c : b->contacts) {
    double w, mu = c.mu, fmin = c.fmin, fmax = c.fmax;
    if (!attr_double(c.obj, b->s_weight, w)) return false;
    if (c.sixd && (!attr_double(c.obj, b->s_mu, mu) || !attr_double(c.obj, b->s_fmin, fmin) ||
                   !attr_double(c.obj, b->s_fmax, fmax)))
      return false;
    const Eigen::Vector3d n =
        c.sixd ? Eigen::Vector3d(b->data->oMf[static_cast<std::size_t>(c.fid)].rotation().col(2)) : c.normal;
    const double share = c.sixd ? 0.25 : 1.0;
    const double hi = w * fmax * share;
    const double lo = std::min(fmin * share, hi);
    for (int k = 0; k < (c.sixd ? 4 : 1); ++k) {
      const Eigen::Map<const Eigen::Vector3d> fv(F + f0 + 3 * k);
      const double fn = n.dot(fv);
      const Eigen::Vector3d ft = fv - fn * n;
      fr = std::min(fr, mu * fn - std::sqrt(ft.dot(ft)));
      nm = std::min(nm, std::min(fn - lo, hi - fn));
      fn_max = std::max(fn_max, std::abs(fn));
    }
    f0 += c.sixd ? 12 : 3;
  }
  return true;
}

bool certify_dynamics(CertBind* b, const double* x, const double* tau, const double* tlim, double dt) {
  const Py_ssize_t nv = b->nv, nb = b->nb, na = b->na, K = static_cast<Py_ssize_t>(b->codes.size());
  CVecMap udot(x, nv), F(x + nv, b->nF), t(tau, na), h(b->nle, nv);
  RowMap M(b->M, nv, nv), Jf(b->Jf, b->nF, nv), Jc(b->Jc, b->nrows, nv);
  if (!b->contacts.empty() && !contact_terms(b)) return false;
  b->Mu.noalias() = M * udot;
  b->JfF.noalias() = Jf.transpose() * F;
  b->res = b->Mu + h - b->JfF;
  b->res.tail(na) -= t;
  const double s_eom = inf_norm(b->Mu) + inf_norm(h) + inf_norm(t) + inf_norm(b->JfF);
  double fr = 0, nm = 0, fn_max = 0;
  bool forces = false;
  const double atol = b->atol, rtol = b->rtol;
  const double inf = std::numeric_limits<double>::infinity();
  for (Py_ssize_t k = 0; k < K; ++k) {
    double val = 0.0, tol = 0.0;
    switch (b->codes[k]) {
      case EOM_BASE: val = inf_norm(b->res.head(nb)); tol = atol + rtol * s_eom; break;
      case EOM_JOINTS: val = inf_norm(b->res.tail(na)); tol = atol + rtol * s_eom; break;
      case CONTACT_ACC: {
        CVecMap ac(b->ac, b->nrows);
        b->Ju.setZero();  // (a point contact's rows 3..5 of J_c hold its angular Jacobian: not used)
        Py_ssize_t i = 0;
        for (const ContactPar& c : b->contacts) {
          const int d = c.sixd ? 6 : 3;
          b->Ju.segment(i, d).noalias() = Jc.middleRows(i, d) * udot;
          i += 6;
        }
        tol = atol + rtol * (inf_norm(b->Ju) + inf_norm(ac));
        b->Ju += ac;
        val = inf_norm(b->Ju);
        break;
      }
      case FRICTION:
      case NORMAL:
        if (!forces && !force_margins(b, x + nv, fr, nm, fn_max)) return false;
        forces = true;
        if (b->codes[k] == FRICTION) {
          val = fr;
          tol = 2 * atol + rtol * inf_norm(F);
        } else {
          val = nm;
          tol = atol + rtol * fn_max;
        }
        break;
      case TORQUE: {
        double m = inf, s = 0.0;
        for (Py_ssize_t i = 0; i < na; ++i) {
          m = std::min(m, tlim[i] - std::abs(tau[i]));
          if (std::isfinite(tlim[i])) s = std::max(s, std::abs(tlim[i]));
        }
        val = m;
        tol = atol + rtol * s;
        break;
      }
      case JOINT_POS:
      case JOINT_VEL: {
        double m = inf, s = 0.0;
        for (std::size_t i = 0; i < b->jl_q.size(); ++i) {
          const double q = b->q[b->qoff + b->jl_q[i]], v = b->v[nb + b->jl_v[i]], a = x[nb + b->jl_v[i]];
          if (b->codes[k] == JOINT_POS) {
            const double q1 = q + v * dt;
            const double p = q1 + 0.5 * a * dt * dt;
            m = std::min(m, std::min(p - std::min(b->jl_lo[i], q1), std::max(b->jl_hi[i], q1) - p));
            s = std::max(s, std::abs(p));
          } else {
            const double v1 = v + a * dt;
            m = std::min(m, std::max(b->jl_vmax[i], std::abs(v)) - std::abs(v1));
            s = std::max(s, std::abs(v1));
          }
        }
        val = m;
        tol = (b->codes[k] == JOINT_POS ? atol * 0.5 * dt * dt : atol * dt) + rtol * (1.0 + s);
        break;
      }
      default: break;
    }
    b->out[k] = val;
    b->out[K + k] = tol;
  }
  return true;
}

void certify_kinematics(CertBind* b, const double* x, double dt) {
  const Py_ssize_t K = static_cast<Py_ssize_t>(b->codes.size());
  const double inf = std::numeric_limits<double>::infinity();
  for (Py_ssize_t k = 0; k < K; ++k) {
    double m = inf, s = 0.0;
    if (b->codes[k] == JOINT_POS_V) {
      for (std::size_t i = 0; i < b->jl_q.size(); ++i) {
        const double q = b->q[b->qoff + b->jl_q[i]];
        const double p = q + x[b->nb + b->jl_v[i]] * dt;
        m = std::min(m, std::min(p - std::min(b->jl_lo[i], q), std::max(b->jl_hi[i], q) - p));
        s = std::max(s, std::abs(p));
      }
      b->out[K + k] = b->atol * dt + b->rtol * (1.0 + s);
    } else {
      for (std::size_t i = 0; i < b->vl_v.size(); ++i) {
        const double qd = x[b->nb + b->vl_v[i]];
        m = std::min(m, b->vl_vmax[i] - std::abs(qd));
        s = std::max(s, std::abs(qd));
      }
      b->out[K + k] = b->atol + b->rtol * (1.0 + s);
    }
    b->out[k] = m;
  }
}

}  // namespace

PyObject* bind_certificate(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 3) {
    PyErr_Format(PyExc_TypeError, "bind_certificate takes 3 arguments (spec, model, data), got %zd", nargs);
    return nullptr;
  }
  CertBind* b = bind(args[0], args[1], args[2]);
  if (!b) return nullptr;
  PyObject* capsule = PyCapsule_New(b, capsule_name, capsule_release);
  if (!capsule) release(b);
  return capsule;
}

PyObject* certify(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 5) {
    PyErr_Format(PyExc_TypeError, "certify takes 5 arguments (handle, x, tau, tau_limit, dt), got %zd", nargs);
    return nullptr;
  }
  auto* b = static_cast<CertBind*>(PyCapsule_GetPointer(args[0], capsule_name));
  if (!b) return nullptr;
  if (!data_matches(*b->model, *b->data)) return nullptr;
  const double dt = PyFloat_AsDouble(args[4]);
  if (dt == -1.0 && PyErr_Occurred()) return nullptr;
  View x, tau, tlim;
  const Py_ssize_t s_any[] = {-1}, s_na[] = {b->na};
  if (!x.open(args[1], "x", Kind::f64, 1, s_any, false)) return nullptr;
  if (x.size() < b->nv + b->nF) {
    PyErr_Format(PyExc_ValueError, "x has %zd entries, the certificate reads %zd", x.size(), b->nv + b->nF);
    return nullptr;
  }
  try {
    if (b->kind == 0) {
      if (!tau.open(args[2], "tau", Kind::f64, 1, s_na, false) ||
          !tlim.open(args[3], "tau_limit", Kind::f64, 1, s_na, false))
        return nullptr;
      if (!certify_dynamics(b, x.f64(), tau.f64(), tlim.f64(), dt)) return nullptr;
    } else {
      certify_kinematics(b, x.f64(), dt);
    }
  } catch (const std::exception& e) {
    PyErr_Format(PyExc_RuntimeError, "pinocchio: %s", e.what());
    return nullptr;
  }
  const Py_ssize_t K = static_cast<Py_ssize_t>(b->codes.size());
  Py_ssize_t first = -1;
  for (Py_ssize_t k = 0; k < K && first < 0; ++k) {
    const int c = b->codes[k];
    const bool residual = c == EOM_BASE || c == EOM_JOINTS || c == CONTACT_ACC;
    const double val = b->out[k], tol = b->out[K + k];
    if (!(residual ? val <= tol : val >= -tol)) first = k;
  }
  // (first failing check, this tick's values and tolerances as an immutable copy: the Certificate
  // keeps it, the bound buffer is reused next tick)
  PyObject* raw = PyBytes_FromStringAndSize(reinterpret_cast<const char*>(b->out),
                                            static_cast<Py_ssize_t>(2 * K * sizeof(double)));
  if (!raw) return nullptr;
  PyObject* idx = PyLong_FromSsize_t(first);
  if (!idx) {
    Py_DECREF(raw);
    return nullptr;
  }
  PyObject* out = PyTuple_Pack(2, idx, raw);
  Py_DECREF(idx);
  Py_DECREF(raw);
  return out;
}

}  // namespace wbc_kernel
