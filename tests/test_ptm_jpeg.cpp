// SPDX-License-Identifier: MIT
// JPEG-compressed PTMs (PTM_FORMAT_JPEG_LRGB / _RGB) as real archives hold them: planes stored
// in index order, `order` the decoding step, references with transform 0 and 1 (plane
// inversion), overflow records, bytes mod 256 (docs/format.md, ../shared/reference/ptm-jpeg.md).
#include <catch2/catch.hpp>

#include <cmath>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "jpeg_codec.h"
#include "screenlit/error.h"
#include "screenlit/ptm_jpeg.h"
#include "screenlit/rti_formats.h"

using namespace screenlit;

namespace {

constexpr int W = 48, H = 32;  // multiples of 8 and 16, as RTIViewer wants

// A PTM header up to and including the bias line: scales 1/64… and biases chosen per term.
std::string Header(const char* format, const float* scale, const int* bias) {
    std::string s = std::string("PTM_1.2\n") + format + "\n" + std::to_string(W) + "\n" + std::to_string(H) + "\n";
    for (int i = 0; i < 6; ++i)
        s += (i ? " " : "") + std::to_string(scale[i]);
    s += "\n";
    for (int i = 0; i < 6; ++i)
        s += (i ? " " : "") + std::to_string(bias[i]);
    return s + "\n";
}

std::vector<uint8_t> Bytes(const std::string& head, const std::vector<uint8_t>& body) {
    std::vector<uint8_t> b(head.begin(), head.end());
    b.insert(b.end(), body.begin(), body.end());
    return b;
}

// Smooth planes with the correlations real fits have: a1 ≈ a0, a5 ≈ 255 − a0 (anti-correlated),
// R and B ≈ G; a few pixels pinned at 0 and 255.
std::vector<std::vector<uint8_t>> TestPlanes(unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<std::vector<uint8_t>> p(9, std::vector<uint8_t>(size_t(W) * H));
    const double f1 = 0.5 + u(rng), f2 = 0.5 + u(rng);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t q = size_t(y) * W + x;
            const double s = std::sin(f1 * x * 0.2) * std::cos(f2 * y * 0.25);
            auto b = [](double v) { return uint8_t(std::lround(std::clamp(v, 0.0, 255.0))); };
            p[0][q] = b(128 + 90 * s);
            p[1][q] = b(130 + 85 * s + 6 * std::sin(x * 0.7));
            p[2][q] = b(128 + 60 * std::cos(x * 0.15 + y * 0.1));
            p[3][q] = b(100 + 40 * std::sin(y * 0.3));
            p[4][q] = b(140 + 30 * std::cos(x * 0.33));
            p[5][q] = b(255 - (128 + 88 * s));
            p[7][q] = b(150 + 100 * std::sin(x * 0.05 + y * 0.07));
            p[6][q] = b(p[7][q] * 0.9 + 10);
            p[8][q] = b(p[7][q] * 0.8 + 30);
        }
    p[0][3] = 255;
    p[5][W * H - 1] = 0;
    p[7][W + 5] = 255;
    return p;
}

const float kScale[6] = {0.5f, 0.5f, 0.25f, 0.75f, 0.75f, 1.0f};
const int kBias[6] = {128, 128, 128, 128, 128, 0};

// The reader's coefficients of an LRGB file from its planes (bottom-up rows, as stored):
// a_k = (byte − bias_k)·scale_k / 255 times the colour byte / 255.
void CheckCoefficients(RelightableReader& r, const std::vector<std::vector<uint8_t>>& planes) {
    RexrBand b;
    r.ReadBand(0, H, b, kPartCoefficients);
    const size_t px = b.Pixels();
    int bad = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t stored = size_t(H - 1 - y) * W + x, p = size_t(y) * W + x;
            for (int k = 0; k < 6; ++k)
                for (int c = 0; c < 3; ++c) {
                    const double expect = (double(planes[size_t(k)][stored]) - kBias[k]) * kScale[k] / 255.0 *
                                          planes[size_t(6 + c)][stored] / 255.0;
                    bad += std::fabs(b.coeff[(size_t(k) * 3 + c) * px + p] - expect) > 1e-6;
                }
        }
    CHECK(bad == 0);
}

std::vector<uint8_t> Flat(uint8_t v) { return std::vector<uint8_t>(size_t(W) * H, v); }

std::string Ints(const std::vector<long>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i)
        s += (i ? " " : "") + std::to_string(v[i]);
    return s + "\n";
}

}  // namespace

TEST_CASE("JPEG PTM rules, from flat planes decoded by hand", "[ptm][jpeg]") {
    // Flat planes JPEG-code exactly at quality 100, so the expected values follow from the rules
    // alone, independent of the encoder: stored values s_p, decoded in the order the header says.
    //   plane 3: no reference                        → 40
    //   plane 0: ref 3, transform 0: 200 + 40 − 128   → 112
    //   plane 5: ref 0, transform 1: 100 + (255 − 112) − 128 → 115
    //   plane 1: ref 5, transform 1: 250 + (255 − 115) − 128 → 262 mod 256 = 6 (a chain of three)
    //   plane 7: no reference → 90; plane 6: ref 7, transform 0: 20 + 90 − 128 → −18 mod 256 = 238
    //   plane 8: ref 7, transform 0: 130 + 90 − 128 = 92, then an overflow record sets pixel 5 to 7
    //   planes 2, 4: no reference → 60, 70
    const uint8_t stored[9] = {200, 250, 60, 40, 70, 100, 20, 90, 130};
    const std::vector<long> order = {1, 3, 6, 0, 7, 2, 5, 4, 8};   // step of each plane: 3, 0, 5, 1, 7, 6, 2, 4, 8
    const std::vector<long> ref = {3, 5, -1, -1, -1, 0, 7, -1, 7};
    const std::vector<long> tr = {0, 1, 0, 0, 0, 1, 0, 0, 0};
    std::vector<std::vector<uint8_t>> streams;
    for (uint8_t s : stored)
        streams.push_back(EncodeJpeg(Flat(s).data(), W, H, 1, 100));
    for (int p = 0; p < 9; ++p)
        REQUIRE(DecodeJpeg(streams[size_t(p)].data(), streams[size_t(p)].size(), W, H, 1, "t") == Flat(stored[p]));
    std::vector<long> sizes, over(9, 0);
    for (auto& s : streams)
        sizes.push_back(long(s.size()));
    over[8] = 1;
    auto file = [&](const std::vector<long>& o, const std::vector<long>& rf, const std::vector<long>& t,
                    const std::vector<long>& motion) {
        std::string head = Header("PTM_FORMAT_JPEG_LRGB", kScale, kBias) + "95\n" + Ints(t) + Ints(motion) +
                           Ints(std::vector<long>(9, 0)) + Ints(o) + Ints(rf) + Ints(sizes) + Ints(over);
        std::vector<uint8_t> body;
        for (int p = 0; p < 9; ++p) {  // in plane order, whatever the decoding order
            body.insert(body.end(), streams[size_t(p)].begin(), streams[size_t(p)].end());
            if (p == 8)
                for (uint8_t v : {0, 0, 0, 5, 7})
                    body.push_back(v);
        }
        return Bytes(head, body);
    };
    const std::vector<long> zero(9, 0);
    auto r = ParsePtmBytes(file(order, ref, tr, zero), "hand.ptm");
    std::vector<std::vector<uint8_t>> expect = {Flat(112), Flat(6), Flat(60), Flat(40), Flat(70),
                                                Flat(115), Flat(238), Flat(90), Flat(92)};
    expect[8][5] = 7;
    CheckCoefficients(*r, expect);

    SECTION("what is refused, in one line naming the file") {
        auto msg = [&](const std::vector<uint8_t>& b) {
            try {
                ParsePtmBytes(b, "bad.ptm");
            } catch (const Error& e) {
                return std::string(e.what());
            }
            return std::string("(no error)");
        };
        std::vector<long> motion = zero;
        motion[4] = 3;
        CHECK_THAT(msg(file(order, ref, tr, motion)),
                   Catch::Equals("bad.ptm: JPEG plane 4 uses motion compensation (transform 0, motion 3,0): not supported"));
        std::vector<long> t2 = tr;
        t2[2] = 2;
        CHECK_THAT(msg(file(order, ref, t2, zero)), Catch::Contains("JPEG plane 2 uses motion compensation (transform 2"));
        std::vector<long> late = order;  // plane 5 (ref 0) decoded before plane 0
        std::swap(late[0], late[5]);
        CHECK_THAT(msg(file(late, ref, tr, zero)),
                   Catch::Equals("bad.ptm: JPEG plane 5 refers to plane 0, which is not decoded before it"));
        std::vector<long> self = ref;
        self[2] = 2;
        CHECK_THAT(msg(file(order, self, tr, zero)), Catch::Contains("JPEG plane 2 refers to plane 2"));
        std::vector<long> dup = order;
        dup[2] = dup[4];
        CHECK_THAT(msg(file(dup, ref, tr, zero)), Catch::Contains("not a permutation of 0..8"));
        std::vector<uint8_t> cut = file(order, ref, tr, zero);
        cut.resize(cut.size() - 3);
        CHECK_THAT(msg(cut), Catch::Contains("bad.ptm: truncated: the JPEG planes need"));
        std::vector<uint8_t> far = file(order, ref, tr, zero);
        far[far.size() - 5] = 0x7f;  // the overflow record's pixel index, big-endian
        CHECK_THAT(msg(far), Catch::Contains("bad.ptm: JPEG plane 8: overflow record for pixel"));
        for (const std::string& m : {msg(file(order, ref, tr, motion)), msg(cut), msg(far)})
            CHECK(m.find('\n') == std::string::npos);
    }
}

TEST_CASE("JPEG PTM encoder: every rule, decoded to the exact planes", "[ptm][jpeg]") {
    const std::vector<std::vector<uint8_t>> planes = TestPlanes(7);
    const std::string head = Header("PTM_FORMAT_JPEG_LRGB", kScale, kBias);
    auto parse = [&](const PtmJpegCoded& c) {
        std::vector<uint8_t> b = Bytes(head + c.header, c.body);
        return ParsePtmBytes(b, "x.ptm");
    };

    SECTION("the real file's plan (a chain 0 -> 5 -> 1 with inversions, R and B from G, order != index), lossless") {
        const PtmJpegPlan plan{{4, 8, 3, 0, 1, 7, 5, 2, 6}, {-1, 5, -1, -1, -1, 0, 7, -1, 7}, {0, 1, 0, 0, 0, 1, 0, 0, 0}};
        const PtmJpegCoded c = EncodePtmJpegPlanes(planes, W, H, 95, 0, &plan);
        CHECK(c.decoded == planes);  // max_error 0: every pixel JPEG got wrong is an overflow record
        CHECK(c.overflow_records > 0);
        CHECK(c.overflow_records < uint64_t(9) * W * H / 2);
        CHECK_THAT(c.header, Catch::Contains("\n4 8 3 0 1 7 5 2 6\n-1 5 -1 -1 -1 0 7 -1 7\n"));
        CheckCoefficients(*parse(c), planes);
    }
    SECTION("the encoder's own plan, lossy within max_error") {
        const PtmJpegCoded c = EncodePtmJpegPlanes(planes, W, H, 90, 8);
        int refs = 0, inverted = 0, worst = 0;
        for (int p = 0; p < 9; ++p) {
            refs += c.plan.reference[size_t(p)] >= 0;
            inverted += c.plan.transform[size_t(p)] == 1;
        }
        CHECK(refs >= 3);      // a1 from a0, R and B from G (or the reverse)
        CHECK(inverted >= 1);  // a5 ≈ 255 − a0
        for (int p = 0; p < 9; ++p)
            for (size_t q = 0; q < planes[0].size(); ++q)
                worst = std::max(worst, std::abs(int(c.decoded[size_t(p)][q]) - int(planes[size_t(p)][q])));
        CHECK(worst <= 8);
        CHECK(worst >= 1);  // lossy: otherwise this tests nothing
        CheckCoefficients(*parse(c), c.decoded);  // the reader rebuilds exactly what the encoder saw
    }
    SECTION("PTM_FORMAT_JPEG_RGB: 18 planes, colour i/6, coefficient i%6") {
        std::vector<std::vector<uint8_t>> rgb;
        for (int c = 0; c < 3; ++c)
            for (int k = 0; k < 6; ++k) {
                std::vector<uint8_t> v = planes[size_t(k)];
                for (auto& x : v)
                    x = uint8_t(std::clamp(int(x) + 20 * c - 20, 0, 255));
                rgb.push_back(v);
            }
        const PtmJpegCoded c = EncodePtmJpegPlanes(rgb, W, H, 80, 0);
        CHECK(c.decoded == rgb);
        std::vector<uint8_t> b = Bytes(Header("PTM_FORMAT_JPEG_RGB", kScale, kBias) + c.header, c.body);
        auto r = ParsePtmBytes(b, "rgb.ptm");
        RexrBand band;
        r->ReadBand(0, H, band, kPartCoefficients);
        const size_t px = band.Pixels();
        int bad = 0;
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
                for (int k = 0; k < 6; ++k)
                    for (int ch = 0; ch < 3; ++ch) {
                        const double e = (double(rgb[size_t(ch * 6 + k)][size_t(H - 1 - y) * W + x]) - kBias[k]) *
                                         kScale[k] / 255.0;
                        bad += std::fabs(band.coeff[(size_t(k) * 3 + ch) * px + size_t(y) * W + x] - e) > 1e-6;
                    }
        CHECK(bad == 0);
    }
    SECTION("a plan the encoder must refuse") {
        PtmJpegPlan plan{{0, 1, 2, 3, 4, 5, 6, 7, 8}, {-1, 2, -1, -1, -1, -1, -1, -1, -1}, {0, 0, 0, 0, 0, 0, 0, 0, 0}};
        CHECK_THROWS_WITH(EncodePtmJpegPlanes(planes, W, H, 90, 8, &plan),
                          "JPEG PTM: JPEG plane 1 refers to plane 2, which is not decoded before it");
        plan.reference[1] = -1;
        plan.transform[3] = 2;
        CHECK_THROWS_WITH(EncodePtmJpegPlanes(planes, W, H, 90, 8, &plan), Catch::Contains("transform 2"));
    }
}
