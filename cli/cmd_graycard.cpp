// SPDX-License-Identifier: MIT
// screenlit graycard IMAGE --roi x,y,w,h [--reflectance 0.18] [--input-colorspace NAME] --out DIR
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>

#include "command.h"
#include "screenlit/error.h"
#include "screenlit/graycard.h"
#include "screenlit/light_set.h"
#include "screenlit/ocio.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct GrayArgs {
    std::string image, roi, colorspace, out;
    double reflectance = 0.18;
    bool force = false, reflectance_given = false;
};

bool EndsWith(const std::string& s, const std::string& tail) {
    return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
}

int RunGray(const GrayArgs& a) {
    int roi[4];
    double reflectance = a.reflectance;
    std::unique_ptr<LightSet> set;
    if (EndsWith(a.image, ".json") || EndsWith(a.image, ".lp")) {
        // A capture manifest: the card's rectangle and reflectance from its gray_card.
        set = std::make_unique<LightSet>(ReadLightSet(a.image));
        if (!set->gray_card.present && a.roi.empty())
            throw Error(a.image + ": no gray_card in this capture (add one to the config, or give a photo and --roi)");
        if (a.roi.empty())
            std::copy(set->gray_card.roi, set->gray_card.roi + 4, roi);
        if (!a.reflectance_given && set->gray_card.present)
            reflectance = set->gray_card.reflectance;
    } else if (a.roi.empty()) {
        throw UsageError("graycard: --roi x,y,w,h is required with a photo (or give a capture.json with a gray_card)");
    }
    if (!a.roi.empty()) {
        std::string t = a.roi;
        for (char& ch : t)
            if (ch == ',')
                ch = ' ';
        std::istringstream in(t);
        std::string extra;
        if (!(in >> roi[0] >> roi[1] >> roi[2] >> roi[3]) || (in >> extra))
            throw UsageError("--roi: '" + a.roi + "' is not x,y,w,h (four integers)");
    }
    std::vector<std::string> inputs{a.image};
    if (set) {
        for (const LightSample& l : set->lights)
            inputs.push_back(set->Resolve(l.file));
        if (!set->black_frame.empty())
            inputs.push_back(set->Resolve(set->black_frame));
    }
    RefuseToOverwriteInput(a.out, inputs);
    if (!a.force && std::filesystem::exists(a.out))
        throw Error(a.out + ": already exists (use --force to replace it)");
    const InputEncoding enc = ParseInputEncoding(a.colorspace);
    GrayCardCalibration cal = set ? MeasureGrayCardInCapture(*set, roi, reflectance, enc)
                                  : MeasureGrayCard(a.image, roi, reflectance, enc);
    const std::string& image = cal.source_image;
    const bool black = !cal.black_image.empty();
    if (cal.non_neutral)
        std::fprintf(stderr,
                     "screenlit: warning: %s: the card's channels differ by more than 3x (linear %.4g, %.4g, %.4g): "
                     "is it a neutral gray card?\n",
                     image.c_str(), cal.card_mean[0], cal.card_mean[1], cal.card_mean[2]);
    WriteGrayCardConfig(a.out, cal, a.force);
    std::printf("gray card in %s (%s%s): linear mean %.5f, %.5f, %.5f over %zu pixels (%zu rejected)\n",
                image.c_str(), black ? "less the black frame, " : "", cal.source_colorspace.c_str(), cal.card_mean[0], cal.card_mean[1], cal.card_mean[2],
                cal.pixels_used, cal.pixels_rejected);
    if (set && set->geometry)
        std::printf("the card lies %.1f mm %s the object point (from its shading across the %zu shots)\n",
                    std::fabs(cal.card_height_mm), cal.card_height_mm <= 0 ? "below" : "above", set->lights.size());
    std::printf("gains %.5f, %.5f, %.5f (white balance %.4f, 1, %.4f; exposure %+.3f stops) to reflectance %g\n",
                cal.gains[0], cal.gains[1], cal.gains[2], cal.gains[0] / cal.gains[1], cal.gains[2] / cal.gains[1],
                std::log2(cal.gains[1]), cal.reflectance);
    std::printf("wrote %s/config.ocio (colour spaces: capture -> linear), graycard.clf, graycard.json\n",
                a.out.c_str());
    std::printf("use: screenlit fit INPUT --ocio-config %s/config.ocio --input-colorspace capture -o OUT.rexr\n",
                a.out.c_str());
    return 0;
}

}  // namespace

RunFn SetupGraycard(CLI::App& cmd) {
    auto a = std::make_shared<GrayArgs>();
    cmd.add_option("image", a->image,
                   "a photo with the gray card in it, lit like the capture; or a capture.json with a gray_card")
        ->required();
    cmd.add_option("--roi", a->roi, "the card's rectangle in pixels: x,y,w,h (default: the capture's gray_card)");
    cmd.add_option_function<double>(
           "--reflectance",
           [a](double v) {
               a->reflectance = v;
               a->reflectance_given = true;
           },
           "the card's reflectance, linear (default 0.18, or the capture's gray_card)")
        ->check(CLI::Range(0.001, 1.0));
    cmd.add_option("--input-colorspace", a->colorspace,
                   "decode the photo as sRGB or linear (default: 8/16-bit sRGB, float linear)");
    cmd.add_option("--out", a->out, "the folder to write: config.ocio, graycard.clf, graycard.json")->required();
    cmd.add_flag("--force", a->force, "replace an existing output folder");
    return [a] { return RunGray(*a); };
}

}  // namespace screenlit::cli
