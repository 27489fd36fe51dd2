// SPDX-License-Identifier: MIT
// HSH basis against values of RTIViewer's getHSH (util.h, order 4), orthonormality by quadrature,
// the fit's linear algebra, and photometric stereo on exact data.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "hsh_fit.h"
#include "screenlit/fit.h"
#include "screenlit/hsh.h"
#include "screenlit/sampled_region.h"

using namespace screenlit;

TEST_CASE("HSH basis reproduces the RTIViewer cross-check table", "[hsh]") {
    const double t0[16] = {0.398942, 0, 0.690988, 0, 0, 0, 0.892062, 0, 0, 0, 0, 0, 1.055502, 0, 0, 0};
    const double t1[16] = {0.398942, 0.470745, 0.505830, 0,        -0.358555, 0.770557, 0.271026, 0,
                           0,        0.263843, -0.694447, 0.739510, -0.123859, 0,        0,        0};
    const double t2[16] = {0.398942,  0.282447,  0.505830, -0.376596, 0.100395,  0.462334, 0.271026, -0.616445,
                           0.344213, -0.246957, 0.194445, 0.443706,  -0.123859, -0.591608, 0.666669, -0.092873};
    const Vec3 dirs[3] = {Vec3(0, 0, 1), Vec3(0.5, 0, 0.866), Vec3(0.3, -0.4, 0.866)};
    const double* tables[3] = {t0, t1, t2};
    for (int d = 0; d < 3; ++d) {
        double b[16];
        HshBasis(3, dirs[d], b);
        for (int k = 0; k < 16; ++k)
            CHECK(b[k] == Approx(tables[d][k]).margin(2e-6));
    }
}

TEST_CASE("The general Legendre rule equals the verbatim table for orders 1-3", "[hsh]") {
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-1, 1);
    for (int t = 0; t < 50; ++t) {
        Vec3 d(u(rng), u(rng), std::fabs(u(rng)) + 0.05);
        double b[16];
        HshBasis(3, d, b);
        for (int l = 0; l <= 3; ++l)
            for (int m = -l; m <= l; ++m)
                CHECK(HshTermGeneral(l, m, d) == Approx(b[l * (l + 1) + m]).margin(1e-9));
    }
}

TEST_CASE("HSH up to order 5 is orthonormal over the hemisphere", "[hsh]") {
    // Midpoint rule in (θ, φ); the error falls as O(1/N²) (4.6e-3 at N = 60 for order 3).
    const int order = 5, T = HshTerms(order), N = 240;
    std::vector<double> G(size_t(T * T), 0.0), b(static_cast<size_t>(T));
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < 2 * N; ++j) {
            const double th = (i + 0.5) * (kPi / 2) / N, ph = (j + 0.5) * 2 * kPi / (2 * N);
            const double w = std::sin(th) * (kPi / 2 / N) * (2 * kPi / (2 * N));
            const Vec3 d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
            for (int l = 0; l <= order; ++l)
                for (int m = -l; m <= l; ++m)
                    b[size_t(l * (l + 1) + m)] = HshTermGeneral(l, m, d);
            for (int p = 0; p < T; ++p)
                for (int q = 0; q < T; ++q)
                    G[size_t(p * T + q)] += w * b[size_t(p)] * b[size_t(q)];
        }
    double worst = 0;
    for (int p = 0; p < T; ++p)
        for (int q = 0; q < T; ++q)
            worst = std::max(worst, std::fabs(G[size_t(p * T + q)] - (p == q ? 1.0 : 0.0)));
    CHECK(worst < 5e-3);
    // HshBasis (what the fitter uses) is that rule, plus RTIViewer's clamp θ ≤ π/2 − 0.04.
    std::vector<double> c(static_cast<size_t>(T));
    for (double th : {0.1, 0.7, 1.3, 1.5})
        for (double ph : {0.3, 2.0, 4.4}) {
            const Vec3 d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
            HshBasis(order, d, c.data());
            for (int l = 4; l <= order; ++l)
                for (int m = -l; m <= l; ++m)
                    CHECK(c[size_t(l * (l + 1) + m)] == Approx(HshTermGeneral(l, m, d)).margin(1e-9));
        }
    // Beyond the clamp, the basis is finite and equals its value at the clamp.
    HshBasis(order, Vec3(1, 0, -0.2), c.data());
    HshBasis(order, Vec3(std::sin(kPi / 2 - 0.04), 0, std::cos(kPi / 2 - 0.04)), b.data());
    for (int k = 0; k < T; ++k)
        CHECK(c[size_t(k)] == Approx(b[size_t(k)]).margin(1e-9));
}

TEST_CASE("Unregularised projection recovers known coefficients exactly", "[fit]") {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Vec3> dirs;
    for (int i = 0; i < 40; ++i)
        dirs.push_back(Normalize(Vec3(u(rng), u(rng), 1.2 + u(rng))));
    const int order = 2, T = HshTerms(order);
    std::vector<double> coef(static_cast<size_t>(T)), b(static_cast<size_t>(T));
    for (double& c : coef)
        c = u(rng);
    std::vector<float> samples(dirs.size());
    for (size_t i = 0; i < dirs.size(); ++i) {
        HshBasis(order, dirs[i], b.data());
        double v = 0;
        for (int k = 0; k < T; ++k)
            v += b[size_t(k)] * coef[size_t(k)];
        samples[i] = float(v);
    }
    std::vector<double> P = HshProjection(dirs, order, 0.0);
    for (int k = 0; k < T; ++k) {
        double c = 0;
        for (size_t i = 0; i < dirs.size(); ++i)
            c += P[size_t(k) * dirs.size() + i] * samples[i];
        CHECK(c == Approx(coef[size_t(k)]).margin(1e-5));
    }
    // Data the model fits exactly has (almost) zero leave-one-out error; λ > 0 adds bias.
    CHECK(HshLoocvRmse(dirs, order, 0.0, samples.data(), 1) < 1e-5);
    CHECK(HshLoocvRmse(dirs, order, 0.1, samples.data(), 1) > HshLoocvRmse(dirs, order, 0.0, samples.data(), 1));
}

TEST_CASE("Photometric stereo recovers normal and albedo, rejecting shadows and highlights", "[fit]") {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Vec3> dirs;
    for (int i = 0; i < 30; ++i)
        dirs.push_back(Normalize(Vec3(u(rng) * 0.8, u(rng) * 0.8, 1.0)));
    const Vec3 n = Normalize(Vec3(0.3, -0.2, 0.9));
    const float rho[3] = {0.6f, 0.4f, 0.2f};
    std::vector<float> rgb(dirs.size() * 3);
    for (size_t i = 0; i < dirs.size(); ++i)
        for (int c = 0; c < 3; ++c)
            rgb[i * 3 + c] = rho[c] * float(std::max(0.0, Dot(n, dirs[i])));
    // Corrupt: two specular spikes and two cast shadows.
    for (int c = 0; c < 3; ++c) {
        rgb[0 * 3 + c] += 3.0f;
        rgb[5 * 3 + c] += 2.0f;
        rgb[9 * 3 + c] = 0.0f;
        rgb[12 * 3 + c] = 0.0f;
    }
    LambertPixel p = PhotometricStereo(dirs, rgb.data());
    REQUIRE(p.ok);
    CHECK(AngleDeg(p.normal, n) < 0.5);
    for (int c = 0; c < 3; ++c)
        CHECK(p.albedo[c] == Approx(rho[c]).epsilon(0.01));
}

TEST_CASE("Photometric stereo on a shiny coloured pixel: a white lobe over many lights is left out", "[fit]") {
    // A glaze-like pixel under a monitor: 30 lights within 40 deg of the zenith, a broad white
    // Blinn-Phong lobe (exponent 60, 4x the diffuse at its peak) that lifts a third of them.
    // The luminance fit alone is pulled tens of degrees towards the mirror direction; the
    // specular-free chroma is exactly Lambertian.
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-0.64, 0.64);
    std::vector<Vec3> dirs;
    while (dirs.size() < 30) {
        const Vec3 d = Normalize(Vec3(u(rng), u(rng), 1.0));
        if (ZenithDeg(d) < 40.0)
            dirs.push_back(d);
    }
    const Vec3 n = Normalize(Vec3(-0.2, 0.05, 1.0)), view(0, 0, 1);
    const float rho[3] = {0.45f, 0.32f, 0.20f};
    std::vector<float> rgb(dirs.size() * 3);
    size_t lifted = 0;
    for (size_t i = 0; i < dirs.size(); ++i) {
        const double d = std::max(0.0, Dot(n, dirs[i]));
        const double spec = 4.0 * 0.32 * std::pow(std::max(0.0, Dot(n, Normalize(dirs[i] + view))), 60.0) * d;
        lifted += spec > 0.1 * 0.32 * d;
        for (int c = 0; c < 3; ++c)
            rgb[i * 3 + c] = float(rho[c] * d + spec);
    }
    REQUIRE(lifted > dirs.size() / 3);  // the lobe reaches a third of the lights
    LambertPixel p = PhotometricStereo(dirs, rgb.data());
    REQUIRE(p.ok);
    CHECK(AngleDeg(p.normal, n) < 1.0);
    // The albedo is an upper envelope's complement: no sample is free of the lobe, so it is
    // biased up, but by percent, not by the factor of the luminance fit.
    for (int c = 0; c < 3; ++c) {
        CHECK(p.albedo[c] > 0.99 * rho[c]);
        CHECK(p.albedo[c] < 1.15 * rho[c]);
    }
}

TEST_CASE("Photometric stereo eight pixels at a time agrees with the per-pixel fit", "[fit]") {
    // A dome's 41 lights to 80 deg; 1003 pixels (not a multiple of eight: the tail is per pixel)
    // tilted up to 60 deg, some dark and noisy (cloth), with cast shadows and highlights, and a
    // block of shiny coloured pixels that take the specular-free refit.
    std::mt19937 rng(29);
    std::uniform_real_distribution<double> u(0, 1);
    std::normal_distribution<double> g(0, 1);
    std::vector<Vec3> dirs;
    for (int i = 0; i < 41; ++i) {
        const double z = std::cos(80.0 * kPi / 180.0 * std::sqrt(u(rng))), a = 2 * kPi * u(rng);
        dirs.push_back(Vec3(std::sqrt(1 - z * z) * std::cos(a), std::sqrt(1 - z * z) * std::sin(a), z));
    }
    const size_t P = 1003, N = dirs.size();
    std::vector<float> rgb(P * N * 3);
    const Vec3 view(0, 0, 1);
    for (size_t p = 0; p < P; ++p) {
        const double t = 60.0 * kPi / 180.0 * std::sqrt(u(rng)), a = 2 * kPi * u(rng);
        const Vec3 n(std::sin(t) * std::cos(a), std::sin(t) * std::sin(a), std::cos(t));
        const bool dark = p % 3 == 0, shiny = p >= 900 && p < 940;
        const double rho[3] = {dark ? 0.011 : 0.2 + 0.6 * u(rng), dark ? 0.010 : 0.2 + 0.4 * u(rng),
                               dark ? 0.009 : 0.1 + 0.3 * u(rng)};
        for (size_t i = 0; i < N; ++i) {
            const double d = std::max(0.0, Dot(n, dirs[i]));
            double spec = shiny ? 1.2 * std::pow(std::max(0.0, Dot(n, Normalize(dirs[i] + view))), 60.0) * d : 0.0;
            if (!shiny && u(rng) < 0.03)
                spec = 2.0 * u(rng);  // a highlight
            const double shadow = u(rng) < 0.05 ? 0.1 : 1.0;  // a cast shadow
            for (int c = 0; c < 3; ++c)
                rgb[(p * N + i) * 3 + size_t(c)] = float((rho[c] * d + spec) * shadow + 0.002 * g(rng));
        }
    }
    std::vector<LambertPixel> one(P), batch(P);
    PsWorkspace ws;
    for (size_t p = 0; p < P; ++p)
        one[p] = PhotometricStereo(dirs, &rgb[p * N * 3], ws);
    PhotometricStereoBatch(dirs, rgb.data(), P, ws, batch.data());
    // Single against double precision: ~1e-5 deg; a sample on the edge of a robust selection may
    // fall the other way, which moves that pixel's normal more, so a few pixels may differ.
    size_t close = 0, same_ok = 0, shiny_exact = 0;
    for (size_t p = 0; p < P; ++p) {
        same_ok += one[p].ok == batch[p].ok;
        if (!one[p].ok || !batch[p].ok)
            continue;
        const bool near = AngleDeg(one[p].normal, batch[p].normal) < 0.01 &&
                          std::fabs(one[p].albedo[0] - batch[p].albedo[0]) <= 1e-4f * one[p].albedo[0] + 1e-7f &&
                          std::fabs(one[p].sigma_deg - batch[p].sigma_deg) <= 1e-3f * one[p].sigma_deg + 1e-5f;
        close += near;
        if (p >= 900 && p < 940)
            shiny_exact += one[p].normal.x == batch[p].normal.x && one[p].albedo[1] == batch[p].albedo[1];
    }
    CHECK(same_ok == P);
    CHECK(double(close) >= 0.995 * double(P));
    // The refit's pixels (18 of the 40 shiny ones pass its gate here) are PhotometricStereo's own, the
    // same bits; a batch that did not hand them over would match none.
    CHECK(shiny_exact >= 10);
    CHECK(std::fabs(Length(batch[1].normal) - 1.0) < 1e-12);
}

TEST_CASE("The sampled region is the spherical hull of the lights; distances are angles", "[blend]") {
    // Lights on a ring at 40° zenith (8 azimuths) plus the zenith: the hull is the ring's
    // octagon, whose edge midpoints lie at atan(tan 40° · cos 22.5°) = 37.76° zenith.
    std::vector<Vec3> dirs{Vec3(0, 0, 1)};
    const double t = 40.0 * kPi / 180;
    for (int a = 0; a < 8; ++a) {
        const double p = a * kPi / 4;
        dirs.push_back(Vec3(std::sin(t) * std::cos(p), std::sin(t) * std::sin(p), std::cos(t)));
    }
    const std::vector<Vec3> hull = SphericalHull(dirs);
    CHECK(hull.size() == 8);  // the zenith is interior
    auto at = [](double zen, double az) {
        const double z = zen * kPi / 180, p = az * kPi / 180;
        return Vec3(std::sin(z) * std::cos(p), std::sin(z) * std::sin(p), std::cos(z));
    };
    CHECK(HullDistanceDeg(hull, Vec3(0, 0, 1)) == 0.0);
    CHECK(HullDistanceDeg(hull, at(39.9, 0)) == 0.0);
    // Beyond a vertex the nearest point is the vertex: exactly the zenith difference.
    CHECK(HullDistanceDeg(hull, at(60, 0)) == Approx(20.0).margin(1e-9));
    // Beyond an edge midpoint: the distance to the great circle through the edge.
    const double mid = std::atan(std::tan(t) * std::cos(kPi / 8)) * 180 / kPi;
    CHECK(HullDistanceDeg(hull, at(70, 22.5)) == Approx(70 - mid).margin(1e-6));
    CHECK(HullDistanceDeg(hull, at(mid - 0.01, 22.5)) == 0.0);
    // Distances are continuous across the boundary and grow monotonically outwards.
    double prev = -1;
    for (double z = 30; z <= 89; z += 0.5) {
        const double d = HullDistanceDeg(hull, at(z, 10));
        CHECK(d >= prev);
        prev = d;
    }
    // One-sided lights (a monitor off to the right): the opposite side at the same zenith
    // is far outside, although a zenith cone would call it sampled.
    std::vector<Vec3> side{at(20, -20), at(20, 20), at(40, -15), at(40, 15)};
    const std::vector<Vec3> sh = SphericalHull(side);
    CHECK(sh.size() == 4);
    CHECK(HullDistanceDeg(sh, at(30, 0)) == 0.0);
    CHECK(HullDistanceDeg(sh, at(30, 180)) > 45.0);
    // Degenerate sets: no direction, a point, directions spread over more than a hemisphere.
    CHECK(SphericalHull({}).empty());
    CHECK(HullDistanceDeg(SphericalHull({Vec3(0, 0, 1)}), at(10, 0)) == Approx(10.0).margin(1e-9));
    CHECK(SphericalHull({Vec3(1, 0, 0.01), Vec3(-1, 0, 0.01), Vec3(0, 1, 0.01), Vec3(0, -1, 0.01), Vec3(0, 0, 1)}).empty());
}
