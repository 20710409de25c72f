// The certificate of a solution in C++ (wbc/certificate.py is the reference; see certificate.cpp).
#pragma once

#include <Python.h>

namespace wbc_kernel {

struct CertBind;

/// bind_certificate(spec, model, data) -> handle: open the robot's M, nle, q, v buffers, the
/// certificate's work and output buffers and the contact objects of `spec` (a dict built by
/// wbc/certificate.py) once, every index checked.
PyObject* bind_certificate(PyObject*, PyObject* const* args, Py_ssize_t nargs);

/// certify(handle, x, tau, tau_limit, dt) -> (int, bytes): this tick's values and tolerances into the
/// bound output buffer; the index of the first check that fails (-1 when all hold) and a copy of
/// the buffer (float64 values, then tolerances).
PyObject* certify(PyObject*, PyObject* const* args, Py_ssize_t nargs);

}  // namespace wbc_kernel
