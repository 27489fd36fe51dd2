// SPDX-License-Identifier: MIT
// The exact vector irradiance of a patch against closed forms, brute-force quadrature
// and numbers checked by brute-force quadrature (200² to 400² cells, agreeing to 1e-6).
#include <catch2/catch.hpp>

#include "screenlit/patch_light.h"

using namespace screenlit;

namespace {

Quad Rect(double x1, double x2, double y1, double y2, double h) {
    // As a monitor facing −z shows it: TL, TR, BR, BL with screen-right = −x.
    return {Vec3(x2, y2, h), Vec3(x1, y2, h), Vec3(x1, y1, h), Vec3(x2, y1, h)};
}

// A patch of size a×a centred at `c` on a plane tilted by `tilt` about the y axis.
Quad TiltedSquare(Vec3 c, double a, double tilt_deg) {
    const double t = tilt_deg * kPi / 180.0;
    const Vec3 u(std::cos(t), 0, -std::sin(t)), v(0, 1, 0);
    return {c - u * (a / 2) + v * (a / 2), c + u * (a / 2) + v * (a / 2), c + u * (a / 2) - v * (a / 2),
            c - u * (a / 2) - v * (a / 2)};
}

// Midpoint rule over an n×n grid: the definition of S, nothing clever.
Vec3 BruteForce(const Quad& q, Vec3 o, int n) {
    const Vec3 e1 = q[1] - q[0], e2 = q[3] - q[0];
    const double dA = Length(Cross(e1, e2)) / (double(n) * n);
    const Vec3 nm = QuadNormalTowards(q, o);
    Vec3 s;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            Vec3 p = q[0] + e1 * ((i + 0.5) / n) + e2 * ((j + 0.5) / n);
            Vec3 r = p - o;
            double d2 = Dot(r, r);
            Vec3 om = r / std::sqrt(d2);
            s += om * (-Dot(nm, om) * dA / d2);
        }
    return s;
}

double RelErr(double a, double b) { return (a - b) / b; }

}  // namespace

TEST_CASE("Lambert's polygon formula equals the parallel-rectangle closed form", "[patch]") {
    const double cases[][5] = {{75, 125, 25, 75, 300}, {-50, 250, -100, 100, 300}, {-200, -20, 40, 300, 150}};
    for (const auto& c : cases) {
        Vec3 a = QuadVectorIrradiance(Rect(c[0], c[1], c[2], c[3], c[4]), Vec3());
        Vec3 b = ParallelRectangleVectorIrradiance(c[0], c[1], c[2], c[3], c[4]);
        CHECK(Length(a - b) < 1e-9 * Length(b) + 1e-12);
    }
}

TEST_CASE("Exact directions checked by brute-force quadrature", "[patch]") {
    // 5×5 cm patch centred at (10, 5, 30) cm.
    Vec3 s1 = Normalize(QuadVectorIrradiance(Rect(75, 125, 25, 75, 300), Vec3()));
    CHECK(s1.x == Approx(0.31013).margin(2e-5));
    CHECK(s1.y == Approx(0.15506).margin(2e-5));
    CHECK(s1.z == Approx(0.93796).margin(2e-5));
    // 30×20 cm (half a monitor) centred at (10, 0, 30) cm.
    Vec3 s2 = Normalize(QuadVectorIrradiance(Rect(-50, 250, -100, 100, 300), Vec3()));
    CHECK(s2.x == Approx(0.24695).margin(2e-5));
    CHECK(std::fabs(s2.y) < 1e-9);
    CHECK(s2.z == Approx(0.96903).margin(2e-5));
    // 10×10 cm on a monitor tilted 30°, centred at (15, 0, 25) cm.
    Vec3 s3 = Normalize(QuadVectorIrradiance(TiltedSquare(Vec3(150, 0, 250), 100, 30), Vec3()));
    CHECK(s3.x == Approx(0.51395).margin(2e-5));
    CHECK(s3.z == Approx(0.85782).margin(2e-5));
}

TEST_CASE("Exact formula agrees with brute-force quadrature, tilted and near", "[patch]") {
    const Quad quads[] = {TiltedSquare(Vec3(150, 0, 250), 100, 30), TiltedSquare(Vec3(-60, 40, 90), 120, -40),
                          Rect(-30, 30, -30, 30, 20)};
    for (const Quad& q : quads) {
        Vec3 exact = QuadVectorIrradiance(q, Vec3());
        Vec3 brute = BruteForce(q, Vec3(), 400);
        CHECK(AngleDeg(exact, brute) < 1e-3);
        CHECK(std::fabs(RelErr(Length(brute), Length(exact))) < 1e-4);
        Vec3 gl = QuadratureVectorIrradiance(q, Vec3(), 1.0, 0.0, 24);
        CHECK(Length(gl - exact) < 1e-6 * Length(exact));
    }
}

TEST_CASE("Clark's approximation errors match the published numbers", "[patch]") {
    struct Case { Quad q; double dir_deg, int_pct; };
    const Case cases[] = {{Rect(75, 125, 25, 75, 300), 0.15, 0.62},
                          {Rect(-50, 250, -100, 100, 300), 4.1, 16.4},
                          {TiltedSquare(Vec3(150, 0, 250), 100, 30), 0.04, 3.9}};
    for (const Case& c : cases) {
        Vec3 exact = QuadVectorIrradiance(c.q, Vec3());
        Vec3 clark = ClarkVectorIrradiance(c.q, Vec3(), 1.0);
        CHECK(AngleDeg(exact, clark) == Approx(c.dir_deg).margin(0.01 + 0.03 * c.dir_deg));
        CHECK(100.0 * RelErr(Length(clark), Length(exact)) == Approx(c.int_pct).margin(0.1));
    }
}

TEST_CASE("Clark's error grows as (a/d)^2", "[patch]") {
    // Halving the patch size quarters the intensity error.
    auto err = [](double a) {
        Quad q = Rect(100 - a / 2, 100 + a / 2, 50 - a / 2, 50 + a / 2, 300);
        return RelErr(Length(ClarkVectorIrradiance(q, Vec3(), 1.0)), Length(QuadVectorIrradiance(q, Vec3())));
    };
    const double e1 = err(80), e2 = err(40), e3 = err(20);
    CHECK(e1 / e2 == Approx(4.0).epsilon(0.05));
    CHECK(e2 / e3 == Approx(4.0).epsilon(0.02));
}

TEST_CASE("A cos^2 emitter profile changes the tilted case by 0.03 deg and -1.9 %", "[patch]") {
    Quad q = TiltedSquare(Vec3(150, 0, 250), 100, 30);
    Vec3 lamb = QuadVectorIrradiance(q, Vec3());
    Vec3 cos2 = QuadratureVectorIrradiance(q, Vec3(), 1.0, 2.0, 16);
    // cos² relative to the centre's cos²: compare shapes at equal on-axis radiance.
    Vec3 om = Normalize(QuadCentroid(q));
    double cos_c = -Dot(QuadNormalTowards(q, Vec3()), om);
    Vec3 cos2n = cos2 / (cos_c * cos_c);
    CHECK(AngleDeg(lamb, cos2n) == Approx(0.03).margin(0.015));
    CHECK(100.0 * RelErr(Length(cos2n), Length(lamb)) == Approx(-1.9).margin(0.2));
}

TEST_CASE("Vertex order does not matter and S points at the patch", "[patch]") {
    Quad q = TiltedSquare(Vec3(-60, 40, 90), 120, -40);
    Quad r = {q[3], q[2], q[1], q[0]};
    Vec3 a = QuadVectorIrradiance(q, Vec3()), b = QuadVectorIrradiance(r, Vec3());
    CHECK(Length(a - b) < 1e-12);
    CHECK(Dot(a, QuadCentroid(q)) > 0);
}

TEST_CASE("An infinite emitting plane gives irradiance pi*L along its normal", "[patch]") {
    const double big = 1e7;
    Vec3 s = QuadVectorIrradiance(Rect(-big, big, -big, big, 1.0), Vec3(), 2.0);
    CHECK(s.z == Approx(kPi * 2.0).epsilon(1e-5));
    CHECK(std::fabs(s.x) < 1e-6);
    CHECK(std::fabs(s.y) < 1e-6);
}

TEST_CASE("Gauss-Legendre rule integrates polynomials exactly", "[patch]") {
    std::vector<double> t, w;
    GaussLegendre01(6, t, w);
    for (int k = 0; k <= 11; ++k) {  // exact to degree 2n-1
        double sum = 0;
        for (int i = 0; i < 6; ++i)
            sum += w[i] * std::pow(t[i], k);
        CHECK(sum == Approx(1.0 / (k + 1)).epsilon(1e-12));
    }
}
