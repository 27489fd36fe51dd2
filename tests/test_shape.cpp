// SPDX-License-Identifier: MIT
// Shape from the normals: the integrators against closed forms, the mask, the plane, the mesh.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <string>

#include "screenlit/error.h"
#include "screenlit/shape.h"
#include "screenlit/simulator.h"
#include "screenlit/vec3.h"
#include "test_util.h"

using namespace screenlit;

namespace {

// The normal field of a height function z(x, row) in pixels: n ∝ (−∂z/∂x, +∂z/∂row, 1) (y up).
NormalField FieldOf(int W, int H, const std::function<void(double, double, double&, double&)>& slopes) {
    NormalField f;
    f.width = W;
    f.height = H;
    const size_t n = size_t(W) * H;
    f.n.resize(3 * n);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            double zx, zr;
            slopes(x, y, zx, zr);
            const Vec3 v = Normalize(Vec3(-zx, zr, 1.0));
            const size_t i = size_t(y) * W + x;
            f.n[i] = float(v.x);
            f.n[n + i] = float(v.y);
            f.n[2 * n + i] = float(v.z);
        }
    return f;
}

double RmsAfterMean(const std::vector<float>& a, const std::vector<double>& b) {
    double ma = 0, mb = 0;
    for (size_t i = 0; i < a.size(); ++i) {
        ma += a[i];
        mb += b[i];
    }
    ma /= double(a.size());
    mb /= double(a.size());
    double s = 0;
    for (size_t i = 0; i < a.size(); ++i)
        s += std::pow((a[i] - ma) - (b[i] - mb), 2);
    return std::sqrt(s / double(a.size()));
}

}  // namespace

TEST_CASE("shape: Poisson integrates a smooth field to its height", "[shape]") {
    // z = A·sin(2πx/W)·cos(πr/H) + B·(x/W)²: integrable, smooth. The edge target is the mean of
    // two point slopes (the trapezoid rule), whose error per edge is |z'''|/12 ≤ A(2π/W)³/12
    // ≈ 5e-6 px here: the heights must agree to well under 1e-3 px.
    const int W = 96, H = 64;
    const double A = 6.0, B = 10.0, kx = 2 * kPi / W, ky = kPi / H;
    std::vector<double> truth;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            truth.push_back(A * std::sin(kx * x) * std::cos(ky * y) + B * (double(x) / W) * (double(x) / W));
    NormalField f = FieldOf(W, H, [&](double x, double y, double& zx, double& zr) {
        zx = A * kx * std::cos(kx * x) * std::cos(ky * y) + 2 * B * x / (double(W) * W);
        zr = -A * ky * std::sin(kx * x) * std::sin(ky * y);
    });
    ShapeReport rep;
    const std::vector<float> z = IntegrateNormals(f, ShapeOptions{}, &rep);
    CHECK(RmsAfterMean(z, truth) < 2e-3);
    CHECK(rep.capped_fraction == 0.0);
    // The robust method keeps a smooth surface as it is (nothing to tear).
    ShapeOptions ro;
    ro.method = ShapeMethod::Robust;
    const std::vector<float> zr = IntegrateNormals(f, ro, &rep);
    CHECK(RmsAfterMean(zr, truth) < 2e-3);
    CHECK(rep.torn_fraction < 1e-3);
}

TEST_CASE("shape: a crack tears with the robust method and smears with Poisson", "[shape]") {
    // The simulator's step in pixels: right of x = W/2 the surface is lifted by D·cos²(π(r−r0)/L)
    // for |r − r0| < L/2, a sheer wall at the crack; the normals on both sides say nothing of it.
    const int W = 128, H = 96;
    const double D = 8.0, L = 0.7 * H, r0 = H / 2.0, xc = W / 2.0;
    std::vector<double> truth;
    auto lifted = [&](double x, double y) { return x >= xc && std::fabs(y - r0) < 0.5 * L; };
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const double c = std::cos(kPi * (y - r0) / L);
            truth.push_back(lifted(x, y) ? D * c * c : 0.0);
        }
    NormalField f = FieldOf(W, H, [&](double x, double y, double& zx, double& zr) {
        zx = 0.0;
        zr = lifted(x, y) ? -D * std::sin(2 * kPi * (y - r0) / L) * kPi / L : 0.0;
    });
    auto jump = [&](const std::vector<float>& z) {  // at the crack's middle, 3 to 10 px either side
        double in = 0, out = 0;
        for (int dx = 3; dx <= 10; ++dx) {
            in += z[size_t(r0) * W + size_t(xc) + dx];
            out += z[size_t(r0) * W + size_t(xc) - 1 - dx];
        }
        return (in - out) / 8.0;
    };
    const std::vector<float> zp = IntegrateNormals(f, ShapeOptions{});
    ShapeOptions ro;
    ro.method = ShapeMethod::Robust;
    ShapeReport rep;
    const std::vector<float> zr = IntegrateNormals(f, ro, &rep);
    INFO("Poisson jump " << jump(zp) << ", robust " << jump(zr) << " of " << D);
    // Least squares spreads the contradiction: well under the true step.
    CHECK(jump(zp) < 0.75 * D);
    // The robust method recovers it (exact normals: within 1 %), and the surface everywhere.
    CHECK(jump(zr) == Approx(D).epsilon(0.01));
    CHECK(RmsAfterMean(zr, truth) < 0.01 * D);
    CHECK(rep.torn_fraction > 0.0);
}

TEST_CASE("shape: NaN, back-facing and grazing normals carry no weight, and none usable is an error", "[shape]") {
    const int W = 64, H = 48;
    NormalField f = FieldOf(W, H, [&](double x, double, double& zx, double& zr) {
        zx = 0.05;
        zr = 0.0;
        (void)x;
    });
    const size_t n = size_t(W) * H;
    // Every 7th pixel NaN, every 11th back-facing: the plane z = 0.05·x must survive.
    for (size_t i = 0; i < n; i += 7)
        f.n[i] = std::numeric_limits<float>::quiet_NaN();
    for (size_t i = 3; i < n; i += 11)
        f.n[2 * n + i] = -0.5f;
    std::vector<double> truth;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            truth.push_back(0.05 * x);
    ShapeOptions ro;
    ro.method = ShapeMethod::Robust;
    ShapeReport rep;
    const std::vector<float> z = IntegrateNormals(f, ro, &rep);
    CHECK(rep.capped_fraction > 0.2);
    CHECK(RmsAfterMean(z, truth) < 0.05);
    for (float& v : f.n)
        v = std::numeric_limits<float>::quiet_NaN();
    CHECK_THROWS_WITH(IntegrateNormals(f, ShapeOptions{}), Catch::Contains("no usable normal"));
    NormalField bad;
    bad.width = 4;
    bad.height = 4;
    bad.n.resize(5);
    CHECK_THROWS_AS(IntegrateNormals(bad, ShapeOptions{}), Error);
    CHECK_THROWS_WITH(ParseShapeMethod("fft"), Catch::Contains("unknown shape method"));
}

TEST_CASE("shape: the auto mask finds the simulated relief and nothing on a uniform slab", "[shape]") {
    CameraSpec cam;
    cam.width_px = 128;
    cam.height_px = 96;
    cam.field_width_mm = 80;
    const Scene sc(SceneKind::Relief, cam);
    const int W = sc.Width(), H = sc.Height();
    const size_t n = size_t(W) * H;
    NormalField f;
    f.width = W;
    f.height = H;
    f.n.resize(3 * n);
    std::vector<float> albedo(3 * n), z(n);
    const double px = cam.field_width_mm / W;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            const Vec3 nn = sc.Normal(x, y);
            f.n[i] = float(nn.x);
            f.n[n + i] = float(nn.y);
            f.n[2 * n + i] = float(nn.z);
            for (int c = 0; c < 3; ++c)
                albedo[c * n + i] = sc.Albedo(x, y)[c];
            z[i] = float(sc.HeightMm(x, y) / px);
        }
    std::string note;
    const std::vector<uint8_t> m = AutoMask(f, albedo, z, &note);
    REQUIRE(m.size() == n);
    size_t both = 0, either = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const bool a = m[size_t(y) * W + x] != 0, b = sc.OnObject(x, y);
            both += a && b;
            either += a || b;
        }
    INFO(note);
    CHECK(double(both) / double(either) > 0.95);  // intersection over union
    // A uniform slab: no object, said so.
    std::fill(albedo.begin(), albedo.end(), 0.4f);
    std::fill(z.begin(), z.end(), 0.0f);
    CHECK(AutoMask(f, albedo, z, &note).empty());
    CHECK(note.find("no object") != std::string::npos);
}

TEST_CASE("shape: levelling removes a plane, and the mesh keeps to its budget and its mask", "[shape]") {
    const int W = 40, H = 30;
    std::vector<float> z(size_t(W) * H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            z[size_t(y) * W + x] = float(3.0 + 0.2 * x - 0.1 * y + (x > 20 && y > 10 ? 5.0 : 0.0));
    std::vector<uint8_t> table(z.size(), 0);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            table[size_t(y) * W + x] = !(x > 20 && y > 10);
    SubtractPlane(z, W, H, table);
    CHECK(std::fabs(z[0]) < 1e-4);
    CHECK(std::fabs(z[size_t(29) * W + 39] - 5.0f) < 1e-4);

    test::ScratchDir dir;
    std::vector<float> albedo(3 * z.size(), 0.5f);
    std::vector<uint8_t> mask(z.size(), 1);
    for (int x = 0; x < W; ++x)
        mask[x] = 0;  // the top row out
    const std::string ply = dir / "m.ply";
    const size_t tris = WriteHeightMesh(ply, z, W, H, 0.25, albedo, mask, 500, false);
    CHECK(tris <= 500);
    CHECK(tris > 100);
    std::ifstream in(ply, std::ios::binary);
    std::string line, header;
    size_t nv = 0, nf = 0;
    while (std::getline(in, line) && line != "end_header") {
        std::sscanf(line.c_str(), "element vertex %zu", &nv);
        std::sscanf(line.c_str(), "element face %zu", &nf);
    }
    CHECK(nf == tris);
    CHECK(nv > 0);
    CHECK(std::filesystem::file_size(ply) == size_t(in.tellg()) + nv * 15 + nf * 13);
    CHECK_THROWS_WITH(WriteHeightMesh(ply, z, W, H, 0.25, albedo, mask, 500, false), Catch::Contains("exists"));
    const std::string obj = dir / "m.obj";
    CHECK(WriteHeightMesh(obj, z, W, H, 0.25, albedo, {}, 100000, false) == size_t(2 * (W - 1) * (H - 1)));
    CHECK(std::filesystem::exists(dir / "m.mtl"));
    CHECK(std::filesystem::exists(dir / "m_albedo.png"));
    std::vector<uint8_t> none(z.size(), 0);
    CHECK_THROWS_WITH(WriteHeightMesh(dir / "e.ply", z, W, H, 1.0, albedo, none, 100, false),
                      Catch::Contains("no triangle"));
}
