// SPDX-License-Identifier: MIT
// screenlit relight IN.rexr --light x,y,z [--mode …] -o OUT.{exr,png,tif,jpg}
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>

#include "command.h"
#include "screenlit/ocio.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/render.h"
#include "screenlit/rti_formats.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct RelightArgs {
    std::string input, output, light, mode = "relit", ocio_config, display, view;
    std::map<std::string, std::string> params;  // --kd … --tile, as given
    double intensity = 1.0;
    bool force = false;
};

int RunRelight(const RelightArgs& a) {
    const RelightMode mode = AsUsage([&] { return ParseRelightMode(a.mode); });
    ModeParams params;
    for (const auto& [name, value] : a.params)
        AsUsage([&] { SetModeParam(params, mode, name, value, "--" + name); });
    const std::unique_ptr<RelightableReader> source = OpenRelightable(a.input);
    RelightableReader& reader = *source;
    const Vec3 l = a.light.empty() ? CheckLightDirection(reader.Header().default_light, a.input + ": the default light")
                                   : ParseLightDirection(a.light, "--light");
    RefuseToOverwriteInput(a.output, {a.input});
    CheckRelightMode(reader.Header(), mode, a.input);
    Image img = RelightFile(reader, l, mode, a.intensity, params);
    const std::string ext = LowercaseExtension(a.output);
    PixelType type = PixelType::Float;
    if (ext != ".exr") {
        // Display files: through the OCIO config's display/view when one is named, else what
        // EncodeForDisplay (and the viewer) does: sRGB, normals as (n+1)/2, heights stretched.
        const bool scene_linear = !reader.Header().DisplayEncoded() && mode != RelightMode::Normal &&
                                  mode != RelightMode::Height;
        if (!a.ocio_config.empty() && scene_linear) {
            OcioDisplayEncoder(a.ocio_config, a.display, a.view).Apply(img.pixels.data(), img.pixels.size() / 3);
            for (float& v : img.pixels)
                v = std::clamp(v, 0.0f, 1.0f);
        } else {
            EncodeForDisplay(reader.Header(), mode, img.pixels.data(), img.pixels.size());
        }
        type = (ext == ".tif" || ext == ".tiff" || ext == ".png16") ? PixelType::UInt16 : PixelType::UInt8;
    }
    WriteImage(a.output, img, type, a.force);
    const std::string ps = ModeParamString(params, mode);
    // The blend of HSH with Lambert (and its alpha) is what the relit image is made of; the other
    // modes do not blend, so their line does not print an alpha.
    char blend[48] = "";
    if (mode == RelightMode::Relit)
        std::snprintf(blend, sizeof blend, ", blend alpha %.2f", BlendAlpha(reader.Header(), l));
    std::printf("wrote %s (%s%s%s, light %.4f,%.4f,%.4f%s)\n", a.output.c_str(), RelightModeName(mode),
                ps.empty() ? "" : " ", ps.c_str(), l.x, l.y, l.z, blend);
    return 0;
}

}  // namespace

RunFn SetupRelight(CLI::App& cmd) {
    auto a = std::make_shared<RelightArgs>();
    cmd.add_option("input", a->input, "a relightable: .rexr, .rti, .ptm or a relight web folder")->required();
    cmd.add_option("--light", a->light, "light direction x,y,z, z >= 0 (default: the file's default light)")
        ->check(LightDirectionCheck());
    cmd.add_option("--mode", a->mode,
                   "relit | hsh | lambert | normal | albedo | height (the stored height layer; display files stretch "
                   "its range) | the enhancements: specular | diffuse-gain | normal-unsharp | image-unsharp | "
                   "luminance-unsharp | coefficient-unsharp | multi-light (docs/viewer.md)")
        ->capture_default_str();
    const std::pair<const char*, const char*> params[] = {
        {"kd", "specular: diffuse weight 0-1 (0.4)"},
        {"ks", "specular: specular weight 0-1 (0.7)"},
        {"exp", "specular: highlight exponent 1-150 (75)"},
        {"gain", "diffuse-gain 1-10 (2); normal-, image-, luminance-unsharp 0.01-4 (1); coefficient-unsharp 0.01-6 (1)"},
        {"env", "normal-unsharp: environment term 0.1-2 (0.5)"},
        {"samples", "multi-light: candidate lights 9, 25 or 49 (25)"},
        {"tile", "multi-light: tile size 8, 16 or 32 px (8)"}};
    for (const auto& [name, help] : params)
        cmd.add_option_function<std::string>(
            std::string("--") + name, [a, n = std::string(name)](const std::string& v) { a->params[n] = v; }, help)
            ->type_name(std::string(name) == "samples" || std::string(name) == "tile" ? "INT" : "NUM");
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
