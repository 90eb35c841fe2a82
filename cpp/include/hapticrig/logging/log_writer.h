#pragma once
/// @file
/// The crash-safe log writer: the loop pushes LogRecords into a lock-free
/// SPSC ring (never blocking); a writer thread drains the ring every
/// `flush_interval_s` and appends the records to the file with pwrite(2).
///
/// Crash safety: once pwrite returns, the bytes are in the kernel's page cache
/// and survive a kill -9 of the process, so a killed run loses at most the
/// records of the last flush interval (10 ms by default, 50 ms at most) plus
/// the ring contents. fdatasync runs every `fsync_interval_s` for power loss.
/// A failed or short write (ENOSPC, EFBIG, EIO) never reaches the loop: the
/// file is truncated back to the last whole record, the records are counted
/// as lost (disk_lost_records) and the writer carries on with the next batch.
/// A file-size limit (RLIMIT_FSIZE, read at construction) is treated as a full
/// disk before the kernel would raise SIGXFSZ, which would kill the process.
///
/// File layout: see log_record.h. The header is rewritten in place by Close()
/// with a "summary" member (pass the loop statistics); if the summary does not
/// fit the reserved header bytes its bulkiest members are dropped and
/// "summary_truncated": true is set.
#include <atomic>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "hapticrig/logging/log_record.h"
#include "hapticrig/logging/spsc_ring.h"

namespace hapticrig {

struct LogWriterOptions {
  std::size_t ring_capacity_records = 1u << 16;  ///< 6.5 s at 10 kHz
  double flush_interval_s = 0.01;                ///< writer period, in (0, 0.05]
  double fsync_interval_s = 1.0;                 ///< fdatasync period; 0 disables
  std::size_t header_bytes = 65536;              ///< reserved header, >= 4096
};

/// What the writer did; from Close() (or stats() while running).
struct LogWriterSummary {
  std::uint64_t records_pushed = 0;     ///< accepted into the ring
  std::uint64_t records_written = 0;    ///< on disk
  std::uint64_t ring_dropped = 0;       ///< ring full: the writer could not keep up
  std::uint64_t disk_lost_records = 0;  ///< write failed (disk full, I/O error)
  std::uint64_t disk_errors = 0;        ///< failed write calls
  std::string last_disk_error;          ///< strerror of the last failure ("" if none)
  nlohmann::json ToJson() const;
};

class LogWriter {
 public:
  /// Creates (truncates) `path`, writes the header {schema, record fields,
  /// flags, "summary": null} merged with `header` (device, gains, loop
  /// settings, ...) and starts the writer thread. Throws std::runtime_error if
  /// the file cannot be created or the header does not fit, and
  /// std::invalid_argument for bad options.
  LogWriter(const std::string& path, const nlohmann::json& header,
            const LogWriterOptions& options = {});
  ~LogWriter();  ///< Close({}) if still open; never throws.
  LogWriter(const LogWriter&) = delete;
  LogWriter& operator=(const LogWriter&) = delete;

  /// Producer side (the tick): seals the checksum and pushes. noexcept, no
  /// allocation, no lock, no I/O. False if the ring was full (counted).
  bool Push(LogRecord record) noexcept;

  /// Stops the thread, writes what is left, rewrites the header with
  /// header["summary"] = summary merged with the writer's counters, syncs
  /// and closes. Idempotent.
  LogWriterSummary Close(const nlohmann::json& summary);

  LogWriterSummary stats() const;
  /// Failed write calls so far; lock-free, for the tick to notice a full disk.
  std::uint64_t disk_errors() const noexcept {
    return disk_errors_.load(std::memory_order_relaxed);
  }
  const std::string& path() const noexcept { return path_; }
  bool is_open() const noexcept { return fd_ >= 0; }

 private:
  void ThreadMain();
  void Drain();  // writer thread (and Close after join)
  void WriteBatch(const LogRecord* records, std::size_t n);
  void WriteHeader(const nlohmann::json& header);

  std::string path_;
  LogWriterOptions options_;
  nlohmann::json header_;
  int fd_ = -1;
  std::uint64_t file_offset_ = 0;  // end of the last whole record
  std::uint64_t file_size_limit_ = 0;  // RLIMIT_FSIZE in bytes, 0 = none
  SpscRing<LogRecord> ring_;
  std::vector<LogRecord> batch_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<std::uint64_t> pushed_{0};
  std::atomic<std::uint64_t> written_{0};
  std::atomic<std::uint64_t> disk_lost_{0};
  std::atomic<std::uint64_t> disk_errors_{0};
  std::string last_error_;  // writer thread until joined
  double last_sync_s_ = 0.0;
};

/// The JSON header of a log file (throws std::runtime_error naming the file
/// if it is not a hapticrig log).
nlohmann::json ReadLogHeader(const std::string& path);

}  // namespace hapticrig
