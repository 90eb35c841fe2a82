#pragma once
// nlohmann::json <-> Python objects (dict/list/str/float/int/bool/None),
// via the json module so no third-party caster is needed.
#include <string>

#include <nlohmann/json.hpp>
#include <pybind11/pybind11.h>

namespace hapticrig::bindings {

inline pybind11::object JsonToPy(const nlohmann::json& j) {
  return pybind11::module_::import("json").attr("loads")(j.dump());
}

inline nlohmann::json PyToJson(const pybind11::handle& obj) {
  const std::string s = pybind11::str(pybind11::module_::import("json").attr("dumps")(obj));
  return nlohmann::json::parse(s);
}

}  // namespace hapticrig::bindings
