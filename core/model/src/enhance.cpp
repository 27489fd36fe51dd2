// SPDX-License-Identifier: MIT
#include "screenlit/enhance.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/parse.h"
#include "screenlit/relight.h"

namespace screenlit {

namespace {

struct ParamRange {
    const char* name;
    double lo, hi;
};

// The RTI viewers' ranges (../reference: RTIViewer's sliders), per mode.
std::vector<ParamRange> Ranges(RelightMode m) {
    switch (m) {
    case RelightMode::Specular: return {{"kd", 0, 1}, {"ks", 0, 1}, {"exp", 1, 150}};
    case RelightMode::DiffuseGain: return {{"gain", 1, 10}};
    case RelightMode::NormalUnsharp: return {{"gain", 0.01, 4}, {"env", 0.1, 2}};
    case RelightMode::ImageUnsharp:
    case RelightMode::LuminanceUnsharp: return {{"gain", 0.01, 4}};
    case RelightMode::CoefficientUnsharp: return {{"gain", 0.01, 6}};
    case RelightMode::MultiLight: return {{"samples", 9, 49}, {"tile", 8, 32}};
    default: return {};
    }
}

double DefaultGain(RelightMode m) { return m == RelightMode::DiffuseGain ? 2.0 : 1.0; }

double Gain(const ModeParams& p, RelightMode m) { return p.gain < 0 ? DefaultGain(m) : p.gain; }

inline float Luma(const float* c) { return 0.2126f * c[0] + 0.7152f * c[1] + 0.0722f * c[2]; }

// One pass of a (2r+1) box along rows then columns, edges clamped (running sums).
void BoxPass(float* img, int W, int H, int r, std::vector<float>& tmp) {
    const float inv = 1.0f / float(2 * r + 1);
    tmp.resize(size_t(std::max(W, H)));
    for (int y = 0; y < H; ++y) {
        float* row = img + size_t(y) * W;
        std::copy(row, row + W, tmp.begin());
        double s = 0;
        for (int k = -r; k <= r; ++k)
            s += tmp[size_t(std::clamp(k, 0, W - 1))];
        for (int x = 0; x < W; ++x) {
            row[x] = float(s) * inv;
            s += tmp[size_t(std::min(x + r + 1, W - 1))] - tmp[size_t(std::max(x - r, 0))];
        }
    }
    for (int x = 0; x < W; ++x) {
        for (int y = 0; y < H; ++y)
            tmp[size_t(y)] = img[size_t(y) * W + x];
        double s = 0;
        for (int k = -r; k <= r; ++k)
            s += tmp[size_t(std::clamp(k, 0, H - 1))];
        for (int y = 0; y < H; ++y) {
            img[size_t(y) * W + x] = float(s) * inv;
            s += tmp[size_t(std::min(y + r + 1, H - 1))] - tmp[size_t(std::max(y - r, 0))];
        }
    }
}

// Multi-light: every candidate's score per tile (0.7 · sharpness / best + 0.3 · lightness / best,
// RTIViewer's k1 and k2), the best candidate per tile, the one-hot choices smoothed over 3×3 tiles
// and interpolated bilinearly between tile centres into per-pixel weights; the image is the
// weighted sum of the candidates' relit images (rendered twice: scores, then the sum, so that
// memory stays two images whatever the number of candidates).
void MultiLight(const RexrHeader& h, const ModeParams& p, int W, int H, const RelitRender& render, float* rgb) {
    const std::vector<Vec3> cand = MultiLightCandidates(h, p.samples);
    const int J = int(cand.size()), T = p.tile;
    const int tx = (W + T - 1) / T, ty = (H + T - 1) / T;
    const size_t px = size_t(W) * H, tiles = size_t(tx) * ty;
    std::vector<float> img(px * 3), Y(px);
    std::vector<double> sharp(size_t(J) * tiles), light(size_t(J) * tiles);
    for (int j = 0; j < J; ++j) {
        render(cand[size_t(j)], img.data());
        for (size_t i = 0; i < px; ++i)
            Y[i] = Luma(&img[i * 3]);
        double* sj = &sharp[size_t(j) * tiles];
        double* lj = &light[size_t(j) * tiles];
        ParallelFor(0, ty, [&](int64_t t) {
            for (int y = int(t) * T; y < std::min(H, int(t + 1) * T); ++y)
                for (int x = 0; x < W; ++x) {
                    auto at = [&](int dx, int dy) {
                        return Y[size_t(std::clamp(y + dy, 0, H - 1)) * W + size_t(std::clamp(x + dx, 0, W - 1))];
                    };
                    // The energy of the Laplacian (1 4 1 / 4 −20 4 / 1 4 1).
                    const double lap = at(-1, -1) + at(1, -1) + at(-1, 1) + at(1, 1) +
                                       4.0 * (at(0, -1) + at(0, 1) + at(-1, 0) + at(1, 0)) - 20.0 * at(0, 0);
                    const size_t ti = size_t(t) * tx + size_t(x / T);
                    sj[ti] += lap * lap;
                    lj[ti] += at(0, 0);
                }
        });
    }
    std::vector<float> choice(size_t(J) * tiles, 0.0f);
    for (size_t t = 0; t < tiles; ++t) {
        double gmax = 0, lmax = 0;
        for (int j = 0; j < J; ++j) {
            gmax = std::max(gmax, sharp[size_t(j) * tiles + t]);
            lmax = std::max(lmax, light[size_t(j) * tiles + t]);
        }
        int best = J / 2;  // the zenith, where nothing is lit or textured
        double best_score = -1;
        for (int j = 0; j < J; ++j) {
            const double s = (gmax > 0 ? 0.7 * sharp[size_t(j) * tiles + t] / gmax : 0.0) +
                             (lmax > 0 ? 0.3 * light[size_t(j) * tiles + t] / lmax : 0.0);
            if (s > best_score + 1e-12) {
                best_score = s;
                best = j;
            }
        }
        choice[size_t(best) * tiles + t] = 1.0f;
    }
    for (int j = 0; j < J; ++j)
        BoxBlur(&choice[size_t(j) * tiles], 1, tx, ty, 1, 1);
    std::fill(rgb, rgb + px * 3, 0.0f);
    for (int j = 0; j < J; ++j) {
        const float* cj = &choice[size_t(j) * tiles];
        if (std::all_of(cj, cj + tiles, [](float v) { return v <= 0.0f; }))
            continue;
        render(cand[size_t(j)], img.data());
        ParallelFor(0, H, [&](int64_t yy) {
            const int y = int(yy);
            const double fy = std::clamp((y + 0.5) / T - 0.5, 0.0, double(ty - 1));
            const int y0 = int(fy), y1 = std::min(y0 + 1, ty - 1);
            const float wy = float(fy - y0);
            for (int x = 0; x < W; ++x) {
                const double fx = std::clamp((x + 0.5) / T - 0.5, 0.0, double(tx - 1));
                const int x0 = int(fx), x1 = std::min(x0 + 1, tx - 1);
                const float wx = float(fx - x0);
                const float w = (1 - wy) * ((1 - wx) * cj[size_t(y0) * tx + x0] + wx * cj[size_t(y0) * tx + x1]) +
                                wy * ((1 - wx) * cj[size_t(y1) * tx + x0] + wx * cj[size_t(y1) * tx + x1]);
                if (w == 0.0f)
                    continue;
                const size_t i = (size_t(y) * W + x) * 3;
                for (int c = 0; c < 3; ++c)
                    rgb[i + c] += w * img[i + c];
            }
        });
    }
}

}  // namespace

std::vector<ModeParamSpec> ModeParamSpecs(RelightMode mode, const ModeParams& p) {
    std::vector<ModeParamSpec> specs;
    for (const ParamRange& r : Ranges(mode))
        specs.push_back({r.name, r.lo, r.hi, ModeParamValue(p, mode, r.name)});
    return specs;
}

std::vector<std::string> ModeParamNames(RelightMode mode) {
    std::vector<std::string> names;
    for (const ParamRange& r : Ranges(mode))
        names.push_back(r.name);
    return names;
}

void SetModeParam(ModeParams& p, RelightMode mode, const std::string& name, const std::string& value,
                  const std::string& what) {
    const std::vector<ParamRange> ranges = Ranges(mode);
    const auto it = std::find_if(ranges.begin(), ranges.end(), [&](const ParamRange& r) { return name == r.name; });
    if (it == ranges.end()) {
        std::string known;
        for (const ParamRange& r : ranges)
            known += (known.empty() ? "" : ", ") + std::string(r.name);
        throw Error(what + ": mode " + RelightModeName(mode) + " has no parameter '" + name + "'" +
                    (known.empty() ? std::string(" (it has none)") : " (it has " + known + ")"));
    }
    const double v = ParseNumber(value, what + ": " + name);
    if (v < it->lo || v > it->hi) {
        char buf[200];
        std::snprintf(buf, sizeof buf, "%s: %s=%g is outside %g-%g for mode %s", what.c_str(), name.c_str(), v, it->lo,
                      it->hi, RelightModeName(mode));
        throw Error(buf);
    }
    if (name == "samples" || name == "tile") {
        const int n = int(v);
        const bool ok = name == "samples" ? (v == 9 || v == 25 || v == 49) : (v == 8 || v == 16 || v == 32);
        if (!ok || n != v)
            throw Error(what + ": " + name + "=" + value + " must be " + (name == "samples" ? "9, 25 or 49" : "8, 16 or 32"));
        (name == "samples" ? p.samples : p.tile) = n;
        return;
    }
    if (name == "kd") p.kd = v;
    else if (name == "ks") p.ks = v;
    else if (name == "exp") p.exp = v;
    else if (name == "gain") p.gain = v;
    else p.env = v;
}

void SetModeParams(ModeParams& p, RelightMode mode, const std::map<std::string, std::string>& keys,
                   const std::string& what) {
    for (const char* n : {"kd", "ks", "exp", "gain", "env", "samples", "tile"})
        if (auto it = keys.find(n); it != keys.end())
            SetModeParam(p, mode, n, it->second, what);
}

double ModeParamValue(const ModeParams& p, RelightMode mode, const std::string& name) {
    if (name == "kd") return p.kd;
    if (name == "ks") return p.ks;
    if (name == "exp") return p.exp;
    if (name == "gain") return Gain(p, mode);
    if (name == "env") return p.env;
    if (name == "samples") return p.samples;
    if (name == "tile") return p.tile;
    throw Error("unknown mode parameter '" + name + "'");
}

std::string ModeParamString(const ModeParams& p, RelightMode mode) {
    std::string s;
    for (const std::string& n : ModeParamNames(mode)) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "%s%s=%g", s.empty() ? "" : "&", n.c_str(), ModeParamValue(p, mode, n));
        s += buf;
    }
    return s;
}

unsigned EnhanceParts(RelightMode mode) {
    switch (mode) {
    case RelightMode::Specular:
    case RelightMode::NormalUnsharp: return kPartNormal;
    case RelightMode::DiffuseGain: return kPartAlbedo;
    case RelightMode::LuminanceUnsharp: return kPartNormal | kPartAlbedo;
    default: return 0;
    }
}

std::vector<Vec3> MultiLightCandidates(const RexrHeader& h, int samples) {
    const int g = samples == 9 ? 3 : samples == 49 ? 7 : 5;
    const double cone = std::clamp(h.sampled_cone_deg, 10.0, 60.0) * kPi / 180.0;
    const double s = std::sin(cone) / std::sqrt(2.0);
    std::vector<Vec3> v;
    for (int i = 0; i < g; ++i)
        for (int j = 0; j < g; ++j) {
            const double x = s * (2.0 * j / (g - 1) - 1.0), y = s * (1.0 - 2.0 * i / (g - 1));
            v.push_back(Vec3(x, y, std::sqrt(std::max(0.0, 1.0 - x * x - y * y))));
        }
    return v;
}

void BoxBlur(float* planes, int channels, int width, int height, int radius, int passes) {
    if (width <= 0 || height <= 0)
        return;
    ParallelFor(0, channels, [&](int64_t c) {
        std::vector<float> tmp;
        for (int k = 0; k < passes; ++k)
            BoxPass(planes + size_t(c) * width * height, width, height, radius, tmp);
    });
}

void Enhance(const RexrHeader& h, const RegionMaps& maps, Vec3 l, RelightMode mode, const ModeParams& p,
             double intensity, const RelitRender& render, float* rgb) {
    const int W = maps.width, H = maps.height;
    const size_t px = size_t(W) * H;
    const unsigned need = EnhanceParts(mode);
    if (((need & kPartNormal) && !maps.normal) || ((need & kPartAlbedo) && !maps.albedo))
        throw Error(std::string("internal error: mode ") + RelightModeName(mode) + " without its maps");
    l = Normalize(l);
    const double g = Gain(p, mode);
    if (mode == RelightMode::MultiLight) {
        MultiLight(h, p, W, H, render, rgb);
    } else {
        render(l, rgb);
    }
    const float* n = maps.normal;
    const float* rho = maps.albedo;
    switch (mode) {
    case RelightMode::Specular: {
        // kd · relit + ks · (n·h)^exp where n·l > 0, h halfway between l and the view (0, 0, 1).
        const Vec3 hv = Normalize(l + Vec3(0, 0, 1));
        ParallelFor(0, H, [&](int64_t y) {
            for (size_t i = size_t(y) * W; i < size_t(y + 1) * W; ++i) {
                const double nx = n[i], ny = n[px + i], nz = n[2 * px + i];
                const double ndl = nx * l.x + ny * l.y + nz * l.z;
                const double ndh = std::max(0.0, nx * hv.x + ny * hv.y + nz * hv.z);
                const float spec = ndl > 0 ? float(p.ks * std::pow(ndh, p.exp)) : 0.0f;
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = float(p.kd) * rgb[i * 3 + c] + spec;
            }
        });
        break;
    }
    case RelightMode::DiffuseGain:
        // ρ + g · (relit − ρ): the PTM diffuse gain's "value at the normal plus gain × the change
        // away from it", with the model's value at the normal taken as its Lambertian one, ρ.
        for (size_t i = 0; i < px; ++i)
            for (int c = 0; c < 3; ++c) {
                const float r = rho[size_t(c) * px + i];
                rgb[i * 3 + c] = std::max(0.0f, r + float(g) * (rgb[i * 3 + c] - r));
            }
        break;
    case RelightMode::NormalUnsharp: {
        // n' = normalize(n + g (n − smooth(n))), smooth = renormalised 5×5 box, 5 passes; the relit
        // colour scaled by the shading ratio (n'·l + env) / (n·l + env).
        std::vector<float> s(n, n + 3 * px);
        BoxBlur(s.data(), 3, W, H, 2, 5);
        ParallelFor(0, H, [&](int64_t y) {
            for (size_t i = size_t(y) * W; i < size_t(y + 1) * W; ++i) {
                Vec3 nn(n[i], n[px + i], n[2 * px + i]);
                const Vec3 sm = Normalize(Vec3(s[i], s[px + i], s[2 * px + i]));
                const Vec3 ne = Length(nn + g * (nn - sm)) > 1e-9 ? Normalize(nn + g * (nn - sm)) : nn;
                const double ratio = (std::max(0.0, Dot(ne, l)) + p.env) / (std::max(0.0, Dot(nn, l)) + p.env);
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = float(rgb[i * 3 + c] * ratio);
            }
        });
        break;
    }
    case RelightMode::ImageUnsharp: {
        // Y' = Y + g (Y − blur Y) on the relit luminance (5×5 box, 5 passes); colour kept.
        std::vector<float> Y(px), B;
        for (size_t i = 0; i < px; ++i)
            Y[i] = Luma(&rgb[i * 3]);
        B = Y;
        BoxBlur(B.data(), 1, W, H, 2, 5);
        for (size_t i = 0; i < px; ++i) {
            const float y2 = Y[i] + float(g) * (Y[i] - B[i]);
            if (Y[i] > 1e-6f) {
                const float k = std::max(0.0f, y2) / Y[i];
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] *= k;
            } else {
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = std::max(0.0f, rgb[i * 3 + c] + (y2 - Y[i]));
            }
        }
        break;
    }
    case RelightMode::LuminanceUnsharp: {
        // relit + g · ρ · (s − blur s), s = max(n·l, 0): the Lambertian shading's detail added.
        std::vector<float> S(px), B;
        for (size_t i = 0; i < px; ++i)
            S[i] = float(std::max(0.0, n[i] * l.x + n[px + i] * l.y + n[2 * px + i] * l.z));
        B = S;
        BoxBlur(B.data(), 1, W, H, 2, 5);
        for (size_t i = 0; i < px; ++i)
            for (int c = 0; c < 3; ++c)
                rgb[i * 3 + c] = std::max(0.0f, rgb[i * 3 + c] + float(g) * rho[size_t(c) * px + i] * (S[i] - B[i]));
        break;
    }
    case RelightMode::CoefficientUnsharp: {
        // Every coefficient plane c' = c + g (c − blur c) (3×3 box, 2 passes): relighting is linear
        // in the coefficients, so this is the relit image's own unsharp mask, per channel.
        std::vector<float> B(px * 3);
        for (size_t i = 0; i < px; ++i)
            for (int c = 0; c < 3; ++c)
                B[size_t(c) * px + i] = rgb[i * 3 + c];
        BoxBlur(B.data(), 3, W, H, 1, 2);
        for (size_t i = 0; i < px; ++i)
            for (int c = 0; c < 3; ++c)
                rgb[i * 3 + c] += float(g) * (rgb[i * 3 + c] - B[size_t(c) * px + i]);
        break;
    }
    default: break;
    }
    const bool clamp = h.DisplayEncoded();
    const float fi = float(intensity);
    for (size_t i = 0; i < px * 3; ++i) {
        const float v = rgb[i] * fi;
        rgb[i] = clamp ? std::clamp(v, 0.0f, 1.0f) : v;
    }
}

}  // namespace screenlit
