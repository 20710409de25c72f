// The strict levels' per-tick numeric work in C++ (wbc/solvers/lexicographic.py is the reference).
#pragma once

#include <Python.h>

namespace wbc_kernel {

struct Hierarchy;

/// bind_hierarchy(G, lo, hi, A, a_lo, a_hi, d, hard_is_eq, spec, mh, tols) -> handle: the plan's row
/// buffers (G m x n, lo, hi), the layout's (A, a_lo, a_hi, written by hierarchy_fill), the variable
/// scale d (n, or empty: none), the hard rows' equality mask (mh), one int64 row per soft level
/// (eq0, me, M, dst, in0, p, srow, scol: see hierarchy.cpp) and tols = (polish_tol, near_tol,
/// hard_exact), each checked once.
PyObject* bind_hierarchy(PyObject*, PyObject* const* args, Py_ssize_t nargs);

/// hierarchy_fill(handle) -> bool: the plan's current rows into the layout (False: a level's
/// equality rows are all zero).
PyObject* hierarchy_fill(PyObject*, PyObject* const* args, Py_ssize_t nargs);

/// hierarchy_polish(handle, x) -> int: x (n) moved in place onto the hard rows; 0 unchanged, 1
/// polished, 2 the rows are missed by more than hard_exact (1 + |bound|) either way.
PyObject* hierarchy_polish(PyObject*, PyObject* const* args, Py_ssize_t nargs);

}  // namespace wbc_kernel
