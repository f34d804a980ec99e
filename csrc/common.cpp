#include "python_api.h"  // first: it sets the limited API

#include "common.h"

// Only for pybind11::value_error / type_error: header-only exception classes that
// pybind11's translator (which runs where torch's bindings call an op from Python)
// turns into ValueError / TypeError. Nothing else of pybind11 is used. From the
// pybind11 package (setup.py puts it first on the include path): torch's own copy
// refuses stable-ABI builds (torch 2.10's does).
#include <pybind11/detail/common.h>

#include <ostream>

namespace edgestereo {

void throw_value_error(const std::string& message) { throw pybind11::value_error(message); }
void throw_type_error(const std::string& message) { throw pybind11::type_error(message); }

std::ostream& operator<<(std::ostream& os, const Sizes& s) {
  os << '[';
  for (size_t i = 0; i < s.values.size(); ++i) os << (i ? ", " : "") << s.values[i];
  return os << ']';
}

std::string device_name(const torch::stable::Device& d) {
  using torch::headeronly::DeviceType;
  std::string name;
  switch (d.type()) {
    case DeviceType::CPU: name = "cpu"; break;
    case DeviceType::CUDA: name = "cuda"; break;
    case DeviceType::Meta: name = "meta"; break;
    case DeviceType::MPS: name = "mps"; break;
    case DeviceType::XPU: name = "xpu"; break;
    case DeviceType::HIP: name = "hip"; break;
    default: name = str("device type ", static_cast<int>(d.type())); break;
  }
  return d.has_index() ? str(name, ':', static_cast<int>(d.index())) : name;
}

}  // namespace edgestereo
