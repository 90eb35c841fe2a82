#pragma once
// Internal to cpp/src/analysis: rows of a batch on a few threads.
#include <algorithm>
#include <cstddef>
#include <exception>
#include <thread>
#include <vector>

namespace hapticrig::analysis::detail {

// Rows [0, rows) in contiguous chunks on up to `threads` threads (0: one per core),
// at least min_rows_per_thread rows each;
// each chunk gets its own scratch, so rows are independent and results identical.
template <class Fn>
void ParallelFor(std::size_t rows, int threads, Fn fn, std::size_t min_rows_per_thread = 512) {
  std::size_t nt = threads > 0 ? static_cast<std::size_t>(threads)
                               : std::max(1u, std::thread::hardware_concurrency());
  nt = std::min(nt, std::max<std::size_t>(1, rows / min_rows_per_thread));
  if (nt <= 1) {
    fn(std::size_t{0}, rows);
    return;
  }
  std::vector<std::thread> pool;
  std::vector<std::exception_ptr> errors(nt);
  const std::size_t chunk = (rows + nt - 1) / nt;
  for (std::size_t t = 0; t < nt; ++t) {
    const std::size_t b = t * chunk, e = std::min(rows, b + chunk);
    pool.emplace_back([&, t, b, e] {
      try {
        fn(b, e);
      } catch (...) {
        errors[t] = std::current_exception();
      }
    });
  }
  for (auto& th : pool) th.join();
  for (auto& err : errors)
    if (err) std::rethrow_exception(err);
}

}  // namespace hapticrig::analysis::detail
