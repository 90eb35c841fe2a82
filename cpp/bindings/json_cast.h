#pragma once
// nlohmann::json <-> Python objects (dict/list/str/float/int/bool/None),
// via the json module so no third-party caster is needed.
#include <cmath>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>
#include <pybind11/pybind11.h>

namespace hapticrig::bindings {

inline pybind11::object JsonToPy(const nlohmann::json& j) {
  return pybind11::module_::import("json").attr("loads")(j.dump());
}

/// Where in `obj` the first float that JSON cannot hold (NaN, ±infinity) is, as
/// a path like `.m_kg` or `.regions[2]`; empty when there is none.
inline std::string FindNonFinite(const pybind11::handle& obj, const std::string& at = "") {
  namespace py = pybind11;
  if (py::isinstance<py::float_>(obj)) {
    return std::isfinite(obj.cast<double>()) ? std::string() : (at.empty() ? "(top)" : at);
  }
  if (py::isinstance<py::dict>(obj)) {
    for (const auto item : py::reinterpret_borrow<py::dict>(obj)) {
      std::string found = FindNonFinite(item.second, at + "." + std::string(py::str(item.first)));
      if (!found.empty()) return found;
    }
  } else if (py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj)) {
    std::size_t i = 0;
    for (const auto item : obj) {
      std::string found = FindNonFinite(item, at + "[" + std::to_string(i++) + "]");
      if (!found.empty()) return found;
    }
  }
  return {};
}

/// `obj` as JSON. A NaN or infinite float (which JSON cannot hold) is refused
/// with std::invalid_argument (ValueError in Python) naming `source` and where
/// the value is, instead of being written as a non-JSON literal.
inline nlohmann::json PyToJson(const pybind11::handle& obj, const std::string& source = "value") {
  const std::string where = FindNonFinite(obj);
  if (!where.empty()) {
    throw std::invalid_argument(source + ": field '" + where.substr(where[0] == '.' ? 1 : 0) +
                                "' is not a finite number (NaN or infinity); give a finite value");
  }
  const std::string s = pybind11::str(pybind11::module_::import("json").attr("dumps")(obj));
  return nlohmann::json::parse(s);
}

}  // namespace hapticrig::bindings
