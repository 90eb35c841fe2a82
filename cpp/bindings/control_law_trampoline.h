#pragma once
// A ControlLaw implemented in Python (subclass hapticrig.control.ControlLaw and
// define update(x_hat) -> force, reset(), optionally velocity_estimate()).
// The loop runs with the GIL released; each call takes it back. A Python
// exception or a non-number becomes a NaN force (which Device::Write refuses
// and the lockstep runner reports) and its text is kept in last_error().
#include <limits>
#include <string>

#include <pybind11/pybind11.h>

#include "hapticrig/control/control_law.h"

namespace hapticrig::bindings {

class PyControlLaw : public ControlLaw {
 public:
  using ControlLaw::ControlLaw;

  double Update(double x_hat_m) noexcept override {
    pybind11::gil_scoped_acquire gil;
    try {
      pybind11::function f = pybind11::get_override(static_cast<const ControlLaw*>(this), "update");
      if (!f) {
        last_error_ = "the Python law does not define update(x_hat)";
        return std::numeric_limits<double>::quiet_NaN();
      }
      return f(x_hat_m).cast<double>();
    } catch (pybind11::error_already_set& e) {
      last_error_ = Describe(e);
      return std::numeric_limits<double>::quiet_NaN();
    } catch (const std::exception& e) {
      last_error_ = e.what();
      return std::numeric_limits<double>::quiet_NaN();
    }
  }

  void Reset() noexcept override {
    pybind11::gil_scoped_acquire gil;
    try {
      pybind11::function f = pybind11::get_override(static_cast<const ControlLaw*>(this), "reset");
      if (f) f();
    } catch (pybind11::error_already_set& e) {
      last_error_ = Describe(e);
    } catch (const std::exception& e) {
      last_error_ = e.what();
    }
  }

  double velocity_estimate_m_s() const noexcept override {
    pybind11::gil_scoped_acquire gil;
    try {
      pybind11::function f =
          pybind11::get_override(static_cast<const ControlLaw*>(this), "velocity_estimate");
      if (f) return f().cast<double>();
    } catch (pybind11::error_already_set& e) {
      last_error_ = Describe(e);
    } catch (const std::exception& e) {
      last_error_ = e.what();
    }
    return std::numeric_limits<double>::quiet_NaN();
  }

  const std::string& last_error() const noexcept { return last_error_; }
  void clear_error() { last_error_.clear(); }

 private:
  // "TypeName: message" without the traceback.
  static std::string Describe(pybind11::error_already_set& e) {
    std::string type = "Exception";
    if (e.type()) type = pybind11::str(e.type().attr("__name__"));
    return type + ": " + std::string(pybind11::str(e.value()));
  }

  mutable std::string last_error_;
};

}  // namespace hapticrig::bindings
