#pragma once
/// @file
/// Two kinds of check (after Drake's drake_assert.h):
///  - HR_DEMAND(cond): a broken *internal* assumption; prints and aborts.
///  - ThrowInvalid / HR_CHECK_ARG: bad *user input*; throws std::invalid_argument
///    whose message names the value, what it was and what to do instead.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hapticrig {

[[noreturn]] inline void AbortWithMessage(const char* cond, const char* file, int line) {
  std::fprintf(stderr, "hapticrig: internal assumption failed: %s at %s:%d\n", cond, file, line);
  std::abort();
}

/// Throws std::invalid_argument with a message built from the parts.
template <typename... Parts>
[[noreturn]] void ThrowInvalid(const Parts&... parts) {
  std::ostringstream os;
  os.precision(6);
  (os << ... << parts);
  throw std::invalid_argument(os.str());
}

/// Requires `value` to be finite and > 0; `what` is e.g. "mass m", `unit` e.g. "kg".
inline void CheckPositive(double value, const char* what, const char* unit) {
  if (!std::isfinite(value) || !(value > 0.0)) {
    ThrowInvalid(what, " must be positive and finite, got ", value, " ", unit);
  }
}

/// Requires `value` to be finite and >= 0.
inline void CheckNonNegative(double value, const char* what, const char* unit) {
  if (!std::isfinite(value) || value < 0.0) {
    ThrowInvalid(what, " must be non-negative and finite, got ", value, " ", unit);
  }
}

}  // namespace hapticrig

#define HR_DEMAND(cond) \
  do { if (!(cond)) ::hapticrig::AbortWithMessage(#cond, __FILE__, __LINE__); } while (0)
