// SPDX-License-Identifier: MIT
// screenlit bench INPUT [--repeat N] [--keep DIR] [--plugin-dir DIR] — the figures of issue 16
// from one run on the same photos: decoding them (8-bit on all cores, as the fit reads them,
// and to float with OIIO one photo at a time), the fit at the default and at --order 2 (each
// in a child process, for its own peak memory), the output's bytes per pixel, the relit error
// the compact layout adds against --layout full, and a relit read through the OIIO plugin
// against opening an ordinary 3-channel half RGB EXR of the same size.
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagecache.h>
#include <OpenImageIO/imageio.h>

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "command.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"
#include "screenlit/render.h"
#include "screenlit/rexr.h"

extern char** environ;

namespace screenlit::cli {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct BenchArgs {
    std::vector<std::string> inputs;
    std::string input, keep, plugin_dir;
    int repeat = 1;
    bool no_full = false;
};

double Seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

template <class F>
double Best(int repeat, F&& f) {
    double best = 1e300;
    for (int i = 0; i < repeat; ++i) {
        const auto t0 = Clock::now();
        f();
        best = std::min(best, Seconds(t0));
    }
    return best;
}

// Every photo decoded on all cores: by OIIO in its native 8 bits, or by the fit's own reader.
template <class F>
void OnAllCores(size_t count, F&& decode_one) {
    std::vector<std::thread> pool;
    std::atomic<size_t> next{0};
    std::mutex mutex;
    std::string failure;
    for (unsigned t = 0; t < std::max(1u, std::thread::hardware_concurrency()); ++t)
        pool.emplace_back([&] {
            for (size_t i; (i = next++) < count;) {
                try {
                    decode_one(i);
                } catch (const std::exception& e) {
                    std::lock_guard<std::mutex> lock(mutex);
                    failure = e.what();
                }
            }
        });
    for (auto& t : pool)
        t.join();
    if (!failure.empty())
        throw Error(failure);
}

void DecodeOiio(const std::string& file, OIIO::TypeDesc type) {
    auto in = OIIO::ImageInput::open(file);
    if (!in)
        throw Error(file + ": cannot decode: " + OIIO::geterror());
    const OIIO::ImageSpec& s = in->spec();
    std::vector<unsigned char> buf(size_t(s.width) * s.height * s.nchannels * type.size());
    if (!in->read_image(0, 0, 0, s.nchannels, type, buf.data()))
        throw Error(file + ": cannot decode: " + in->geterror());
}

std::string ReadTextFileIfAny(const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    std::string s = ss.str();
    while (!s.empty() && s.back() == '\n')
        s.pop_back();
    return s;
}

struct ChildRun {
    double seconds = 0.0, peak_mib = 0.0;
    std::string output;
};

// `screenlit ARGS…` in a child process, its output into `log` (none: this process's own); waits
// for it. Returns its exit status and resource use.
int RunSelf(const std::vector<std::string>& args, const std::string& log, rusage& ru) {
    const std::string self = fs::read_symlink("/proc/self/exe").string();
    std::vector<std::string> argv{self};
    argv.insert(argv.end(), args.begin(), args.end());
    std::vector<char*> cargv;
    for (std::string& a : argv)
        cargv.push_back(a.data());
    cargv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    if (!log.empty()) {
        posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
        posix_spawn_file_actions_adddup2(&fa, 1, 2);
    }
    pid_t pid;
    std::fflush(stdout);
    const int rc = posix_spawn(&pid, self.c_str(), &fa, nullptr, cargv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0)
        throw Error(self + ": cannot start `" + args.at(0) + "`: " + std::strerror(rc));
    int status = 0;
    ru = rusage{};
    wait4(pid, &status, 0, &ru);
    return status;
}

// `screenlit fit …` in a child process: its wall time and its own peak memory.
ChildRun RunFit(const std::vector<std::string>& args) {
    std::vector<std::string> argv{"fit"};
    argv.insert(argv.end(), args.begin(), args.end());
    const std::string log = (fs::temp_directory_path() / ("screenlit-bench-" + std::to_string(getpid()) + ".log")).string();
    const auto t0 = Clock::now();
    rusage ru;
    const int status = RunSelf(argv, log, ru);
    ChildRun r;
    r.seconds = Seconds(t0);
    r.peak_mib = double(ru.ru_maxrss) / 1024.0;
    r.output = ReadTextFileIfAny(log);
    fs::remove(log);
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
        throw Error("the fit failed: " + r.output);
    return r;
}

double BytesPerPixel(const std::string& file) {
    RexrReader r(file);
    return double(fs::file_size(file)) / (double(r.Header().width) * r.Header().height);
}

// The directory holding rexr.imageio.so: --plugin-dir, else beside this executable's install
// (../lib/screenlit/oiio-plugins) or build tree (../plugin), else $OIIO_LIBRARY_PATH.
std::string FindPluginDir(const std::string& given) {
    if (!given.empty())
        return given;
    const fs::path bin = fs::read_symlink("/proc/self/exe").parent_path();
    for (const fs::path& d : {bin / "../lib/screenlit/oiio-plugins", bin / "../plugin"})
        if (fs::exists(d / "rexr.imageio.so"))
            return fs::weakly_canonical(d).string();
    const char* env = std::getenv("OIIO_LIBRARY_PATH");
    return env ? env : "";
}

// The coefficients part of a .rexr (OpenEXR's reader, whatever the extension) as half planes.
struct Planes {
    OIIO::ImageSpec spec;
    std::vector<uint16_t> px;  // half bits, interleaved
};

Planes ReadPlanes(const std::string& rexr) {
    auto in = OIIO::ImageInput::create("openexr");
    OIIO::ImageSpec first;
    if (!in || !in->open(rexr, first))
        throw Error(rexr + ": cannot open as OpenEXR: " + OIIO::geterror());
    for (int sub = 0; in->seek_subimage(sub, 0); ++sub) {
        if (in->spec().get_string_attribute("name") != "coefficients")
            continue;
        Planes p;
        p.spec = in->spec();
        p.px.resize(size_t(p.spec.width) * p.spec.height * p.spec.nchannels);
        if (!in->read_image(sub, 0, 0, p.spec.nchannels, OIIO::TypeDesc::HALF, p.px.data()))
            throw Error(rexr + ": cannot read the coefficients: " + in->geterror());
        return p;
    }
    throw Error(rexr + ": no coefficients part");
}

void BenchPlaneCodecs(const std::string& rexr, const std::string& tmp, int repeat, double plain_read) {
    const Planes p = ReadPlanes(rexr);
    const double pixels = double(p.spec.width) * p.spec.height;
    std::printf("planes codecs   the %d planes (half) in each codec; decoded to float with OIIO, all cores; x = against "
                "the plain RGB EXR's read\n", p.spec.nchannels);
    for (const char* codec : {"piz", "zip", "zips", "rle", "b44", "none"}) {
        OIIO::ImageSpec spec(p.spec.width, p.spec.height, p.spec.nchannels, OIIO::TypeDesc::HALF);
        spec.channelnames = p.spec.channelnames;
        spec.attribute("compression", codec);
        {
            auto out = OIIO::ImageOutput::create("openexr");
            if (!out || !out->open(tmp, spec) || !out->write_image(OIIO::TypeDesc::HALF, p.px.data()) || !out->close())
                throw Error(tmp + ": cannot write: " + (out ? out->geterror() : OIIO::geterror()));
        }
        std::vector<float> back(p.px.size());
        const double t = Best(3 * repeat, [&] {
            auto in = OIIO::ImageInput::open(tmp);
            if (!in || !in->read_image(0, 0, 0, p.spec.nchannels, OIIO::TypeFloat, back.data()))
                throw Error(tmp + ": cannot read back");
        });
        std::printf("  %-5s %6.2f bytes/pixel  %.3f s = %.2f x%s\n", codec, double(fs::file_size(tmp)) / pixels, t,
                    t / plain_read, std::string(codec) == "b44" ? "  (lossy)" : "");
    }
    fs::remove(tmp);
}

}  // namespace

int RunBenchOne(const BenchArgs& a) {
    const LightSet set = ReadLightSet(a.input);
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    const fs::path work = a.keep.empty() ? fs::temp_directory_path() / ("screenlit-bench-" + std::to_string(getpid()))
                                         : fs::path(a.keep);
    fs::create_directories(work);
    const auto cleanup = [&] {
        if (a.keep.empty())
            fs::remove_all(work);
    };
    try {
        const unsigned threads = std::max(1u, std::thread::hardware_concurrency());
        std::printf("photos          %zu, %s\n", files.size(), a.input.c_str());
        std::printf("threads         %u\n", threads);
        // 1. Decoding alone.
        const double d8 = Best(a.repeat, [&] { OnAllCores(files.size(), [&](size_t i) { DecodeOiio(files[i], OIIO::TypeDesc::UINT8); }); });
        int W = 0, H = 0;
        const double dfit = Best(a.repeat, [&] {
            OnAllCores(files.size(), [&](size_t i) {
                PhotoStack one({files[i]}, InputEncoding::Auto);
                W = one.Width();
                H = one.Height();
                std::vector<float> rows(size_t(W) * 64 * 3);
                for (int y = 0; y < H; y += 64)
                    one.ReadRows(0, y, std::min(64, H - y), rows.data());
            });
        });
        const double dfloat = Best(a.repeat, [&] {
            for (const std::string& f : files)
                DecodeOiio(f, OIIO::TypeFloat);
        });
        std::printf("size            %d x %d (%.1f MP)\n", W, H, double(W) * H / 1e6);
        std::printf("decode 8-bit    %.2f s  (OIIO, all cores)\n", d8);
        std::printf("decode for fit  %.2f s  (the fit's reader: libjpeg-turbo for JPEG, linear float out, all cores)\n", dfit);
        std::printf("decode float    %.2f s  (OIIO read_image to float, one photo at a time: the baseline)\n", dfloat);
        // 2. The fits, each in its own process.
        const std::string def = (work / "default.rexr").string(), o2 = (work / "order2.rexr").string(),
                          full = (work / "full.rexr").string();
        ChildRun fd, f2, ff;
        fd.seconds = f2.seconds = 1e300;
        for (int i = 0; i < a.repeat; ++i) {
            const ChildRun r1 = RunFit({a.input, "-o", def, "--force"});
            if (r1.seconds < fd.seconds)
                fd = r1;
            const ChildRun r2 = RunFit({a.input, "-o", o2, "--order", "2", "--force"});
            if (r2.seconds < f2.seconds)
                f2 = r2;
        }
        RexrReader rd(def);
        const RexrHeader& hd = rd.Header();
        std::printf("fit default     %.2f s = %.3f x float decode (target <= 0.7); peak %.0f MiB; order %d, compact "
                    "%d components; %.2f bytes/pixel (target <= 6)\n",
                    fd.seconds, fd.seconds / dfloat, fd.peak_mib, hd.order, hd.compact.components, BytesPerPixel(def));
        std::printf("fit --order 2   %.2f s = %.3f x float decode (target <= 0.6); peak %.0f MiB; %.2f bytes/pixel\n",
                    f2.seconds, f2.seconds / dfloat, f2.peak_mib, BytesPerPixel(o2));
        // 3. The error the compact layout adds: relit against the full layout of the same fit,
        // under the sampled lights and midway between neighbouring ones.
        if (!a.no_full) {
            ff = RunFit({a.input, "-o", full, "--layout", "full", "--force"});
            std::printf("fit full        %.2f s; peak %.0f MiB; %.2f bytes/pixel\n", ff.seconds, ff.peak_mib,
                        BytesPerPixel(full));
            RexrReader rf(full);
            std::vector<Vec3> lights;
            const std::vector<Vec3>& dirs = hd.light_directions;
            for (size_t i = 0; i < dirs.size(); i += std::max<size_t>(1, dirs.size() / 4)) {
                lights.push_back(dirs[i]);
                lights.push_back(Normalize(dirs[i] + dirs[(i + 1) % dirs.size()]));
            }
            double sq = 0.0;
            size_t n = 0;
            for (const Vec3& l : lights) {
                const Image c = RelightFile(rd, l, RelightMode::Relit), f = RelightFile(rf, l, RelightMode::Relit);
                for (size_t k = 0; k < c.pixels.size(); ++k) {
                    const double d = 255.0 * (double(c.pixels[k]) - f.pixels[k]);
                    sq += d * d;
                }
                n += c.pixels.size();
            }
            std::printf("compact added   %.3f RMSE (0-255) relit against the full layout under %zu lights (sampled and "
                        "between); %.3f at the sampled lights (the fit's own)\n",
                        std::sqrt(sq / double(n)), lights.size(), hd.compact.rmse_added);
        }
        // 4. Opening it relit through the plugin, against an ordinary RGB EXR of the same size.
        const std::string plugin_dir = FindPluginDir(a.plugin_dir);
        if (plugin_dir.empty() || !fs::exists(fs::path(plugin_dir) / "rexr.imageio.so")) {
            std::printf("plugin read     skipped: rexr.imageio.so not found (--plugin-dir)\n");
        } else {
            OIIO::attribute("plugin_searchpath", plugin_dir);
            const std::string plain = (work / "plain.exr").string();
            {
                Image img = RelightFile(rd, hd.default_light, RelightMode::Relit);
                WriteImage(plain, img, PixelType::Half, true, {}, {{"compression", "piz"}});  // 3 half channels, PIZ
            }
            const std::string rest = def + "?light=0.3,0.2,0.93";
            auto read_buf = [](const std::string& name) {
                OIIO::ImageBuf b(name);
                if (!b.read(0, 0, true, OIIO::TypeFloat))
                    throw Error(name + ": " + b.geterror());
            };
            auto read_cache = [](const std::string& name, int w, int h) {
                OIIO::ImageCache* ic = OIIO::ImageCache::create(false);
                ic->attribute("max_memory_MB", 4096.0f);
                std::vector<float> px(size_t(w) * h * 3);
                const bool ok = ic->get_pixels(OIIO::ustring(name), 0, 0, 0, w, 0, h, 0, 1, 0, 3, OIIO::TypeFloat,
                                               px.data());
                const std::string err = ok ? "" : ic->geterror();
                OIIO::ImageCache::destroy(ic, true);
                if (!ok)
                    throw Error(name + ": " + err);
            };
            read_buf(rest);  // the plugin loaded, the files in the page cache
            read_buf(plain);
            const double tp = Best(3 * a.repeat, [&] { read_buf(plain); });
            const double tr = Best(3 * a.repeat, [&] { read_buf(rest); });
            const double cp = Best(3 * a.repeat, [&] { read_cache(plain, W, H); });
            const double cr = Best(3 * a.repeat, [&] { read_cache(rest, W, H); });
            std::printf("plain RGB EXR   %.3f s ImageBuf, %.3f s ImageCache  (3 half channels, PIZ, %.2f bytes/pixel)\n", tp, cp,
                        double(fs::file_size(plain)) / (double(W) * H));
            std::printf("plugin relit    %.3f s ImageBuf = %.2f x, %.3f s ImageCache = %.2f x  (target <= 2)\n", tr,
                        tr / tp, cr, cr / cp);
            // 5. The EXR codecs on the file's planes: size and the time to decode them all to float.
            if (hd.compact.components > 0)
                BenchPlaneCodecs(def, (work / "planes.exr").string(), a.repeat, tp);
        }
    } catch (...) {
        cleanup();
        throw;
    }
    cleanup();
    return 0;
}

// Each capture in turn (the bench's synthetic one and the one that looks like a real capture),
// every figure of one capture measured in the same run. Several captures: each in a child
// `screenlit bench` of its own, because Linux hands a spawned child its parent's peak memory as
// its own starting ru_maxrss (the high-water mark survives exec): the second capture's fits
// would report the first one's peak.
int RunBench(const BenchArgs& a) {
    std::setvbuf(stdout, nullptr, _IOLBF, 0);  // each figure as it is measured, also into a pipe
    if (a.inputs.size() == 1) {
        BenchArgs one = a;
        one.input = a.inputs[0];
        return RunBenchOne(one);
    }
    for (size_t i = 0; i < a.inputs.size(); ++i) {
        if (i > 0)
            std::printf("\n");
        std::vector<std::string> argv{"bench", a.inputs[i], "--repeat", std::to_string(a.repeat)};
        if (!a.keep.empty())
            argv.insert(argv.end(), {"--keep", (fs::path(a.keep) / std::to_string(i + 1)).string()});
        if (!a.plugin_dir.empty())
            argv.insert(argv.end(), {"--plugin-dir", a.plugin_dir});
        if (a.no_full)
            argv.push_back("--no-full");
        rusage ru;
        const int status = RunSelf(argv, "", ru);
        if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
            throw Error(a.inputs[i] + ": the bench failed (above)");
    }
    return 0;
}

RunFn SetupBench(CLI::App& cmd) {
    auto a = std::make_shared<BenchArgs>();
    cmd.add_option("input", a->inputs, "capture.json or .lp of the photos to benchmark (one or more captures)")->required();
    cmd.add_option("--repeat", a->repeat, "runs of each measurement; the best time is reported")
        ->check(CLI::Range(1, 20))
        ->capture_default_str();
    cmd.add_option("--keep", a->keep, "keep the fitted files in this folder");
    cmd.add_option("--plugin-dir", a->plugin_dir, "the folder holding rexr.imageio.so (default: beside the install)");
    cmd.add_flag("--no-full", a->no_full, "skip the full-layout fit (and the error the compact layout adds)");
    return [a] { return RunBench(*a); };
}

}  // namespace screenlit::cli
