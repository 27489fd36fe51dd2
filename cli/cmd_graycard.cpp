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
#include "screenlit/ocio.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct GrayArgs {
    std::string image, roi, colorspace, out;
    double reflectance = 0.18;
    bool force = false;
};

int RunGray(const GrayArgs& a) {
    int roi[4];
    {
        std::string t = a.roi;
        for (char& ch : t)
            if (ch == ',')
                ch = ' ';
        std::istringstream in(t);
        std::string extra;
        if (!(in >> roi[0] >> roi[1] >> roi[2] >> roi[3]) || (in >> extra))
            throw Error("--roi: '" + a.roi + "' is not x,y,w,h (four integers)");
    }
    RefuseToOverwriteInput(a.out, {a.image});
    if (!a.force && std::filesystem::exists(a.out))
        throw Error(a.out + ": already exists (use --force to replace it)");
    const InputEncoding enc = ParseInputEncoding(a.colorspace);
    GrayCardCalibration cal = MeasureGrayCard(a.image, roi, a.reflectance, enc);
    if (cal.non_neutral)
        std::fprintf(stderr,
                     "screenlit: warning: %s: the card's channels differ by more than 3x (linear %.4g, %.4g, %.4g): "
                     "is it a neutral gray card?\n",
                     a.image.c_str(), cal.card_mean[0], cal.card_mean[1], cal.card_mean[2]);
    WriteGrayCardConfig(a.out, cal, a.force);
    std::printf("gray card in %s (%s): linear mean %.5f, %.5f, %.5f over %zu pixels (%zu rejected)\n",
                a.image.c_str(), cal.source_colorspace.c_str(), cal.card_mean[0], cal.card_mean[1], cal.card_mean[2],
                cal.pixels_used, cal.pixels_rejected);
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
    cmd.add_option("image", a->image, "a photo with the gray card in it, lit like the capture")->required();
    cmd.add_option("--roi", a->roi, "the card's rectangle in pixels: x,y,w,h")->required();
    cmd.add_option("--reflectance", a->reflectance, "the card's reflectance (linear)")
        ->check(CLI::Range(0.001, 1.0))->capture_default_str();
    cmd.add_option("--input-colorspace", a->colorspace,
                   "decode the photo as sRGB or linear (default: 8/16-bit sRGB, float linear)");
    cmd.add_option("--out", a->out, "the folder to write: config.ocio, graycard.clf, graycard.json")->required();
    cmd.add_flag("--force", a->force, "replace an existing output folder");
    return [a] { return RunGray(*a); };
}

}  // namespace screenlit::cli
