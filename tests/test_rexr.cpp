// SPDX-License-Identifier: MIT
// .rexr: write/read round trip, relight against the coefficients, and corrupt input.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <cstring>
#include <atomic>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>

#include "compact_basis.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/render.h"
#include "screenlit/fit.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/capture_plan.h"
#include "screenlit/rexr.h"
#include "screenlit/simulator.h"
#include "test_util.h"

using namespace screenlit;

// The largest single allocation while g_track_allocations is set: this binary's operator new
// records it (every other test is unaffected: it allocates as before). Not under ASan, whose
// own operator new must pair with its delete (it checks allocation sizes itself).
static std::atomic<bool> g_track_allocations{false};
static std::atomic<size_t> g_largest_allocation{0};
#if defined(__SANITIZE_ADDRESS__)
#define SCREENLIT_COUNTS_ALLOCATIONS 0
#else
#define SCREENLIT_COUNTS_ALLOCATIONS 1
void* operator new(size_t n) {
    if (g_track_allocations.load(std::memory_order_relaxed)) {
        size_t prev = g_largest_allocation.load();
        while (n > prev && !g_largest_allocation.compare_exchange_weak(prev, n)) {
        }
    }
    if (void* p = std::malloc(n ? n : 1))
        return p;
    throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, size_t) noexcept { std::free(p); }
#endif

namespace {

// An EXR header written byte by byte (the layout of the OpenEXR file format spec): one half
// channel R, the given data window, screenlit:version 1, optional tiles; no pixel data.
std::string TinyExrHeader(int64_t w, int64_t h, int version_flags = 0, uint32_t tile = 0, int32_t lie = -1) {
    std::string out = std::string("\x76\x2f\x31\x01", 4);
    auto i32 = [](int64_t v) {
        const uint32_t u = uint32_t(v);
        return std::string{char(u & 0xff), char(u >> 8 & 0xff), char(u >> 16 & 0xff), char(u >> 24 & 0xff)};
    };
    out += std::string(1, char(2)) + std::string(1, char(version_flags & 0xff)) + std::string(1, char(version_flags >> 8 & 0xff)) +
           std::string(1, char(0));
    auto attr = [&](const std::string& name, const std::string& type, const std::string& data) {
        out += name + std::string(1, '\0') + type + std::string(1, '\0') + i32(int64_t(data.size())) + data;
    };
    attr("channels", "chlist", std::string("R\0", 2) + i32(1) + std::string(4, '\0') + i32(1) + i32(1) + std::string(1, '\0'));
    attr("compression", "compression", std::string(1, '\0'));
    const std::string box = i32(0) + i32(0) + i32(w - 1) + i32(h - 1);
    attr("dataWindow", "box2i", box);
    attr("displayWindow", "box2i", box);
    attr("lineOrder", "lineOrder", std::string(1, '\0'));
    if (tile)
        attr("tiles", "tiledesc", i32(tile) + i32(tile) + std::string(1, '\0'));
    if (lie >= 0)  // an attribute whose size claims more than the file holds
        out += std::string("screenlit:basis\0string\0", 23) + i32(lie);
    attr("screenlit:version", "int", i32(1));
    return out + std::string(1, '\0');
}

// A multi-part header list (the version-2 layout): `parts` headers of one half channel each,
// with the given part type and chunk count, then the empty header that ends the list.
std::string TinyMultiPartHeader(int parts, int64_t w, int64_t h, const std::string& type, int32_t chunks) {
    std::string out = std::string("\x76\x2f\x31\x01", 4) + std::string("\x02\x10\x00\x00", 4);
    auto i32 = [](int64_t v) {
        const uint32_t u = uint32_t(v);
        return std::string{char(u & 0xff), char(u >> 8 & 0xff), char(u >> 16 & 0xff), char(u >> 24 & 0xff)};
    };
    auto attr = [&](const std::string& name, const std::string& atype, const std::string& data) {
        out += name + std::string(1, '\0') + atype + std::string(1, '\0') + i32(int64_t(data.size())) + data;
    };
    for (int p = 0; p < parts; ++p) {
        attr("channels", "chlist", std::string("R\0", 2) + i32(1) + std::string(4, '\0') + i32(1) + i32(1) + std::string(1, '\0'));
        attr("chunkCount", "int", i32(chunks));
        attr("compression", "compression", std::string(1, '\0'));
        const std::string box = i32(0) + i32(0) + i32(w - 1) + i32(h - 1);
        attr("dataWindow", "box2i", box);
        attr("displayWindow", "box2i", box);
        attr("lineOrder", "lineOrder", std::string(1, '\0'));
        attr("name", "string", "part" + std::to_string(p));
        attr("type", "string", type);
        out += std::string(1, '\0');
    }
    return out + std::string(1, '\0');
}


RexrHeader SmallHeader(bool fl) {
    RexrHeader h;
    h.width = 7;
    h.height = 37;  // more than one ZIP block, not a multiple
    h.order = 2;
    h.light_directions = {Vec3(0, 0, 1), Normalize(Vec3(0.3, 0.1, 0.9))};
    h.sampled_cone_deg = 30;
    h.blend_width_deg = 20;
    h.default_light = Normalize(Vec3(0.1, 0.1, 1));
    h.float_coefficients = fl;
    return h;
}

void Fill(RexrBand& b) {
    for (size_t i = 0; i < b.coeff.size(); ++i)
        b.coeff[i] = float(0.01 * double(i % 97) - 0.3);
    for (size_t p = 0; p < b.Pixels(); ++p) {
        Vec3 n = Normalize(Vec3(0.01 * double(p % 11), -0.02 * double(p % 7), 1));
        b.normal[p] = float(n.x);
        b.normal[b.Pixels() + p] = float(n.y);
        b.normal[2 * b.Pixels() + p] = float(n.z);
        for (int c = 0; c < 3; ++c) {
            b.albedo[c * b.Pixels() + p] = 0.2f + 0.1f * c;
            b.preview[c * b.Pixels() + p] = 0.5f;
        }
    }
}

}  // namespace

TEST_CASE(".rexr round trip in bands, half and float", "[rexr]") {
    for (bool fl : {false, true}) {
        test::ScratchDir d;
        const RexrHeader h = SmallHeader(fl);
        RexrBand all;
        all.Resize(0, h.height, h.width, h.Terms());
        Fill(all);
        {
            RexrWriter w(d / "t.rexr", h, false);
            for (int y0 = 0; y0 < h.height; y0 += 16) {
                const int rows = std::min(16, h.height - y0);
                RexrBand b;
                b.Resize(y0, rows, h.width, h.Terms());
                const size_t n = b.Pixels(), off = size_t(y0) * h.width, N = all.Pixels();
                for (int q = 0; q < h.Terms() * 3; ++q)
                    std::copy_n(&all.coeff[q * N + off], n, &b.coeff[q * n]);
                for (int q = 0; q < 3; ++q) {
                    std::copy_n(&all.normal[q * N + off], n, &b.normal[q * n]);
                    std::copy_n(&all.albedo[q * N + off], n, &b.albedo[q * n]);
                    std::copy_n(&all.preview[q * N + off], n, &b.preview[q * n]);
                }
                w.WriteBand(b);
            }
            w.SetFitRmse(3.25);
            CHECK(!std::filesystem::exists(d / "t.rexr"));  // staged until finished
            w.Finish();
        }
        RexrReader r(d / "t.rexr");
        const RexrHeader& g = r.Header();
        CHECK(g.width == 7);
        CHECK(g.height == 37);
        CHECK(g.order == 2);
        CHECK(g.light_directions.size() == 2);
        CHECK(g.fit_rmse == Approx(3.25));
        CHECK(g.float_coefficients == fl);
        CHECK(g.sampled_cone_deg == Approx(30));
        RexrBand b;
        r.ReadBand(0, h.height, b);
        const double tol = fl ? 1e-7 : 1e-3;  // half: 11-bit mantissa
        for (size_t i = 0; i < all.coeff.size(); ++i)
            CHECK(b.coeff[i] == Approx(all.coeff[i]).margin(tol));
        // Relight = Σ basis·coefficients inside the sampled region.
        std::vector<float> rgb(b.Pixels() * 3);
        const Vec3 l = Normalize(Vec3(0.2, 0.1, 0.95));
        RelightBand(g, b, l, RelightMode::Relit, 1.0, rgb.data());
        double w[9];
        HshBasis(2, l, w);
        double expect = 0;
        for (int k = 0; k < 9; ++k)
            expect += w[k] * b.coeff[(size_t(k) * 3 + 1) * b.Pixels() + 5];
        CHECK(rgb[5 * 3 + 1] == Approx(expect).margin(1e-5));
        // Far outside the region relit is pure Lambert.
        const Vec3 g80(std::sin(80 * kPi / 180), 0, std::cos(80 * kPi / 180));
        CHECK(BlendAlpha(g, g80) == 1.0);
        CHECK(BlendAlpha(g, l) == 0.0);
        RelightBand(g, b, g80, RelightMode::Relit, 1.0, rgb.data());
        const double ndl = b.normal[5] * g80.x + b.normal[b.Pixels() + 5] * g80.y + b.normal[2 * b.Pixels() + 5] * g80.z;
        CHECK(rgb[5 * 3] == Approx(b.albedo[5] * ndl).margin(1e-6));
    }
}

namespace {

// A compact header of order 2 (T = 9) with K = 3 components made up by hand.
RexrHeader CompactHeader() {
    RexrHeader h = SmallHeader(false);
    h.layout = "compact";
    CompactModel& cm = h.compact;
    cm.components = 3;
    const int D = 3 * h.Terms();
    for (int j = 0; j < D; ++j)
        cm.mean.push_back(float(0.05 * std::sin(0.7 * j) + (j < 3 ? 0.4 : 0.0)));
    for (int k = 0; k < cm.components; ++k)
        for (int j = 0; j < D; ++j)
            cm.basis.push_back(float(0.3 * std::cos(1.3 * j + k)));
    cm.step = 1.0f / 256;
    cm.albedo_step = 1.0f / 512;
    cm.normal_step = 1.0f / 512;
    return h;
}

void FillCompact(const RexrHeader& h, RexrBand& b) {
    b.Resize(0, h.height, h.width, h.Terms(), h.compact.components, kPartPlanes | kPartNormal | kPartAlbedo | kPartPreview);
    const size_t n = b.Pixels();
    for (size_t p = 0; p < n; ++p) {
        for (int k = 0; k < b.components; ++k)
            b.planes[size_t(k) * n + p] = float(0.37 * std::sin(0.11 * double(p) * (k + 1)) + (k == 0 ? 0.5 : 0.0));
        const Vec3 nn = Normalize(Vec3(0.01 * double(p % 11), -0.02 * double(p % 7), 1));
        b.normal[p] = float(nn.x);
        b.normal[n + p] = float(nn.y);
        b.normal[2 * n + p] = float(nn.z);
        for (int c = 0; c < 3; ++c)
            b.albedo[size_t(c) * n + p] = float(0.15 + 0.1 * c + 0.01 * double(p % 5));
    }
    FinishCompactBand(h, b);
}

// Overwrites `len` bytes at the value of attribute `name` of type `type` (after its size field).
void PatchAttribute(const std::string& path, const std::string& name, const std::string& type, const void* bytes,
                    size_t len, int size_delta = 0) {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    std::string head(1 << 20, '\0');
    f.read(&head[0], std::streamsize(head.size()));
    const std::string key = name + '\0' + type + '\0';
    const size_t at = head.find(key);
    REQUIRE(at != std::string::npos);
    f.clear();
    if (size_delta) {
        int32_t size;
        std::memcpy(&size, &head[at + key.size()], 4);
        size += size_delta;
        f.seekp(std::streamoff(at + key.size()));
        f.write(reinterpret_cast<const char*>(&size), 4);
    }
    if (len) {
        f.seekp(std::streamoff(at + key.size() + 4));
        f.write(static_cast<const char*>(bytes), std::streamsize(len));
    }
}

}  // namespace

TEST_CASE("Compact .rexr: the stored values read back exactly, relit from the planes as from the coefficients",
          "[rexr][compact]") {
    test::ScratchDir d;
    const RexrHeader h = CompactHeader();
    RexrBand all;
    FillCompact(h, all);
    // Every stored value is on its lattice, exactly representable in half.
    CHECK(QuantizeToStep(all.planes[5], h.compact.step) == all.planes[5]);
    CHECK(std::fmod(all.planes[5] / h.compact.step, 1.0f) == 0.0f);
    {
        RexrWriter w(d / "c.rexr", h, false);
        w.WriteBand(all);
        w.SetFitRmse(1.5);
        w.SetCompactRmse(0.25);
        w.Finish();
    }
    RexrReader r(d / "c.rexr");
    const RexrHeader& g = r.Header();
    CHECK(g.version == 2);
    CHECK(g.Compact());
    CHECK(g.compact.components == 3);
    CHECK(g.compact.mean == h.compact.mean);
    CHECK(g.compact.basis == h.compact.basis);
    CHECK(g.compact.step == h.compact.step);
    CHECK(g.compact.rmse_added == Approx(0.25));
    CHECK(g.fit_rmse == Approx(1.5));
    // Planes only: the planes and the albedo they need, nothing else.
    RexrBand b;
    r.ReadBand(0, h.height, b, kPartPlanes);
    CHECK(b.planes == all.planes);
    CHECK(b.albedo == all.albedo);
    CHECK(b.normal.empty());
    CHECK(b.coeff.empty());
    // Everything: the coefficients expanded by the formula of docs/format.md.
    RexrBand e;
    r.ReadBand(0, h.height, e);
    CHECK(e.normal == all.normal);
    const size_t n = e.Pixels(), p = 17;
    float chi[3];
    ChromaFactors(e.albedo[p], e.albedo[n + p], e.albedo[2 * n + p], h.compact.chroma_epsilon, chi);
    for (int t : {0, 4, 8})
        for (int c = 0; c < 3; ++c) {
            double z = h.compact.mean[size_t(t) * 3 + c];
            for (int k = 0; k < 3; ++k)
                z += e.planes[size_t(k) * n + p] * h.compact.basis[size_t(k) * 27 + size_t(t) * 3 + c];
            CHECK(e.coeff[(size_t(t) * 3 + c) * n + p] == Approx(chi[c] * z).margin(1e-6));
        }
    // The preview (lossy DWAB in the file) is the HSH model under the default light.
    std::vector<float> rgb(n * 3), rgb2(n * 3);
    RelightBand(g, e, g.default_light, RelightMode::Hsh, 1.0, rgb.data());
    double worst = 0, sq = 0;
    for (size_t q = 0; q < n; ++q)
        for (int c = 0; c < 3; ++c) {
            const double rel = std::fabs(double(e.preview[size_t(c) * n + q]) - rgb[q * 3 + c]) /
                               std::max(0.05, std::fabs(double(rgb[q * 3 + c])));
            worst = std::max(worst, rel);
            sq += rel * rel;
        }
    // DWAB at level 45 (visually lossless) on this deliberately high-frequency preview: an error
    // of about 1 % of the value, 5 % at most.
    CHECK(std::sqrt(sq / double(3 * n)) < 0.015);
    CHECK(worst < 0.06);
    // Relit from the planes == relit from the expanded coefficients, inside and beyond the region.
    RexrBand coeff_only = e;
    coeff_only.planes.clear();
    coeff_only.components = 0;
    for (const Vec3 l : {Normalize(Vec3(0.2, 0.1, 0.95)), Normalize(Vec3(0.8, 0, 0.45)), Vec3(1, 0, 0.1)}) {
        RelightBand(g, e, l, RelightMode::Relit, 1.0, rgb.data());
        RelightBand(g, coeff_only, l, RelightMode::Relit, 1.0, rgb2.data());
        for (size_t q = 0; q < rgb.size(); ++q)
            REQUIRE(rgb[q] == Approx(rgb2[q]).margin(2e-6));
    }
    // What each relight needs.
    CHECK(RelightParts(g, Normalize(Vec3(0.2, 0.1, 0.95)), RelightMode::Relit) == kPartPlanes);
    CHECK(RelightParts(g, Vec3(1, 0, 0.1), RelightMode::Relit) == (kPartNormal | kPartAlbedo));
    CHECK(RelightParts(g, Vec3(0, 0, 1), RelightMode::Normal) == kPartNormal);
}

TEST_CASE("Each pixel pays for its own signal: its normal to its error, its trailing planes at the mean",
          "[rexr][compact]") {
    const float base = 1.0f / 512.0f;
    // The normal's step: the largest power of two at most half of σ = 2°·√(1/C − 1).
    CHECK(NormalStepForConfidence(1.0f, base) == base);
    CHECK(NormalStepForConfidence(31.0f / 32.0f, base) == base);  // σ = 0.36°: 2⁻⁹
    CHECK(NormalStepForConfidence(0.0f, base) == 0.125f);
    CHECK(NormalStepForConfidence(std::nanf(""), base) == 0.125f);
    CHECK(NormalStepForConfidence(0.5f, 0.0f) == 0.0f);
    for (int k = 1; k < 32; ++k) {
        const float c = float(k) / 32.0f, s = NormalStepForConfidence(c, base);
        const double sigma = 2.0 * kPi / 180.0 * std::sqrt(1.0 / c - 1.0);
        INFO("C = " << c << ", sigma " << sigma << " rad, step " << s);
        CHECK(s == float(std::exp2(std::round(std::log2(s)))));  // a power of two
        if (s > base && s < 0.125f) {
            CHECK(s <= 0.5 * sigma);
            CHECK(2.0 * s > 0.5 * sigma);
        }
    }
    CHECK(NormalStepForConfidence(0.5f, base) == 1.0f / 64.0f);   // σ = 2°: 0.0175
    CHECK(NormalStepForConfidence(1.0f / 32.0f, base) == 1.0f / 16.0f);  // σ = 11.1°

    // Rounded normals: unit within 2⁻⁹, x and y on the step's lattice, idempotent, and each
    // within s·√2/z of the fit's (x and y move by s/2 at most, by s towards zero at the unit
    // disc's edge, and z follows).
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (const float s : {base, 1.0f / 64.0f, 1.0f / 16.0f, 0.125f}) {
        double worst_len = 0.0, worst_angle = 0.0;
        for (int i = 0; i < 4000; ++i) {
            Vec3 v(u(rng), u(rng), u(rng));
            if (Length(v) < 0.1 || Length(v) > 1.0)
                continue;
            v = Normalize(v);
            float n[3] = {float(v.x), float(v.y), float(v.z)};
            QuantizeNormal(n, s, base);
            float again[3] = {n[0], n[1], n[2]};
            QuantizeNormal(again, s, base);
            REQUIRE(again[0] == n[0]);
            REQUIRE(again[1] == n[1]);
            REQUIRE(again[2] == n[2]);
            const Vec3 q(n[0], n[1], n[2]);
            if (s > base) {
                REQUIRE(std::fmod(n[0] / s, 1.0f) == 0.0f);
                REQUIRE(std::fmod(n[1] / s, 1.0f) == 0.0f);
                REQUIRE((n[2] == 0.0f || std::signbit(n[2]) == std::signbit(float(v.z))));
                worst_len = std::max(worst_len, std::fabs(Length(q) - 1.0));
            }
            if (std::fabs(v.z) >= 0.3) {
                const double angle = std::acos(std::clamp(Dot(Normalize(q), v), -1.0, 1.0));
                const double bound = s * std::sqrt(2.0) / std::fabs(v.z) + base;
                worst_angle = std::max(worst_angle, angle / bound);
                REQUIRE(angle <= bound);
            }
        }
        INFO("step " << s << ": worst | |n| - 1 | " << worst_len << ", worst angle " << worst_angle << " of its bound");
        CHECK(worst_len <= base);
        CHECK(worst_angle > 0.1);  // the bound is not loose by more than 10x
    }

    // Trailing planes: set to their value at the mean while together they hold at most tail_sq.
    CompactEncoder enc;
    enc.analysis = Eigen::MatrixXf::Zero(4, 9);
    enc.zero = Eigen::Vector4f(0.5f, 0.25f, 1.0f, 0.75f);
    enc.tail_sq = 0.01f;
    float v[4] = {3.0f, 2.0f, 1.05f, 0.70f};  // tail: 0.05² + 0.05² = 0.005, then + 1.75² > 0.01
    TruncatePlanes(enc, v);
    CHECK(v[0] == 3.0f);
    CHECK(v[1] == 2.0f);
    CHECK(v[2] == 1.0f);
    CHECK(v[3] == 0.75f);
    float w[4] = {0.5f, 0.25f, 1.0f, 0.90f};  // the last plane alone holds 0.0225: nothing moves
    TruncatePlanes(enc, w);
    CHECK(w[3] == 0.90f);
    CHECK(w[2] == 1.0f);
    float x[4] = {0.55f, 0.30f, 1.02f, 0.76f};  // 0.0055 + 0.0004 + 0.0025 + 0.0001 ≤ 0.01: all
    TruncatePlanes(enc, x);
    CHECK(x[0] == 0.5f);
    CHECK(x[3] == 0.75f);
}

TEST_CASE("Bad compact headers give one-line errors before anything is allocated", "[rexr][compact][errors]") {
    test::ScratchDir d;
    const RexrHeader h = CompactHeader();
    RexrBand all;
    FillCompact(h, all);
    {
        RexrWriter w(d / "c.rexr", h, false);
        w.WriteBand(all);
        w.Finish();
    }
    struct Case {
        std::string name, message;
        std::function<void(const std::string&)> patch;
    };
    const int32_t zero = 0, many = 1000, four = 4;
    const float nan = std::numeric_limits<float>::quiet_NaN(), big = 1e30f;
    const Case cases[] = {
        {"k0.rexr", "screenlit:compactComponents 0 is outside 1..27",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactComponents", "int", &zero, 4); }},
        {"k1000.rexr", "screenlit:compactComponents 1000 is outside 1..27",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactComponents", "int", &many, 4); }},
        {"mismatch.rexr", "screenlit:compactBasis has 81 values, not 4 components x 3 x 9 terms",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactComponents", "int", &four, 4); }},
        {"nan.rexr", "compactBasis hold a value that is not finite",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactBasis", "floatvector", &nan, 4); }},
        {"huge.rexr", "compactBasis hold a value that is not finite or beyond 1e6",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactMean", "floatvector", &big, 4); }},
        {"step.rexr", "screenlit:compactStep",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactStep", "float", &nan, 4); }},
        // A basis attribute whose size claims 4 bytes fewer: the next name starts inside it.
        {"cut.rexr", "c.rexr",
         [&](const std::string& f) { PatchAttribute(f, "screenlit:compactBasis", "floatvector", nullptr, 0, -4); }},
    };
    for (const Case& c : cases) {
        std::filesystem::copy_file(d / "c.rexr", d / c.name);
        c.patch(d / c.name);
        std::string what;
        try {
            RexrReader r(d / c.name);
            RexrBand b;
            r.ReadBand(0, h.height, b);
        } catch (const Error& e) {
            what = e.what();
        }
        INFO(c.name << ": " << what);
        CHECK_THAT(what, Catch::StartsWith(d / c.name));
        if (c.name != "cut.rexr")
            CHECK_THAT(what, Catch::Contains(c.message));
        CHECK(what.find('\n') == std::string::npos);
    }
}

TEST_CASE("Version-1 files (one part, full layout) still read, and relight as the version that wrote them",
          "[rexr][compat]") {
    const std::string dir = std::string(SCREENLIT_SOURCE_DIR) + "/tests/data/v1/";
    RexrReader r(dir + "v1.rexr");
    const RexrHeader& h = r.Header();
    CHECK(h.version == 1);
    CHECK(h.layout == "full");
    CHECK(h.order == 2);
    CHECK(h.width == 32);
    const std::pair<Vec3, const char*> cases[] = {{Vec3(0.3, 0.2, 0.93), "v1_relit.exr"},
                                                  {Vec3(0.9, 0, 0.43), "v1_relit_beyond.exr"}};
    for (const auto& [l, file] : cases) {
        const Image mine = RelightFile(r, l, RelightMode::Relit);
        const Image then = ReadImage(dir + file);
        REQUIRE(then.pixels.size() == mine.pixels.size());
        for (size_t k = 0; k < mine.pixels.size(); ++k)
            REQUIRE(mine.pixels[k] == Approx(then.pixels[k]).margin(1e-6));
    }
}

TEST_CASE("Corrupt and foreign files give clear errors", "[rexr][errors]") {
    test::ScratchDir d;
    std::ofstream(d / "junk.rexr") << "hello, not an exr";
    CHECK_THROWS_WITH(RexrReader(d / "junk.rexr"), Catch::EndsWith("junk.rexr: not an OpenEXR file (no EXR magic number)"));
    CHECK_THROWS_WITH(RexrReader(d / "none.rexr"), Catch::EndsWith("none.rexr: cannot open file"));
    // A truncated .rexr.
    const RexrHeader h = SmallHeader(false);
    {
        RexrWriter w(d / "t.rexr", h, false);
        RexrBand b;
        b.Resize(0, h.height, h.width, h.Terms());
        Fill(b);
        w.WriteBand(b);
        w.Finish();
    }
    const auto size = std::filesystem::file_size(d / "t.rexr");
    std::filesystem::copy_file(d / "t.rexr", d / "cut.rexr");
    std::filesystem::resize_file(d / "cut.rexr", size / 2);
    bool failed = false;
    try {
        RexrReader r(d / "cut.rexr");
        RexrBand b;
        r.ReadBand(0, h.height, b);
    } catch (const Error& e) {
        failed = true;
        CHECK_THAT(std::string(e.what()), Catch::StartsWith(d / "cut.rexr"));
    }
    CHECK(failed);
    // An existing output is refused.
    CHECK_THROWS_WITH(RexrWriter(d / "t.rexr", h, false), Catch::Contains("already exists"));
}

TEST_CASE("The sampled hull round-trips and is validated on read", "[rexr][blend]") {
    test::ScratchDir d;
    RexrHeader h = SmallHeader(false);
    h.sampled_hull = {Normalize(Vec3(0.3, 0, 1)), Normalize(Vec3(0, 0.3, 1)), Normalize(Vec3(-0.3, -0.3, 1))};
    h.lambert_prior = 0.3;
    auto write = [&](const std::string& f, const RexrHeader& hh) {
        RexrWriter w(d / f, hh, false);
        RexrBand b;
        b.Resize(0, hh.height, hh.width, hh.Terms());
        Fill(b);
        w.WriteBand(b);
        w.Finish();
    };
    write("h.rexr", h);
    RexrReader r(d / "h.rexr");
    REQUIRE(r.Header().sampled_hull.size() == 3);
    for (size_t i = 0; i < 3; ++i)
        CHECK(AngleDeg(r.Header().sampled_hull[i], h.sampled_hull[i]) < 1e-4);
    CHECK(r.Header().lambert_prior == Approx(0.3));
    // Inside the triangle: HSH (α = 0); 10° beyond a vertex with a 20° width: α = 0.5.
    CHECK(BlendAlpha(r.Header(), Vec3(0, 0, 1)) == 0.0);
    const Vec3 v = h.sampled_hull[0];
    const double t = std::atan2(v.x, v.z) + 10.0 * kPi / 180;
    CHECK(BlendAlpha(r.Header(), Vec3(std::sin(t), 0, std::cos(t))) == Approx(0.5).margin(1e-4));
    RexrHeader bad = h;
    bad.sampled_hull[1] = Vec3(0, 2, 1);
    write("bad.rexr", bad);
    CHECK_THROWS_WITH(RexrReader(d / "bad.rexr"), Catch::EndsWith("screenlit:sampledHull: vertex 1 is not a unit vector"));
    // The near-field surface (height grid) round-trips; a count that does not match the size
    // or a non-finite height is refused before use.
    RexrHeader g = h;
    g.height_grid_w = 3;
    g.height_grid_h = 2;
    g.height_grid_mm = {0, -1.5f, -24, 0.25f, 3, -7};
    write("g.rexr", g);
    RexrReader rg(d / "g.rexr");
    CHECK(rg.Header().height_grid_w == 3);
    CHECK(rg.Header().height_grid_mm == g.height_grid_mm);
    RexrHeader g2 = g;
    g2.height_grid_mm.pop_back();
    write("g2.rexr", g2);
    CHECK_THROWS_WITH(RexrReader(d / "g2.rexr"), Catch::EndsWith("screenlit:heightGridMm: 5 values for a 3x2 grid"));
    RexrHeader g3 = g;
    g3.height_grid_mm[2] = std::numeric_limits<float>::infinity();
    write("g3.rexr", g3);
    CHECK_THROWS_WITH(RexrReader(d / "g3.rexr"), Catch::Contains("a height is not a finite value"));
}

TEST_CASE("Fitting in many row bands (pipelined, sparse model choice) equals fitting in one", "[rexr][fit]") {
    test::ScratchDir dir;
    CaptureConfig cfg = LoadCaptureConfig(test::SampleConfig("single_monitor.json"));
    cfg.camera.width_px = 300;  // wider than the 256-pixel far-field span
    cfg.camera.height_px = 70;
    const CapturePlan plan = MakePlan(cfg, "exr");
    SimulateOptions so;
    so.noise_sigma = 0.002;
    Simulator sim(plan, SceneKind::Sphere, Material{MaterialKind::Glossy}, so);
    std::filesystem::create_directories(dir / "images");
    for (size_t i = 0; i < plan.shots.size(); ++i)
        WriteImage(dir / plan.shots[i].file, sim.RenderShot(i), PixelType::Float);
    WriteImage(dir / plan.black_file, sim.RenderBlack(), PixelType::Float);
    WritePlanFiles(plan, dir.Path(), false);
    for (const char* manifest : {"capture.json", "lights.lp"}) {  // near field and far field
        const LightSet set = ReadLightSet(dir / manifest);
        FitOptions fo;
        fo.order = 3;
        fo.lambda = 0.01;
        fo.lambert_prior = 0.1;
        const FitReport one = FitCapture(set, fo, dir / "one.rexr");
        fo.band_bytes = 1;  // the minimum: 16-row bands, 5 of them
        const FitReport many = FitCapture(set, fo, dir / "many.rexr");
        CHECK(many.rmse == Approx(one.rmse).epsilon(1e-4));
        RexrReader a(dir / "one.rexr"), b(dir / "many.rexr");
        RexrBand ba, bb;
        a.ReadBand(0, 70, ba);
        b.ReadBand(0, 70, bb);
        double worst = 0;
        for (size_t k = 0; k < ba.coeff.size(); ++k)
            worst = std::max(worst, double(std::fabs(ba.coeff[k] - bb.coeff[k])));
        for (size_t k = 0; k < ba.normal.size(); ++k)
            worst = std::max(worst, double(std::fabs(ba.normal[k] - bb.normal[k])));
        CHECK(worst == 0.0);  // the same arithmetic per pixel, whatever the band layout
        // The automatic choice in many bands reads a subsample spread over the whole image:
        // it must see the sphere, so it cannot pick a plain far-field model of the table.
        FitOptions autofit;
        autofit.band_bytes = 1;
        const FitReport ch = FitCapture(set, autofit, dir / "auto.rexr");
        CHECK(ch.order >= 2);
        CHECK(ch.loocv_rmse > 0.5);  // glossy highlights are in the subsample
        std::filesystem::remove(dir / "one.rexr");
        std::filesystem::remove(dir / "many.rexr");
        std::filesystem::remove(dir / "auto.rexr");
    }
}

TEST_CASE("Headers claiming huge sizes fail at once, before anything large is allocated", "[rexr][errors][limits]") {
    test::ScratchDir d;
    struct Case {
        std::string name, bytes, message;
    } cases[] = {
        {"huge.rexr", TinyExrHeader(1000000, 1000000), "image size 1000000x1000000 out of range (1..65536 per side)"},
        {"tall.rexr", TinyExrHeader(1, 2147483647), "image size 1x2147483647 out of range"},
        {"wide.rexr", TinyExrHeader(2147483647, 1), "image size 2147483647x1 out of range"},
        {"within.rexr", TinyExrHeader(65536, 65536), "claims 65536x65536 pixels of 2 bytes, more than a file of"},
        {"tiles.rexr", TinyExrHeader(64, 64, 0x02, 1u << 30), "tile size 1073741824x1073741824 out of range"},
        {"lie.rexr", TinyExrHeader(64, 64, 0, 0, 1 << 30), "attribute screenlit:basis claims 1073741824 bytes, more than the file holds"},
        {"deep.rexr", TinyExrHeader(64, 64, 0x08), "a deep EXR, not a .rexr"},
        {"untyped.rexr", TinyExrHeader(64, 64, 0x10), "part 0 is of type '', not a scanline or tiled image"},
        {"deeppart.rexr", TinyMultiPartHeader(2, 64, 64, "deepscanline", 64), "part 0 is of type 'deepscanline'"},
        {"tiledpart.rexr", TinyMultiPartHeader(2, 64, 64, "tiledimage", 64), "tiled part 0 without its tile description"},
        {"chunks.rexr", TinyMultiPartHeader(4, 64, 64, "scanlineimage", 1 << 30),
         "part 0 claims 1073741824 chunks, its 64x64 pixels make 64"},
        {"parts.rexr", TinyMultiPartHeader(17, 8, 8, "scanlineimage", 8), "more than 16 parts"},
        {"tables.rexr", TinyMultiPartHeader(4, 65536, 65536, "scanlineimage", 65536),
         "chunks of 4 parts, more than a file of"},
        {"cut.rexr", TinyExrHeader(64, 64).substr(0, 20), "the header is cut short"},
    };
    for (const Case& c : cases) {
        {
            std::ofstream f(d / c.name, std::ios::binary);
            f << c.bytes;
        }
        INFO(c.name << ": " << c.bytes.size() << " bytes");
        g_largest_allocation = 0;
        g_track_allocations = true;
        std::string what;
        try {
            RexrReader r(d / c.name);
        } catch (const Error& e) {
            what = e.what();
        }
        g_track_allocations = false;
        CHECK_THAT(what, Catch::Contains(c.message));
        CHECK_THAT(what, Catch::StartsWith(d / c.name));
        if (SCREENLIT_COUNTS_ALLOCATIONS)
            CHECK(g_largest_allocation < 64 * 1024);  // file names and messages; no pixel, offset or tile buffers
    }
}

namespace {

// Rows [y0, y0+rows) of `all` as a band of its own (every member the band holds).
RexrBand Rows(const RexrBand& all, int y0, int rows) {
    RexrBand b;
    b.Resize(y0, rows, all.width, all.terms, all.components,
             (all.coeff.empty() ? 0u : unsigned(kPartCoefficients)) | (all.planes.empty() ? 0u : unsigned(kPartPlanes)) |
                 kPartNormal | kPartAlbedo | kPartPreview);
    const size_t n = all.Pixels(), bn = b.Pixels(), off = size_t(y0) * all.width;
    for (auto mem : {&RexrBand::coeff, &RexrBand::planes, &RexrBand::normal, &RexrBand::albedo, &RexrBand::preview}) {
        const size_t planes = (all.*mem).size() / std::max<size_t>(1, n);
        for (size_t c = 0; c < planes; ++c)
            std::copy_n((all.*mem).begin() + c * n + off, bn, (b.*mem).begin() + c * bn);
    }
    return b;
}

std::string Bytes(const std::filesystem::path& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
}

}  // namespace

TEST_CASE("The overview part: 2^L-block means of the stored values, the same however the bands arrive",
          "[rexr][overview]") {
    CHECK(RexrOverviewLevel(1280, 1280) == 0);
    CHECK(RexrOverviewLevel(1281, 10) == 2);     // 321 px
    CHECK(RexrOverviewLevel(4608, 2592) == 2);   // 1152 × 648: a 12 MP capture, 1/16 more pixels
    CHECK(RexrOverviewLevel(5121, 1) == 3);      // 5121/4 = 1281 > 1280
    CHECK(RexrOverviewLevel(12000, 8000) == 4);  // 100 MP: 750 × 500
    CHECK(RexrOverviewLevel(65536, 65536) == 6);

    test::ScratchDir d;
    for (const bool compact : {true, false}) {
        INFO((compact ? "compact" : "full, float coefficients"));
        RexrHeader h = compact ? CompactHeader() : SmallHeader(true);
        h.width = 1283;  // the last column of blocks 3 wide, the last row of blocks (37 = 9·4 + 1) one high
        RexrBand all;
        if (compact) {
            FillCompact(h, all);
        } else {
            all.Resize(0, h.height, h.width, h.Terms());
            Fill(all);
        }
        // One band, and bands of 5, 7, 13 and 12 rows (a block split across bands).
        {
            RexrWriter w(d / "one.rexr", h, true);
            w.WriteBand(all);
            w.Finish();
        }
        {
            RexrWriter w(d / "bands.rexr", h, true);
            int y = 0;
            for (int rows : {5, 7, 13, 12}) {
                w.WriteBand(Rows(all, y, rows));
                y += rows;
            }
            w.Finish();
        }
        CHECK(Bytes(d / "one.rexr") == Bytes(d / "bands.rexr"));

        RexrReader r(d / "bands.rexr");
        REQUIRE(r.Header().overview_level == 2);
        const unsigned model = (compact ? kPartPlanes : kPartCoefficients) | kPartNormal | kPartAlbedo;
        RexrBand stored, ov;
        r.ReadBand(0, h.height, stored, model);
        r.ReadOverview(ov, model);
        REQUIRE(ov.width == 321);
        REQUIRE(ov.rows == 10);
        // The block means of what the file holds, in double; normals unit again.
        const int W = h.width, H = h.height, OW = 321, OH = 10;
        double worst = 0;
        for (auto mem : {&RexrBand::coeff, &RexrBand::planes, &RexrBand::normal, &RexrBand::albedo}) {
            const std::vector<float>& s = stored.*mem;
            const std::vector<float>& o = ov.*mem;
            if (s.empty())
                continue;
            REQUIRE(o.size() == s.size() / (size_t(W) * H) * size_t(OW) * OH);
            const size_t planes = s.size() / (size_t(W) * H);
            std::vector<double> want(planes * OW * OH, 0.0);
            for (size_t c = 0; c < planes; ++c)
                for (int y = 0; y < H; ++y)
                    for (int x = 0; x < W; ++x) {
                        const int bw = std::min(4, W - (x / 4) * 4), bh = std::min(4, H - (y / 4) * 4);
                        want[(c * OH + y / 4) * OW + x / 4] += s[(c * H + y) * W + x] / double(bw * bh);
                    }
            if (mem == &RexrBand::normal)
                for (size_t p = 0; p < size_t(OW) * OH; ++p) {
                    const double len = std::sqrt(want[p] * want[p] + want[OW * OH + p] * want[OW * OH + p] +
                                                 want[2 * OW * OH + p] * want[2 * OW * OH + p]);
                    for (int a = 0; a < 3; ++a)
                        want[a * OW * OH + p] /= len;
                }
            // Half channels hold the mean to 11 bits (2^-11 relative); float coefficients to float's.
            // Compact: each mean on its channel's lattice, within half a step of the exact mean.
            const double rel = (mem == &RexrBand::coeff) ? 1e-6 : 1.0 / 2048;
            const double step = !compact                      ? 0.0
                                : mem == &RexrBand::normal ? h.compact.normal_step
                                : mem == &RexrBand::albedo ? h.compact.albedo_step
                                                           : h.compact.step;
            for (size_t i = 0; i < want.size(); ++i) {
                const double err = std::abs(o[i] - want[i]) / (std::abs(want[i]) + 0.5 * step + 1e-4);
                worst = std::max(worst, err / rel);
                REQUIRE(std::abs(o[i] - want[i]) <= 0.5 * step + rel * std::abs(want[i]) + 1e-7);
                if (step > 0.0)
                    REQUIRE(o[i] == QuantizeToStep(o[i], float(step)));
            }
        }
        INFO("worst error " << worst << " of its bound");
        CHECK(worst > 0.0);  // the comparison saw values
    }
    // A small file has none; asking for it is an error naming the file.
    {
        RexrHeader h = SmallHeader(false);
        RexrBand all;
        all.Resize(0, h.height, h.width, h.Terms());
        Fill(all);
        RexrWriter w(d / "small.rexr", h, true);
        w.WriteBand(all);
        w.Finish();
        RexrReader r(d / "small.rexr");
        CHECK(r.Header().overview_level == 0);
        RexrBand b;
        CHECK_THROWS_WITH(r.ReadOverview(b, kPartNormal), Catch::StartsWith(d / "small.rexr") && Catch::Contains("no overview"));
    }
    // A level that does not make the overview's size, or out of range: one line before any pixel.
    for (const int32_t level : {3, 0, 40}) {
        std::filesystem::copy_file(d / "one.rexr", d / "bad.rexr", std::filesystem::copy_options::overwrite_existing);
        PatchAttribute(d / "bad.rexr", "screenlit:overviewLevel", "int", &level, 4);
        std::string what;
        try {
            RexrReader r(d / "bad.rexr");
        } catch (const Error& e) {
            what = e.what();
        }
        INFO("level " << level);
        CHECK_THAT(what, Catch::StartsWith(d / "bad.rexr") &&
                             Catch::Contains(level == 3 ? "part 'overview' is 321x10 from 0,0, not the 161x5 from 0,0 that screenlit:overviewLevel 3 makes of 1283x37"
                                                        : "screenlit:overviewLevel"));
    }
}

TEST_CASE("The confidence part and cast shadows given late: the file again with the horizon, the rest unchanged",
          "[rexr][shadows]") {
    test::ScratchDir d;
    RexrHeader h = SmallHeader(false);
    h.has_confidence = true;
    h.horizon_azimuths = 4;
    RexrBand all;
    all.Resize(0, h.height, h.width, h.Terms(), 0, kPartAll | kPartConfidence);
    Fill(all);
    for (size_t i = 0; i < all.confidence.size(); ++i)
        all.confidence[i] = float(i % 17) / 16.0f;
    all.confidence[3] = std::nanf("");  // what a damaged file could hold: read back as 0
    all.confidence[4] = 7.0f;           // and as 1
    // The horizon grid (level 0: the image) with known codes.
    std::vector<uint8_t> codes(size_t(4) * h.width * h.height);
    for (size_t i = 0; i < codes.size(); ++i)
        codes[i] = uint8_t(i % 179);
    const std::string note = "stored: a test's shadows";
    auto write = [&](const std::string& path, bool early, bool with_codes) {
        RexrWriter w(path, h, false);
        if (early)
            w.SetCastShadows(with_codes ? codes : std::vector<uint8_t>{}, note);
        w.WriteBand(all);
        if (!early)
            w.SetCastShadows(with_codes ? codes : std::vector<uint8_t>{}, note);
        w.SetFitRmse(1.5);
        w.Finish();
    };
    write(d / "early.rexr", true, true);
    write(d / "late.rexr", false, true);
    write(d / "none.rexr", false, false);
    // Given before the first band the part is written directly; after, the file is written again
    // with it (its parts' chunks copied, so in another order): the same values either way.
    {
        RexrReader e(d / "early.rexr"), l(d / "late.rexr");
        RexrBand be, bl;
        const unsigned parts = kPartAll | kPartConfidence | kPartHorizon;
        e.ReadBand(0, h.height, be, parts);
        l.ReadBand(0, h.height, bl, parts);
        CHECK(be.coeff == bl.coeff);
        CHECK(be.normal == bl.normal);
        CHECK(be.albedo == bl.albedo);
        CHECK(be.preview == bl.preview);
        CHECK(be.confidence == bl.confidence);
        CHECK(be.horizon == bl.horizon);
        CHECK(e.Header().cast_shadows == l.Header().cast_shadows);
        CHECK(test::ReadBytes(d / "early.rexr").size() == test::ReadBytes(d / "late.rexr").size());
    }
    RexrReader late(d / "late.rexr"), none(d / "none.rexr");
    CHECK(late.Header().has_confidence);
    CHECK(late.Header().cast_shadows == note);
    CHECK(late.Header().horizon_azimuths == 4);
    CHECK(late.Header().fit_rmse == Approx(1.5));
    CHECK(late.ReadHorizonCodes() == codes);
    CHECK(none.Header().horizon_azimuths == 0);  // asked for, but none stored: no part
    CHECK(none.Header().cast_shadows == note);
    CHECK(none.ReadHorizonCodes().empty());
    RexrBand b;
    late.ReadBand(0, h.height, b, kPartConfidence | kPartNormal);
    REQUIRE(b.confidence.size() == all.confidence.size());
    CHECK(b.confidence[3] == 0.0f);
    CHECK(b.confidence[4] == 1.0f);
    for (size_t i = 5; i < b.confidence.size(); ++i)
        CHECK(b.confidence[i] == all.confidence[i]);  // multiples of 1/16: exact in half
    // The rewrite leaves no temporary behind, and a writer never finished leaves nothing at all.
    {
        RexrWriter w(d / "gone.rexr", h, false);
        w.WriteBand(all);
    }
    for (const auto& e : std::filesystem::directory_iterator(d.Path()))
        CHECK(e.path().filename().string().find(".tmp-") == std::string::npos);
    CHECK(!std::filesystem::exists(d / "gone.rexr"));
    // The shadows must be given when the header asks for them.
    RexrWriter w(d / "missing.rexr", h, false);
    w.WriteBand(all);
    CHECK_THROWS_WITH(w.Finish(), Catch::Contains("cast shadows were never given"));
}
