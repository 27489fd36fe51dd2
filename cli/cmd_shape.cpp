// SPDX-License-Identifier: MIT
// screenlit shape IN -o height.exr [--method poisson|robust] [--mask auto|none|FILE] [--units mm|px]
//                    [--level none|plane] [--mesh out.ply|out.obj] [--max-triangles N] [--preview P.png]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/rexr.h"
#include "screenlit/rti_formats.h"
#include "screenlit/shape.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct ShapeArgs {
    std::string store;
    std::string input, output, method = "poisson", mask = "auto", units = "auto", level = "none", mesh, preview,
        background = "plane";
    size_t max_triangles = 2000000;
    int passes = ShapeOptions{}.reweightings;
    double pixel_mm = 0.0;
    bool force = false;
};

// A shaded relief for people to look at: the height lit from the upper left (a hillshade),
// tinted by height, sRGB 8-bit; slopes exaggerated so that the steepest tenth reach about 25°
// (at most 10×: a 4 mm coin over 80 mm reads as flat otherwise). Returns the exaggeration.
double WritePreview(const std::string& path, const std::vector<float>& z, int W, int H, const std::vector<uint8_t>& mask) {
    std::vector<float> v;
    for (float h : z)
        if (std::isfinite(h))
            v.push_back(h);
    if (v.empty())
        v.push_back(0.0f);
    std::sort(v.begin(), v.end());
    const float lo = v[v.size() / 100], hi = v[v.size() - 1 - v.size() / 100];
    auto slopes = [&](int x, int y, float& dzdx, float& dzdr) {
        dzdx = 0.5f * (z[size_t(y) * W + std::min(x + 1, W - 1)] - z[size_t(y) * W + std::max(x - 1, 0)]);
        dzdr = 0.5f * (z[size_t(std::min(y + 1, H - 1)) * W + x] - z[size_t(std::max(y - 1, 0)) * W + x]);
    };
    std::vector<float> g;
    for (int y = 0; y < H; y += std::max(1, H / 256))
        for (int x = 0; x < W; x += std::max(1, W / 256)) {
            float a, b;
            slopes(x, y, a, b);
            g.push_back(std::hypot(a, b));
        }
    std::nth_element(g.begin(), g.begin() + g.size() * 9 / 10, g.end());
    const double p90 = g[g.size() * 9 / 10];
    const double ex = std::clamp(p90 > 0 ? 0.47 / p90 : 1.0, 1.0, 10.0);
    Image img(W, H, 3);
    const double lx = -0.5, ly = 0.5, lz = 0.707;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            float dzdx, dzdr;
            slopes(x, y, dzdx, dzdr);
            // Normal of z(x, row): (−∂z/∂x, +∂z/∂row, 1) with y up.
            const double nx = -ex * dzdx, ny = ex * dzdr, nn = std::sqrt(nx * nx + ny * ny + 1.0);
            const double shade = std::max(0.0, (nx * lx + ny * ly + lz) / nn);
            const double t = hi > lo ? std::clamp((z[i] - lo) / (hi - lo), 0.0f, 1.0f) : 0.5;
            const double tint[3] = {0.35 + 0.65 * t, 0.55 + 0.25 * t, 1.0 - 0.6 * t};
            const bool in = (mask.empty() || mask[i]) && std::isfinite(z[i]);
            for (int c = 0; c < 3; ++c)
                img.at(x, y, c) = float(in ? (0.15 + 0.85 * shade) * tint[c] : 0.3 * shade);
        }
    WriteImageSrgb8(path, img);
    return ex;
}

int RunShape(const ShapeArgs& a) {
    const ShapeMethod method = ParseShapeMethod(a.method);
    RefuseToOverwriteInput(a.output, {a.input});
    if (!a.mesh.empty())
        RefuseToOverwriteInput(a.mesh, {a.input});
    if (LowercaseExtension(a.output) != ".exr")
        throw UsageError(a.output + ": the height map is written as a float EXR (.exr)");
    if (!a.mesh.empty() && LowercaseExtension(a.mesh) != ".ply" && LowercaseExtension(a.mesh) != ".obj")
        throw UsageError(a.mesh + ": --mesh writes .ply or .obj");
    if (!a.store.empty()) {
        RefuseToOverwriteInput(a.store, {a.input});
        if (LowercaseExtension(a.store) != ".rexr" && LowercaseExtension(a.store) != ".exr")
            throw UsageError(a.store + ": --store writes a .rexr");
        if (!IsExrFile(a.input))
            throw UsageError(a.input + ": --store adds a layer to a .rexr (convert an .rti or .ptm to .rexr first)");
    }
    if (!a.preview.empty() && LowercaseExtension(a.preview) != ".png")
        throw UsageError(a.preview + ": --preview writes a PNG");
    const auto t0 = std::chrono::steady_clock::now();
    const std::unique_ptr<RelightableReader> source = OpenRelightable(a.input);
    const RexrHeader& h = source->Header();
    const int W = h.width, H = h.height;
    if (W < 2 || H < 2)
        throw Error(a.input + ": a height map needs at least 2x2 pixels");
    double pixel_mm = a.pixel_mm > 0.0 ? a.pixel_mm : h.pixel_mm;
    std::string units = a.units;
    if (units == "auto")
        units = pixel_mm > 0.0 ? "mm" : "px";
    if (units == "mm" && !(pixel_mm > 0.0))
        throw Error(a.input + ": the capture's pixel size is unknown (no screenlit:pixelSizeMm): use --units px or --pixel-mm");
    // The normals, band by band into whole planes; the albedo (for the mask and the mesh) only
    // after the integration, whose buffers are gone by then: the peak stays one plane set lower.
    const size_t n = size_t(W) * H;
    auto read_planes = [&](unsigned part) {
        std::vector<float> planes(3 * n);
        RexrBand band;
        for (int y0 = 0; y0 < H; y0 += 64) {
            const int rows = std::min(64, H - y0);
            source->ReadBand(y0, rows, band, part);
            const std::vector<float>& src = part == kPartNormal ? band.normal : band.albedo;
            const size_t bp = band.Pixels(), off = size_t(y0) * W;
            for (int c = 0; c < 3; ++c)
                std::copy_n(&src[c * bp], bp, &planes[c * n + off]);
        }
        return planes;
    };
    NormalField f;
    f.width = W;
    f.height = H;
    f.n = read_planes(kPartNormal);
    if (h.format != "rexr")
        std::printf("note: %s stores no normals: they are derived from its %s model (a least-squares Lambertian fit of it over 37 light directions)\n",
                    a.input.c_str(), h.basis.c_str());
    // The normals' confidence (fits since December 2026): it weights the integration and finds the object.
    std::vector<float> confidence;
    if (h.has_confidence) {
        confidence.resize(n);
        RexrBand band;
        for (int y0 = 0; y0 < H; y0 += 64) {
            const int rows = std::min(64, H - y0);
            source->ReadBand(y0, rows, band, kPartConfidence);
            std::copy(band.confidence.begin(), band.confidence.end(), confidence.begin() + ptrdiff_t(size_t(y0) * W));
        }
    }
    // The object: only its pixels are integrated (each part on its own, the natural boundary at
    // its edge); the background is the plane they stand on.
    std::vector<uint8_t> mask;
    std::string note;
    if (a.mask == "auto" && !confidence.empty()) {
        mask = ConfidenceMask(confidence, W, H, &note);
    } else if (a.mask != "auto" && a.mask != "none") {
        const Image m = ReadImage(a.mask);
        if (m.width != W || m.height != H)
            throw Error(a.mask + ": the mask is " + std::to_string(m.width) + "x" + std::to_string(m.height) + ", " +
                        a.input + " is " + std::to_string(W) + "x" + std::to_string(H));
        mask.resize(n);
        size_t on = 0;
        for (size_t i = 0; i < n; ++i)
            on += mask[i] = m.pixels[i * m.channels] > 0.5f ? 1 : 0;
        if (on == 0)
            throw Error(a.mask + ": the mask marks no pixel as object (object = values above 0.5)");
        if (on == n)
            throw Error(a.mask + ": the mask marks every pixel as object (nothing to leave out: --mask none "
                        "integrates every pixel)");
        note = "mask " + a.mask + ": object " + std::to_string(int(std::lround(100.0 * on / n))) + " % of the image";
    }
    ShapeOptions opt;
    opt.method = method;
    opt.reweightings = a.passes;
    opt.confidence = confidence;
    opt.background = a.background == "nan" ? std::nanf("") : 0.0f;
    ShapeReport rep;
    std::vector<float> z;
    // `object`: the object's pixels for the zero, the mesh and the preview; the solve is constrained
    // to it unless the fit trusts every normal (then the table is integrated with the object).
    std::vector<uint8_t> object = mask;
    {
        ProgressBar bar("shape");
        opt.progress = bar.Fn();
        const bool find_object = a.mask == "auto" && mask.empty();
        if (find_object && confidence.empty()) {
            // A file without a confidence (older fits, .rti, .ptm): the object from its albedo and
            // the height of a first integration against the image's border, then integrated alone.
            const std::vector<float> albedo = read_planes(kPartAlbedo);
            const std::vector<float> z0 = IntegrateNormals(f, ShapeOptions(), &rep);
            mask = object = AutoMask(f, albedo, z0, &note);
        }
        opt.mask = mask;
        z = IntegrateNormals(f, opt, &rep);
        if (find_object && !confidence.empty()) {
            // Every normal trusted (a coin on a matte table): the whole image integrated, the
            // object found from its albedo and height against the border, for the zero alone.
            const std::string trusted = note;
            object = AutoMask(f, read_planes(kPartAlbedo), z, &note);
            note = trusted + "\n" + note;
        }
    }
    f.n = {};
    const std::vector<float> albedo = read_planes(kPartAlbedo);
    if (rep.capped_fraction > 0.5)
        throw Error(a.input + ": " + std::to_string(int(std::lround(100 * rep.capped_fraction))) +
                    " % of the normals are missing, NaN or grazing: no height map worth writing");
    std::vector<uint8_t> background;
    if (mask.empty() && !object.empty()) {
        background.resize(n);
        for (size_t i = 0; i < n; ++i)
            background[i] = !object[i];
    }
    // Levelling and the zero where the background was integrated (no constraining mask): the plane
    // fitted to it, and its median. With a mask the background is the plane (0) already.
    if (mask.empty()) {
        if (a.level == "plane")
            SubtractPlane(z, W, H, background);
        std::vector<float> bz;
        for (size_t i = 0; i < n; i += std::max<size_t>(1, n / 1000000))
            if (background.empty() || background[i])
                bz.push_back(z[i]);
        std::nth_element(bz.begin(), bz.begin() + bz.size() / 2, bz.end());
        const float zero = background.empty() ? 0.0f : bz[bz.size() / 2];
        for (float& v : z)
            v -= zero;
    }
    const double scale = units == "mm" ? pixel_mm : 1.0;
    Image out(W, H, 1);
    for (size_t i = 0; i < n; ++i)
        out.pixels[i] = float(z[i] * scale);
    char pmm[32];
    std::snprintf(pmm, sizeof pmm, "%.9g", pixel_mm);
    std::vector<std::pair<std::string, std::string>> attrs = {
        {"screenlit:heightUnits", units}, {"screenlit:shapeMethod", ShapeMethodName(method)},
        {"screenlit:shapeSource", a.input},
        {"screenlit:heightZero", !mask.empty() ? "each object's boundary (median); the background its plane"
                                 : background.empty() ? "mean" : "background median"}};
    if (pixel_mm > 0.0)
        attrs.push_back({"screenlit:pixelSizeMm", pmm});
    WriteImage(a.output, out, PixelType::Float, a.force, {"Z"}, attrs);
    float lo = 0.0f, hi = 0.0f;
    bool any = false;
    for (float v : out.pixels)
        if (std::isfinite(v)) {
            lo = any ? std::min(lo, v) : v;
            hi = any ? std::max(hi, v) : v;
            any = true;
        }
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!note.empty())
        std::printf("%s\n", note.c_str());
    std::printf("wrote %s: %dx%d, %s, height %.4g to %.4g %s; slope residual %.3g px/px", a.output.c_str(), W, H,
                ShapeMethodName(method), lo, hi, units.c_str(), rep.rms_residual);
    if (method == ShapeMethod::Robust)
        std::printf(", %d passes, %d CG steps, %.2f %% of edges torn", rep.passes, rep.cg_steps,
                    100.0 * rep.torn_fraction);
    else if (rep.cg_steps > 0)
        std::printf(", %d CG steps", rep.cg_steps);
    std::printf("; %.2f %% of normals grazing or missing; %.1f s\n", 100.0 * rep.capped_fraction, secs);
    if (!a.preview.empty()) {
        const double ex = WritePreview(a.preview, z, W, H, object);
        std::printf("wrote %s (shaded relief, slopes exaggerated %.1fx)\n", a.preview.c_str(), ex);
    }
    if (!a.store.empty()) {
        StoreHeight(a.input, a.store, out.pixels, units, a.force);
        std::printf("wrote %s (%s with its height layer Z, %s)\n", a.store.c_str(), a.input.c_str(), units.c_str());
    }
    if (!a.mesh.empty()) {
        const size_t tris = WriteHeightMesh(a.mesh, z, W, H, scale, albedo, object, a.max_triangles, a.force);
        std::printf("wrote %s (%zu triangles, %s)\n", a.mesh.c_str(), tris, units.c_str());
    }
    return 0;
}

}  // namespace

RunFn SetupShape(CLI::App& cmd) {
    auto a = std::make_shared<ShapeArgs>();
    cmd.add_option("input", a->input, "a .rexr (or .rti, .ptm, relight web folder)")->required();
    cmd.add_option("-o,--output", a->output, "the height map (float EXR, one Z channel)")->required();
    cmd.add_option("--method", a->method,
                   "poisson (least squares, DCT: fast, smooth) | robust (reweighted: keeps discontinuities, "
                   "ignores outlier normals)")
        ->check(CLI::IsMember({"poisson", "robust"}))->capture_default_str();
    cmd.add_option("--passes", a->passes, "robust: reweighting passes (each a conjugate-gradient solve)")
        ->check(CLI::Range(1, 1000))->capture_default_str();
    cmd.add_option("--mask", a->mask,
                   "the object, integrated alone: auto (where the fit trusts the normals; files without a confidence: "
                   "from albedo and height against the border), none (every pixel), or an image (values above 0.5 = object)")
        ->capture_default_str();
    cmd.add_option("--background", a->background, "the height outside the mask: plane (0, the plane the object stands on) or nan")
        ->check(CLI::IsMember({"plane", "nan"}))->capture_default_str();
    cmd.add_option("--units", a->units, "auto (mm when the capture knows its pixel size), mm or px")
        ->check(CLI::IsMember({"auto", "mm", "px"}))->capture_default_str();
    cmd.add_option("--pixel-mm", a->pixel_mm, "the size of a pixel on the object (mm), overriding the file's")
        ->check(CLI::Range(1e-6, 1e3));
    cmd.add_option("--level", a->level, "none, or plane: subtract the plane fitted to the background (a tilted table)")
        ->check(CLI::IsMember({"none", "plane"}))->capture_default_str();
    cmd.add_option("--mesh", a->mesh, "also write a mesh: .ply (vertex colours) or .obj (+ .mtl + albedo PNG)");
    cmd.add_option("--max-triangles", a->max_triangles, "the mesh's triangle budget (a regular sub-grid)")
        ->check(CLI::Range(size_t(2), size_t(1) << 31))->capture_default_str();
    cmd.add_option("--preview", a->preview, "also write a shaded relief (PNG)");
    cmd.add_option("--store", a->store, "also write a copy of the .rexr with the height as its Z layer "
                                        "(read by relight/the plugin with mode=height)");
    cmd.add_flag("--force", a->force, "replace existing outputs");
    return [a] { return RunShape(*a); };
}

}  // namespace screenlit::cli
