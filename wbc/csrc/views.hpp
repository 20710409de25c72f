// Checked views of Python buffers (numpy arrays) as Eigen maps.
//
// Every array that crosses into C++ goes through `View::open`: it requests the buffer with the
// C-contiguous flag, checks the item format (float64 or int32), the number of dimensions and each
// extent, and writability for outputs. A failed check sets a Python ValueError naming the argument
// and returns false, so no pointer of the wrong size or layout ever reaches Pinocchio. The thin
// Python wrapper (wbc/kernel.py) checks the same things first and raises wbc's InputError; these
// checks keep a direct call of wbc._kernel safe as well.
#pragma once

#include <Python.h>

#include <Eigen/Core>
#include <cstdint>
#include <cmath>
#include <cstring>

namespace wbc_kernel {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMatrix>;
using VecMap = Eigen::Map<Eigen::VectorXd>;
using CVecMap = Eigen::Map<const Eigen::VectorXd>;

enum class Kind { f64, i32, i64, b8 };

inline const char* kind_name(Kind k) {
  switch (k) {
    case Kind::f64: return "float64";
    case Kind::i32: return "int32";
    case Kind::i64: return "int64";
    default: return "bool";
  }
}

/// Whether a buffer's struct-module format and item size are those of `kind`.
inline bool format_is(const char* fmt, Py_ssize_t itemsize, Kind kind) {
  if (fmt[0] == '<' || fmt[0] == '=' || fmt[0] == '@') ++fmt;
  if (fmt[0] == 0 || fmt[1] != 0) return false;
  const char c = fmt[0];
  switch (kind) {
    case Kind::f64: return c == 'd' && itemsize == 8;
    case Kind::i32: return (c == 'i' || c == 'l') && itemsize == 4;
    case Kind::i64: return (c == 'l' || c == 'q') && itemsize == 8;
    default: return c == '?' && itemsize == 1;
  }
}

/// A released-on-destruction buffer view of one argument.
class View {
 public:
  View() = default;
  View(const View&) = delete;
  View& operator=(const View&) = delete;
  ~View() {
    if (open_) PyBuffer_Release(&buf_);
  }

  /// Open `obj` as a C-contiguous array of `kind` with `ndim` dimensions; `shape[i] < 0` accepts
  /// any extent in dimension i. Returns false with a ValueError set when anything differs.
  bool open(PyObject* obj, const char* name, Kind kind, int ndim, const Py_ssize_t* shape,
            bool writable) {
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &buf_, flags) != 0) {
      PyErr_Clear();
      PyErr_Format(PyExc_ValueError, "%s must be a %sC-contiguous %s array", name,
                   writable ? "writable " : "", kind_name(kind));
      return false;
    }
    open_ = true;
    if (!format_is(buf_.format ? buf_.format : "B", buf_.itemsize, kind)) {
      PyErr_Format(PyExc_ValueError, "%s must have dtype %s, got format '%s'", name, kind_name(kind),
                   buf_.format ? buf_.format : "B");
      return false;
    }
    if (buf_.ndim != ndim) {
      PyErr_Format(PyExc_ValueError, "%s must have %d dimension(s), got %d", name, ndim, buf_.ndim);
      return false;
    }
    for (int i = 0; i < ndim; ++i) {
      if (shape[i] >= 0 && buf_.shape[i] != shape[i]) {
        PyErr_Format(PyExc_ValueError, "%s has extent %zd in dimension %d, expected %zd", name,
                     buf_.shape[i], i, shape[i]);
        return false;
      }
    }
    return true;
  }

  Py_ssize_t extent(int i) const { return buf_.shape[i]; }
  Py_ssize_t size() const { return buf_.len / buf_.itemsize; }
  double* f64() const { return static_cast<double*>(buf_.buf); }
  const std::int32_t* i32() const { return static_cast<const std::int32_t*>(buf_.buf); }
  const std::int64_t* i64() const { return static_cast<const std::int64_t*>(buf_.buf); }
  const bool* b8() const { return static_cast<const bool*>(buf_.buf); }
  bool is_open() const { return open_; }

  /// The whole buffer as a (rows x cols) row-major map; `rows * cols` must equal size().
  RowMap rows(Eigen::Index r, Eigen::Index c) const { return RowMap(f64(), r, c); }
  VecMap vec() const { return VecMap(f64(), size()); }

 private:
  Py_buffer buf_{};
  bool open_ = false;
};

/// True when all `n` values are finite; otherwise sets ValueError naming `name` and the index.
inline bool all_finite(const double* x, Py_ssize_t n, const char* name) {
  for (Py_ssize_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i])) {
      PyErr_Format(PyExc_ValueError, "%s has a non-finite entry at index %zd", name, i);
      return false;
    }
  }
  return true;
}

}  // namespace wbc_kernel
