// SPDX-License-Identifier: MIT
// screenlit info F.rexr
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "command.h"
#include "screenlit/rti_formats.h"

namespace screenlit::cli {

RunFn SetupInfo(CLI::App& cmd) {
    auto file = std::make_shared<std::string>();
    cmd.add_option("file", *file, "a relightable image: .rexr, .rti, .ptm or a relight web folder")->required();
    return [file] {
        const std::unique_ptr<RelightableReader> r = OpenRelightable(*file);
        const RexrHeader& h = r->Header();
        if (h.format != "rexr") {
            std::printf("%s: %s\n", file->c_str(),
                        h.format == "rti"   ? "RTI HSH 1.2 (.rti)"
                        : h.format == "ptm" ? "polynomial texture map (.ptm)"
                                            : "relight web format (info.json + planes)");
            std::printf("  size            %d x %d\n", h.width, h.height);
            if (h.basis == "ptm")
                std::printf("  model           PTM biquadratic, 6 coefficients per channel, 8-bit\n");
            else if (h.Tabulated())
                std::printf("  model           relight %s: %d principal components of the light response, "
                            "tabulated at %d %s, 8-bit\n",
                            h.basis == "rbf" ? "RBF" : "bilinear", h.table.planes, h.table.samples,
                            h.basis == "rbf" ? "lights (Gaussian interpolation)" : "octahedral grid samples");
            else
                std::printf("  model           HSH (RTI convention) order %d, %d coefficients per channel, 8-bit\n",
                            h.order, h.Terms());
            std::printf("  colour space    %s%s\n", h.color_space.c_str(),
                        h.DisplayEncoded() ? " (display-encoded, as the RTI tools fit JPEGs; relit values clamp to 0-1)"
                                           : h.format == "relight-web"
                                                 ? " (scene-linear: relight fitted linear RGB, its \"colorprofile\")"
                                                 : " (scene-linear: written by screenlit convert --encoding linear)");
            if (h.sampled_hull.empty())
                std::printf("  sampled region  %s\n", h.sampled_cone_deg >= 90 ? "not recorded (the whole hemisphere)"
                                                                               : "a cone (recorded by screenlit)");
            else
                std::printf("  sampled region  spherical hull of %zu lights (recorded by screenlit)\n", h.sampled_hull.size());
            std::printf("  normal, albedo  derived from the model (Lambertian fit over 37 directions)\n");
            return 0;
        }
        double zmin = 90, zmax = 0;
        for (const Vec3& d : h.light_directions) {
            zmin = std::min(zmin, ZenithDeg(d));
            zmax = std::max(zmax, ZenithDeg(d));
        }
        std::printf("%s: screenlit relightable EXR\n", file->c_str());
        std::printf("  size            %d x %d\n", h.width, h.height);
        std::error_code ec;
        const double bytes = double(std::filesystem::file_size(*file, ec));
        std::printf("  model           HSH (%s) order %d, %d coefficients per channel\n", h.basis.c_str(), h.order,
                    h.Terms());
        if (h.Compact()) {
            const CompactModel& cm = h.compact;
            std::printf("  layout          compact (version %d): %d planes pca.c00..c%02d x a per-image basis, the albedo's "
                        "colour factored out; planes to %.3g, albedo to %.3g, normals to %.3g; the encoding added a "
                        "relit RMSE of %.3f at the sampled lights (0-255)\n",
                        h.version, cm.components, cm.components - 1, cm.step, cm.albedo_step, cm.normal_step,
                        cm.rmse_added);
        } else {
            std::printf("  layout          full (version %d): hsh.c00..c%02d.{R,G,B} in %s\n", h.version, h.Terms() - 1,
                        h.float_coefficients ? "float" : "half");
        }
        std::printf("  layers          %s R,G,B preview; N.{X,Y,Z}; albedo.{R,G,B}; coefficients%s%s%s; %.2f bytes per pixel\n",
                    h.version >= 2 ? "one part each:" : "one part:",
                    h.has_height ? (h.height_units == "mm" ? "; height Z (mm)" : "; height Z (px)") : "",
                    h.has_confidence ? "; the normals' confidence C" : "",
                    h.has_reflectance ? "; reflectance specular.{R,G,B}, exponent (a Blinn-Phong lobe per shiny pixel: "
                                        "relit = the coefficients' model + the lobe)"
                                      : "",
                    ec ? 0.0 : bytes / (double(h.width) * h.height));
        if (h.overview_level > 0) {
            const int L = h.overview_level;
            std::printf("  overview        level %d: %d x %d, the model's 2^%d-block means (what screenlit view shows "
                        "first)\n",
                        L, int((int64_t(h.width) + (1 << L) - 1) >> L), int((int64_t(h.height) + (1 << L) - 1) >> L), L);
        }
        if (h.horizon_azimuths > 0) {
            const int G = h.horizon_level;
            std::printf("  cast shadows    horizon H00..H%02d (%d azimuths) on a %d x %d grid, visibility ramp %g deg\n",
                        h.horizon_azimuths - 1, h.horizon_azimuths, int((int64_t(h.width) + (1 << G) - 1) >> G),
                        int((int64_t(h.height) + (1 << G) - 1) >> G), h.shadow_softness_deg);
        } else if (h.cast_shadows.empty()) {
            std::printf("  cast shadows    none\n");
        }
        if (!h.cast_shadows.empty())
            std::printf("  %s%s\n", h.horizon_azimuths > 0 ? "                " : "cast shadows    ", h.cast_shadows.c_str());
        if (h.pixel_mm > 0.0)
            std::printf("  pixel size      %.4g mm on the object\n", h.pixel_mm);
        std::printf("  sampled lights  %zu, zenith %.1f-%.1f deg\n", h.light_directions.size(), zmin, zmax);
        if (h.sampled_hull.empty())
            std::printf("  sampled region  cone of %.1f deg; blend width %.1f deg\n", h.sampled_cone_deg, h.blend_width_deg);
        else
            std::printf("  sampled region  spherical hull of %zu lights (zenith up to %.1f deg); blend width %.1f deg\n",
                        h.sampled_hull.size(), h.sampled_cone_deg, h.blend_width_deg);
        std::printf("  default light   %.4f, %.4f, %.4f\n", h.default_light.x, h.default_light.y, h.default_light.z);
        std::printf("  fit RMSE        %.3f (0-255), regularisation %.4g, lambert prior %.4g\n", h.fit_rmse,
                    h.regularization, h.lambert_prior);
        std::printf("  colour space    %s%s%s\n", h.color_space.c_str(), h.input_colorspace.empty() ? "" : "; photos decoded as ",
                    h.input_colorspace.c_str());
        return 0;
    };
}

}  // namespace screenlit::cli
