// SPDX-License-Identifier: MIT
// A PBR texture set from a relightable (pbr_export.h).
#include "screenlit/pbr_export.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>

#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/reflectance.h"
#include "screenlit/rti_formats.h"
#include "screenlit/staged_output.h"

namespace screenlit {

double RoughnessFromExponent(double e) {
    if (!(e > 0.0))
        return 1.0;
    return std::pow(2.0 / (e + 2.0), 0.25);
}

void MetallicFromSpecular(const float diffuse[3], const float specular[3], float& metallic, float base[3]) {
    // glTF's specular–glossiness → metallic–roughness conversion (KHR_materials_pbrSpecularGlossiness'
    // reference converter): the metallic value that explains the specular colour's brightness
    // between a dielectric's 4 % and a metal's own, the base colour blended from both readings.
    constexpr double kDielectric = 0.04, kEps = 1e-6;
    auto perceived = [](const float* c) {
        return std::sqrt(0.299 * c[0] * c[0] + 0.587 * c[1] * c[1] + 0.114 * c[2] * c[2]);
    };
    const double spec_max = std::max({specular[0], specular[1], specular[2]});
    const double one_minus = 1.0 - std::min(1.0, spec_max);
    const double d = perceived(diffuse), s = perceived(specular);
    double m = 0.0;
    if (s >= kDielectric) {
        const double a = kDielectric, b = d * one_minus / (1.0 - kDielectric) + s - 2.0 * kDielectric,
                     c = kDielectric - s;
        const double disc = std::max(0.0, b * b - 4.0 * a * c);
        m = std::clamp((-b + std::sqrt(disc)) / (2.0 * a), 0.0, 1.0);
    }
    metallic = float(m);
    for (int k = 0; k < 3; ++k) {
        const double from_diffuse = diffuse[k] * (one_minus / (1.0 - kDielectric) / std::max(1.0 - m, kEps));
        const double from_specular = (specular[k] - kDielectric * (1.0 - m)) / std::max(m, kEps);
        base[k] = float(std::clamp(from_diffuse + (from_specular - from_diffuse) * m * m, 0.0, 1.0));
    }
}

namespace {

uint8_t Code8(double v) { return uint8_t(std::clamp(v, 0.0, 1.0) * 255.0 + 0.5); }
uint8_t Srgb8(double v) { return Code8(LinearToSrgb(float(v))); }

// A plane of the image's aspect facing +z (metres: the object's size when the file knows its pixel
// size, else 1 m wide), UV (0, 0) at the image's top left: glTF's buffer and the JSON naming it.
nlohmann::json PlaneGltf(double w, double h, const std::string& bin, size_t& bytes, std::vector<char>& data) {
    const float x = float(w / 2), y = float(h / 2);
    const float pos[12] = {-x, y, 0, x, y, 0, x, -y, 0, -x, -y, 0};
    const float nrm[12] = {0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
    const float uv[8] = {0, 0, 1, 0, 1, 1, 0, 1};
    const float tan[16] = {1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1};
    const uint16_t idx[6] = {0, 3, 2, 0, 2, 1};  // counter-clockwise seen from +z
    data.clear();
    auto put = [&](const void* p, size_t n) {
        const size_t at = data.size();
        data.resize(at + n);
        std::memcpy(&data[at], p, n);
        return at;
    };
    const size_t o_pos = put(pos, sizeof pos), o_nrm = put(nrm, sizeof nrm), o_uv = put(uv, sizeof uv),
                 o_tan = put(tan, sizeof tan), o_idx = put(idx, sizeof idx);
    bytes = data.size();
    using nlohmann::json;
    json views = json::array(), acc = json::array();
    auto view = [&](size_t off, size_t len, int target) {
        views.push_back({{"buffer", 0}, {"byteOffset", off}, {"byteLength", len}, {"target", target}});
        return int(views.size()) - 1;
    };
    acc.push_back({{"bufferView", view(o_pos, sizeof pos, 34962)}, {"componentType", 5126}, {"count", 4}, {"type", "VEC3"},
                   {"min", {-x, -y, 0}}, {"max", {x, y, 0}}});
    acc.push_back({{"bufferView", view(o_nrm, sizeof nrm, 34962)}, {"componentType", 5126}, {"count", 4}, {"type", "VEC3"}});
    acc.push_back({{"bufferView", view(o_uv, sizeof uv, 34962)}, {"componentType", 5126}, {"count", 4}, {"type", "VEC2"}});
    acc.push_back({{"bufferView", view(o_tan, sizeof tan, 34962)}, {"componentType", 5126}, {"count", 4}, {"type", "VEC4"}});
    acc.push_back({{"bufferView", view(o_idx, sizeof idx, 34963)}, {"componentType", 5123}, {"count", 6}, {"type", "SCALAR"}});
    json g;
    g["buffers"] = json::array({{{"uri", bin}, {"byteLength", bytes}}});
    g["bufferViews"] = views;
    g["accessors"] = acc;
    g["meshes"] = json::array({{{"name", "plane"},
                                {"primitives", json::array({{{"attributes", {{"POSITION", 0}, {"NORMAL", 1}, {"TEXCOORD_0", 2}, {"TANGENT", 3}}},
                                                             {"indices", 4},
                                                             {"material", 0}}})}}});
    return g;
}

}  // namespace

PbrExportReport ExportPbr(const std::string& in, const std::string& dir, const PbrExportOptions& opt) {
    std::unique_ptr<RelightableReader> reader = OpenRelightable(in);
    const RexrHeader& h = reader->Header();
    const int W = h.width, H = h.height;
    const size_t n = size_t(W) * H;
    StagedDir staged(dir, opt.force);
    const std::string tmp = staged.Path() + "/";
    // 8-bit maps (interleaved), the 16-bit normal as floats in 0..1.
    std::vector<uint8_t> base(n * 3), spec(n * 3), rough(n), metal(n), mr(n * 3, 0), ndx;
    Image normal(W, H, 3), normal_dx;
    if (opt.directx)
        normal_dx = Image(W, H, 3);
    Image base_lin, rough_lin, metal_lin;
    if (opt.exr) {
        base_lin = Image(W, H, 3);
        rough_lin = Image(W, H, 1);
        metal_lin = Image(W, H, 1);
    }
    const unsigned parts = kPartNormal | kPartAlbedo | (h.has_reflectance ? kPartReflectance : 0u);
    PbrExportReport rep;
    rep.width = W;
    rep.height = H;
    std::vector<float> lobe_rough;
    size_t lobes = 0, metals = 0;
    RexrBand b;
    for (int y0 = 0; y0 < H; y0 += 64) {
        const int rows = std::min(64, H - y0);
        reader->ReadBand(y0, rows, b, parts);
        const size_t px = b.Pixels();
        const bool lob = b.reflectance.size() == 4 * px;
        for (size_t p = 0; p < px; ++p) {
            const size_t q = size_t(y0) * W + p;
            float rho[3], ks[3] = {0.04f, 0.04f, 0.04f}, e = 0.0f;
            for (int c = 0; c < 3; ++c)
                rho[c] = std::max(0.0f, b.albedo[size_t(c) * px + p]);
            if (lob && b.reflectance[3 * px + p] > 0.0f) {
                e = b.reflectance[3 * px + p];
                for (int c = 0; c < 3; ++c)
                    ks[c] = b.reflectance[size_t(c) * px + p];
            }
            float m = 0.0f, bc[3];
            MetallicFromSpecular(rho, ks, m, bc);
            const double r = RoughnessFromExponent(e);
            if (e > 0.0f) {
                ++lobes;
                lobe_rough.push_back(float(r));
            }
            metals += m > 0.5f;
            for (int c = 0; c < 3; ++c) {
                base[q * 3 + size_t(c)] = Srgb8(bc[c]);
                spec[q * 3 + size_t(c)] = Srgb8(e > 0.0f ? ks[c] : 0.0f);
                const float nv = b.normal[size_t(c) * px + p];
                normal.pixels[q * 3 + size_t(c)] = std::clamp(0.5f * (nv + 1.0f), 0.0f, 1.0f);
                if (opt.directx)
                    normal_dx.pixels[q * 3 + size_t(c)] = std::clamp(0.5f * ((c == 1 ? -nv : nv) + 1.0f), 0.0f, 1.0f);
                if (opt.exr)
                    base_lin.pixels[q * 3 + size_t(c)] = bc[c];
            }
            rough[q] = Code8(r);
            metal[q] = Code8(m);
            mr[q * 3 + 1] = rough[q];  // glTF: G roughness, B metallic
            mr[q * 3 + 2] = metal[q];
            if (opt.exr) {
                rough_lin.pixels[q] = float(r);
                metal_lin.pixels[q] = m;
            }
        }
    }
    rep.lobe_share = double(lobes) / double(n);
    rep.metal_share = double(metals) / double(n);
    if (!lobe_rough.empty()) {
        std::nth_element(lobe_rough.begin(), lobe_rough.begin() + ptrdiff_t(lobe_rough.size() / 2), lobe_rough.end());
        rep.median_roughness = lobe_rough[lobe_rough.size() / 2];
    }
    auto add = [&](const std::string& f) { rep.files.push_back(f); return tmp + f; };
    WriteImageU8(add("basecolor.png"), W, H, 3, base);
    WriteImageU8(add("metallic.png"), W, H, 1, metal);
    WriteImageU8(add("roughness.png"), W, H, 1, rough);
    WriteImageU8(add("metallicRoughness.png"), W, H, 3, mr);
    WriteImageU8(add("specular.png"), W, H, 3, spec);
    WriteImage(add("normal.png"), normal, PixelType::UInt16);
    if (opt.directx)
        WriteImage(add("normal_directx.png"), normal_dx, PixelType::UInt16);
    if (opt.exr) {
        WriteImage(add("basecolor.exr"), base_lin, PixelType::Half);
        WriteImage(add("roughness.exr"), rough_lin, PixelType::Half);
        WriteImage(add("metallic.exr"), metal_lin, PixelType::Half);
    }
    // The glTF material on a plane of the object's size (metres), and a plain JSON for other tools.
    const double wm = h.pixel_mm > 0.0 ? W * h.pixel_mm / 1000.0 : 1.0, hm = wm * H / W;
    size_t bytes = 0;
    std::vector<char> bin;
    nlohmann::json g = PlaneGltf(wm, hm, "plane.bin", bytes, bin);
    {
        std::ofstream f(add("plane.bin"), std::ios::binary);
        f.write(bin.data(), std::streamsize(bin.size()));
        if (!f)
            throw Error(dir + "/plane.bin: cannot write");
    }
    const std::string name = std::filesystem::path(in).stem().string();
    g["asset"] = {{"version", "2.0"}, {"generator", "screenlit export --pbr"}};
    g["scene"] = 0;
    g["scenes"] = nlohmann::json::array({{{"nodes", {0}}}});
    g["nodes"] = nlohmann::json::array({{{"mesh", 0}, {"name", name}}});
    g["images"] = nlohmann::json::array({{{"uri", "basecolor.png"}}, {{"uri", "metallicRoughness.png"}}, {{"uri", "normal.png"}}});
    g["samplers"] = nlohmann::json::array({{{"magFilter", 9729}, {"minFilter", 9987}, {"wrapS", 33071}, {"wrapT", 33071}}});
    g["textures"] = nlohmann::json::array({{{"source", 0}, {"sampler", 0}}, {{"source", 1}, {"sampler", 0}}, {{"source", 2}, {"sampler", 0}}});
    g["materials"] = nlohmann::json::array({{{"name", name},
                                             {"pbrMetallicRoughness",
                                              {{"baseColorTexture", {{"index", 0}}},
                                               {"metallicRoughnessTexture", {{"index", 1}}},
                                               {"metallicFactor", 1.0},
                                               {"roughnessFactor", 1.0}}},
                                             {"normalTexture", {{"index", 2}}}}});
    std::ofstream(add("material.gltf")) << g.dump(1) << "\n";
    nlohmann::json m = {
        {"source", in},
        {"size_px", {W, H}},
        {"size_m", {wm, hm}},
        {"maps",
         {{"basecolor", {{"file", "basecolor.png"}, {"encoding", "sRGB"}}},
          {"metallic", {{"file", "metallic.png"}, {"encoding", "linear"}}},
          {"roughness", {{"file", "roughness.png"}, {"encoding", "linear"}, {"meaning", "perceptual roughness; GGX alpha = roughness^2 = sqrt(2/(e+2)) of the Blinn-Phong exponent e"}}},
          {"metallicRoughness", {{"file", "metallicRoughness.png"}, {"encoding", "linear"}, {"channels", "G roughness, B metallic (glTF)"}}},
          {"specular", {{"file", "specular.png"}, {"encoding", "sRGB"}, {"meaning", "the lobe's specular albedo k_s (0 without a lobe)"}}},
          {"normal", {{"file", "normal.png"}, {"encoding", "linear 16-bit, (n+1)/2"}, {"convention", "OpenGL (+Y up), tangent space of the image plane"}}}}},
        {"reflectance_layer", h.has_reflectance},
        {"lobe_share", rep.lobe_share}};
    if (opt.directx)
        m["maps"]["normal_directx"] = {{"file", "normal_directx.png"}, {"encoding", "linear 16-bit, (n+1)/2"}, {"convention", "DirectX (+Y down)"}};
    std::ofstream(add("material.json")) << m.dump(1) << "\n";
    for (const std::string& f : {std::string("material.gltf"), std::string("material.json")})
        if (!std::ifstream(tmp + f))
            throw Error(dir + "/" + f + ": cannot write");
    staged.Commit();
    return rep;
}

}  // namespace screenlit
