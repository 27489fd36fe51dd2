// SPDX-License-Identifier: MIT
// screenlit eval IN.rexr TEST.lp [--mode M] [--csv F]
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>

#include "command.h"
#include "screenlit/error.h"
#include "screenlit/light_set.h"
#include "screenlit/photo_stack.h"
#include "screenlit/relight.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct EvalArgs {
    std::string input, test, csv, mode = "relit", colorspace;
    bool force = false;
};

int RunEval(const EvalArgs& a) {
    const RelightMode mode = ParseRelightMode(a.mode);
    RexrReader reader(a.input);
    const RexrHeader& h = reader.Header();
    const LightSet set = ReadLightSet(a.test);
    std::vector<std::string> files;
    for (const LightSample& l : set.lights)
        files.push_back(set.Resolve(l.file));
    PhotoStack photos(files, ParseInputEncoding(a.colorspace));
    if (photos.Width() != h.width || photos.Height() != h.height)
        throw Error(files[0] + ": size " + std::to_string(photos.Width()) + "x" + std::to_string(photos.Height()) +
                    " differs from " + a.input + " (" + std::to_string(h.width) + "x" + std::to_string(h.height) + ")");
    std::vector<float> black;
    if (!set.black_frame.empty()) {  // a capture.json's black frame is subtracted, as in fit
        PhotoStack bs({set.Resolve(set.black_frame)}, ParseInputEncoding(a.colorspace));
        if (bs.Width() != h.width || bs.Height() != h.height)
            throw Error(set.Resolve(set.black_frame) + ": black frame size differs from " + a.input);
        black.resize(size_t(h.width) * h.height * 3);
        bs.ReadRows(0, 0, h.height, black.data());
    }
    constexpr int kBins = 9;  // 10° bins, the last 80–90
    double bin_sq[kBins] = {}, total_sq = 0;
    size_t bin_n[kBins] = {}, bin_px[kBins] = {};
    std::vector<float> photo(size_t(h.width) * h.height * 3);
    for (size_t i = 0; i < set.lights.size(); ++i) {
        const LightSample& l = set.lights[i];
        Image rel = RelightFile(reader, l.direction, mode);
        photos.ReadRows(i, 0, h.height, photo.data());
        double sq = 0;
        const float inv = float(1.0 / l.intensity);
        for (size_t k = 0; k < photo.size(); ++k) {
            const double d = 255.0 * (double(rel.pixels[k]) - (photo[k] - (black.empty() ? 0.0f : black[k])) * inv);
            sq += d * d;
        }
        const int bin = std::min(kBins - 1, int(ZenithDeg(l.direction) / 10.0));
        bin_sq[bin] += sq;
        bin_px[bin] += photo.size();
        bin_n[bin] += 1;
        total_sq += sq;
    }
    const double rmse = std::sqrt(total_sq / (double(photo.size()) * set.lights.size()));
    std::printf("%-12s %6s %8s\n", "zenith", "lights", "rmse");
    std::string csv = "model,zenith_min,zenith_max,count,rmse\n";
    for (int b = 0; b < kBins; ++b) {
        if (!bin_n[b])
            continue;
        const double r = std::sqrt(bin_sq[b] / bin_px[b]);
        std::printf("%3d-%-3d deg  %6zu %8.3f\n", b * 10, b * 10 + 10, bin_n[b], r);
        char line[128];
        std::snprintf(line, sizeof line, "%s,%d,%d,%zu,%.4f\n", RelightModeName(mode), b * 10, b * 10 + 10, bin_n[b], r);
        csv += line;
    }
    if (!a.csv.empty()) {
        RefuseToOverwriteInput(a.csv, {a.input, a.test});
        StagedFile f(a.csv, a.force);
        std::ofstream(f.Path()) << csv;
        f.Commit();
    }
    std::printf("rmse %.4f\n", rmse);
    return 0;
}

}  // namespace

RunFn SetupEval(CLI::App& cmd) {
    auto a = std::make_shared<EvalArgs>();
    cmd.add_option("input", a->input, "a relightable EXR (.rexr)")->required();
    cmd.add_option("test", a->test, "held-out photos: an .lp or capture.json")->required();
    cmd.add_option("--mode", a->mode, "relight mode to evaluate")->capture_default_str();
    cmd.add_option("--input-colorspace", a->colorspace, "decode the photos as sRGB or linear");
    cmd.add_option("--csv", a->csv, "also write the per-bin table as CSV");
    cmd.add_flag("--force", a->force, "replace an existing CSV");
    return [a] { return RunEval(*a); };
}

}  // namespace screenlit::cli
