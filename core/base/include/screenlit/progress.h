// SPDX-License-Identifier: MIT
// screenlit — progress reporting from long core operations. The CLI turns the calls
// into a bar with an ETA on a terminal; the core never prints.
#pragma once

#include <cstddef>
#include <functional>

namespace screenlit {

/// Called with (work done, total work); may be called from several threads.
using ProgressFn = std::function<void(size_t done, size_t total)>;

}  // namespace screenlit
