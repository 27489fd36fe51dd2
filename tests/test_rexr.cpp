// SPDX-License-Identifier: MIT
// .rexr: write/read round trip, relight against the coefficients, and corrupt input.
#include <catch2/catch.hpp>

#include <filesystem>
#include <fstream>

#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/relight.h"
#include "screenlit/rexr.h"
#include "test_util.h"

using namespace screenlit;

namespace {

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
