#pragma once
// Each binding file registers an init function that adds its classes and
// functions to hapticrig._core, so files can be added without editing a
// central list:
//   static const hapticrig::bindings::Registrar kReg(20, "plant", &InitPlant);
// Lower `order` runs first (types used in later signatures register early).
#include <vector>

#include <pybind11/pybind11.h>

namespace hapticrig::bindings {

using InitFn = void (*)(pybind11::module_&);

struct Registration {
  int order;
  const char* name;
  InitFn fn;
};

std::vector<Registration>& Registry();

struct Registrar {
  Registrar(int order, const char* name, InitFn fn) { Registry().push_back({order, name, fn}); }
};

}  // namespace hapticrig::bindings
