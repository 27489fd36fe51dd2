// SPDX-License-Identifier: MIT
// screenlit CLI — a progress bar with ETA on stderr, shown only when stderr is a terminal.
#pragma once

#include <chrono>
#include <mutex>
#include <string>

#include "screenlit/progress.h"

namespace screenlit::cli {

class ProgressBar {
public:
    explicit ProgressBar(std::string label);
    ~ProgressBar();
    void Update(size_t done, size_t total);
    /// A ProgressFn that forwards to this bar.
    ProgressFn Fn() {
        return [this](size_t d, size_t t) { Update(d, t); };
    }

private:
    std::string m_label;
    bool m_tty;
    bool m_drawn = false;
    std::mutex m_mutex;
    std::chrono::steady_clock::time_point m_start, m_last;
};

}  // namespace screenlit::cli
