// SPDX-License-Identifier: MIT
// screenlit relight IN.rexr --light x,y,z [--mode …] -o OUT.{exr,png,tif,jpg}
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "command.h"
#include "screenlit/ocio.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/relight.h"
#include "screenlit/rti_formats.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct RelightArgs {
    std::string input, output, light, mode = "relit", ocio_config, display, view;
    double intensity = 1.0;
    bool force = false;
};

int RunRelight(const RelightArgs& a) {
    const RelightMode mode = ParseRelightMode(a.mode);
    const std::unique_ptr<RelightableReader> source = OpenRelightable(a.input);
    RelightableReader& reader = *source;
    Vec3 l = a.light.empty() ? reader.Header().default_light : ParseVec3(a.light, "--light");
    if (Length(l) < 1e-9)
        throw Error("--light: zero vector");
    l = Normalize(l);
    RefuseToOverwriteInput(a.output, {a.input});
    CheckRelightMode(reader.Header(), mode, a.input);
    Image img = RelightFile(reader, l, mode, a.intensity);
    const std::string ext = LowercaseExtension(a.output);
    PixelType type = PixelType::Float;
    if (ext != ".exr") {
        // Display files: normals as (n+1)/2, everything else display-encoded: through the
        // OCIO config's display/view when one is named, else sRGB.
        if (mode == RelightMode::Height) {
            // Heights for the eye: the file's range stretched to 0..1.
            const auto mm = std::minmax_element(img.pixels.begin(), img.pixels.end());
            const float lo = *mm.first, span = std::max(1e-12f, *mm.second - *mm.first);
            for (float& v : img.pixels)
                v = (v - lo) / span;
        } else if (reader.Header().DisplayEncoded() && mode != RelightMode::Normal) {
            // .rti/.ptm values are display-encoded already (what RTIViewer shows).
        } else if (!a.ocio_config.empty() && mode != RelightMode::Normal) {
            OcioDisplayEncoder(a.ocio_config, a.display, a.view).Apply(img.pixels.data(), img.pixels.size() / 3);
            for (float& v : img.pixels)
                v = std::clamp(v, 0.0f, 1.0f);
        } else {
            for (float& v : img.pixels)
                v = mode == RelightMode::Normal ? std::clamp(0.5f * (v + 1.0f), 0.0f, 1.0f) : LinearToSrgb(v);
        }
        type = (ext == ".tif" || ext == ".tiff" || ext == ".png16") ? PixelType::UInt16 : PixelType::UInt8;
    }
    WriteImage(a.output, img, type, a.force);
    std::printf("wrote %s (%s, light %.4f,%.4f,%.4f, blend alpha %.2f)\n", a.output.c_str(), RelightModeName(mode), l.x,
                l.y, l.z, mode == RelightMode::Relit ? BlendAlpha(reader.Header(), l) : 0.0);
    return 0;
}

}  // namespace

RunFn SetupRelight(CLI::App& cmd) {
    auto a = std::make_shared<RelightArgs>();
    cmd.add_option("input", a->input, "a relightable EXR (.rexr)")->required();
    cmd.add_option("--light", a->light, "light direction x,y,z (default: the file's default light)");
    cmd.add_option("--mode", a->mode, "relit | hsh | lambert | normal | albedo | height (the stored height layer; display files stretch its range)")->capture_default_str();
    cmd.add_option("--intensity", a->intensity, "scale")->check(CLI::Range(0.0, 1e6))->capture_default_str();
    cmd.add_option("-o,--output", a->output, "output image (.exr linear float; .png/.jpg/.tif display-encoded)")
        ->required();
    cmd.add_option("--ocio-config", a->ocio_config, "encode PNG/JPEG/TIFF for a display of this OCIO config");
    cmd.add_option("--display", a->display, "with --ocio-config: the display (default: the config's)");
    cmd.add_option("--view", a->view, "with --ocio-config: the view (default: the display's)");
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a] { return RunRelight(*a); };
}

}  // namespace screenlit::cli
