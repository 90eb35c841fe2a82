#include "hapticrig/sysid/record_from_log.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "hapticrig/common/check.h"
#include "hapticrig/logging/log_writer.h"

namespace hapticrig::sysid {

std::vector<LogRecord> ReadLogRecords(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("log: cannot open '" + path + "'");
  std::string first;
  std::getline(in, first);
  const std::string magic = "HAPTICRIG-LOG 1";
  if (first.rfind(magic, 0) != 0) {
    throw std::runtime_error("log: '" + path + "' is not a hapticrig log (no '" + magic +
                             "' line)");
  }
  const auto hb = first.find("header_bytes="), rb = first.find("record_bytes=");
  if (hb == std::string::npos || rb == std::string::npos) {
    throw std::runtime_error("log: '" + path + "': bad first line '" + first + "'");
  }
  const std::size_t header_bytes = std::stoul(first.substr(hb + 13));
  const std::size_t record_bytes = std::stoul(first.substr(rb + 13));
  if (record_bytes != sizeof(LogRecord)) {
    throw std::runtime_error("log: '" + path + "' has records of " +
                             std::to_string(record_bytes) + " bytes, this reader knows " +
                             std::to_string(sizeof(LogRecord)));
  }
  in.seekg(0, std::ios::end);
  const std::size_t size = static_cast<std::size_t>(in.tellg());
  if (size < header_bytes) throw std::runtime_error("log: '" + path + "': header is cut short");
  const std::size_t count = (size - header_bytes) / record_bytes;  // a torn tail is ignored
  std::vector<LogRecord> records(count);
  in.seekg(static_cast<std::streamoff>(header_bytes));
  in.read(reinterpret_cast<char*>(records.data()),
          static_cast<std::streamsize>(count * record_bytes));
  if (!in) throw std::runtime_error("log: '" + path + "': cannot read the records");
  for (std::size_t i = 0; i < count; ++i) {
    if (!RecordIntact(records[i])) {
      throw std::runtime_error("log: '" + path + "': record " + std::to_string(i) +
                               " fails its checksum (corrupted file)");
    }
  }
  return records;
}

IdentificationRecord LogRecordsToIdentificationRecord(const std::vector<LogRecord>& records,
                                                      double period_s, double delta_m,
                                                      double max_force_N,
                                                      const std::string& description) {
  CheckPositive(period_s, "log period_s", "s");
  IdentificationRecord rec;
  rec.delta_m = delta_m;
  rec.period_s = period_s;
  rec.max_force_N = max_force_N;
  rec.description = description;
  rec.time_s.reserve(records.size());
  rec.position_m.reserve(records.size());
  rec.force_N.reserve(records.size());
  bool first = true;
  std::uint64_t tick0 = 0;
  for (const LogRecord& r : records) {
    if ((r.flags & (kFlagReadTimeout | kFlagReadError)) != 0) continue;
    if (first) {
      tick0 = r.tick;
      first = false;
    }
    rec.time_s.push_back(static_cast<double>(r.tick - tick0) * period_s);
    rec.position_m.push_back(r.x_hat_m);
    rec.force_N.push_back(r.force_command_N);
  }
  return rec;
}

IdentificationRecord IdentificationRecordFromLog(const std::string& path) {
  const nlohmann::json h = ReadLogHeader(path);
  const auto number = [&](const char* group, const char* key) {
    if (!h.contains(group) || !h[group].is_object() || !h[group].contains(key) ||
        !h[group][key].is_number()) {
      throw std::runtime_error("log: '" + path + "' has no number " + group + "." + key +
                               " in its header; is it an excitation trial log?");
    }
    return h[group][key].get<double>();
  };
  const double period_s = number("device", "period_s");
  // Δ as the device gave it (delta_m); a log from before that field has only 1/Δ.
  const bool has_delta = h.contains("device") && h["device"].is_object() &&
                         h["device"].contains("delta_m");
  const double counts_per_m = has_delta ? 0.0 : number("device", "counts_per_m");
  const double delta_m = has_delta ? number("device", "delta_m")
                                   : (counts_per_m > 0.0 ? 1.0 / counts_per_m : 0.0);
  const double max_force_N = number("excitation", "max_force_N");
  const bool described = h.contains("description") && h["description"].is_string();
  const std::string description = described ? h["description"].get<std::string>() : path;
  return LogRecordsToIdentificationRecord(ReadLogRecords(path), period_s, delta_m, max_force_N,
                                          description);
}

}  // namespace hapticrig::sysid
