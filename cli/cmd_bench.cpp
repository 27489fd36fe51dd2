// SPDX-License-Identifier: MIT
// screenlit bench INPUT [--order N|auto] — the speed and memory of `fit` against the
// time to merely decode the same photos with OpenImageIO, measured in one process.
#include <OpenImageIO/imageio.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <atomic>
#include <mutex>
#include <unistd.h>
#include <vector>

#include "command.h"
#include "progress.h"
#include "screenlit/error.h"
#include "screenlit/fit.h"

namespace screenlit::cli {

namespace {

struct BenchArgs {
    std::string input, order = "auto", keep;
    int repeat = 1;
};

// Peak resident memory of this process so far (VmHWM), in MiB.
double PeakRssMiB() {
    std::ifstream st("/proc/self/status");
    std::string key;
    while (st >> key) {
        if (key == "VmHWM:") {
            double kb = 0;
            st >> kb;
            return kb / 1024.0;
        }
        st.ignore(1 << 12, '\n');
    }
    return 0;
}

double Seconds(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

int RunBench(const BenchArgs& a) {
    const LightSet set = ReadLightSet(a.input);
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    if (!set.black_frame.empty())
        files.push_back(set.Resolve(set.black_frame));
    const unsigned threads = std::max(1u, std::thread::hardware_concurrency());
    double best_decode = 1e300, best_fit = 1e300;
    FitReport rep;
    size_t pixels = 0;
    for (int rep_i = 0; rep_i < a.repeat; ++rep_i) {
        // 1. Decode every photo fully (native type, no conversion) on all cores.
        auto t0 = std::chrono::steady_clock::now();
        std::vector<std::thread> pool;
        std::atomic<size_t> next{0};
        std::string failure;
        std::mutex fail_mutex;
        for (unsigned t = 0; t < threads; ++t)
            pool.emplace_back([&] {
                std::vector<unsigned char> buf;
                for (size_t i; (i = next++) < files.size();) {
                    auto in = OIIO::ImageInput::open(files[i]);
                    bool ok = bool(in);
                    if (ok) {
                        const OIIO::ImageSpec& s = in->spec();
                        buf.resize(s.image_bytes(true));
                        ok = in->read_image(0, 0, 0, s.nchannels, s.format, buf.data());
                        pixels = size_t(s.width) * s.height;
                    }
                    if (!ok) {
                        std::lock_guard<std::mutex> lock(fail_mutex);
                        failure = files[i];
                    }
                }
            });
        for (auto& t : pool)
            t.join();
        if (!failure.empty())
            throw Error(failure + ": cannot decode");
        best_decode = std::min(best_decode, Seconds(t0));
        // 2. The fit, writing a .rexr to a temporary file.
        const std::string out = a.keep.empty()
                                    ? (std::filesystem::temp_directory_path() /
                                       ("screenlit-bench-" + std::to_string(::getpid()) + ".rexr")).string()
                                    : a.keep;
        FitOptions opt;
        opt.force = true;
        if (a.order != "auto")
            opt.order = std::stoi(a.order);
        t0 = std::chrono::steady_clock::now();
        {
            ProgressBar bar("fit");
            rep = FitCapture(set, opt, out, bar.Fn());
        }
        best_fit = std::min(best_fit, Seconds(t0));
        if (a.keep.empty())
            std::filesystem::remove(out);
    }
    std::printf("photos        %zu of %.1f MP (%d x %d)\n", files.size(), pixels / 1e6, rep.width, rep.height);
    std::printf("threads       %u\n", threads);
    std::printf("decode only   %.2f s\n", best_decode);
    std::printf("fit           %.2f s  (HSH order %d, %d terms, + photometric stereo)\n", best_fit, rep.order,
                (rep.order + 1) * (rep.order + 1));
    std::printf("ratio         %.3f  (fit / decode; target <= 1.2)\n", best_fit / best_decode);
    std::printf("peak memory   %.0f MiB  (target <= 1024)\n", PeakRssMiB());
    return 0;
}

}  // namespace

RunFn SetupBench(CLI::App& cmd) {
    auto a = std::make_shared<BenchArgs>();
    cmd.add_option("input", a->input, "capture.json or .lp of the photos to benchmark")->required();
    cmd.add_option("--order", a->order, "HSH order, or auto")->capture_default_str();
    cmd.add_option("--repeat", a->repeat, "runs; the best time of each is reported")->check(CLI::Range(1, 20));
    cmd.add_option("--keep", a->keep, "keep the fitted .rexr here");
    return [a] { return RunBench(*a); };
}

}  // namespace screenlit::cli
