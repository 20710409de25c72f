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
#include <cstring>

namespace wbc_kernel {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMap = Eigen::Map<RowMatrix>;
using VecMap = Eigen::Map<Eigen::VectorXd>;
using CVecMap = Eigen::Map<const Eigen::VectorXd>;

enum class Kind { f64, i32 };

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
                   writable ? "writable " : "", kind == Kind::f64 ? "float64" : "int32");
      return false;
    }
    open_ = true;
    const char* fmt = buf_.format ? buf_.format : "B";
    if (fmt[0] == '<' || fmt[0] == '=' || fmt[0] == '@') ++fmt;
    const bool format_ok = kind == Kind::f64 ? (std::strcmp(fmt, "d") == 0 && buf_.itemsize == 8)
                                             : ((std::strcmp(fmt, "i") == 0 || std::strcmp(fmt, "l") == 0) &&
                                                buf_.itemsize == 4);
    if (!format_ok) {
      PyErr_Format(PyExc_ValueError, "%s must have dtype %s, got format '%s'", name,
                   kind == Kind::f64 ? "float64" : "int32", buf_.format ? buf_.format : "B");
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
