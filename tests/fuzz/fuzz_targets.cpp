// SPDX-License-Identifier: MIT
// Fuzz targets, one per parser: bytes in, either a clean screenlit::Error (or, through the
// plugin, a failed open with a message) or a readable file whose every part is then used.
//   rti  ptm  web (info.json)  rexr (core reader)  plugin (the OIIO ImageInput)
//   lp   capture (capture.json)  config (capture config)  ocio (calibration sidecar)
//   plan (a tiled fit's plan)  part (a tile part, against a seed plan)  dome (a highlight-RTI
//   rig for the simulator)  lights (the lights manifest `screenlit lights` writes)
//   notes (the annotation page `screenlit view` keeps beside a file, and its IIIF form)
// Two builds of this file: `make fuzz` (clang, -fsanitize=fuzzer,address,undefined) makes one
// libFuzzer binary, build-fuzz/tests/fuzz/fuzz_screenlit, linked as fuzz_TARGET: the name it
// is run by picks the target. The normal (and `make asan`) build makes `fuzz_replay TARGET
// FILE...`, which feeds files to a target the same way: the suite replays
// tests/fuzz/regressions/ (every input that ever crashed) with it.
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cstdint>
#include <iterator>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "screenlit/annotations.h"
#include "screenlit/capture_config.h"
#include "screenlit/fit.h"
#include "screenlit/simulator.h"
#include "screenlit/error.h"
#include "screenlit/light_field.h"
#include "screenlit/light_set.h"
#include "screenlit/ocio.h"
#include "screenlit/relight.h"
#include "screenlit/rexr.h"
#include "screenlit/rti_formats.h"

// The plugin's factory, compiled into this binary from plugin/rexrinput.cpp.
extern "C" OIIO::ImageInput* rexr_input_imageio_create();

namespace {

// A scratch folder of this process, created once.
const std::string& Scratch() {
    static const std::string d = [] {
        const std::string p = "/tmp/screenlit-fuzz-" + std::to_string(getpid());
        std::filesystem::create_directories(p);
        return p;
    }();
    return d;
}

std::string WriteScratch(const std::string& name, const uint8_t* data, size_t size) {
    const std::string path = Scratch() + "/" + name;
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
    return path;
}

// Copies a seed file named by an environment variable's folder into the scratch folder once.
void CopyFromEnv(const char* var, const std::vector<std::string>& names) {
    const char* from = std::getenv(var);
    for (const std::string& n : names)
        if (from && std::filesystem::exists(std::string(from) + "/" + n))
            std::filesystem::copy_file(std::string(from) + "/" + n, Scratch() + "/" + n,
                                       std::filesystem::copy_options::overwrite_existing);
}

// Every band, relit in each mode: what relight, convert and the plugin do with a file.
void Exercise(screenlit::RelightableReader& r) {
    const screenlit::RexrHeader& h = r.Header();
    screenlit::RexrBand band;
    std::vector<float> rgb;
    const screenlit::RelightMode modes[] = {screenlit::RelightMode::Relit, screenlit::RelightMode::Hsh,
                                            screenlit::RelightMode::Normal};
    for (int y0 = 0; y0 < h.height; y0 += 64) {
        const int rows = std::min(64, h.height - y0);
        // Every part (a compact file's coefficients expanded), the horizon and the normals'
        // confidence (files with them).
        r.ReadBand(y0, rows, band, screenlit::kPartAll | screenlit::kPartHorizon | screenlit::kPartConfidence);
        for (float c : band.confidence)
            if (!(c >= 0.0f && c <= 1.0f))
                __builtin_trap();  // the reader hands on confidences in [0, 1] only
        rgb.resize(band.Pixels() * 3);
        for (auto m : modes)
            screenlit::RelightBand(h, band, screenlit::Vec3(0.3, -0.2, 0.93), m, 1.0, rgb.data());
        screenlit::RelightBand(h, band, screenlit::Vec3(-0.9, 0.0, 0.1), screenlit::RelightMode::Relit, 1.0, rgb.data());
        // Only what one relight needs, as the plugin reads it (a compact file's planes alone).
        const screenlit::Vec3 l(0.3, -0.2, 0.93);
        r.ReadBand(y0, rows, band, screenlit::RelightParts(h, l, screenlit::RelightMode::Relit));
        screenlit::RelightBand(h, band, l, screenlit::RelightMode::Relit, 1.0, rgb.data());
    }
    // The horizon grid as a copy of the file hands it to its writer.
    (void)r.ReadHorizonCodes();
    // The overview, as the viewer reads it first (large files only).
    if (h.overview_level > 0) {
        r.ReadOverview(band, screenlit::kPartAll);
        rgb.resize(band.Pixels() * 3);
        screenlit::RelightBand(h, band, screenlit::Vec3(0.3, -0.2, 0.93), screenlit::RelightMode::Relit, 1.0, rgb.data());
    }
}

void ExerciseLights(const screenlit::LightSet& set) {
    for (size_t i = 0; i < set.lights.size() && i < 64; ++i) {
        (void)set.Resolve(set.lights[i].file);
        if (set.geometry)
            (void)screenlit::LightVectorAt(set, i, screenlit::Vec3(1.0, -2.0, 0.5));
    }
}

const char* const kTargets[] = {"rti",  "ptm",    "web",  "rexr", "plugin", "lp",
                                "capture", "config", "ocio", "plan", "part", "dome", "lights", "notes"};

// "read" when the input was read whole, else "error: " and the one-line message.
std::string RunOne(const std::string& target, const uint8_t* data, size_t size) {
    try {
        if (target == "rti") {
            auto r = screenlit::ParseRtiBytes(std::vector<uint8_t>(data, data + size), "fuzz.rti");
            Exercise(*r);
        } else if (target == "ptm") {
            auto r = screenlit::ParsePtmBytes(std::vector<uint8_t>(data, data + size), "fuzz.ptm");
            Exercise(*r);
        } else if (target == "web") {
            // relight web: the bytes are info.json, beside nine fixed 8x4 planes (plane_K.jpg)
            // from the seeds ($SCREENLIT_FUZZ_WEB_PLANES); the JSON decides everything else.
            static const bool planes = [] {
                std::vector<std::string> names;
                for (int i = 0; i < 9; ++i)
                    names.push_back("plane_" + std::to_string(i) + ".jpg");
                CopyFromEnv("SCREENLIT_FUZZ_WEB_PLANES", names);
                return true;
            }();
            (void)planes;
            WriteScratch("info.json", data, size);
            auto r = screenlit::OpenRelightable(Scratch());
            Exercise(*r);
        } else if (target == "rexr") {
            screenlit::RexrReader r(WriteScratch("fuzz.rexr", data, size));
            Exercise(r);
        } else if (target == "plugin") {
            // The host's view: open (with REST hints when the input starts with "?…\n"), then
            // every kind of subimage read whole, as oiiotool and iv do. The bytes after that
            // line are the file (.rexr, .rti or .ptm: the plugin claims all three).
            std::string rest;
            size_t skip = 0;
            if (size > 0 && data[0] == '?') {
                while (skip < size && data[skip] != '\n' && skip < 256)
                    ++skip;
                rest.assign(reinterpret_cast<const char*>(data), skip);
                skip = std::min(size, skip + 1);
            }
            const std::string file = WriteScratch("fuzz.rexr", data + skip, size - skip);
            std::unique_ptr<OIIO::ImageInput> in(rexr_input_imageio_create());
            OIIO::ImageSpec spec;
            // Every view (the sweep, normal, albedo subimages) unless the input asks for others.
            if (rest.find("views=") == std::string::npos)
                rest += rest.empty() ? "?views=all" : "&views=all";
            if (in->valid_file(file) && in->open(file + rest, spec)) {
                // The plugin's own reads (read_native_scanlines, what OIIO's read_image and
                // ImageCache call), all rows of each subimage in uneven runs. (Through
                // read_image, OIIO's conversion buffers made ASan 50x slower here.)
                std::vector<float> pixels;
                for (int s : {0, 1, 17, 18, 19}) {
                    if (!in->seek_subimage(s, 0))
                        continue;
                    const OIIO::ImageSpec si = in->spec();
                    pixels.resize(size_t(si.width) * 70 * size_t(si.nchannels));
                    for (int y = si.y; y < si.y + si.height; y += 70)
                        in->read_native_scanlines(s, 0, y, std::min(y + 70, si.y + si.height), 0, pixels.data());
                    in->read_native_scanline(s, 0, si.y + si.height - 1, 0, pixels.data());
                }
                in->close();
            }
            const std::string err = in->geterror();
            if (!err.empty())
                return "error: " + err;
        } else if (target == "lp") {
            ExerciseLights(screenlit::ReadLp(WriteScratch("lights.lp", data, size)));
        } else if (target == "capture") {
            ExerciseLights(screenlit::ReadCaptureJson(WriteScratch("capture.json", data, size)));
        } else if (target == "plan") {
            (void)screenlit::FitPlanHeight(WriteScratch("plan.json", data, size));
        } else if (target == "part") {
            // A tile part read whole against the seeds' plan ($SCREENLIT_FUZZ_PLAN: plan.json).
            CopyFromEnv("SCREENLIT_FUZZ_PLAN", {"plan.json"});
            (void)screenlit::ReadTilePart(WriteScratch("tile.part", data, size), Scratch() + "/plan.json");
        } else if (target == "dome") {
            const screenlit::DomeScene d = screenlit::LoadDomeScene(WriteScratch("rig.json", data, size));
            (void)screenlit::DomeLightDirection(d.lights.empty() ? screenlit::DomeLight() : d.lights[0],
                                                screenlit::Vec3(1.0, 2.0, 0.0));
        } else if (target == "lights") {
            // A lights manifest (directions, intensities, positions and the camera): what `fit` reads.
            ExerciseLights(screenlit::ReadLightSet(WriteScratch("photos.lights.json", data, size)));
        } else if (target == "notes") {
            // An annotation page as the viewer's server reads it (GET/PUT /api/annotations) and
            // publish turns it into a IIIF canvas's.
            const std::string text(reinterpret_cast<const char*>(data), size);
            (void)screenlit::CheckAnnotations(text, "fuzz.annotations.json");
            (void)screenlit::AnnotationsForCanvas(text, "https://m/c/1/a", "https://m/c/1");
        } else if (target == "config") {
            (void)screenlit::ParseCaptureConfig(std::string(reinterpret_cast<const char*>(data), size), "fuzz.json");
        } else if (target == "ocio") {
            // The gray-card calibration as `fit` reads it: config.ocio naming graycard.clf. The
            // first byte picks the file the rest replaces (even: config.ocio, odd: graycard.clf);
            // the other is the sample calibration's ($SCREENLIT_FUZZ_OCIO).
            if (size < 1)
                return "error: empty input";
            CopyFromEnv("SCREENLIT_FUZZ_OCIO", {(data[0] & 1) ? "config.ocio" : "graycard.clf"});
            WriteScratch((data[0] & 1) ? "graycard.clf" : "config.ocio", data + 1, size - 1);
            screenlit::OcioDecoder dec(Scratch() + "/config.ocio", "capture");
            float rgb[3 * 6] = {0, 0, 0, 0.18f, 0.18f, 0.18f, 1, 1, 1, -0.5f, 2.0f, 0.5f, 1e30f, 0, 0, 0.01f, 0.5f, 0.99f};
            dec.Apply(rgb, 6);
            for (int c = 0; c < 3; ++c)
                (void)dec.Table8(c);
        }
    } catch (const screenlit::Error& e) {
        return std::string("error: ") + e.what();  // the expected outcome for bad input
    }
    return "read";
}

}  // namespace

#ifdef SCREENLIT_LIBFUZZER
namespace {
std::string g_target;
}

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
    OIIO::attribute("threads", 1);  // deterministic, and the fuzzer's own process is the unit
    const std::string self = std::filesystem::path((*argv)[0]).filename().string();
    g_target = self.rfind("fuzz_", 0) == 0 ? self.substr(5) : "";
    if (std::find(std::begin(kTargets), std::end(kTargets), g_target) == std::end(kTargets)) {
        std::fprintf(stderr, "fuzz_screenlit: run it as fuzz_TARGET (a link), TARGET one of "
                             "rti ptm web rexr plugin lp capture config ocio plan part dome lights notes; not '%s'\n",
                     self.c_str());
        std::exit(2);
    }
    return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    (void)RunOne(g_target, data, size);
    return 0;
}
#else
// fuzz_replay TARGET FILE...: each file through the target; exit 0 when none crashed (a
// crash or a sanitizer report ends the process). Prints one line per file.
int main(int argc, char** argv) {
    std::string target = argc > 1 ? argv[1] : "";
    if (std::find(std::begin(kTargets), std::end(kTargets), target) == std::end(kTargets)) {
        std::fprintf(stderr, "usage: fuzz_replay rti|ptm|web|rexr|plugin|lp|capture|config|ocio|plan|part|dome|lights|notes "
                             "FILE...\n");
        return 2;
    }
    OIIO::attribute("threads", 1);
    for (int i = 2; i < argc; ++i) {
        std::ifstream in(argv[i], std::ios::binary);
        if (!in) {
            std::fprintf(stderr, "fuzz_replay: %s: cannot open file\n", argv[i]);
            return 2;
        }
        const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        const std::string outcome = RunOne(target, bytes.data(), bytes.size());
        std::printf("%s %s: %zu bytes, no crash: %s\n", target.c_str(), argv[i], bytes.size(), outcome.c_str());
    }
    std::filesystem::remove_all(Scratch());
    return 0;
}
#endif
