// SPDX-License-Identifier: MIT
#include "screenlit/view_pyramid.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <system_error>

#include <sys/mman.h>

#include <Imath/half.h>

#include "band_levels.h"
#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/render.h"

namespace screenlit {

namespace {

namespace fs = std::filesystem;

constexpr int kCoarsestSide = 256;  // the last level fits this a side
// Rows a read asks for: 64 (two of PIZ's 32-row blocks, decoded on two threads: 32 read a 100 MP
// file in 17.5 s where 64 took 9.7 s), or a level's block (`multiple`, a power of two) if larger.
int ReadRows(int multiple = 1) { return std::max(multiple, 64); }

// The planar quantities of a band, paired between two bands by member (a reader of a file
// without parts fills every member; only those both bands hold are used).
constexpr std::vector<float> RexrBand::*kMembers[] = {&RexrBand::coeff,  &RexrBand::planes, &RexrBand::normal, &RexrBand::horizon,
                                                       &RexrBand::albedo, &RexrBand::height, &RexrBand::preview,
                                                       &RexrBand::reflectance};
constexpr int kMemberCount = 8;
struct Pair {
    const std::vector<float>* a;
    std::vector<float>* b;
};
std::vector<Pair> Pairs(const RexrBand& a, RexrBand& b) {
    std::vector<Pair> v;
    for (auto mem : kMembers)
        if (!(a.*mem).empty() && !(b.*mem).empty())
            v.push_back({&(a.*mem), &(b.*mem)});
    return v;
}

struct Stamp {
    fs::file_time_type time{};
    uintmax_t size = 0;
    bool operator==(const Stamp& o) const { return time == o.time && size == o.size; }
};

Stamp StampOf(const std::string& path) {
    std::error_code ec;
    Stamp s;
    s.time = fs::last_write_time(path, ec);
    if (ec)
        throw Error(path + ": the file disappeared while it was being viewed");
    s.size = fs::is_directory(path, ec) ? 0 : fs::file_size(path, ec);
    if (ec)
        throw Error(path + ": the file disappeared while it was being viewed");
    return s;
}

// Makes room in `b` for a w × h band of these parts (each member as Resize sizes it) without
// touching the memory, advised as transparent huge pages first: the first view's gathered band
// (~60 MB at full HD) is then faulted in as ~30 2-MiB pages instead of ~15 000 4-KiB ones, which
// were most of the first view's time on this machine (docs/viewer.md). Where the kernel offers
// no huge pages the advice is ignored.
void ReserveHuge(RexrBand& b, int w, int h, int terms, int components, unsigned parts, int azimuths) {
    RexrBand unit;  // one pixel: how many floats each member holds per pixel
    unit.Resize(0, 1, 1, terms, components, parts, azimuths);
    const size_t n = size_t(w) * size_t(h);
    for (auto mem : kMembers) {
        const size_t count = (unit.*mem).size() * n;
        std::vector<float>& v = b.*mem;
        if (count == 0 || v.capacity() >= count)
            continue;
        std::vector<float>().swap(v);
        v.reserve(count);
#ifdef MADV_HUGEPAGE
        constexpr uintptr_t kHuge = uintptr_t(2) << 20;
        const uintptr_t lo = (uintptr_t(v.data()) + kHuge - 1) & ~(kHuge - 1);
        const uintptr_t hi = uintptr_t(v.data() + count) & ~(kHuge - 1);
        if (hi > lo)
            madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);
#endif
    }
}

}  // namespace

void RenormaliseNormals(RexrBand& b) {
    const size_t px = b.Pixels();
    if (b.normal.size() != 3 * px)
        return;
    for (size_t i = 0; i < px; ++i) {
        const double x = b.normal[i], y = b.normal[px + i], z = b.normal[2 * px + i];
        const double n = std::sqrt(x * x + y * y + z * z);
        if (n > 1e-12) {
            b.normal[i] = float(x / n);
            b.normal[px + i] = float(y / n);
            b.normal[2 * px + i] = float(z / n);
        }
    }
}

void HalveBand(const RexrBand& a, RexrBand& b) {
    const int w = (a.width + 1) / 2, rows = (a.rows + 1) / 2;
    b.y0 = a.y0 / 2;
    b.rows = rows;
    b.width = w;
    b.terms = a.terms;
    b.components = a.components;
    b.azimuths = a.azimuths;
    for (auto mem : kMembers) {
        const size_t ch = a.Pixels() ? (a.*mem).size() / a.Pixels() : 0;
        (b.*mem).assign(ch * size_t(w) * rows, 0.0f);
    }
    for (const Pair& q : Pairs(a, b)) {
        const int ch = int(q.b->size() / b.Pixels());
        ParallelFor(0, ch, [&](int64_t c) {
            const float* sp = q.a->data() + size_t(c) * a.Pixels();
            float* dp = q.b->data() + size_t(c) * b.Pixels();
            for (int y = 0; y < b.rows; ++y)
                for (int x = 0; x < b.width; ++x) {
                    float sum = 0.0f;
                    int n = 0;
                    for (int dy = 0; dy < 2; ++dy)
                        for (int dx = 0; dx < 2; ++dx) {
                            const int sx = 2 * x + dx, sy = 2 * y + dy;
                            if (sx < a.width && sy < a.rows) {
                                sum += sp[size_t(sy) * a.width + sx];
                                ++n;
                            }
                        }
                    dp[size_t(y) * b.width + x] = sum / float(n);
                }
        });
    }
    RenormaliseNormals(b);
}

struct ViewPyramid::Impl {
    std::unique_ptr<RelightableReader> reader;
    std::vector<std::unique_ptr<RelightableReader>> retired;  // readers replaced by Reopen
    std::string path;
    Stamp stamp;
    unsigned parts = 0;  // what each level holds
    int components = 0, terms = 0, azimuths = 0;
    std::vector<int> lw, lh;     // level sizes
    std::vector<RexrBand> level; // kept levels (empty below `kept`)
    int kept = 0;
    uint64_t kept_bytes = 0;
    size_t floats_per_px = 0;

    std::mutex render_mu;
    // The on-demand region (a level finer than `kept`): level pixels [rx0, rx0+rw) × [ry0, ry0+rrows),
    // each member as the file stores it (half, or float): at level 0 the file's values exactly,
    // in half the memory of floats (a full-HD window's region is ~190 MB so, not ~380).
    std::vector<Imath::half> region_h[kMemberCount];
    std::vector<float> region_f[kMemberCount];
    int region_level = -1, rx0 = 0, ry0 = 0, rw = 0, rrows = 0;
    // The last view's model data at the window's pixels, and which view it was.
    RexrBand gathered;
    std::vector<uint8_t> inside;
    std::vector<float> rgb;  // the last view relit (kept: no allocation per repaint)
    RexrBand overview;       // the file's overview (level h.overview_level), until the model is in
    bool g_overview = false; // the gathered band came from it
    int g_level = -1, g_w = 0, g_h = 0;
    double g_x0 = 0, g_y0 = 0, g_scale = 0;

    // Error when the file is not the one the levels came from (rewritten, removed).
    void CheckUnchanged() const {
        if (!(StampOf(path) == stamp))
            throw Error(path + ": the file changed while it was being viewed; reopen it (screenlit view)");
    }

    void SizeBand(RexrBand& b, int w, int h) const {
        b.Resize(0, h, w, terms, components, parts, azimuths);
        for (auto mem : kMembers)
            std::fill((b.*mem).begin(), (b.*mem).end(), 0.0f);
    }

    // Adds the level-0 rows of `src` (rows src.y0 …) into `dst`, the level-L pixels
    // [dx0, dx0 + dst.width) × [dy0, dy0 + dst.rows): each a block average.
    void Accumulate(const RexrBand& src, int L, int dx0, int dy0, RexrBand& dst) {
        const int W = reader->Header().width, H = reader->Header().height, B = 1 << L;
        const size_t spx = src.Pixels(), dpx = dst.Pixels();
        for (const Pair& q : Pairs(src, dst)) {
            const int ch = int(q.b->size() / dpx);
            ParallelFor(0, ch, [&](int64_t c) {
                const float* sp = q.a->data() + size_t(c) * spx;
                float* dp = q.b->data() + size_t(c) * dpx;
                for (int r = 0; r < src.rows; ++r) {
                    const int y = src.y0 + r, ly = (y >> L) - dy0;
                    if (ly < 0 || ly >= dst.rows)
                        continue;
                    const int bh = std::min(B, H - (y >> L) * B);
                    for (int lx = 0; lx < dst.width; ++lx) {
                        const int gx = (dx0 + lx) * B, bw = std::min(B, W - gx);
                        if (bw <= 0)
                            break;
                        float sum = 0.0f;
                        for (int x = gx; x < gx + bw; ++x)
                            sum += sp[size_t(r) * W + x];
                        dp[size_t(ly) * dst.width + lx] += sum / float(bw * bh);
                    }
                }
            });
        }
    }

    void Gather(const RexrBand* src, int L, const ViewRequest& r, RexrBand& g);
    ViewPixels Finish(const RexrHeader& h, const ViewRequest& r, RelightMode mode, int level);

    // Level L+1 from level L: 2×2 averages.
    void Halve(int L) { HalveBand(level[size_t(L)], level[size_t(L + 1)]); }

    // Whether the file stores member `mi` (kMembers) as half: the region keeps it so.
    bool HalfMember(int mi) const {
        const std::vector<float> RexrBand::*mem = kMembers[mi];
        if (reader->Header().format != "rexr" || mem == &RexrBand::height)
            return false;  // .rti/.ptm/relight folders' values are derived in float
        return !(mem == &RexrBand::coeff && reader->Header().float_coefficients);
    }

    // The level-L pixels [x0, x1) × [y0, y1) read from the file into the region, a block of rows
    // at a time (whole 2^L blocks: each read's level rows are complete, averaged, then stored).
    void LoadRegion(int L, int x0, int y0, int x1, int y1) {
        const RexrHeader& h = reader->Header();
        region_level = -1;
        rw = x1 - x0;
        rrows = y1 - y0;
        RexrBand probe;
        SizeBand(probe, 1, 1);  // which members the levels hold
        const size_t rpx = size_t(rw) * rrows;
        for (int mi = 0; mi < kMemberCount; ++mi) {
            const size_t ch = (probe.*kMembers[mi]).size();
            region_h[mi].clear();
            region_f[mi].clear();
            if (ch == 0)
                continue;
            if (HalfMember(mi))
                region_h[mi].resize(ch * rpx);
            else
                region_f[mi].resize(ch * rpx);
        }
        RexrBand band, acc;
        const int B = 1 << L, top = y0 * B, bottom = std::min(h.height, y1 * B);
        const int step = ReadRows(B);  // a multiple of B: reads start on a block's first row
        for (int y = top; y < bottom; y += step) {
            const int rows = std::min(step, bottom - y);
            reader->ReadBand(y, rows, band, parts);
            const int ly0 = y >> L, lrows = ((y + rows - 1) >> L) - ly0 + 1;
            SizeBand(acc, rw, lrows);
            Accumulate(band, L, x0, ly0, acc);
            if (L > 0)
                RenormaliseNormals(acc);
            const size_t apx = acc.Pixels(), off = size_t(ly0 - y0) * rw;
            for (int mi = 0; mi < kMemberCount; ++mi) {
                const std::vector<float>& a = acc.*kMembers[mi];
                if (a.empty())
                    continue;
                for (size_t c = 0; c < a.size() / apx; ++c) {
                    const float* from = a.data() + c * apx;
                    if (HalfMember(mi))
                        std::copy_n(from, apx, region_h[mi].data() + c * rpx + off);
                    else
                        std::copy_n(from, apx, region_f[mi].data() + c * rpx + off);
                }
            }
        }
        region_level = L;
        rx0 = x0;
        ry0 = y0;
    }
};

ViewPyramid::ViewPyramid(std::unique_ptr<RelightableReader> reader, const std::string& path, uint64_t budget)
    : m(std::make_unique<Impl>()) {
    m->reader = std::move(reader);
    m->path = path;
    m->stamp = StampOf(path);
    const RexrHeader& h = m->reader->Header();
    m->terms = h.Terms();
    m->components = h.Compact() ? h.compact.components : 0;
    m->azimuths = h.horizon_azimuths;
    m->parts = (h.Compact() ? kPartPlanes : kPartCoefficients) | kPartNormal | kPartAlbedo |
               (h.has_height ? kPartHeight : 0u) | (h.horizon_azimuths > 0 ? kPartHorizon : 0u) |
               (h.has_reflectance ? kPartReflectance : 0u);
    m->floats_per_px = size_t(h.Compact() ? m->components : 3 * m->terms) + 6 + (h.has_height ? 1 : 0) +
                       size_t(h.horizon_azimuths);
    for (int L = 0;; ++L) {
        m->lw.push_back((h.width + (1 << L) - 1) >> L);
        m->lh.push_back((h.height + (1 << L) - 1) >> L);
        if (std::max(m->lw.back(), m->lh.back()) <= kCoarsestSide || L >= 16)
            break;
    }
    const int n = int(m->lw.size());
    m->kept = n - 1;
    m->kept_bytes = uint64_t(m->lw.back()) * m->lh.back() * m->floats_per_px * 4;
    for (int L = n - 2; L >= 0; --L) {
        const uint64_t b = uint64_t(m->lw[size_t(L)]) * m->lh[size_t(L)] * m->floats_per_px * 4;
        if (m->kept_bytes + b > budget)
            break;
        m->kept_bytes += b;
        m->kept = L;
    }
    m->level.resize(size_t(n));
}

ViewPyramid::~ViewPyramid() = default;

const RexrHeader& ViewPyramid::Header() const { return m->reader->Header(); }
int ViewPyramid::Levels() const { return int(m->lw.size()); }
int ViewPyramid::FinestKept() const { return m->kept; }
uint64_t ViewPyramid::KeptBytes() const { return m->kept_bytes; }

void ViewPyramid::LoadOverview() {
    const RexrHeader& h = m->reader->Header();
    if (h.overview_level <= 0 || h.overview_level >= Levels())
        return;
    RexrBand o;
    m->reader->ReadOverview(o, m->parts);
    if (o.width != m->lw[size_t(h.overview_level)] || o.rows != m->lh[size_t(h.overview_level)])
        throw Error(m->path + ": internal error: the overview's size");
    std::lock_guard<std::mutex> lock(m->render_mu);
    m->overview = std::move(o);
    overview_ = true;
}

void ViewPyramid::Load(const ProgressFn& progress) {
    const RexrHeader& h = m->reader->Header();
    const int L = m->kept;
    m->SizeBand(m->level[size_t(L)], m->lw[size_t(L)], m->lh[size_t(L)]);
    RexrBand band;
    const int step = ReadRows();
    for (int y = 0; y < h.height; y += step) {
        const int rows = std::min(step, h.height - y);
        m->reader->ReadBand(y, rows, band, m->parts);
        if (L == 0) {
            // Full resolution kept: the band's values as they are.
            RexrBand& d = m->level[0];
            for (const Pair& q : Pairs(band, d)) {
                const int ch = int(q.b->size() / d.Pixels());
                for (int c = 0; c < ch; ++c)
                    std::copy_n(q.a->data() + size_t(c) * band.Pixels(), band.Pixels(),
                                q.b->data() + size_t(c) * d.Pixels() + size_t(y) * h.width);
            }
        } else {
            m->Accumulate(band, L, 0, 0, m->level[size_t(L)]);
        }
        loaded_rows_ = y + rows;
        if (progress)
            progress(size_t(y + rows), size_t(h.height));
    }
    if (L > 0)  // averages: unit again (level 0 keeps the file's values, as relight reads them)
        RenormaliseNormals(m->level[size_t(L)]);
    for (int k = L; k + 1 < Levels(); ++k)
        m->Halve(k);
    // The overview served only while the model loaded (a render of it may still be running).
    std::lock_guard<std::mutex> lock(m->render_mu);
    loaded_ = true;
    m->overview = RexrBand();
    overview_ = false;
}

void CheckViewRequest(const ViewRequest& r) {
    // A 4K window at most: the gathered model holds ~30 floats a window pixel (1 GB there).
    if (r.out_w <= 0 || r.out_h <= 0 || r.out_w > 8192 || r.out_h > 8192 || int64_t(r.out_w) * r.out_h > 3840 * 2160)
        throw Error("view size " + std::to_string(r.out_w) + "x" + std::to_string(r.out_h) +
                    ": outside 1-8192 a side and 3840x2160 pixels");
    if (!(r.scale > 0) || r.scale > 1e5 || !std::isfinite(r.x0) || !std::isfinite(r.y0) || std::abs(r.x0) > 1e7 ||
        std::abs(r.y0) > 1e7)
        throw Error("view: invalid position or scale");
}

// The model at the window's pixels: the nearest level-L pixel of each window pixel's centre,
// from `src` (level-L pixels from (0, 0)), or with src null from the region read on demand;
// `inside` marks the pixels on the image. Pixels off the image repeat its edge (alpha 0 later),
// so that the enhancements' filters see the image's edge as `relight` does (its filters clamp there).
void ViewPyramid::Impl::Gather(const RexrBand* src, int L, const ViewRequest& r, RexrBand& g) {
    const double B = double(1 << L);
    const int W = lw[size_t(L)], H = lh[size_t(L)];
    const int ox = src ? 0 : rx0, oy = src ? 0 : ry0, sw = src ? src->width : rw, sh = src ? src->rows : rrows;
    inside.assign(size_t(r.out_w) * r.out_h, 0);
    std::vector<int> sx(size_t(r.out_w)), sy(size_t(r.out_h));
    std::vector<uint8_t> in_x(size_t(r.out_w)), in_y(size_t(r.out_h));
    auto index = [](double v, int n, int origin, int extent, uint8_t& in) {
        in = v >= 0 && v < n;
        return std::clamp(int(std::clamp(v, 0.0, double(n - 1))) - origin, 0, extent - 1);
    };
    for (int i = 0; i < r.out_w; ++i)
        sx[size_t(i)] = index(std::floor((r.x0 + (i + 0.5) * r.scale) / B), W, ox, sw, in_x[size_t(i)]);
    for (int j = 0; j < r.out_h; ++j)
        sy[size_t(j)] = index(std::floor((r.y0 + (j + 0.5) * r.scale) / B), H, oy, sh, in_y[size_t(j)]);
    for (int j = 0; j < r.out_h; ++j)
        for (int i = 0; i < r.out_w; ++i)
            inside[size_t(j) * r.out_w + i] = in_x[size_t(i)] & in_y[size_t(j)];
    const size_t spx = size_t(sw) * sh, gpx = g.Pixels();
    auto copy = [&](auto* base, std::vector<float>& dst) {
        const int ch = int(dst.size() / gpx);
        ParallelFor(0, int64_t(ch) * r.out_h, [&](int64_t cj) {
            const int c = int(cj / r.out_h), j = int(cj % r.out_h);
            float* out = dst.data() + size_t(c) * gpx + size_t(j) * r.out_w;
            const auto* row = base + size_t(c) * spx + size_t(sy[size_t(j)]) * sw;
            for (int i = 0; i < r.out_w; ++i)
                out[i] = float(row[sx[size_t(i)]]);
        });
    };
    for (int mi = 0; mi < kMemberCount; ++mi) {
        std::vector<float>& dst = g.*kMembers[mi];
        if (dst.empty())
            continue;
        if (src) {
            if (!(src->*kMembers[mi]).empty())
                copy((src->*kMembers[mi]).data(), dst);
        } else if (!region_h[mi].empty()) {
            copy(region_h[mi].data(), dst);
        } else if (!region_f[mi].empty()) {
            copy(region_f[mi].data(), dst);
        }
    }
}

ViewPixels ViewPyramid::Impl::Finish(const RexrHeader& h, const ViewRequest& r, RelightMode mode, int level) {
    const size_t px = size_t(r.out_w) * r.out_h;
    ViewPixels out;
    out.width = r.out_w;
    out.height = r.out_h;
    out.level = level;
    out.rgba.resize(px * 4);
    EncodeForDisplay8(h, mode, rgb.data(), px, out.rgba.data());
    for (size_t i = 0; i < px; ++i)
        if (!inside[i])
            out.rgba[i * 4 + 3] = 0;
    return out;
}

void ViewPyramid::Reopen(std::unique_ptr<RelightableReader> reader) {
    std::lock_guard<std::mutex> lock(m->render_mu);
    if (!loaded_)
        throw Error(m->path + ": the model is still being read");
    const RexrHeader &a = m->reader->Header(), &b = reader->Header();
    if (a.width != b.width || a.height != b.height || a.Terms() != b.Terms() || a.Compact() != b.Compact() ||
        a.compact.components != b.compact.components || a.has_height != b.has_height)
        throw Error(m->path + ": the rewritten file is not the same model");
    m->retired.push_back(std::move(m->reader));
    m->reader = std::move(reader);
    m->stamp = StampOf(m->path);
}

std::vector<float> ViewPyramid::HeightProfile(double x0, double y0, double x1, double y1, int samples) {
    std::lock_guard<std::mutex> lock(m->render_mu);
    const RexrHeader& h = Header();
    if (!h.has_height)
        throw Error(m->path + ": no height layer (screenlit shape --store adds one)");
    for (double v : {x0, y0, x1, y1})
        if (!(std::fabs(v) <= 1e7))
            throw Error("profile: a coordinate outside +-1e7 px");
    if (samples < 2 || samples > 4096)
        throw Error("profile: samples outside 2-4096");
    m->CheckUnchanged();
    // Pixel centres at +0.5: the sample's position in pixel-index coordinates, clamped to the image.
    auto cx = [&](double v) { return std::clamp(v - 0.5, 0.0, double(h.width - 1)); };
    auto cy = [&](double v) { return std::clamp(v - 0.5, 0.0, double(h.height - 1)); };
    const int top = int(std::floor(std::min(cy(y0), cy(y1))));
    const int bottom = std::min(h.height - 1, int(std::floor(std::max(cy(y0), cy(y1)))) + 1);
    RexrBand band;
    m->reader->ReadBand(top, bottom - top + 1, band, kPartHeight);
    if (band.height.size() != band.Pixels())
        throw Error(m->path + ": the height layer could not be read");
    std::vector<float> out(static_cast<size_t>(samples), 0.0f);
    for (int i = 0; i < samples; ++i) {
        const double t = double(i) / (samples - 1);
        const double x = cx(x0 + t * (x1 - x0)), y = cy(y0 + t * (y1 - y0));
        const int ix = std::min(int(x), std::max(0, h.width - 2)), iy = std::clamp(int(y), top, std::max(top, bottom - 1));
        const int jx = std::min(ix + 1, h.width - 1), jy = std::min(iy + 1, bottom);
        const double fx = x - ix, fy = y - iy;
        auto at = [&](int px, int py) { return double(band.height[size_t(py - top) * h.width + size_t(px)]); };
        out[size_t(i)] = float((1 - fy) * ((1 - fx) * at(ix, iy) + fx * at(jx, iy)) +
                               fy * ((1 - fx) * at(ix, jy) + fx * at(jx, jy)));
    }
    return out;
}

ViewPixels ViewPyramid::Render(const ViewRequest& r) {
    std::lock_guard<std::mutex> lock(m->render_mu);
    const RexrHeader& h = Header();
    const bool from_overview = !loaded_;
    if (from_overview && !overview_) {
        char buf[64];
        std::snprintf(buf, sizeof buf, ": loading (%.0f %%)", 100.0 * LoadedRows() / std::max(1, h.height));
        throw Error(m->path + buf);
    }
    m->CheckUnchanged();
    CheckViewRequest(r);
    CheckRelightMode(h, r.mode, m->path);
    // While the model loads, every view from the overview's level (finer ones are not in yet).
    // Else the level with 1–2 of its pixels per window pixel, as sharp as the file allows; but a
    // level read from the file is taken only up to √2 of its pixels per window pixel (the next
    // coarser one, upsampled by at most √2, beyond): the region read stays within twice the window's
    // pixels, not four times.
    int L = from_overview ? h.overview_level : std::clamp(int(std::floor(std::log2(r.scale) + 1e-9)), 0, Levels() - 1);
    if (!from_overview && L < m->kept && r.scale > std::sqrt(2.0) * double(1 << L))
        ++L;
    const double B = double(1 << L);
    const int W = m->lw[size_t(L)], H = m->lh[size_t(L)];
    const RexrBand* src = from_overview ? &m->overview : &m->level[size_t(L)];
    if (!from_overview && L < m->kept) {
        // A finer level than memory holds: the level-L pixels in view, and a sixteenth of the view
        // around them for small pans, read from the file.
        const int vx0 = std::clamp(int(std::floor(r.x0 / B)), 0, W), vy0 = std::clamp(int(std::floor(r.y0 / B)), 0, H);
        const int vx1 = std::clamp(int(std::ceil((r.x0 + r.out_w * r.scale) / B)), 0, W);
        const int vy1 = std::clamp(int(std::ceil((r.y0 + r.out_h * r.scale) / B)), 0, H);
        const bool have = m->region_level == L && vx0 >= m->rx0 && vy0 >= m->ry0 && vx1 <= m->rx0 + m->rw &&
                          vy1 <= m->ry0 + m->rrows;
        if (!have) {
            const int mx = (vx1 - vx0) / 16 + 1, my = (vy1 - vy0) / 16 + 1;
            // The last view's gathered model goes first: it is gathered again from the new
            // region anyway, and the two together were the server's peak (a full-HD window's
            // gathered band is ~245 MB).
            m->g_level = -1;
            m->gathered = RexrBand();
            m->LoadRegion(L, std::max(0, vx0 - mx), std::max(0, vy0 - my), std::min(W, vx1 + mx),
                          std::min(H, vy1 + my));
        }
        src = nullptr;  // the region
    }
    if (!(m->g_level == L && m->g_overview == from_overview && m->g_w == r.out_w && m->g_h == r.out_h &&
          m->g_x0 == r.x0 && m->g_y0 == r.y0 && m->g_scale == r.scale)) {
        ReserveHuge(m->gathered, r.out_w, r.out_h, m->terms, m->components, m->parts, m->azimuths);
        m->gathered.Resize(0, r.out_h, r.out_w, m->terms, m->components, m->parts, m->azimuths);
        m->Gather(src, L, r, m->gathered);
        m->g_overview = from_overview;
        m->g_level = L;
        m->g_w = r.out_w;
        m->g_h = r.out_h;
        m->g_x0 = r.x0;
        m->g_y0 = r.y0;
        m->g_scale = r.scale;
    }
    m->rgb.resize(size_t(r.out_w) * r.out_h * 3);
    RelightRegion(h, m->gathered, Normalize(r.light), r.mode, r.params, r.intensity, m->rgb.data());
    ViewPixels out = m->Finish(h, r, r.mode, L);
    out.provisional = from_overview;
    return out;
}

}  // namespace screenlit
