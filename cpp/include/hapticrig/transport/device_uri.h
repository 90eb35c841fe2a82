#pragma once
/// @file
/// Device URIs: `scheme://target?key=value&key=value`, e.g.
/// `sim://phantom?c=0.05&td=0.005`, `sim:///abs/model.json`, `hid://1209:4852/SN`.
/// No percent-decoding: keys and values are taken verbatim.
#include <string>
#include <utility>
#include <vector>

namespace hapticrig {

struct DeviceUri {
  std::string text;    ///< the URI as given
  std::string scheme;  ///< e.g. "sim" (lower case)
  std::string target;  ///< what follows "://" up to '?', e.g. "phantom"
  std::vector<std::pair<std::string, std::string>> query;  ///< in order of appearance

  /// Throws std::invalid_argument for a missing "scheme://", an empty scheme,
  /// a query item without '=' or an empty key (the message quotes the URI).
  static DeviceUri Parse(const std::string& text);
};

/// Parses a whole string as a finite double; throws std::invalid_argument
/// naming `key`, the value and the URI otherwise.
double ParseUriNumber(const std::string& key, const std::string& value, const std::string& uri);

}  // namespace hapticrig
