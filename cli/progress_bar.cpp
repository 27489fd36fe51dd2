// SPDX-License-Identifier: MIT
#include "progress_bar.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>

namespace screenlit::cli {

ProgressBar::ProgressBar(std::string label)
    : m_label(std::move(label)), m_tty(::isatty(2) == 1 && !std::getenv("SCREENLIT_NO_PROGRESS")),
      m_start(std::chrono::steady_clock::now()), m_last(m_start) {}

ProgressBar::~ProgressBar() {
    if (m_drawn)
        std::fputc('\n', stderr);
}

void ProgressBar::Update(size_t done, size_t total) {
    if (!m_tty || total == 0)
        return;
    std::lock_guard<std::mutex> lock(m_mutex);
    const auto now = std::chrono::steady_clock::now();
    if (done < total && now - m_last < std::chrono::milliseconds(100))
        return;
    m_last = now;
    const double frac = double(done) / double(total);
    const double elapsed = std::chrono::duration<double>(now - m_start).count();
    const double eta = frac > 0 ? elapsed * (1.0 - frac) / frac : 0.0;
    constexpr int kWidth = 30;
    const int filled = int(frac * kWidth + 0.5);
    std::string bar(size_t(filled), '=');
    bar.resize(kWidth, ' ');
    std::fprintf(stderr, "\r%-12s [%s] %3d%%  %zu/%zu  ETA %d:%02d ", m_label.c_str(), bar.c_str(),
                 int(frac * 100 + 0.5), done, total, int(eta) / 60, int(eta) % 60);
    std::fflush(stderr);
    m_drawn = true;
}

}  // namespace screenlit::cli
