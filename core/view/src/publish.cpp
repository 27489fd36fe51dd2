// SPDX-License-Identifier: MIT
// screenlit publish: the model as 8-bit PNG tiles per level, the light weights on a grid, and
// model.json (docs/viewer.md, "A static site"). Two passes over the file: the channels' ranges
// (quantiles of a bounded sample), then the levels streamed a tile row at a time.
#include "screenlit/publish.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "band_levels.h"
#include "parallel.h"
#include "screenlit/enhance.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/relight.h"

namespace screenlit {

namespace fs = std::filesystem;

namespace {

constexpr size_t kSamplePerChannel = 1 << 20;  // values kept per channel for its quantiles
// Each end's share of values clipped to an 8-bit channel's range (a few extreme pixels would
// otherwise coarsen every other's codes); 16-bit channels keep the whole range: 8 bits at 10⁻⁴
// gave a relit RMSE of 0.80 (0-255) on the test relief where the whole range gave 0.85; 16 bits
// at 10⁻⁴ 0.056, with the whole range 0.004.
double Tail(int bits) { return bits == 16 ? 0.0 : 1e-4; }

// The tiles' channels: the model's J (a compact file's planes, else its coefficients [t·3 + c]),
// then the normal's x, y, z and the albedo's r, g, b, the horizon's azimuths, the lobes.
struct Layout {
    bool compact = false;
    int J = 0;
    int A = 0;  // the horizon's azimuths (cast shadows), after the albedo
    int S = 0;  // the reflectance layer's k_s R, G, B and exponent (4, files with one), after the horizon
    int Count() const { return J + 6 + A + S; }
};

// The tiles hold a lobe's exponent as log2(e) (0: none): 8-bit codes of e itself would be steps of
// 16 over 0–4096, a third of a typical exponent; of log2(e), 1/21 octave (3 %).
void ExponentToLog2(RexrBand& b) {
    if (b.reflectance.size() != 4 * b.Pixels())
        return;
    for (size_t p = 3 * b.Pixels(); p < b.reflectance.size(); ++p)
        b.reflectance[p] = b.reflectance[p] > 0.0f ? std::log2(b.reflectance[p]) : 0.0f;
}
void ExponentFromLog2(RexrBand& b) {
    if (b.reflectance.size() != 4 * b.Pixels())
        return;
    for (size_t p = 3 * b.Pixels(); p < b.reflectance.size(); ++p)
        b.reflectance[p] = b.reflectance[p] >= 0.5f ? std::exp2(b.reflectance[p]) : 0.0f;
}

const float* ChannelOf(const Layout& lay, const RexrBand& b, int ch) {
    const size_t px = b.Pixels();
    if (ch < lay.J)
        return lay.compact ? &b.planes[size_t(ch) * px] : &b.coeff[size_t(ch) * px];
    if (ch < lay.J + 3)
        return &b.normal[size_t(ch - lay.J) * px];
    if (ch >= lay.J + 6 + lay.A)
        return &b.reflectance[size_t(ch - lay.J - 6 - lay.A) * px];
    if (ch >= lay.J + 6)
        return &b.horizon[size_t(ch - lay.J - 6) * px];
    return &b.albedo[size_t(ch - lay.J - 3) * px];
}

float* ChannelOf(const Layout& lay, RexrBand& b, int ch) {
    return const_cast<float*>(ChannelOf(lay, static_cast<const RexrBand&>(b), ch));
}

// A channel's codes: 0…top (255, or 65535 with 16 bits) over [lo, hi], the ends clamped.
struct Range {
    float lo = 0, hi = 1;
    uint32_t Code(float v, uint32_t top) const {
        const double t = (double(v) - lo) / (double(hi) - lo) * top;
        return uint32_t(std::clamp(t, 0.0, double(top)) + 0.5);
    }
    float Value(uint32_t code, uint32_t top) const { return float(lo + (double(hi) - lo) * (double(code) / top)); }
};

// Rows of several bands of one level, one after another, as one band.
RexrBand Concat(const std::vector<RexrBand>& parts) {
    RexrBand out = parts.front();
    if (parts.size() == 1)
        return out;
    int rows = 0;
    for (const RexrBand& p : parts)
        rows += p.rows;
    out.rows = rows;
    const size_t px = size_t(out.width) * rows;
    for (auto mem : {&RexrBand::coeff, &RexrBand::planes, &RexrBand::normal, &RexrBand::albedo, &RexrBand::horizon,
                     &RexrBand::reflectance}) {
        const std::vector<float>& first = parts.front().*mem;
        if (first.empty())
            continue;
        const size_t ch = first.size() / parts.front().Pixels();
        std::vector<float> v(ch * px);
        for (size_t c = 0; c < ch; ++c) {
            size_t at = c * px;
            for (const RexrBand& p : parts) {
                const std::vector<float>& src = p.*mem;
                std::copy_n(src.begin() + std::ptrdiff_t(c * p.Pixels()), p.Pixels(), v.begin() + std::ptrdiff_t(at));
                at += p.Pixels();
            }
        }
        out.*mem = std::move(v);
    }
    return out;
}

}  // namespace

const std::vector<std::string>& PublishedModes() {
    static const std::vector<std::string> m = {"relit",  "hsh",    "lambert",  "brdf",
                                               "normal", "albedo", "specular", "diffuse-gain"};
    return m;
}

namespace {

// One publish: the layout of the tiles' channels, each channel's range (pass 1), the levels'
// tiles (pass 2, with the relit error the codes add), the light grid and model.json.
class PublishJob {
public:
    PublishJob(RelightableReader& reader_, const std::string& name_, const std::string& dir_,
               const PublishOptions& opt_, const ProgressFn& progress_)
        : reader(reader_), h(reader_.Header()), name(name_), dir(dir_), opt(opt_), progress(progress_) {}
    PublishSummary Run() {
        Setup();
        Ranges();
        Tiles();
        WriteLightGrid();
        WriteModelJson();
        for (const auto& e : fs::recursive_directory_iterator(dir))
            if (e.is_regular_file())
                sum.bytes += e.file_size();
        return sum;
    }

private:
    void Setup();
    void Ranges();
    void Tiles();
    void Measure(const RexrBand& b);
    void Feed(int L, const RexrBand& b);
    void WriteLightGrid();
    void WriteModelJson();

    RelightableReader& reader;
    const RexrHeader& h;
    const std::string& name;
    const std::string& dir;
    const PublishOptions& opt;
    const ProgressFn& progress;
    Layout lay;
    unsigned parts = 0;
    int C = 0, T = 0, bits = 8, bytes = 1, strips = 0, levels = 0;
    uint32_t top = 255;
    std::vector<int> lw, lh;    // the levels' sizes
    size_t total = 0;           // progress: one read for the ranges, one for the tiles
    std::vector<Range> range;   // per channel
    PublishSummary sum;
    RexrBand band;
    std::vector<std::vector<RexrBand>> pending;  // per level: the halved bands of its next tile row
    std::vector<int> pending_rows;
    std::vector<Vec3> lights;   // where the codes' relit error is measured
    double sq = 0.0;
    size_t sq_n = 0;
};

void PublishJob::Setup() {
    if (opt.tile < 64 || opt.tile > 1024 || (opt.tile & (opt.tile - 1)))
        throw Error("--tile " + std::to_string(opt.tile) + ": not a power of two in 64-1024");
    if (opt.bits != 8 && opt.bits != 16)
        throw Error("--bits " + std::to_string(opt.bits) + ": 8 or 16");
    if (opt.grid < 9 || opt.grid > 257 || opt.grid % 2 == 0)
        throw Error("light grid " + std::to_string(opt.grid) + ": not an odd number in 9-257");
    lay.compact = h.Compact();
    lay.J = lay.compact ? h.compact.components : 3 * h.Terms();
    lay.A = h.horizon_azimuths;
    lay.S = h.has_reflectance ? 4 : 0;
    parts = (lay.compact ? kPartPlanes : kPartCoefficients) | kPartNormal | kPartAlbedo | (lay.A > 0 ? kPartHorizon : 0u) |
            (lay.S > 0 ? kPartReflectance : 0u);
    // Each channel is one byte in a tile (8 bits) or two, high then low (16 bits).
    C = lay.Count();
    T = opt.tile;
    // A file with lobes gets 16-bit tiles: an 8-bit normal is 0.45° coarse, and a lobe's highlight
    // moves twice as far (the simulated coin: relit RMSE 49.6 added with 8 bits, 0.097 with 16).
    bits = h.has_reflectance ? 16 : opt.bits;
    sum.bits = bits;
    bytes = bits / 8;
    strips = (C * bytes + 2) / 3;
    top = bits == 16 ? 65535u : 255u;
    for (int L = 0;; ++L) {
        lw.push_back(int((int64_t(h.width) + (int64_t(1) << L) - 1) >> L));
        lh.push_back(int((int64_t(h.height) + (int64_t(1) << L) - 1) >> L));
        if (std::max(lw.back(), lh.back()) <= T || L >= 20)
            break;
    }
    levels = int(lw.size());
    // One read for the ranges, one for the tiles: progress over both.
    total = 2 * size_t(h.height);

}

// Pass 1: each channel's range, from the quantiles of a regular sample.
void PublishJob::Ranges() {
    const uint64_t pixels = uint64_t(h.width) * h.height;
    const uint64_t stride = std::max<uint64_t>(1, pixels / kSamplePerChannel);
    std::vector<std::vector<float>> sample(static_cast<size_t>(C));
    const int read_rows = 64;
    for (int y = 0; y < h.height; y += read_rows) {
        const int rows = std::min(read_rows, h.height - y);
        reader.ReadBand(y, rows, band, parts);
        ExponentToLog2(band);
        const uint64_t first = uint64_t(y) * h.width;
        const uint64_t start = (stride - first % stride) % stride;
        for (int ch = 0; ch < C; ++ch) {
            const float* v = ChannelOf(lay, band, ch);
            for (uint64_t i = start; i < band.Pixels(); i += stride)
                if (std::isfinite(v[i]))
                    sample[size_t(ch)].push_back(v[i]);
        }
        if (progress)
            progress(size_t(y + rows), total);
    }
    range.assign(static_cast<size_t>(C), Range());
    for (int ch = 0; ch < C; ++ch) {
        Range& r = range[size_t(ch)];
        if (ch >= lay.J && ch < lay.J + 3) {
            r = {-1.0f, 1.0f};  // unit normals
            continue;
        }
        if (ch >= lay.J + 6 + lay.A) {  // the lobes: k_s in [0, 1], the exponent over its stored range
            if (ch < lay.J + 6 + lay.A + 3) {
                r = {0.0f, 1.0f};
                continue;
            }
        } else if (ch >= lay.J + 6) {
            r = {0.0f, 90.0f};  // horizon elevations (degrees)
            continue;
        }
        std::vector<float>& s = sample[size_t(ch)];
        if (s.empty()) {
            r = {0.0f, 1.0f};
            continue;
        }
        const double tail = Tail(bits);
        const size_t lo_i = size_t(tail * double(s.size() - 1)), hi_i = size_t((1.0 - tail) * double(s.size() - 1));
        std::nth_element(s.begin(), s.begin() + std::ptrdiff_t(lo_i), s.end());
        r.lo = s[lo_i];
        std::nth_element(s.begin(), s.begin() + std::ptrdiff_t(hi_i), s.end());
        r.hi = s[hi_i];
        if (!(r.hi - r.lo > 1e-6f))
            r.hi = r.lo + 1e-6f;
        std::vector<float>().swap(s);
    }

}

// Pass 2: the levels, a tile row at a time.
void PublishJob::Tiles() {
    sum.levels = levels;
    for (int L = 0; L < levels; ++L)
        fs::create_directories(fs::path(dir) / "tiles" / std::to_string(L));
    pending.assign(static_cast<size_t>(levels), {});
    pending_rows.assign(static_cast<size_t>(levels), 0);
    // The relit error the 8-bit codes add: at up to 8 of the sampled lights (or the standard
    // sweep's 30° ring for files that list none), every 8th row of level 0.
    if (!h.light_directions.empty()) {
        const size_t n = h.light_directions.size(), k = std::min<size_t>(8, n);
        for (size_t i = 0; i < k; ++i)
            lights.push_back(h.light_directions[i * n / k]);
    } else {
        for (const RelightView& v : StandardViews(h.default_light, RelightMode::Relit))
            if (v.name.find("zen30") != std::string::npos)
                lights.push_back(v.light);
    }
    for (int y = 0; y < h.height; y += T) {
        const int rows = std::min(T, h.height - y);
        reader.ReadBand(y, rows, band, parts);
        ExponentToLog2(band);
        Feed(0, band);
        if (progress)
            progress(size_t(h.height + y + rows), total);
    }
    sum.rmse_added = sq_n ? std::sqrt(sq / double(sq_n)) : 0.0;

}

// The relit error the codes add, on every 8th row of a level-0 band.
void PublishJob::Measure(const RexrBand& b) {
    RexrBand s;
    const int rows = (b.rows + 7) / 8;
    s.Resize(0, rows, b.width, b.terms, b.components, parts, b.azimuths);
    RexrBand q = s;
    const size_t spx = s.Pixels();
    for (int ch = 0; ch < C; ++ch) {
        const float* src = ChannelOf(lay, b, ch);
        float* a = ChannelOf(lay, s, ch);
        float* d = ChannelOf(lay, q, ch);
        for (int r = 0; r < rows; ++r)
            for (int x = 0; x < b.width; ++x) {
                const float v = src[size_t(r) * 8 * b.width + x];
                a[size_t(r) * b.width + x] = v;
                d[size_t(r) * b.width + x] = range[size_t(ch)].Value(range[size_t(ch)].Code(v, top), top);
            }
    }
    ExponentFromLog2(s);  // relit as the page relights: the exponent from its code
    ExponentFromLog2(q);
    std::vector<float> ra(spx * 3), rq(spx * 3);
    for (const Vec3& l : lights) {
        RelightBand(h, s, l, RelightMode::Relit, 1.0, ra.data());
        RelightBand(h, q, l, RelightMode::Relit, 1.0, rq.data());
        for (size_t i = 0; i < ra.size(); ++i) {
            const double e = 255.0 * (double(ra[i]) - rq[i]);
            sq += e * e;
        }
        sq_n += ra.size();
    }
}

// Level L's rows [b.y0, b.y0 + b.rows): its tiles, and the halved rows for level L + 1.
void PublishJob::Feed(int L, const RexrBand& b) {
    // b: level-L rows [b.y0, b.y0 + b.rows), b.y0 a multiple of T, b.rows = T or the level's last.
    const int ty = b.y0 / T, tiles_x = (lw[size_t(L)] + T - 1) / T;
    if (L == 0)
        Measure(b);
    ParallelFor(0, tiles_x, [&](int64_t tx) {
        const int x0 = int(tx) * T, tw = std::min(T, lw[size_t(L)] - x0), th = b.rows;
        std::vector<uint8_t> px(size_t(tw) * th * strips * 3, 0);
        for (int ch = 0; ch < C; ++ch) {
            const float* v = ChannelOf(lay, b, ch);
            const Range& r = range[size_t(ch)];
            for (int y = 0; y < th; ++y)
                for (int x = 0; x < tw; ++x) {
                    const uint32_t code = r.Code(v[size_t(y) * b.width + x0 + x], top);
                    for (int i = 0; i < bytes; ++i) {
                        const int at = ch * bytes + i, s = at / 3, k = at % 3;
                        px[((size_t(s) * th + y) * tw + x) * 3 + k] = uint8_t(code >> (8 * (bytes - 1 - i)));
                    }
                }
        }
        const fs::path file = fs::path(dir) / "tiles" / std::to_string(L) /
                              (std::to_string(tx) + "_" + std::to_string(ty) + ".png");
        WriteImageU8(file.string(), tw, th * strips, 3, px);
    });
    sum.tiles += size_t(tiles_x);
    if (L + 1 >= levels)
        return;
    RexrBand half;
    HalveBand(b, half);
    const size_t next = size_t(L + 1);
    pending[next].push_back(std::move(half));
    pending_rows[next] += pending[next].back().rows;
    const int first = pending[next].front().y0;
    if (pending_rows[next] == T || first + pending_rows[next] == lh[next]) {
        const RexrBand chunk = Concat(pending[next]);
        pending[next].clear();
        pending_rows[next] = 0;
        Feed(L + 1, chunk);
    }
}

// The light grid: the model's basis weights and the blend's α at each node.
void PublishJob::WriteLightGrid() {
    const int terms = h.Terms(), n = opt.grid;
    std::vector<float> grid(size_t(n) * n * size_t(terms + 1));
    std::vector<double> w(static_cast<size_t>(terms));
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const double lx = -1.0 + 2.0 * i / (n - 1), ly = -1.0 + 2.0 * j / (n - 1), r2 = lx * lx + ly * ly;
            // Beyond the disc: its edge's direction, so that interpolation near the horizon is continuous.
            const Vec3 l = r2 <= 1.0 ? Vec3(lx, ly, std::sqrt(1.0 - r2)) : Normalize(Vec3(lx, ly, 0.0));
            ModelBasis(h, l, w.data());
            float* out = &grid[(size_t(j) * n + i) * size_t(terms + 1)];
            for (int t = 0; t < terms; ++t)
                out[t] = float(w[size_t(t)]);
            out[terms] = float(BlendAlpha(h, l));
        }
    {
        std::ofstream f(fs::path(dir) / "lights.bin", std::ios::binary);
        f.write(reinterpret_cast<const char*>(grid.data()), std::streamsize(grid.size() * sizeof(float)));
        if (!f)
            throw Error(name + ": cannot write " + (fs::path(dir) / "lights.bin").string());
    }

}

void PublishJob::WriteModelJson() {
    const int terms = h.Terms(), n = opt.grid;
    nlohmann::json j;
    j["screenlit_published"] = 1;
    j["name"] = name;
    j["path"] = name;
    j["width"] = h.width;
    j["height"] = h.height;
    j["format"] = h.format;
    j["layout"] = h.layout;
    j["order"] = h.order;
    j["color_space"] = h.color_space;
    j["display_encoded"] = h.DisplayEncoded();
    j["default_light"] = {h.default_light.x, h.default_light.y, h.default_light.z};
    j["sampled_cone_deg"] = h.sampled_cone_deg;
    j["pixel_size_mm"] = h.pixel_mm;  // the scale bar and the ruler
    j["tile"] = T;
    nlohmann::json lv = nlohmann::json::array();
    for (int L = 0; L < levels; ++L)
        lv.push_back({lw[size_t(L)], lh[size_t(L)]});
    j["levels"] = lv;
    j["strips"] = strips;
    j["bits"] = bits;
    j["channels"] = lay.J;
    j["compact"] = lay.compact;
    j["chroma_epsilon"] = lay.compact ? h.compact.chroma_epsilon : 0.0f;
    j["azimuths"] = lay.A;  // horizon channels after the albedo's (cast shadows, docs/format.md)
    j["lobes"] = lay.S;     // the reflectance layer's channels after the horizon's: k_s R, G, B, log2 of the exponent
    j["shadow_softness_deg"] = h.shadow_softness_deg;
    nlohmann::json rg = nlohmann::json::array();
    for (const Range& r : range)
        rg.push_back({r.lo, r.hi});
    j["ranges"] = rg;
    j["terms"] = terms;
    std::vector<float> mix(size_t(lay.J) * 3 * terms, 0.0f), mean(size_t(3) * terms, 0.0f);
    if (lay.compact) {
        mix = h.compact.basis;
        mean = h.compact.mean;
    } else {
        for (int k = 0; k < lay.J; ++k)
            mix[size_t(k) * 3 * terms + size_t(k)] = 1.0f;  // coefficient k = t·3 + c: weight w_t in channel c
    }
    j["mix"] = mix;
    j["mean"] = mean;
    j["grid"] = {{"n", n}, {"file", "lights.bin"}};
    j["rmse_added"] = sum.rmse_added;
    nlohmann::json modes = nlohmann::json::array();
    for (const std::string& mn : PublishedModes()) {
        nlohmann::json ps = nlohmann::json::array();
        for (const ModeParamSpec& p : ModeParamSpecs(ParseRelightMode(mn)))
            ps.push_back({{"name", p.name}, {"lo", p.lo}, {"hi", p.hi}, {"value", p.value}});
        modes.push_back({{"name", mn}, {"params", ps}});
        sum.modes.push_back(mn);
    }
    j["modes"] = modes;
    {
        std::ofstream f(fs::path(dir) / "model.json");
        f << j.dump() << "\n";
        if (!f)
            throw Error(name + ": cannot write " + (fs::path(dir) / "model.json").string());
    }
}

}  // namespace

PublishSummary PublishModel(RelightableReader& reader, const std::string& name, const std::string& dir,
                            const PublishOptions& opt, const ProgressFn& progress) {
    return PublishJob(reader, name, dir, opt, progress).Run();
}

}  // namespace screenlit
