// SPDX-License-Identifier: MIT
// screenlit (private) — parallel loops on OpenImageIO's shared thread pool.
//
// OIIO's parallel_for runs ranges shorter than paropt::minitems (default 1024) on the
// calling thread only; image rows are far fewer than that, so we always ask for
// one-item granularity. The pool size follows OIIO's "threads" attribute.
#pragma once

#include <OpenImageIO/parallel.h>

#include <atomic>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>

namespace screenlit {

/// fn(i) for i in [begin, end) on the pool. An exception thrown by fn (a photo that fails to
/// read) is rethrown here, on the caller's thread, after the loop: OIIO 2.4's pool waits on
/// its futures without get(), so an exception inside a task would otherwise vanish and the
/// caller would go on with a buffer never filled (found by the fault tests: a truncated EXR
/// photo gave a "successful" fit).
///
/// The caller's writes before the loop happen-before every fn(i), and every fn(i) happens-
/// before the return, through atomics here and not only through the pool's own (uncompiled
/// here, so invisible to ThreadSanitizer) synchronisation: `make tsan` then sees our code's
/// ordering as it is, and reports only real races.
inline void ParallelFor(int64_t begin, int64_t end, const std::function<void(int64_t)>& fn) {
    std::mutex mutex;
    std::exception_ptr first;
    std::atomic<bool> failed{false};
    std::atomic<int> published{0};
    std::atomic<int64_t> finished{0};
    published.store(1, std::memory_order_release);
    OIIO::parallel_for(
        begin, end,
        [&](int64_t i) {
            (void)published.load(std::memory_order_acquire);
            if (!failed.load(std::memory_order_relaxed)) {  // a failing loop skips the rest
                try {
                    fn(i);
                } catch (...) {
                    std::lock_guard<std::mutex> lock(mutex);
                    if (!first)
                        first = std::current_exception();
                    failed = true;
                }
            }
            finished.fetch_add(1, std::memory_order_release);
        },
        OIIO::paropt(0, OIIO::paropt::SplitDir::Y, 1));
    (void)finished.load(std::memory_order_acquire);
    if (first)
        std::rethrow_exception(first);
}

}  // namespace screenlit
