// The compiled fill of a plan: the C++ twin of wbc/plan.py's gather() and fill() for the built-in
// row types, step for step in the same order of floating-point operations, so that both paths
// write the same buffers (the Python fill is the reference; tests/test_kernel.py compares them).
//
// Rows (docs/theory.md §3, §5-§6; all task rows pre-multiplied by sqrt(w)):
//   task, acceleration level   sqrt(w) J u-dot = sqrt(w) (a_ref + Kd v_ref) + sqrt(w) Kp e - sqrt(w) Kd J v - sqrt(w) J-dot v
//   task, velocity level       sqrt(w) J q-dot = sqrt(w) v_ref + sqrt(w) K e
//   with e = target - value for linear features and e = log3(R* R^T) for orientation rows;
//   contact motion             J_c u-dot = -J-dot_c v - Kd J_c v - Kp (r - r0)
//   dynamics                   [M_u  -J_f,u^T] (u-dot, F) = -h_u           (tau eliminated; full M otherwise)
//   torque limits              -tau_max - h_a <= M_a u-dot - J_f,a^T F <= tau_max - h_a  (full form: -tau_max <= tau <= tau_max)
//   (the physics rows are filled whenever the plan has them, zero contacts included: wbc.plan.PhysicsLayout)
//   friction                   pyramid rows C f <= 0, f_min <= n.f <= w f_max (6D: per corner, n the sole's z axis)
//   force regularisation       sqrt(w_reg) F = sqrt(w_reg) F_ref
//   joint limits               wbc/tasks/limits.py (JointLimits, JointVelocityLimits), both levels
#include "plan_fill.hpp"

#include "pinocchio/algorithm/centroidal.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/multibody.hpp"
#include "pinocchio/spatial.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <exception>
#include <memory>
#include <string>
#include <vector>

#include "pinobj.hpp"
#include "views.hpp"

namespace wbc_kernel {

using pinocchio::Data;
using pinocchio::Model;
using Mat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using Vec3 = Eigen::Vector3d;

namespace {
constexpr double BIG = 1e20;  // wbc.plan.BIG: the bound standing for "no bound"
}

/// One JointLimits (kind 0) or JointVelocityLimits (kind 1) block of rows, on the constraint's own arrays.
struct Limit {
  long kind = 0, row0 = 0, n = 0;
  View idx, lo, hi, vmax;
};

struct PlanFill {
  PyObject* model_obj = nullptr;  // strong references: the C++ objects stay alive while bound
  PyObject* data_obj = nullptr;
  Model* model = nullptr;
  Data* data = nullptr;
  // sizes and switches
  long nv = 0, nb = 0, nF = 0, n = 0, m = 0, K = 0, k = 0, R = 0, na = 0;
  long com_row = -1, joint_row = 0, dyn0 = 0, dyn1 = 0, tl0 = 0, tl1 = 0, reg0 = 0, reg1 = 0;
  bool acc = false, physics = false, eliminate_tau = true, c_has_kd = false, c_has_kp = false, jf_is_cJ = false,
       weight_share = true, floating = false;
  double mass = 0.0, weight_mg = 0.0;
  // gather
  View frame_ids, need_pose, Jfeat, drift, val, Jv, rot, joint_q, q, v, gravity;
  View G, lo, hi;
  // built-in tasks
  View t_src, t_dst, t_sw, t_skp, t_skd, t_sgain, t_tgt, t_c0, t_J, t_e, t_rhs, ori, ori_target;
  // contacts and physics
  View c_src, c_dst, c_kd, c_kp, c_anchor, c_rhs, c_J, jf_src, Jf, sixd, sixd_corners;
  View fr_normal_rows, fr_point_fmax, fr_point_fmin, fr_point_contact, fr6d, fr6d_par;
  View reg_contact, reg_coef, reg_sw, reg_fref, cweights, cw_share;
  // joint limits: per block (gain, a_max), copied from the constraint objects each tick
  std::vector<std::unique_ptr<Limit>> limits;
  View lim_head, lim_par;

  ~PlanFill() {
    Py_XDECREF(model_obj);
    Py_XDECREF(data_obj);
  }
};

namespace {

// ------------------------------------------------------------------------------------ binding
/// The plan's sources (a dict: record name -> object, wbc/kernel.py): a field "record.name" is
/// attribute `name` of source `record` (a key without a dot is an entry of the dict itself).
class Spec {
 public:
  explicit Spec(PyObject* d) : d_(d) {}

  bool integer(const char* key, long& out) const {
    PyObject* o = item(key);
    if (!o) return false;
    out = PyLong_AsLong(o);
    Py_DECREF(o);
    if (out == -1 && PyErr_Occurred()) {
      PyErr_Clear();
      PyErr_Format(PyExc_ValueError, "plan field %s must be an integer", key);
      return false;
    }
    return true;
  }
  bool flag(const char* key, bool& out) const {
    long x = 0;
    if (!integer(key, x)) return false;
    out = x != 0;
    return true;
  }
  bool real(const char* key, double& out) const {
    PyObject* o = item(key);
    if (!o) return false;
    out = PyFloat_AsDouble(o);
    Py_DECREF(o);
    if (out == -1.0 && PyErr_Occurred()) {
      PyErr_Clear();
      PyErr_Format(PyExc_ValueError, "plan field %s must be a number", key);
      return false;
    }
    return std::isfinite(out) || (PyErr_Format(PyExc_ValueError, "plan field %s is not finite", key), false);
  }
  /// A slice of rows (start, stop; step 1).
  bool rows(const char* key, long& start, long& stop) const {
    PyObject* o = item(key);
    if (!o) return false;
    Py_ssize_t a = 0, b = 0, st = 0;
    const bool ok = PySlice_Check(o) && PySlice_Unpack(o, &a, &b, &st) == 0 && st == 1;
    Py_DECREF(o);
    if (!ok) {
      PyErr_Clear();
      PyErr_Format(PyExc_ValueError, "plan field %s must be a slice of rows", key);
      return false;
    }
    start = static_cast<long>(a), stop = static_cast<long>(b);
    return true;
  }
  /// Array `key` of `kind` with extents `shape` (a negative extent: any).
  bool array(const char* key, View& out, Kind kind, int ndim, const Py_ssize_t* shape, bool writable) const {
    PyObject* o = item(key);
    if (!o) return false;
    const bool ok = out.open(o, key, kind, ndim, shape, writable);  // (the buffer holds its own reference)
    Py_DECREF(o);
    return ok;
  }
  bool array(const char* key, View& out, Kind kind, std::initializer_list<Py_ssize_t> shape,
             bool writable = false) const {
    return array(key, out, kind, static_cast<int>(shape.size()), shape.begin(), writable);
  }

 private:
  PyObject* item(const char* key) const {  // a new reference
    const char* dot = std::strchr(key, '.');
    if (!dot) {
      PyObject* o = PyDict_GetItemString(d_, key);  // borrowed
      if (!o) PyErr_Format(PyExc_KeyError, "plan sources have no entry %s", key);
      Py_XINCREF(o);
      return o;
    }
    const std::string record(key, dot);
    PyObject* src = PyDict_GetItemString(d_, record.c_str());  // borrowed
    if (!src) {
      PyErr_Format(PyExc_KeyError, "plan sources have no record %s (field %s)", record.c_str(), key);
      return nullptr;
    }
    PyObject* o = PyObject_GetAttrString(src, dot + 1);
    if (!o) {
      PyErr_Clear();
      PyErr_Format(PyExc_KeyError, "plan record %s has no field %s", record.c_str(), dot + 1);
    }
    return o;
  }
  PyObject* d_;
};

// ------------------------------------------------------------------------------------ the field table
/// The extents the bound arrays are checked against: sizes of the model, or sizes that the first
/// array of a block defines (DEF(d) in that array's extent; every later use must match it).
enum Dim : int {
  NV, NQ, NA, NFRAMES, N_F,             // the model; the contact forces (plan field layout.nF)
  K_FRAMES, M_ROWS, N_COLS, K_FEAT,     // the gather; G
  R_TASK, N_ORI,                        // the built-in task rows; their orientation entries
  C_ROWS, N_SOLES, N_CON, N_CON3, N_CON1, N_NORMAL, N_SOLEFR, N_LIM,  // contacts, friction, limits
  N_DIMS
};
constexpr int ANY = -1;        // any extent
constexpr int CJ = -2;         // contact.J's rows: any when J_f is the motion rows' Jacobian, else C_ROWS
constexpr int LIT = 1000;      // LIT + x: the literal extent x
constexpr int DEF0 = -1000;    // DEF(d): this extent defines d
constexpr int DEF(int d) { return DEF0 - d; }
constexpr int NO_RANGE = -1;

/// One bound array: its plan field ("record.name", wbc/plan_records.py), the member it opens, its
/// dtype, extents, writability, and for an index array the range [lo, hi) of its entries (hi a Dim).
struct ArrayField {
  const char* key;
  View PlanFill::*member;
  Kind kind;
  int ndim;
  int extent[3];
  bool writable;
  long lo;
  int hi;
};

struct FlagField { const char* key; bool PlanFill::*member; };
struct IntField { const char* key; long PlanFill::*member; };
struct RealField { const char* key; double PlanFill::*member; };
struct RowsField { const char* key; long PlanFill::*start; long PlanFill::*stop; };

constexpr FlagField FLAGS[] = {
    {"kernel.acc", &PlanFill::acc}, {"kernel.physics", &PlanFill::physics},
    {"layout.eliminate_tau", &PlanFill::eliminate_tau}, {"contact.has_kd", &PlanFill::c_has_kd},
    {"kernel.has_kp", &PlanFill::c_has_kp}, {"contact.jf_is_cJ", &PlanFill::jf_is_cJ},
    {"kernel.weight_share", &PlanFill::weight_share}, {"robot.floating_base", &PlanFill::floating}};
constexpr IntField INTS[] = {{"layout.nb", &PlanFill::nb}, {"layout.nF", &PlanFill::nF},
                             {"feat.com_row", &PlanFill::com_row}, {"feat.joint_row", &PlanFill::joint_row}};
constexpr RowsField ROWS[] = {{"dyn.dynamics", &PlanFill::dyn0, &PlanFill::dyn1},
                              {"dyn.torque_limits", &PlanFill::tl0, &PlanFill::tl1},
                              {"force_reg.rows", &PlanFill::reg0, &PlanFill::reg1}};
constexpr RealField REALS[] = {{"robot.mass", &PlanFill::mass}, {"force_reg.weight_mg", &PlanFill::weight_mg}};

constexpr bool RW = true, RO = false;
constexpr ArrayField ARRAYS[] = {
    // gather
    {"feat.frame_ids", &PlanFill::frame_ids, Kind::i64, 1, {DEF(K_FRAMES)}, RO, 0, NFRAMES},
    {"plan.G", &PlanFill::G, Kind::f64, 2, {DEF(M_ROWS), DEF(N_COLS)}, RW, 0, NO_RANGE},
    {"feat.Jfeat", &PlanFill::Jfeat, Kind::f64, 2, {DEF(K_FEAT), NV}, RW, 0, NO_RANGE},
    {"feat.need_pose", &PlanFill::need_pose, Kind::b8, 1, {K_FRAMES}, RO, 0, NO_RANGE},
    {"feat.drift", &PlanFill::drift, Kind::f64, 1, {K_FEAT}, RW, 0, NO_RANGE},
    {"feat.val", &PlanFill::val, Kind::f64, 1, {K_FEAT}, RW, 0, NO_RANGE},
    {"feat.Jv", &PlanFill::Jv, Kind::f64, 1, {K_FEAT}, RW, 0, NO_RANGE},
    {"feat.rot", &PlanFill::rot, Kind::f64, 3, {K_FRAMES, LIT + 3, LIT + 3}, RW, 0, NO_RANGE},
    {"feat.joint_q", &PlanFill::joint_q, Kind::i64, 1, {NA}, RO, 0, NQ},
    {"robot.q", &PlanFill::q, Kind::f64, 1, {NQ}, RO, 0, NO_RANGE},
    {"robot.v", &PlanFill::v, Kind::f64, 1, {NV}, RO, 0, NO_RANGE},
    {"robot.gravity", &PlanFill::gravity, Kind::f64, 1, {LIT + 3}, RO, 0, NO_RANGE},
    {"plan.lo", &PlanFill::lo, Kind::f64, 1, {M_ROWS}, RW, 0, NO_RANGE},
    {"plan.hi", &PlanFill::hi, Kind::f64, 1, {M_ROWS}, RW, 0, NO_RANGE},
    // built-in tasks
    {"tasks.src", &PlanFill::t_src, Kind::i64, 1, {DEF(R_TASK)}, RO, 0, K_FEAT},
    {"tasks.dst", &PlanFill::t_dst, Kind::i64, 1, {R_TASK}, RO, 0, M_ROWS},
    {"tasks.sw", &PlanFill::t_sw, Kind::f64, 1, {R_TASK}, RO, 0, NO_RANGE},
    {"tasks.skp", &PlanFill::t_skp, Kind::f64, 1, {R_TASK}, RO, 0, NO_RANGE},
    {"tasks.skd", &PlanFill::t_skd, Kind::f64, 1, {R_TASK}, RO, 0, NO_RANGE},
    {"tasks.sgain", &PlanFill::t_sgain, Kind::f64, 1, {R_TASK}, RO, 0, NO_RANGE},
    {"tasks.tgt", &PlanFill::t_tgt, Kind::f64, 1, {R_TASK}, RO, 0, NO_RANGE},
    {"tasks.c0", &PlanFill::t_c0, Kind::f64, 1, {R_TASK}, RO, 0, NO_RANGE},
    {"tasks.J", &PlanFill::t_J, Kind::f64, 2, {R_TASK, NV}, RW, 0, NO_RANGE},
    {"tasks.e", &PlanFill::t_e, Kind::f64, 1, {R_TASK}, RW, 0, NO_RANGE},
    {"tasks.rhs", &PlanFill::t_rhs, Kind::f64, 1, {R_TASK}, RW, 0, NO_RANGE},
    {"kernel.ori", &PlanFill::ori, Kind::i64, 2, {DEF(N_ORI), LIT + 6}, RO, 0, NO_RANGE},
    {"kernel.ori_target", &PlanFill::ori_target, Kind::f64, 3, {N_ORI, LIT + 3, LIT + 3}, RO, 0, NO_RANGE},
    // contacts and physics
    {"contact.src", &PlanFill::c_src, Kind::i64, 1, {DEF(C_ROWS)}, RO, 0, K_FEAT},
    {"contact.dst", &PlanFill::c_dst, Kind::i64, 1, {C_ROWS}, RO, 0, M_ROWS},
    {"contact.kd", &PlanFill::c_kd, Kind::f64, 1, {C_ROWS}, RO, 0, NO_RANGE},
    {"contact.kp", &PlanFill::c_kp, Kind::f64, 1, {C_ROWS}, RO, 0, NO_RANGE},
    {"contact.anchor", &PlanFill::c_anchor, Kind::f64, 1, {C_ROWS}, RO, 0, NO_RANGE},
    {"contact.rhs", &PlanFill::c_rhs, Kind::f64, 1, {C_ROWS}, RW, 0, NO_RANGE},
    {"contact.Jf", &PlanFill::Jf, Kind::f64, 2, {N_F, NV}, RW, 0, NO_RANGE},
    {"contact.J", &PlanFill::c_J, Kind::f64, 2, {CJ, NV}, RW, 0, NO_RANGE},
    {"contact.jf_src", &PlanFill::jf_src, Kind::i64, 1, {N_F}, RO, -1, K_FEAT},
    {"kernel.sixd", &PlanFill::sixd, Kind::i64, 2, {DEF(N_SOLES), LIT + 2}, RO, 0, NO_RANGE},
    {"kernel.sixd_corners", &PlanFill::sixd_corners, Kind::f64, 3, {N_SOLES, LIT + 4, LIT + 3}, RO, 0, NO_RANGE},
    {"contact.cweights", &PlanFill::cweights, Kind::f64, 1, {DEF(N_CON)}, RO, 0, NO_RANGE},
    {"force_reg.share", &PlanFill::cw_share, Kind::f64, 1, {N_CON}, RW, 0, NO_RANGE},
    {"friction.normal_rows", &PlanFill::fr_normal_rows, Kind::i64, 1, {DEF(N_NORMAL)}, RO, 0, M_ROWS},
    {"kernel.fr6d", &PlanFill::fr6d, Kind::i64, 2, {DEF(N_SOLEFR), LIT + 5}, RO, 0, NO_RANGE},
    {"force_reg.contact", &PlanFill::reg_contact, Kind::i64, 1, {N_CON3}, RO, 0, N_CON1},
    {"force_reg.coef", &PlanFill::reg_coef, Kind::f64, 1, {N_CON3}, RO, 0, NO_RANGE},
    {"force_reg.sw", &PlanFill::reg_sw, Kind::f64, 1, {N_CON3}, RO, 0, NO_RANGE},
    {"kernel.reg_fref", &PlanFill::reg_fref, Kind::f64, 1, {N_CON3}, RO, 0, NO_RANGE},
    {"friction.point_fmax", &PlanFill::fr_point_fmax, Kind::f64, 1, {N_NORMAL}, RO, 0, NO_RANGE},
    {"friction.point_fmin", &PlanFill::fr_point_fmin, Kind::f64, 1, {N_NORMAL}, RO, 0, NO_RANGE},
    {"friction.point_contact", &PlanFill::fr_point_contact, Kind::i64, 1, {N_NORMAL}, RO, 0, N_CON1},
    {"kernel.fr6d_par", &PlanFill::fr6d_par, Kind::f64, 2, {N_SOLEFR, LIT + 4}, RO, 0, NO_RANGE},
    // joint limits: per block (gain, a_max), copied from the constraint objects each tick
    {"kernel.lim_head", &PlanFill::lim_head, Kind::i64, 2, {DEF(N_LIM), LIT + 3}, RO, 0, NO_RANGE},
    {"kernel.lim_par", &PlanFill::lim_par, Kind::f64, 2, {N_LIM, LIT + 2}, RO, 0, NO_RANGE},
};

/// All entries of an index array in [lo, hi); ValueError naming it otherwise.
bool in_range(const View& a, long lo, long hi, const char* name) {
  const std::int64_t* x = a.i64();
  for (Py_ssize_t i = 0; i < a.size(); ++i) {
    if (x[i] < lo || x[i] >= hi) {
      PyErr_Format(PyExc_ValueError, "%s[%zd] = %lld is outside [%ld, %ld)", name, i,
                   static_cast<long long>(x[i]), lo, hi);
      return false;
    }
  }
  return true;
}

bool slice_ok(long a, long b, long m, const char* name) {
  if (0 <= a && a <= b && b <= m) return true;
  PyErr_Format(PyExc_ValueError, "plan rows %s = [%ld, %ld) are outside the %ld rows of G", name, a, b, m);
  return false;
}

/// Every scalar and array of the field tables, in order: each array's extents checked against the
/// sizes (those its block's first array defines), each index array's entries against their range.
bool bind_fields(PlanFill& p, const Spec& s, long dims[N_DIMS]) {
  for (const auto& f : FLAGS)
    if (!s.flag(f.key, p.*f.member)) return false;
  for (const auto& f : INTS)
    if (!s.integer(f.key, p.*f.member)) return false;
  for (const auto& f : ROWS)
    if (!s.rows(f.key, p.*f.start, p.*f.stop)) return false;
  for (const auto& f : REALS)
    if (!s.real(f.key, p.*f.member)) return false;
  p.nv = p.model->nv;
  p.na = p.nv - p.nb;
  if (p.nb < 0 || p.na < 0 || p.nF < 0 || !(p.mass > 0.0)) {
    PyErr_SetString(PyExc_ValueError, "plan fields: inconsistent nb, nF or mass");
    return false;
  }
  dims[NV] = p.nv, dims[NQ] = p.model->nq, dims[NA] = p.na, dims[NFRAMES] = p.model->nframes, dims[N_F] = p.nF;
  for (const auto& f : ARRAYS) {
    Py_ssize_t shape[3] = {-1, -1, -1};
    for (int i = 0; i < f.ndim; ++i) {
      const int e = f.extent[i];
      shape[i] = e >= LIT ? e - LIT : (e >= 0 ? dims[e] : (e == CJ && !p.jf_is_cJ ? dims[C_ROWS] : -1));
    }
    View& v = p.*f.member;
    if (!s.array(f.key, v, f.kind, f.ndim, shape, f.writable)) return false;
    for (int i = 0; i < f.ndim; ++i) {
      if (f.extent[i] <= DEF0) {
        const int d = DEF0 - f.extent[i];
        dims[d] = v.extent(i);
        if (d == N_CON) dims[N_CON3] = 3 * dims[N_CON], dims[N_CON1] = std::max(dims[N_CON], 1L);
      }
    }
    if (f.hi != NO_RANGE && !in_range(v, f.lo, dims[f.hi], f.key)) return false;
  }
  p.k = dims[K_FRAMES], p.m = dims[M_ROWS], p.n = dims[N_COLS], p.K = dims[K_FEAT], p.R = dims[R_TASK];
  return true;
}

/// The checks across fields that the table's extents do not express (the feature rows add up, the
/// orientation, sole and friction records point inside their buffers, the row blocks inside G).
bool check_records(PlanFill& p, const long dims[N_DIMS]) {
  const long nv = p.nv, nF = p.nF, k = p.k, m = p.m, K = p.K, R = p.R;
  if (p.n < nv + nF) {
    PyErr_Format(PyExc_ValueError, "plan.G has %ld columns, fewer than nv + nF = %ld", p.n, nv + nF);
    return false;
  }
  if (6 * k > K || (p.com_row >= 0 && p.com_row + 3 > K) || p.joint_row < 0 || p.joint_row + p.na != K) {
    PyErr_SetString(PyExc_ValueError, "plan feature rows (6 per frame, 3 for the CoM, one per joint) do not add up");
    return false;
  }
  for (long i = 0; i < dims[N_ORI]; ++i) {  // (e0, e1, slot, axis0, axis1, axis2): e[e0:e1] = log3(...)[axes]
    const std::int64_t* o = p.ori.i64() + 6 * i;
    bool ok = 0 <= o[0] && o[0] < o[1] && o[1] <= R && o[1] - o[0] <= 3 && 0 <= o[2] && o[2] < k;
    for (long j = 0; ok && j < o[1] - o[0]; ++j) ok = 0 <= o[3 + j] && o[3 + j] < 3;
    if (!ok) {
      PyErr_Format(PyExc_ValueError, "kernel.ori[%ld] is not (e0, e1, slot, axes) within the task rows", i);
      return false;
    }
  }
  if (p.jf_is_cJ && dims[C_ROWS] != nF) {
    PyErr_SetString(PyExc_ValueError, "contact.jf_is_cJ needs as many contact motion rows as force variables");
    return false;
  }
  for (long i = 0; i < dims[N_SOLES]; ++i) {
    const std::int64_t* x = p.sixd.i64() + 2 * i;
    if (x[0] < 0 || x[0] >= k || x[1] < 0 || x[1] + 12 > nF) {
      PyErr_Format(PyExc_ValueError, "kernel.sixd[%ld] (slot, force offset) is out of range", i);
      return false;
    }
  }
  const long ncon = dims[N_CON];
  for (long i = 0; i < dims[N_SOLEFR]; ++i) {  // (slot, row0, row1, f0, contact), (mu, n_faces, f_min, f_max)
    const std::int64_t* x = p.fr6d.i64() + 5 * i;
    const double nfaces = p.fr6d_par.f64()[4 * i + 1];
    // x[3] is the first column of the contact's forces in G (nv + its offset in F)
    if (x[0] < 0 || x[0] >= k || x[1] < 0 || x[2] > m || x[3] < nv || x[3] + 12 > nv + nF || x[4] < 0 ||
        x[4] >= ncon || !(nfaces >= 3 && nfaces <= 64) || x[2] - x[1] != 4 * (static_cast<long>(nfaces) + 1)) {
      PyErr_Format(PyExc_ValueError, "kernel.fr6d[%ld] (slot, rows, force offset, contact) is out of range", i);
      return false;
    }
  }
  const long nd = p.eliminate_tau ? p.nb : nv;
  return slice_ok(p.dyn0, p.dyn1, m, "dyn.dynamics") && slice_ok(p.tl0, p.tl1, m, "dyn.torque_limits") &&
         slice_ok(p.reg0, p.reg1, m, "force_reg.rows") &&
         (p.dyn1 == p.dyn0 || p.dyn1 - p.dyn0 == nd ||
          (PyErr_SetString(PyExc_ValueError, "plan dynamics rows do not match nb / nv"), false)) &&
         (p.tl1 == p.tl0 || p.tl1 - p.tl0 == p.na ||
          (PyErr_SetString(PyExc_ValueError, "plan torque-limit rows do not match na"), false)) &&
         (p.reg1 == p.reg0 || p.reg1 - p.reg0 == 3 * ncon ||
          (PyErr_SetString(PyExc_ValueError, "plan force-regularisation rows are not 3 per contact"), false));
}

/// The joint-limit blocks: per block its (kind, first row, rows) and the constraint's own arrays,
/// entries "lim<i>_idx", "lim<i>_vmax" (and for a JointLimits "lim<i>_lo", "lim<i>_hi") of the sources.
bool bind_limits(PlanFill& p, const Spec& s) {
  const long nl = p.lim_head.extent(0);
  for (long i = 0; i < nl; ++i) {
    auto L = std::make_unique<Limit>();
    const std::int64_t* h = p.lim_head.i64() + 3 * i;
    L->kind = h[0], L->row0 = h[1], L->n = h[2];
    if ((L->kind != 0 && L->kind != 1) || L->n < 0 || L->row0 < 0 || L->row0 + L->n > p.m) {
      PyErr_Format(PyExc_ValueError, "kernel.lim_head[%ld] (kind, first row, rows) is out of range", i);
      return false;
    }
    const std::string k_idx = "lim" + std::to_string(i) + "_idx", k_lo = "lim" + std::to_string(i) + "_lo",
                      k_hi = "lim" + std::to_string(i) + "_hi", k_vmax = "lim" + std::to_string(i) + "_vmax";
    if (!(s.array(k_idx.c_str(), L->idx, Kind::i64, {L->n}) && s.array(k_vmax.c_str(), L->vmax, Kind::f64, {L->n}) &&
          in_range(L->idx, 0, p.na, k_idx.c_str())))
      return false;
    if (L->kind == 0 &&
        !(s.array(k_lo.c_str(), L->lo, Kind::f64, {L->n}) && s.array(k_hi.c_str(), L->hi, Kind::f64, {L->n})))
      return false;
    p.limits.push_back(std::move(L));
  }
  return true;
}

bool bind_all(PlanFill& p, const Spec& s) {
  long dims[N_DIMS] = {};
  return bind_fields(p, s, dims) && check_records(p, dims) && bind_limits(p, s);
}

// ------------------------------------------------------------------------------------ one tick
inline Vec3 cross(const Vec3& a, const Vec3& b) {  // np.cross's formula, term for term
  return Vec3(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]);
}

inline double norm3(const Vec3& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

/// Frame Jacobians, drifts, positions and rotations; CoM rows; joint positions (plan.gather).
void gather(PlanFill& p) {
  const Model& model = *p.model;
  Data& data = *p.data;
  const long nv = p.nv;
  RowMap Jfeat = p.Jfeat.rows(p.K, nv);
  double* drift = p.drift.f64();
  double* val = p.val.f64();
  for (long s = 0; s < p.k; ++s) {
    const auto fid = static_cast<pinocchio::FrameIndex>(p.frame_ids.i64()[s]);
    auto J = Jfeat.middleRows(6 * s, 6);
    J.setZero();
    pinocchio::getFrameJacobian(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED, J);  // also sets oMf[fid]
    if (p.acc) {
      const pinocchio::Motion a = pinocchio::getFrameClassicalAcceleration(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED);
      Eigen::Map<Eigen::Matrix<double, 6, 1>> d(drift + 6 * s);
      d = a.toVector();
    }
    if (p.need_pose.b8()[s]) {
      const pinocchio::SE3& oMf = data.oMf[fid];
      Eigen::Map<Vec3> pos(val + 6 * s);
      Eigen::Map<Mat3> Rs(p.rot.f64() + 9 * s);
      pos = oMf.translation();
      Rs = oMf.rotation();
    }
  }
  if (p.com_row >= 0) {
    const long c = p.com_row;
    Jfeat.middleRows(c, 3) = data.Jcom;
    Eigen::Map<Vec3>(val + c) = data.com[0];
    if (p.acc) {  // RobotModel.com_drift: c-ddot at zero generalized acceleration
      Eigen::Map<Vec3> cd(drift + c);
      if (p.floating) {
        // b = nle - g, g = J_com^T (-m g0); (A_g-dot v)_lin = R_base b[:3]
        const Vec3 mg = -p.mass * Eigen::Map<const Vec3>(p.gravity.f64());
        const Vec3 g3 = data.Jcom.leftCols(3).transpose() * mg;
        const Vec3 b3 = data.nle.head<3>() - g3;
        const Vec3 f_lin = data.oMi[1].rotation() * b3;
        cd = f_lin / p.mass;
      } else {
        pinocchio::computeCentroidalMomentumTimeVariation(model, data, CVecMap(p.q.f64(), model.nq),
                                                          CVecMap(p.v.f64(), nv), Eigen::VectorXd::Zero(nv));
        cd = data.dhg.linear() / p.mass;
      }
    }
  }
  const double* q = p.q.f64();
  const std::int64_t* jq = p.joint_q.i64();
  for (long j = 0; j < p.na; ++j) val[p.joint_row + j] = q[jq[j]];
}

/// Built-in task rows (the first part of plan.fill).
void fill_tasks(PlanFill& p) {
  const long R = p.R, nv = p.nv;
  if (R == 0) return;
  const std::int64_t* src = p.t_src.i64();
  const std::int64_t* dst = p.t_dst.i64();
  const double *sw = p.t_sw.f64(), *skp = p.t_skp.f64(), *skd = p.t_skd.f64(), *sgain = p.t_sgain.f64(),
               *tgt = p.t_tgt.f64(), *c0 = p.t_c0.f64(), *val = p.val.f64(), *drift = p.drift.f64();
  double *e = p.t_e.f64(), *rhs = p.t_rhs.f64(), *lo = p.lo.f64(), *hi = p.hi.f64();
  for (long r = 0; r < R; ++r) e[r] = tgt[r] - val[src[r]];
  for (long i = 0; i < p.ori.extent(0); ++i) {  // orientation rows: e = log3(R* R^T), world axes
    const std::int64_t* o = p.ori.i64() + 6 * i;
    const Mat3 Rt = Eigen::Map<const Mat3>(p.ori_target.f64() + 9 * i);
    const Mat3 Rs = Eigen::Map<const Mat3>(p.rot.f64() + 9 * o[2]);
    const Eigen::Matrix3d D = Rt * Rs.transpose();  // column-major: what log3 takes
    const Vec3 ev = pinocchio::log3(D);
    for (long j = 0; j < o[1] - o[0]; ++j) e[o[0] + j] = ev[o[3 + j]];
  }
  RowMap Jfeat = p.Jfeat.rows(p.K, nv);
  if (p.acc) {
    Eigen::Map<Eigen::VectorXd> Jv(p.Jv.f64(), p.K);
    Jv.noalias() = Jfeat * CVecMap(p.v.f64(), nv);
    for (long r = 0; r < R; ++r) {
      double x = skp[r] * e[r];
      x -= Jv[src[r]] * skd[r];
      x += c0[r];
      x -= drift[src[r]] * sw[r];
      rhs[r] = x;
    }
  } else {
    for (long r = 0; r < R; ++r) rhs[r] = sgain[r] * e[r] + c0[r];
  }
  RowMap tJ = p.t_J.rows(R, nv);
  RowMap G = p.G.rows(p.m, p.n);
  for (long r = 0; r < R; ++r) {
    tJ.row(r) = Jfeat.row(src[r]) * sw[r];
    G.row(dst[r]).head(nv) = tJ.row(r);
    lo[dst[r]] = rhs[r];
    hi[dst[r]] = rhs[r];
  }
}

/// A sole's pyramid about its own axes (Contact6D.force_inequalities): faces along +-t1, +-t2.
void pyramid_basis(double mu, int n_faces, const Vec3& t1, const Vec3& t2, const Vec3& nn,
                   Eigen::Ref<RowMatrix> out) {
  const double mu_in = mu * std::cos(M_PI / n_faces);
  for (int a = 0; a < n_faces; ++a) {
    const double ang = 2 * M_PI * a / n_faces;
    const double ca = std::cos(ang), sa = std::sin(ang);
    for (int j = 0; j < 3; ++j) out(a, j) = ca * t1[j] + sa * t2[j] - mu_in * nn[j];
  }
}

/// Dynamics, contact motion, friction, torque limits and force regularisation (plan._fill_physics).
void fill_physics(PlanFill& p, const double* tau_max) {
  const long nv = p.nv, nb = p.nb, nF = p.nF, K = p.K;
  const Data& data = *p.data;
  RowMap G = p.G.rows(p.m, p.n);
  RowMap Jfeat = p.Jfeat.rows(K, nv);
  RowMap Jf = p.Jf.rows(nF, nv);
  double *lo = p.lo.f64(), *hi = p.hi.f64();
  const double* w = p.cweights.f64();
  const double* v = p.v.f64();
  // contact motion
  const long nc = p.c_src.extent(0);
  if (nc) {
    const std::int64_t* src = p.c_src.i64();
    const std::int64_t* dst = p.c_dst.i64();
    RowMap cJ = p.jf_is_cJ ? Jf : p.c_J.rows(nc, nv);
    double* rhs = p.c_rhs.f64();
    for (long r = 0; r < nc; ++r) {
      cJ.row(r) = Jfeat.row(src[r]);
      rhs[r] = -p.drift.f64()[src[r]];
    }
    if (p.c_has_kd) {
      const Eigen::VectorXd cJv = cJ * CVecMap(v, nv);
      for (long r = 0; r < nc; ++r) rhs[r] -= p.c_kd.f64()[r] * cJv[r];
    }
    if (p.c_has_kp) {
      for (long r = 0; r < nc; ++r) rhs[r] -= p.c_kp.f64()[r] * (p.val.f64()[src[r]] - p.c_anchor.f64()[r]);
    }
    for (long r = 0; r < nc; ++r) {
      G.row(dst[r]).head(nv) = cJ.row(r);
      lo[dst[r]] = rhs[r];
      hi[dst[r]] = rhs[r];
    }
  }
  // force Jacobian: point rows from the features, 6D corners J_lin - [R c]x J_ang
  if (!p.jf_is_cJ) {
    const std::int64_t* js = p.jf_src.i64();
    for (long r = 0; r < nF; ++r)
      if (js[r] >= 0) Jf.row(r) = Jfeat.row(js[r]);
    for (long i = 0; i < p.sixd.extent(0); ++i) {
      const long s = p.sixd.i64()[2 * i], f0 = p.sixd.i64()[2 * i + 1];
      const Mat3 Rm = Eigen::Map<const Mat3>(p.rot.f64() + 9 * s);
      const auto Jl = Jfeat.middleRows(6 * s, 3);
      const auto Ja = Jfeat.middleRows(6 * s + 3, 3);
      for (long j = 0; j < 4; ++j) {
        const Vec3 r = Rm * Eigen::Map<const Vec3>(p.sixd_corners.f64() + 12 * i + 3 * j);
        auto Jc = Jf.middleRows(f0 + 3 * j, 3);
        for (long col = 0; col < nv; ++col) {  // v_corner = v + w x r = v - [r]x w
          Jc(0, col) = Jl(0, col) - (r[1] * Ja(2, col) - r[2] * Ja(1, col));
          Jc(1, col) = Jl(1, col) - (r[2] * Ja(0, col) - r[0] * Ja(2, col));
          Jc(2, col) = Jl(2, col) - (r[0] * Ja(1, col) - r[1] * Ja(0, col));
        }
      }
    }
  }
  const Eigen::MatrixXd& M = data.M;  // symmetric (robot.update / the binding symmetrise it)
  const Eigen::VectorXd& h = data.nle;
  if (p.dyn1 > p.dyn0) {  // [M_u  -J_f,u^T] x = -h_u  (tau eliminated) ; [M  -J_f^T  -S^T] x = -h
    const long nd = p.dyn1 - p.dyn0;
    G.block(p.dyn0, 0, nd, nv) = M.topRows(nd);
    G.block(p.dyn0, nv, nd, nF) = -Jf.leftCols(nd).transpose();
    for (long r = 0; r < nd; ++r) lo[p.dyn0 + r] = hi[p.dyn0 + r] = -h[r];
  }
  if (p.tl1 > p.tl0 && p.eliminate_tau) {  // tau = M_a udot + h_a - J_f,a^T F within +-tau_max
    const long na = p.na;
    G.block(p.tl0, 0, na, nv) = M.bottomRows(na);
    G.block(p.tl0, nv, na, nF) = -Jf.rightCols(na).transpose();
    for (long r = 0; r < na; ++r) {
      lo[p.tl0 + r] = -(tau_max[r] + h[nb + r]);
      hi[p.tl0 + r] = tau_max[r] - h[nb + r];
    }
  } else if (p.tl1 > p.tl0) {  // full form: the tau block itself within +-tau_max
    for (long r = 0; r < p.na; ++r) {
      lo[p.tl0 + r] = -tau_max[r];
      hi[p.tl0 + r] = tau_max[r];
    }
  }
  // friction: point contacts' normal-force rows follow the ramp; 6D rows follow the sole
  for (long i = 0; i < p.fr_normal_rows.extent(0); ++i) {
    const long row = p.fr_normal_rows.i64()[i];
    const double fmax = w[p.fr_point_contact.i64()[i]] * p.fr_point_fmax.f64()[i];
    hi[row] = fmax;
    lo[row] = std::min(p.fr_point_fmin.f64()[i], fmax);
  }
  for (long i = 0; i < p.fr6d.extent(0); ++i) {
    const std::int64_t* x = p.fr6d.i64() + 5 * i;
    const double* par = p.fr6d_par.f64() + 4 * i;
    const int nfaces = static_cast<int>(par[1]);
    const long row0 = x[1], f0 = x[3], mrows = nfaces + 1;
    const Mat3 Rm = Eigen::Map<const Mat3>(p.rot.f64() + 9 * x[0]);
    const Vec3 nrm = Rm.col(2);
    RowMatrix pyr(nfaces, 3);
    pyramid_basis(par[0], nfaces, Rm.col(0), Rm.col(1), nrm, pyr);
    const double fmax = w[x[4]] * par[3] / 4;
    G.block(row0, f0, 4 * mrows, 12).setZero();
    for (long c = 0; c < 4; ++c) {
      const long r0 = row0 + c * mrows;
      G.block(r0, f0 + 3 * c, nfaces, 3) = pyr;
      G.block(r0 + nfaces, f0 + 3 * c, 1, 3) = nrm.transpose();
      for (long r = 0; r < nfaces; ++r) {
        lo[r0 + r] = -BIG;
        hi[r0 + r] = 0.0;
      }
      lo[r0 + nfaces] = std::clamp(std::min(par[2] / 4, fmax), -BIG, BIG);  // np.clip(l, -BIG, BIG)
      hi[r0 + nfaces] = std::clamp(fmax, -BIG, BIG);
    }
  }
  // force regularisation  sqrt(w_reg) (F_net - F_ref), 3 rows per contact (its net force)
  if (p.reg1 > p.reg0) {
    double* ref = lo + p.reg0;
    const long ncon = p.cweights.extent(0), nr = 3 * ncon;
    if (p.weight_share) {  // each contact's share of m g along its normal, by ramp weight
      double tot = 0.0;
      for (long c = 0; c < ncon; ++c) tot += w[c];
      const double share = tot > 0 ? p.weight_mg / tot : 0.0;
      double* cs = p.cw_share.f64();
      for (long c = 0; c < ncon; ++c) cs[c] = w[c] * share;
      for (long j = 0; j < nr; ++j) ref[j] = cs[p.reg_contact.i64()[j]] * p.reg_coef.f64()[j];
    } else {  // the contacts' own references (net of a sole's corners), summed by wbc/kernel.py
      for (long j = 0; j < nr; ++j) ref[j] = p.reg_fref.f64()[j] * p.reg_sw.f64()[j];
    }
    for (long j = 0; j < nr; ++j) hi[p.reg0 + j] = ref[j];
  }
}

/// Joint limit rows: C = selection of the limited joints' velocity columns, bounds as in
/// wbc/tasks/limits.py term for term, clipped to +-BIG as plan.fill clips a constraint's bounds.
void fill_limits(PlanFill& p, double dt) {
  RowMap G = p.G.rows(p.m, p.n);
  double *lo = p.lo.f64(), *hi = p.hi.f64();
  const double *q = p.q.f64(), *v = p.v.f64();
  const long qoff = p.floating ? 7 : 0;
  const double dt2 = dt * dt;  // Python's dt**2
  for (std::size_t b = 0; b < p.limits.size(); ++b) {
    const Limit& L = *p.limits[b];
    const double gain = p.lim_par.f64()[2 * b], a_max = p.lim_par.f64()[2 * b + 1];
    const std::int64_t* idx = L.idx.i64();
    const double* vmax = L.vmax.f64();
    for (long i = 0; i < L.n; ++i) {
      const long row = L.row0 + i;
      G.row(row).head(p.nv).setZero();
      G(row, p.nb + idx[i]) = 1.0;
      double l, u;
      const double vi = v[p.nb + idx[i]];
      if (L.kind == 1) {  // JointVelocityLimits
        if (p.acc) {
          l = (-vmax[i] - vi) / dt;
          u = (vmax[i] - vi) / dt;
        } else {
          l = -vmax[i];
          u = vmax[i];
        }
      } else {  // JointLimits
        const double qi = q[qoff + idx[i]], ql = L.lo.f64()[i], qh = L.hi.f64()[i];
        if (p.acc) {
          const double hi_p = 2.0 * (qh - qi - vi * dt) / dt2;
          const double lo_p = 2.0 * (ql - qi - vi * dt) / dt2;
          const double d_hi = std::max(qh - qi - vi * dt, 0.0);
          const double d_lo = std::max(qi + vi * dt - ql, 0.0);
          const double hi_v = (std::sqrt(2 * a_max * d_hi) - vi) / dt;
          const double lo_v = (-std::sqrt(2 * a_max * d_lo) - vi) / dt;
          const double hi_vm = (vmax[i] - vi) / dt, lo_vm = (-vmax[i] - vi) / dt;
          u = std::min(std::min(hi_p, hi_v), hi_vm);
          l = std::max(std::max(lo_p, lo_v), lo_vm);
        } else {
          l = std::max(-vmax[i], gain * (ql - qi) / dt);
          u = std::min(vmax[i], gain * (qh - qi) / dt);
        }
        const double l2 = std::min(l, u), u2 = std::max(u, l);
        l = l2, u = u2;
      }
      lo[row] = std::clamp(l, -BIG, BIG);
      hi[row] = std::clamp(u, -BIG, BIG);
    }
  }
}

}  // namespace

PlanFill* bind_plan(PyObject* sources, PyObject* model_obj, PyObject* data_obj) {
  if (!PyDict_Check(sources)) {
    PyErr_SetString(PyExc_TypeError, "bind_plan: the plan sources must be a dict");
    return nullptr;
  }
  auto p = std::make_unique<PlanFill>();
  p->model = as_model(model_obj);
  if (!p->model) return nullptr;
  p->data = as_data(data_obj, *p->model);
  if (!p->data) return nullptr;
  Py_INCREF(model_obj);
  Py_INCREF(data_obj);
  p->model_obj = model_obj;
  p->data_obj = data_obj;
  if (!bind_all(*p, Spec(sources))) return nullptr;
  return p.release();
}

void release_plan(PlanFill* plan) { delete plan; }

bool fill_plan(PlanFill* p, PyObject* tau_limit, double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) {
    PyErr_Format(PyExc_ValueError, "dt must be positive and finite, got %g", dt);
    return false;
  }
  if (p->model->nv != p->nv || !data_matches(*p->model, *p->data)) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "the model changed since the plan was bound");
    return false;
  }
  View tau;
  const Py_ssize_t s_tau[] = {p->na};
  if (!tau.open(tau_limit, "tau_limit", Kind::f64, 1, s_tau, false)) return false;
  try {
    gather(*p);
    fill_tasks(*p);
    if (p->physics) fill_physics(*p, tau.f64());
    fill_limits(*p, dt);
  } catch (const std::exception& e) {
    PyErr_Format(PyExc_RuntimeError, "pinocchio: %s", e.what());
    return false;
  }
  return true;
}

PyObject* rows_finite(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 6) {
    PyErr_Format(PyExc_TypeError, "rows_finite takes 6 arguments (G, lo, hi, sense, max_row, big), got %zd", nargs);
    return nullptr;
  }
  View G, lo, hi, sense;
  const Py_ssize_t any2[] = {-1, -1};
  if (!G.open(args[0], "G", Kind::f64, 2, any2, false)) return nullptr;
  const Py_ssize_t s_m[] = {G.extent(0)};
  if (!lo.open(args[1], "lo", Kind::f64, 1, s_m, false) || !hi.open(args[2], "hi", Kind::f64, 1, s_m, false) ||
      !sense.open(args[3], "sense", Kind::i32, 1, s_m, false))
    return nullptr;
  const double max_row = PyFloat_AsDouble(args[4]);
  if (max_row == -1.0 && PyErr_Occurred()) return nullptr;
  const double big = PyFloat_AsDouble(args[5]);
  if (big == -1.0 && PyErr_Occurred()) return nullptr;
  const double* g = G.f64();
  bool ok = true;  // (written as !(a <= b): false for NaN)
  for (Py_ssize_t i = 0, k = G.size(); i < k; ++i) ok &= std::abs(g[i]) <= max_row;
  const double *l = lo.f64(), *h = hi.f64();
  const std::int32_t* s = sense.i32();
  for (Py_ssize_t i = 0, m = G.extent(0); i < m; ++i) {
    ok &= l[i] >= -big && h[i] <= big;
    if (s[i] == 5) ok &= std::abs(h[i]) <= max_row;
  }
  return PyBool_FromLong(ok);
}

}  // namespace wbc_kernel
