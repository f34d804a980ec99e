// Python.h for the limited C API of the project's minimum CPython (setup.py passes
// EDGESTEREO_PY_LIMITED_API, 3.9): one build of _C serves every CPython from there
// on. torch's build helper defines Py_LIMITED_API as its own minimum (3.10), so the
// value is set here, before Python.h is read.
#pragma once

#ifdef EDGESTEREO_PY_LIMITED_API
#undef Py_LIMITED_API
#define Py_LIMITED_API EDGESTEREO_PY_LIMITED_API
#endif
#include <Python.h>
