// SPDX-License-Identifier: MIT
// screenlit (private) — parallel loops on OpenImageIO's shared thread pool.
//
// OIIO's parallel_for runs ranges shorter than paropt::minitems (default 1024) on the
// calling thread only; image rows are far fewer than that, so we always ask for
// one-item granularity. The pool size follows OIIO's "threads" attribute.
#pragma once

#include <OpenImageIO/parallel.h>

#include <cstdint>
#include <functional>

namespace screenlit {

inline void ParallelFor(int64_t begin, int64_t end, const std::function<void(int64_t)>& fn) {
    OIIO::parallel_for(begin, end, fn, OIIO::paropt(0, OIIO::paropt::SplitDir::Y, 1));
}

}  // namespace screenlit
