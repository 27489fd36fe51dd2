// SPDX-License-Identifier: MIT
// The reflectance layer's per-pixel fit (reflectance.h): a metal's lobe and normal recovered from
// a dome's samples with noise and clipping; matte pixels keep no lobe; the stored quantisation.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <random>

#include "screenlit/reflectance.h"

using namespace screenlit;

namespace {

// A museum dome's 41 directions (tests/scenes.py dome41_lights).
std::vector<Vec3> Dome41() {
    const double zen[8] = {6, 18, 30, 42, 54, 66, 76, 82};
    const int cnt[8] = {1, 6, 6, 6, 7, 7, 4, 4};
    std::vector<Vec3> d;
    for (int r = 0; r < 8; ++r)
        for (int i = 0; i < cnt[r]; ++i) {
            const double az = (360.0 / cnt[r] * i + 17 * (r + 1)) * kPi / 180, z = zen[r] * kPi / 180;
            d.emplace_back(std::sin(z) * std::cos(az), std::sin(z) * std::sin(az), std::cos(z));
        }
    return d;
}

// Samples of diffuse ρ plus lobe (k_s, e) at normal n under `lights`, Gaussian noise σ, clipped at 1.
std::vector<float> Render(const std::vector<Vec3>& lights, Vec3 n, const float rho[3], const float ks[3], double e,
                          double sigma, unsigned seed, double clip_at = 1.0) {
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, sigma);
    std::vector<float> rgb(lights.size() * 3);
    for (size_t i = 0; i < lights.size(); ++i) {
        const double d = std::max(0.0, Dot(n, lights[i])), lobe = BlinnPhongLobe(n, Normalize(lights[i]), e);
        for (int c = 0; c < 3; ++c)
            rgb[i * 3 + size_t(c)] = float(std::min(clip_at, rho[c] * d + ks[c] * lobe + g(rng)));
    }
    return rgb;
}

// A groove along y: a light across it (|azimuth's cosine| > 0.5) below `wall_deg` of elevation is
// cast-shadowed, leaving 2 % of its light (flare, ambient).
bool InGrooveShadow(Vec3 l, double wall_deg) {
    const double h = std::hypot(l.x, l.y);
    return h > 0.0 && std::fabs(l.x) > 0.5 * h && std::atan2(l.z, h) < wall_deg * kPi / 180.0;
}

}  // namespace

TEST_CASE("Photometric stereo in a groove: cast shadows under up to half of a dome's lights are left out", "[reflectance]") {
    // A matte pixel at the bottom of a groove whose walls rise to 60 deg: 20 of the dome's 41
    // lights shadowed (more than the robust path's rank trimming drops: its darkest 20 %).
    const std::vector<Vec3> lights = Dome41();
    const Vec3 n = Normalize(Vec3(0.2, 0.1, 1.0));
    const float rho[3] = {0.45f, 0.40f, 0.35f}, none[3] = {0, 0, 0};
    size_t shadowed = 0;
    for (const Vec3& l : lights)
        shadowed += InGrooveShadow(l, 60.0);
    REQUIRE(shadowed > lights.size() / 3);
    REQUIRE(2 * shadowed < lights.size());
    const size_t P = 16, N = lights.size();
    std::vector<float> rgb(P * N * 3);
    for (size_t p = 0; p < P; ++p) {
        std::vector<float> px = Render(lights, n, rho, none, 0.0, 0.003, unsigned(p + 1));
        for (size_t i = 0; i < N; ++i)
            for (int c = 0; c < 3; ++c)
                if (InGrooveShadow(lights[i], 60.0))
                    px[i * 3 + size_t(c)] = 0.02f * rho[c] + px[i * 3 + size_t(c)] - rho[c] * float(std::max(0.0, Dot(n, lights[i])));
        std::copy(px.begin(), px.end(), rgb.begin() + ptrdiff_t(p * N * 3));
    }
    PsWorkspace ws;
    std::vector<LambertPixel> batch(P);
    PhotometricStereoBatch(lights, rgb.data(), P, ws, batch.data());
    double worst = 0.0, worst_batch = 0.0;
    for (size_t p = 0; p < P; ++p) {
        const LambertPixel one = PhotometricStereo(lights, &rgb[p * N * 3], ws);
        REQUIRE(one.ok);
        REQUIRE(batch[p].ok);
        worst = std::max(worst, AngleDeg(one.normal, n));
        worst_batch = std::max(worst_batch, AngleDeg(batch[p].normal, n));
        CHECK(one.albedo[0] == Approx(rho[0]).epsilon(0.03));
    }
    // Noise 0.003 over ~23 lit samples: a few tenths of a degree. With the shadows in the first
    // fit the normal is tilted away from the walls by 10-20 deg.
    CHECK(worst < 1.0);
    CHECK(worst_batch < 1.0);
}

TEST_CASE("A metal's dark samples away from its lobe are not taken for cast shadows", "[reflectance]") {
    // One pixel of the simulated coin (`simulate --scene coin --material glossy --camera dslr-jpeg`
    // under the dome's 41 lights, 27 fitted; pixel 205, 203 of the 512² capture, linear): brass, a
    // near-black diffuse part (0.04) and a sharp lobe (its true normal below) that lifts a few lights
    // near the zenith, clipped at 1. Most other samples are below a tenth of the bright ones, as a
    // groove's shadows are. Left out, the few bright ones were fitted by a grazing-lit surface:
    // normal 76 deg off, albedo 9.3, and no lobe found beside it: what the coin's pixels got before
    // the fit without the shadows was asked to be lit under half the samples facing the first fit's
    // normal, and under half of those facing its own (each check alone prevents it here).
    const double s[27][6] = {
        {0.099960991, 0.030560997, 0.994521908, 0.09084, 0.09306, 0.08228},
        {-0.021555992, 0.308263881, 0.951056633, 0.10946, 0.11193, 0.09990},
        {-0.277742849, 0.135463926, 0.951056483, 1.00000, 1.00000, 0.98225},
        {0.021555992, -0.308263881, 0.951056633, 0.07227, 0.07227, 0.06848},
        {0.277742849, -0.135463926, 0.951056483, 0.04231, 0.04231, 0.03955},
        {-0.179184080, 0.466790208, 0.866025385, 0.09531, 0.09531, 0.09084},
        {-0.493844223, 0.078217035, 0.866025391, 1.00000, 1.00000, 0.98225},
        {0.179184080, -0.466790208, 0.866025385, 0.03560, 0.03560, 0.03310},
        {0.493844223, -0.078217035, 0.866025391, 0.03310, 0.03310, 0.03071},
        {-0.411957960, 0.527281949, 0.743144929, 0.08650, 0.08650, 0.08228},
        {-0.662618769, -0.093124968, 0.743144741, 1.00000, 1.00000, 0.98225},
        {0.411957960, -0.527281949, 0.743144929, 0.02624, 0.02624, 0.02624},
        {0.662618769, 0.093124968, 0.743144741, 0.02519, 0.02519, 0.02315},
        {-0.586145158, 0.557622150, 0.587785158, 0.03689, 0.03689, 0.03434},
        {-0.801422039, -0.110596005, 0.587785028, 0.19807, 0.20156, 0.18448},
        {0.286155985, -0.756718959, 0.587784968, 0.02315, 0.02315, 0.02122},
        {0.770041973, -0.248080991, 0.587784979, 0.01764, 0.01764, 0.01600},
        {-0.189937015, 0.893582071, 0.406737032, 0.01938, 0.01938, 0.01938},
        {-0.817054125, 0.408641063, 0.406737062, 0.02732, 0.02732, 0.02732},
        {-0.216584014, -0.887500059, 0.406737027, 0.01938, 0.01938, 0.01764},
        {0.558838046, -0.722679060, 0.406737034, 0.01161, 0.01161, 0.01161},
        {0.580206960, 0.705637952, 0.406736972, 0.01161, 0.01161, 0.01161},
        {-0.470408828, 0.848639690, 0.241921912, 0.01521, 0.01521, 0.01521},
        {0.470408828, -0.848639690, 0.241921912, 0.00182, 0.00182, 0.00182},
        {0.848639690, 0.470408828, 0.241921912, 0.00273, 0.00273, 0.00212},
        {-0.687898126, -0.712339131, 0.139173026, 0.01298, 0.01298, 0.01298},
        {0.712339131, -0.687898126, 0.139173026, 0.00121, 0.00121, 0.00121}};
    std::vector<Vec3> lights;
    std::vector<float> rgb;
    for (const auto& r : s) {
        lights.emplace_back(r[0], r[1], r[2]);
        for (int c = 0; c < 3; ++c)
            rgb.push_back(float(r[3 + c]));
    }
    const Vec3 truth = Normalize(Vec3(-0.2414991, 0.00708438, 0.9703752));
    const std::vector<float> clip(lights.size(), 0.93f);  // JPEG photos' clip level
    PsWorkspace pws;
    const LambertPixel lp = PhotometricStereo(lights, rgb.data(), pws);
    REQUIRE(lp.ok);
    CHECK(lp.albedo[1] < 1.0f);
    GlossyWorkspace ws;
    const GlossyPixel gp = FitGlossy(lights, rgb.data(), clip.data(), lp, 0.0022, ws, LobePrior{100.0, 0.3});
    REQUIRE(gp.lobe);
    CHECK(AngleDeg(gp.normal, truth) < 1.0);
    // Eight pixels at once (the fit's batch) agree.
    std::vector<float> eight;
    for (int k = 0; k < 8; ++k)
        eight.insert(eight.end(), rgb.begin(), rgb.end());
    LambertPixel batch[8];
    PhotometricStereoBatch(lights, eight.data(), 8, pws, batch);
    CHECK(batch[0].ok);
    CHECK(batch[0].albedo[1] < 1.0f);
}

TEST_CASE("A glossy pixel shadowed under most of the dome's lights: its lobe is fitted to the lit ones", "[reflectance]") {
    // The glossy stone's grooves: walls to 70 deg leave 17 of 41 lights (27 of them fitted, the rest
    // held out), too few for photometric stereo to call the rest shadows; a varnish lobe (k_s 0.35,
    // e 60). The lobe's fit must find them below what it predicts: with them, the model is a
    // compromise whose normal is tens of degrees off and whose highlight lands between lights.
    const std::vector<Vec3> all = Dome41();
    std::vector<Vec3> lights, held;
    for (size_t i = 0; i < all.size(); ++i)
        (i % 3 != 1 ? lights : held).push_back(all[i]);
    size_t shadowed = 0;
    for (const Vec3& l : all)
        shadowed += InGrooveShadow(l, 70.0);
    REQUIRE(2 * shadowed > all.size());
    const std::vector<float> clip(lights.size(), 1.0f);
    const float rho[3] = {0.45f, 0.40f, 0.35f}, ks[3] = {0.35f, 0.35f, 0.35f};
    const double e = 60.0;
    double worst = 0.0, worst_held = 0.0;
    for (const Vec3 n : {Normalize(Vec3(0.3, 0.1, 1.0)), Normalize(Vec3(-0.2, 0.25, 1.0)), Normalize(Vec3(0.05, -0.3, 1.0))}) {
        std::vector<float> rgb = Render(lights, n, rho, ks, e, 0.003, 3);
        for (size_t i = 0; i < lights.size(); ++i)
            if (InGrooveShadow(lights[i], 70.0))
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + size_t(c)] *= 0.02f;
        PsWorkspace pws;
        const LambertPixel lp = PhotometricStereo(lights, rgb.data(), pws);
        GlossyWorkspace ws;
        // The capture's typical lobe (SampleLobes' median; not this pixel's): what decides the clipped
        // highlight's height.
        const GlossyPixel gp = FitGlossy(lights, rgb.data(), clip.data(), lp, 0.003, ws, LobePrior{40.0, 0.25});
        REQUIRE(gp.fitted);
        worst = std::max(worst, AngleDeg(gp.normal, n));
        // Relit at the held-out lights the shadows leave lit: diffuse + lobe against the truth.
        for (const Vec3& l : held) {
            if (InGrooveShadow(l, 70.0))
                continue;
            const double truth = rho[1] * std::max(0.0, Dot(n, l)) + ks[1] * BlinnPhongLobe(n, l, e);
            const double model = gp.diffuse[1] * std::max(0.0, Dot(gp.normal, l)) +
                                 (gp.lobe ? gp.specular[1] * BlinnPhongLobe(gp.normal, l, gp.exponent) : 0.0);
            worst_held = std::max(worst_held, std::fabs(model - truth));
        }
    }
    // Measured: normals 0.3-2.8 deg off, relit within 0.28 where the truth's highlight peaks at
    // 1.76 (its fitted samples clip at 1, so k_s and e trade against each other). With the
    // shadows in the fit: 7.5-14.6 deg and 0.8-1.6.
    CHECK(worst < 4.0);
    CHECK(worst_held < 0.4);
}

TEST_CASE("A metal's lobe, normal and albedos are fitted from a dome's noisy, clipped samples", "[reflectance]") {
    // Brass: a dark diffuse part and a coloured lobe, so the specular-free chroma does not cancel
    // it. 27 of the dome's 41 lights (every third held out, as the coin), noise 0.002
    // (a DSLR's at the coin's levels), the highlight's peak clipped at 1.
    std::vector<Vec3> lights;
    const std::vector<Vec3> all = Dome41();
    for (size_t i = 0; i < all.size(); ++i)
        if (i % 3 != 1)
            lights.push_back(all[i]);
    const std::vector<float> clip(lights.size(), 1.0f);
    const float rho[3] = {0.08f, 0.055f, 0.022f}, ks[3] = {0.70f, 0.52f, 0.25f};
    int clipped_cases = 0;
    for (const auto& [n, e] : {std::pair{Normalize(Vec3(0.25, -0.15, 1.0)), 60.0},
                               std::pair{Normalize(Vec3(-0.35, 0.30, 1.0)), 150.0},
                               std::pair{Normalize(Vec3(0.05, 0.10, 1.0)), 25.0}}) {
        const std::vector<float> rgb = Render(lights, n, rho, ks, e, 0.002, 7);
        for (float v : rgb)
            clipped_cases += v >= 1.0f;
        PsWorkspace pws;
        const LambertPixel lp = PhotometricStereo(lights, rgb.data(), pws);
        GlossyWorkspace ws;
        const GlossyPixel gp = FitGlossy(lights, rgb.data(), clip.data(), lp, 0.002, ws);
        INFO("exponent " << e << ": Lambertian normal off by " << AngleDeg(lp.normal, n) << " deg");
        REQUIRE(gp.lobe);
        CHECK(AngleDeg(gp.normal, n) < 0.5);
        CHECK(gp.exponent == Approx(e).epsilon(0.10));
        for (int c = 0; c < 3; ++c) {
            CHECK(gp.specular[c] == Approx(ks[c]).epsilon(0.10));
            CHECK(gp.diffuse[c] == Approx(rho[c]).margin(0.01));
        }
        CHECK(gp.sigma_deg < 1.0f);
        CHECK(gp.sse_lobe < 0.1 * gp.sse_lambert);
    }
    CHECK(clipped_cases > 0);  // the clipping was exercised
}

TEST_CASE("Matte pixels keep no lobe: noise, a cast shadow, a little interreflection", "[reflectance]") {
    const std::vector<Vec3> lights = Dome41();
    const float rho[3] = {0.30f, 0.22f, 0.15f}, none[3] = {0, 0, 0};
    int kept = 0;
    for (unsigned seed = 1; seed <= 200; ++seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(-0.5, 0.5);
        const Vec3 n = Normalize(Vec3(u(rng), u(rng), 1.0));
        std::vector<float> rgb = Render(lights, n, rho, none, 0.0, 0.004, seed);
        for (int c = 0; c < 3; ++c) {
            rgb[size_t(30 + seed % 10) * 3 + size_t(c)] *= 0.1f;   // a cast shadow
            rgb[size_t(5 + seed % 20) * 3 + size_t(c)] *= 1.12f;   // light from a neighbour
        }
        PsWorkspace pws;
        const LambertPixel lp = PhotometricStereo(lights, rgb.data(), pws);
        GlossyWorkspace ws;
        kept += FitGlossy(lights, rgb.data(), nullptr, lp, 0.004, ws).fitted;
    }
    CHECK(kept == 0);
}

TEST_CASE("The stored lobe: exponents on 1/8 octave, albedos on the step, idempotent", "[reflectance]") {
    float ks[3] = {0.3001f, -0.1f, 0.5f}, e = 100.0f;
    QuantizeLobe(ks, e, 1.0f / 1024);
    CHECK(std::log2(e) * 8 == Approx(std::round(std::log2(e) * 8)).margin(0.01));  // then to a half
    CHECK(std::abs(e - 100.0f) / 100.0f < 0.045f);  // within half a step (2^(1/16) − 1)
    CHECK(ks[1] == 0.0f);
    CHECK(ks[0] * 1024 == Approx(std::round(ks[0] * 1024)).margin(1e-6));
    float ks2[3] = {ks[0], ks[1], ks[2]}, e2 = e;
    QuantizeLobe(ks2, e2, 1.0f / 1024);
    CHECK(e2 == e);
    for (int c = 0; c < 3; ++c)
        CHECK(ks2[c] == ks[c]);
    float k3[3] = {0.5f, 0.5f, 0.5f}, e3 = 1.0f;  // below the range: no lobe
    QuantizeLobe(k3, e3, 0.0f);
    CHECK(e3 == 0.0f);
    CHECK(k3[0] == 0.0f);
    // The lobe's normalisation: on the mirror direction of a tilted normal it peaks at (e+8)/8·(n·d).
    const Vec3 n = Normalize(Vec3(0.2, 0.1, 1.0));
    const Vec3 d = Normalize(n * (2.0 * n.z) - Vec3(0, 0, 1));  // v reflected about n
    CHECK(BlinnPhongLobe(n, d, 64.0) == Approx(72.0 / 8.0 * Dot(n, d)).epsilon(1e-9));
    CHECK(BlinnPhongLobe(n, d, 1.0) == 0.0);  // out of range
}

TEST_CASE("The lobe fit's Jacobian (variable projection) is the residuals' derivative", "[reflectance]") {
    // The residuals of y ≈ a·D + b·S with a, b re-solved at every (n, e) differentiated by central
    // differences, against LobeResiduals' closed form, off the optimum (the normal 6° and the
    // exponent 0.4 octaves away) where the re-solved a, b move with the parameters: the part a
    // derivative with a, b held (Kaufman's) leaves out. Steps of 1e-3: truncation ~(h·√e)² and the
    // single-precision exponential's 1e-7 over h each ~1e-4 of the largest entry (measured: 2–5e-5).
    const std::vector<Vec3> lights = Dome41();
    const size_t N = lights.size();
    const Vec3 truth = Normalize(Vec3(0.25, -0.15, 1.0));
    struct Case {
        const char* name;
        double rho, ks, e_truth, clip, wb, b0;
        int free_a, free_b;  // a, b expected inside their bounds (1) or on one (0)
    };
    for (const Case& c : {Case{"a and b free", 0.30, 0.35, 60.0, 10.0, 0.0, 0.0, 1, 1},
                          Case{"a clipped highlight and the k_s prior", 0.30, 0.60, 60.0, 0.55, 40.0, 0.4, 1, 1},
                          Case{"k_s on its bound", 0.05, 3.0, 40.0, 100.0, 0.0, 0.0, 1, 0}}) {
        INFO(c.name);
        std::vector<double> y(N);
        std::vector<unsigned char> clipped(N, 0);
        std::mt19937 rng(3);
        std::normal_distribution<double> g(0.0, 0.003);
        for (size_t i = 0; i < N; ++i) {
            const double v = c.rho * std::max(0.0, Dot(truth, lights[i])) +
                             c.ks * BlinnPhongLobe(truth, Normalize(lights[i]), c.e_truth) + g(rng);
            y[i] = std::min(v, c.clip);
            clipped[i] = v >= c.clip;
        }
        if (c.clip < 1.0)
            CHECK(std::count(clipped.begin(), clipped.end(), 1) >= 2);
        const Vec3 n = Normalize(truth + Vec3(0.08, 0.07, 0.0));
        const Vec3 t1 = Normalize(Cross(n, Vec3(1, 0, 0))), t2 = Cross(n, t1);
        const double e = c.e_truth * std::pow(2.0, 0.4);
        GlossyWorkspace ws;
        double a = 0, b = 0, prow[3];
        std::vector<double> r, jac;
        LobeResiduals(lights, y, clipped, n, t1, t2, e, c.wb, c.b0, ws, a, b, r, &jac, prow);
        CHECK((a > 0.0) == bool(c.free_a));
        CHECK((b > 0.0 && b < kLobeMaxSpecular) == bool(c.free_b));
        const double h = 1e-3;
        double worst = 0.0, largest = 0.0, prior_worst = 0.0;
        for (int p = 0; p < 3; ++p) {
            std::vector<double> rp, rm;
            double ap, bp, am, bm;
            const auto at = [&](double s, std::vector<double>& out, double& ao, double& bo) {
                const Vec3 nn = p == 2 ? n : Normalize(n + (p == 0 ? t1 : t2) * s);
                GlossyWorkspace w2;
                LobeResiduals(lights, y, clipped, nn, t1, t2, p == 2 ? e * std::exp(s) : e, c.wb, c.b0, w2, ao, bo, out);
            };
            at(h, rp, ap, bp);
            at(-h, rm, am, bm);
            for (size_t i = 0; i < N; ++i) {
                const double num = (rp[i] - rm[i]) / (2 * h);
                worst = std::max(worst, std::fabs(num - jac[i * 3 + size_t(p)]));
                largest = std::max(largest, std::fabs(num));
            }
            const double prior_num = -std::sqrt(c.wb) * (bp - bm) / (2 * h);
            prior_worst = std::max(prior_worst, std::fabs(prior_num - prow[p]));
            largest = std::max(largest, std::fabs(prior_num));
        }
        CHECK(largest > 0.1);
        CHECK(worst <= 5e-4 * largest);
        CHECK(prior_worst <= 5e-4 * largest);
    }
}

TEST_CASE("A lobe is evaluated at the stored normal's direction, whatever its length", "[reflectance]") {
    // A stored normal is unit only to its lattice (the compact layout's 2⁻⁹: |n| − 1 up to 1.4e-3):
    // (n·h)^e must not raise that to the e-th power (e = 2000: a factor 16 at the peak).
    const Vec3 n = Normalize(Vec3(0.1, -0.2, 1.0)), d = Normalize(Vec3(0.3, -0.5, 1.0));
    for (double e : {8.0, 76.0, 2000.0})
        for (double scale : {1.0 - 1.4e-3, 1.0 + 1.4e-3, 1.0 + 4e-4}) {
            const double unit = BlinnPhongLobe(n, d, e), scaled = BlinnPhongLobe(n * scale, d, e);
            REQUIRE(unit > 0.0);
            CHECK(std::fabs(scaled / unit - 1.0) < 1e-12);
        }
}
