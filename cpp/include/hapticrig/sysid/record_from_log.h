#pragma once
/// @file
/// From the loop's log back to the fit's input: the IdentificationRecord of
/// an excitation trial (excitation/excitation_law.h runs the trial; sysid only fits).
///
/// LogRecordsToIdentificationRecord: the ticks with a fresh sample (no read
/// timeout / read error flag), t_k = (tick_k - tick_0) T, y_k = x_hat_m,
/// F_k = force_command_N (IdentificationRecordFromLog does it for a trial's
/// log file, taking T, Δ and the force limit from its header). ReadLogRecords
/// reads the records of a log file (schema hapticrig.log/1, see
/// logging/log_record.h), checking every record's checksum.
#include <string>
#include <vector>

#include "hapticrig/logging/log_record.h"
#include "hapticrig/sysid/fit.h"

namespace hapticrig::sysid {

/// The records of a hapticrig log file in tick order (a torn last record is
/// ignored). Throws std::runtime_error naming the file when it is not a
/// hapticrig log, has another record size, or a record fails its checksum.
std::vector<LogRecord> ReadLogRecords(const std::string& path);

/// The identification record of the logged ticks with a fresh sample (see the
/// file comment). `period_s` [s] is the loop period; delta_m, max_force_N and
/// description are copied into the result.
IdentificationRecord LogRecordsToIdentificationRecord(const std::vector<LogRecord>& records,
                                                      double period_s, double delta_m,
                                                      double max_force_N,
                                                      const std::string& description);

/// The identification record of an excitation trial's log file: the records
/// (ReadLogRecords) converted with the period, encoder step and force limit
/// of its header (device.period_s, device.delta_m, or 1 / device.counts_per_m in older logs,
/// excitation.max_force_N) and its description. Throws std::runtime_error
/// naming the file when it is not a hapticrig log or lacks those members.
IdentificationRecord IdentificationRecordFromLog(const std::string& path);

}  // namespace hapticrig::sysid
