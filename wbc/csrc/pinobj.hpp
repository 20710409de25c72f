// The C++ Model/Data behind Pinocchio's Python objects (module.cpp defines these).
#pragma once

#include <Python.h>

#include "pinocchio/multibody.hpp"

namespace wbc_kernel {

/// The C++ Model behind a pinocchio.Model, or nullptr with TypeError set.
pinocchio::Model* as_model(PyObject* obj);

/// The C++ Data behind a pinocchio.Data created from `model`, or nullptr with an error set.
pinocchio::Data* as_data(PyObject* obj, const pinocchio::Model& model);

/// Whether `data` still has the sizes of `model` (ValueError set when not).
bool data_matches(const pinocchio::Model& model, const pinocchio::Data& data);

}  // namespace wbc_kernel
