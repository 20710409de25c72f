// The strict levels' per-tick numeric work in C++: the equal-norm fill of DAQP's hierarchy and the
// hard-row polish (wbc/solvers/lexicographic.py is the reference, `WBC_KERNEL=0`; the math is in
// its module docstring and docs/theory.md §7.1).
//
// fill: for each soft level k with equality rows G_k (m_k rows, plan rows [e_k, e_k + m_k)):
//   K = G_k G_k^T, c_k^2 = tr K / M_k (M_k the power of two >= m_k), W_k = H_M[:, :m_k] U_k^T with
//   U_k the eigenvectors of K (each column's largest entry made positive, as the Python path does)
//   when K has an off-diagonal non-zero, else W_k = H_M[:, :m_k]; the layout's rows of the level
//   are W_k G_k (bounds W_k g_k), its inequality rows C_k with the slack column -c_k, the hard rows
//   copied; where the tie-break weights differ the variables are y (x = D y) and every G is G D.
// polish: x moved by the minimum-norm step onto the hard rows it misses by more than 1e-12
//   (1 + |bound|) (a Cholesky factor of Gr Gr^T, else a complete orthogonal decomposition).
#include "hierarchy.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <memory>
#include <vector>

#include "views.hpp"

namespace wbc_kernel {

namespace {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

/// One soft level of the layout (plan rows, layout rows and columns).
struct Level {
  Index eq0, me, M, dst;       // equality rows: plan rows [eq0, eq0 + me) -> layout rows [dst, dst + M)
  Index in0, p, srow, scol;    // inequality rows: plan rows [in0, in0 + p) -> layout rows [srow, ...), slacks
  MatrixXd Hd;                 // H_M[:, :me]
};

const char capsule_name[] = "wbc._kernel.Hierarchy";

}  // namespace

struct Hierarchy {
  Index m = 0, n = 0, cols = 0, rows = 0, mh = 0;
  View G, lo, hi, A, alo, ahi, d, eq;
  bool scaled = false;
  std::vector<Level> levels;
  MatrixXd K, U, W, Gr;
  RowMatrix Gy;  // G D, the rows in y (x = D y), when the variables are scaled
  VectorXd g, target, rr, z, xc, scale, b;
  double polish_tol = 1e-12, near_tol = 1e-8, hard_exact = 1e-10;  // (bind's tols: the Python path's)
  std::vector<Index> held;
};

namespace {

void release(PyObject* capsule) {
  delete static_cast<Hierarchy*>(PyCapsule_GetPointer(capsule, capsule_name));
}

MatrixXd hadamard_columns(Index M, Index m) {
  MatrixXd H = MatrixXd::Ones(1, 1);
  while (H.rows() < M) {
    const Index k = H.rows();
    MatrixXd N(2 * k, 2 * k);
    N << H, H, H, -H;
    H.swap(N);
  }
  return H.leftCols(m) / std::sqrt(static_cast<double>(M));
}

/// The eigenvectors of the symmetric K (columns, ascending eigenvalues), each column's entry of
/// largest magnitude made positive (the first such entry on a tie).
void canonical_eigenvectors(const MatrixXd& K, MatrixXd& U) {
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(K);
  U = es.eigenvectors();
  for (Index j = 0; j < U.cols(); ++j) {
    Index i = 0;
    U.col(j).cwiseAbs().maxCoeff(&i);
    if (U(i, j) < 0.0) U.col(j) = -U.col(j);
  }
}

bool meets(const Hierarchy& h, const RowMap& Gh, const double* lo, const double* hi, const bool* eq,
           const VectorXd& x, VectorXd& g) {
  g.noalias() = Gh * x;
  for (Index i = 0; i < h.mh; ++i) {
    double miss = std::max(lo[i] - g[i], g[i] - hi[i]);
    if (eq[i]) miss = std::max(miss, std::abs(g[i] - hi[i]));
    if (!(miss <= h.scale[i])) return false;
  }
  return true;
}

}  // namespace

PyObject* bind_hierarchy(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 11) {
    PyErr_Format(PyExc_TypeError,
                 "bind_hierarchy takes 11 arguments (G, lo, hi, A, a_lo, a_hi, d, hard_is_eq, spec, mh, tols), got %zd",
                 nargs);
    return nullptr;
  }
  auto h = std::make_unique<Hierarchy>();
  const Py_ssize_t any2[] = {-1, -1}, any1[] = {-1};
  if (!h->G.open(args[0], "G", Kind::f64, 2, any2, false)) return nullptr;
  h->m = h->G.extent(0);
  h->n = h->G.extent(1);
  const Py_ssize_t s_m[] = {h->m};
  if (!h->lo.open(args[1], "lo", Kind::f64, 1, s_m, false) || !h->hi.open(args[2], "hi", Kind::f64, 1, s_m, false) ||
      !h->A.open(args[3], "A", Kind::f64, 2, any2, true))
    return nullptr;
  h->rows = h->A.extent(0);
  h->cols = h->A.extent(1);
  const Py_ssize_t s_r[] = {h->rows};
  if (!h->alo.open(args[4], "a_lo", Kind::f64, 1, s_r, true) || !h->ahi.open(args[5], "a_hi", Kind::f64, 1, s_r, true) ||
      !h->d.open(args[6], "d", Kind::f64, 1, any1, false))
    return nullptr;
  h->scaled = h->d.size() != 0;
  if (h->scaled && h->d.size() != h->n) {
    PyErr_Format(PyExc_ValueError, "d has %zd entries, expected 0 or %zd", h->d.size(), h->n);
    return nullptr;
  }
  h->mh = PyLong_AsSsize_t(args[9]);
  if (PyErr_Occurred()) return nullptr;
  const Py_ssize_t s_mh[] = {h->mh};
  if (h->mh < 0 || h->mh > h->m || !h->eq.open(args[7], "hard_is_eq", Kind::b8, 1, s_mh, false)) {
    if (!PyErr_Occurred()) PyErr_Format(PyExc_ValueError, "mh = %zd is not within the plan's %zd rows", h->mh, h->m);
    return nullptr;
  }
  View tols;
  const Py_ssize_t s_3[] = {3};
  if (!tols.open(args[10], "tols", Kind::f64, 1, s_3, false)) return nullptr;
  h->polish_tol = tols.f64()[0];
  h->near_tol = tols.f64()[1];
  h->hard_exact = tols.f64()[2];
  View spec;
  const Py_ssize_t s_spec[] = {-1, 8};
  if (!spec.open(args[8], "spec", Kind::i64, 2, s_spec, false)) return nullptr;
  const std::int64_t* sp = spec.i64();
  for (Py_ssize_t k = 0; k < spec.extent(0); ++k, sp += 8) {
    Level L{sp[0], sp[1], sp[2], sp[3], sp[4], sp[5], sp[6], sp[7], MatrixXd()};
    const bool ok = L.me >= 0 && L.p >= 0 && L.M >= L.me && (L.me == 0 || L.M < 2 * L.me) &&
                    L.eq0 >= h->mh && L.eq0 + L.me <= h->m && L.in0 >= h->mh && L.in0 + L.p <= h->m &&
                    L.dst >= 0 && L.dst + L.M <= h->rows && L.srow >= 0 && L.srow + L.p <= h->rows &&
                    L.scol >= h->n && L.scol + L.p <= h->cols;
    if (!ok) {
      PyErr_Format(PyExc_ValueError, "spec row %zd does not fit the plan (%zd x %zd) and the layout (%zd x %zd)", k,
                   h->m, h->n, h->rows, h->cols);
      return nullptr;
    }
    L.Hd = hadamard_columns(L.M, L.me);
    h->levels.push_back(std::move(L));
  }
  h->g.resize(h->mh);
  h->target.resize(h->mh);
  h->scale.resize(h->mh);
  h->xc.resize(h->n);
  PyObject* capsule = PyCapsule_New(h.get(), capsule_name, release);
  if (capsule) h.release();
  return capsule;
}

PyObject* hierarchy_fill(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 1) {
    PyErr_Format(PyExc_TypeError, "hierarchy_fill takes 1 argument (handle), got %zd", nargs);
    return nullptr;
  }
  auto* h = static_cast<Hierarchy*>(PyCapsule_GetPointer(args[0], capsule_name));
  if (!h) return nullptr;
  const Index n = h->n;
  const RowMap Gx = h->G.rows(h->m, n);
  if (h->scaled) h->Gy.noalias() = Gx * CVecMap(h->d.f64(), n).asDiagonal();  // (norms equalised in y)
  const Eigen::Map<const RowMatrix> G(h->scaled ? h->Gy.data() : h->G.f64(), h->m, n);
  RowMap A = h->A.rows(h->rows, h->cols);
  const double* lo = h->lo.f64();
  const double* hi = h->hi.f64();
  double* alo = h->alo.f64();
  double* ahi = h->ahi.f64();
  A.topLeftCorner(h->mh, n) = G.topRows(h->mh);
  for (Index i = 0; i < h->mh; ++i) {
    alo[i] = lo[i];
    ahi[i] = hi[i];
  }
  for (Level& L : h->levels) {
    double c = 1.0;
    if (L.me > 0) {
      const auto Ge = G.middleRows(L.eq0, L.me);
      h->K.noalias() = Ge * Ge.transpose();
      const double tr = h->K.trace();
      if (!(tr > 0.0)) Py_RETURN_FALSE;  // (no norm to equalise)
      c = std::sqrt(tr / static_cast<double>(L.M));
      bool bent = false;
      for (Index i = 0; i < L.me && !bent; ++i)
        for (Index j = 0; j < L.me; ++j)
          if (i != j && h->K(i, j) != 0.0) {
            bent = true;
            break;
          }
      if (bent) {
        canonical_eigenvectors(h->K, h->U);
        h->W.noalias() = L.Hd * h->U.transpose();
      } else {
        h->W = L.Hd;
      }
      A.block(L.dst, 0, L.M, n).noalias() = h->W * Ge;
      h->b.noalias() = h->W * CVecMap(hi + L.eq0, L.me);
      for (Index i = 0; i < L.M; ++i) alo[L.dst + i] = ahi[L.dst + i] = h->b[i];
    }
    if (L.p > 0) {
      A.block(L.srow, 0, L.p, n) = G.middleRows(L.in0, L.p);
      for (Index i = 0; i < L.p; ++i) {
        A(L.srow + i, L.scol + i) = -c;
        alo[L.srow + i] = lo[L.in0 + i];
        ahi[L.srow + i] = hi[L.in0 + i];
      }
    }
  }
  Py_RETURN_TRUE;
}

PyObject* hierarchy_polish(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 2) {
    PyErr_Format(PyExc_TypeError, "hierarchy_polish takes 2 arguments (handle, x), got %zd", nargs);
    return nullptr;
  }
  auto* h = static_cast<Hierarchy*>(PyCapsule_GetPointer(args[0], capsule_name));
  if (!h) return nullptr;
  const Index n = h->n, mh = h->mh;
  View xv;
  const Py_ssize_t s_n[] = {n};
  if (!xv.open(args[1], "x", Kind::f64, 1, s_n, true)) return nullptr;
  VecMap x = xv.vec();
  const RowMap Gh(h->G.f64(), mh, n);
  const double* lo = h->lo.f64();
  const double* hi = h->hi.f64();
  const bool* eq = h->eq.b8();
  VectorXd& g = h->g;
  g.noalias() = Gh * x;
  bool missed = false;
  for (Index i = 0; i < mh; ++i) {
    const double t = eq[i] ? hi[i] : std::min(std::max(g[i], lo[i]), hi[i]);
    h->target[i] = t;
    missed = missed || std::abs(t - g[i]) > h->polish_tol * (1.0 + std::abs(t));
  }
  if (!missed) return PyLong_FromLong(0);
  h->held.clear();
  for (Index i = 0; i < mh; ++i) {
    const bool near_hi = g[i] >= hi[i] - h->near_tol * (1.0 + std::abs(hi[i]));
    const bool near_lo = g[i] <= lo[i] + h->near_tol * (1.0 + std::abs(lo[i]));
    if (eq[i]) h->target[i] = hi[i];
    else if (near_hi) h->target[i] = hi[i];
    else if (near_lo) h->target[i] = lo[i];
    if (eq[i] || near_hi || near_lo) h->held.push_back(i);
    h->scale[i] = h->hard_exact * (1.0 + std::min(std::abs(lo[i]), std::abs(hi[i])));
  }
  const Index r = static_cast<Index>(h->held.size());
  h->Gr.resize(r, n);
  h->rr.resize(r);
  for (Index k = 0; k < r; ++k) {
    h->Gr.row(k) = Gh.row(h->held[k]);
    h->rr[k] = h->target[h->held[k]] - g[h->held[k]];
  }
  VectorXd& xc = h->xc;
  Eigen::LLT<MatrixXd> llt(h->Gr * h->Gr.transpose());
  if (llt.info() == Eigen::Success) {
    h->z = llt.solve(h->rr);
    if (h->z.allFinite()) {
      xc = x + h->Gr.transpose() * h->z;
      if (meets(*h, Gh, lo, hi, eq, xc, g)) {
        x = xc;
        return PyLong_FromLong(1);
      }
    }
  }
  Eigen::CompleteOrthogonalDecomposition<MatrixXd> cod(h->Gr);
  cod.setThreshold(1e-12);
  xc = x + cod.solve(h->rr);
  if (xc.allFinite() && meets(*h, Gh, lo, hi, eq, xc, g)) {
    x = xc;
    return PyLong_FromLong(1);
  }
  xc = x;
  return PyLong_FromLong(meets(*h, Gh, lo, hi, eq, xc, g) ? 0 : 2);
}

}  // namespace wbc_kernel
