// hapticrig._core: the compiled core. Every *.cc here registers itself.
#include <algorithm>
#include <cstring>

#include "registry.h"

namespace hapticrig::bindings {
std::vector<Registration>& Registry() {
  static std::vector<Registration> registry;
  return registry;
}
}  // namespace hapticrig::bindings

PYBIND11_MODULE(_core, m) {
  m.doc() = "hapticrig compiled core (C++): device model, plant, control laws, loop, sysid";
  auto regs = hapticrig::bindings::Registry();
  std::stable_sort(regs.begin(), regs.end(), [](const auto& a, const auto& b) {
    return a.order != b.order ? a.order < b.order : std::strcmp(a.name, b.name) < 0;
  });
  for (const auto& r : regs) r.fn(m);
}
