// A minimal, deterministic parallel-for on std::thread.
//
// Why not OpenMP: OpenMP's worker threads spin while they wait, which made a competing library ten
// times slower when the other core was busy. Plain threads that block on join cost ~20 us to start and
// never spin. Work items are claimed from an atomic counter; each item writes only its own output slot,
// so results do not depend on the number of threads.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

namespace sgbot {

/// Resolves a user's thread count: 0 means every hardware thread, otherwise the value itself.
inline int resolve_threads(int num_threads) {
  if (num_threads > 0) return num_threads;
  const unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

/// How many threads parallel_for uses for n items: min(resolve_threads(num_threads), n), at least 1.
inline std::size_t worker_count(std::size_t n, int num_threads) {
  return std::max<std::size_t>(
      1, std::min<std::size_t>(static_cast<std::size_t>(resolve_threads(num_threads)), n));
}

/// Calls fn(i, worker) for every i in [0, n) on worker_count(n, num_threads) threads (the caller's
/// thread is worker 0), so that items can use per-worker scratch state; then, on a worker that finds
/// no item left, when_idle(worker) (e.g. to help items still running) before the threads join. Which
/// worker runs which item varies from run to run: results must not depend on it. The first exception
/// thrown by any item stops the claiming of new items and is rethrown after all threads have joined.
template <class Fn, class Idle>
void parallel_for_workers(std::size_t n, int num_threads, Fn&& fn, Idle&& when_idle) {
  const std::size_t workers = worker_count(n, num_threads);
  std::atomic<std::size_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](std::size_t worker) {
    for (std::size_t i = next.fetch_add(1); i < n; i = next.fetch_add(1)) {
      try {
        fn(i, worker);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next.store(n);
      }
    }
    when_idle(worker);
  };
  if (workers <= 1) {
    work(0);
  } else {
    std::vector<std::thread> threads;
    threads.reserve(workers - 1);
    for (std::size_t t = 1; t < workers; ++t) threads.emplace_back(work, t);
    work(0);
    for (auto& thread : threads) thread.join();
  }
  if (error) std::rethrow_exception(error);
}

template <class Fn>
void parallel_for_workers(std::size_t n, int num_threads, Fn&& fn) {
  parallel_for_workers(n, num_threads, std::forward<Fn>(fn), [](std::size_t) {});
}

/// Calls fn(i) for every i in [0, n) on up to `num_threads` threads (the caller's thread included).
/// The first exception thrown by any item is rethrown after all threads have joined.
template <class Fn>
void parallel_for(std::size_t n, int num_threads, Fn&& fn) {
  parallel_for_workers(n, num_threads, [&fn](std::size_t i, std::size_t) { fn(i); });
}

}  // namespace sgbot
