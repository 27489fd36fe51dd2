// SPDX-License-Identifier: MIT
#include "screenlit/simulator.h"

#include "parallel.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "screenlit/error.h"

namespace screenlit {

SceneKind ParseSceneKind(const std::string& name) {
    if (name == "sphere") return SceneKind::Sphere;
    if (name == "relief") return SceneKind::Relief;
    if (name == "stone") return SceneKind::Stone;
    if (name == "step") return SceneKind::Step;
    if (name == "ball") return SceneKind::Ball;
    if (name == "fossil") return SceneKind::Fossil;
    if (name == "coin") return SceneKind::Coin;
    throw Error("unknown scene '" + name + "' (known: sphere, relief, stone, step, ball, fossil, coin)");
}

MaterialKind ParseMaterialKind(const std::string& name) {
    if (name == "matte") return MaterialKind::Matte;
    if (name == "glossy") return MaterialKind::Glossy;
    throw Error("unknown material '" + name + "' (known: matte, glossy)");
}

SimulateOptions DslrJpegCamera() {
    SimulateOptions o;
    o.noise_sigma = 0.0008;
    o.shot_noise = 2e-5;
    o.black_level = 0.001;
    o.flare = 0.02;
    o.vignetting = 0.25;
    return o;
}

// ---------------------------------------------------------------------------------
// Scenes: analytic height fields h(x, y) in mm with their gradients.

namespace {

struct HeightSample {
    double h, hx, hy;  // height and ∂h/∂x, ∂h/∂y
    float albedo[3];
    bool object;       // false on the table
    float spec[4] = {-1, -1, -1, -1};  // the object's own lobe (ks R, G, B, exponent); -1: the material's
};

// A hemisphere of radius R standing on a table; its apex is the object point (the
// origin), so the table is the plane z = −R.
HeightSample SphereAt(double x, double y, double R) {
    HeightSample s{};
    const double r2 = x * x + y * y;
    s.h = -R;
    if (r2 < R * R) {
        const double z = std::sqrt(R * R - r2);
        s.h = z - R;
        s.object = true;
        // Guard the rim, where the gradient diverges: cap the slope (the pixel is then
        // a near-vertical wall, which is what a camera sees there).
        const double hh = std::max(z, 1e-3 * R);
        s.hx = -x / hh;
        s.hy = -y / hh;
        const double phi = std::atan2(y, x);
        s.albedo[0] = 0.72f;
        s.albedo[1] = float(0.50 + 0.10 * std::sin(3.0 * phi));
        s.albedo[2] = float(0.30 + 0.12 * z / R);
    } else {
        s.albedo[0] = s.albedo[1] = s.albedo[2] = 0.25f;
    }
    return s;
}

HeightSample ReliefAt(double x, double y, double Rc) {
    HeightSample s{};
    const double r = std::sqrt(x * x + y * y);
    const double rs = std::max(r, 1e-9);
    double dh_dr = 0.0;
    // Coin body: a 1.5 mm disc with a smooth (logistic) edge.
    {
        const double A = 1.5, w = 0.04 * Rc;
        const double t = (Rc - r) / w, sg = 1.0 / (1.0 + std::exp(-t));
        s.h += A * sg;
        dh_dr += -A * sg * (1.0 - sg) / w;
    }
    // Raised rim.
    {
        const double A = 1.0, r0 = 0.9 * Rc, w = 0.035 * Rc;
        const double g = A * std::exp(-std::pow((r - r0) / w, 2));
        s.h += g;
        dh_dr += g * (-2.0 * (r - r0) / (w * w));
    }
    s.hx += dh_dr * x / rs;
    s.hy += dh_dr * y / rs;
    // A ring of beads: A·g(r)·c(θ) with c = ½(1 + cos 16θ).
    {
        const double A = 0.6, r0 = 0.74 * Rc, w = 0.03 * Rc;
        const double g = std::exp(-std::pow((r - r0) / w, 2)), gp = g * (-2.0 * (r - r0) / (w * w));
        const double th = std::atan2(y, x), c = 0.5 * (1.0 + std::cos(16 * th)), cp = -8.0 * std::sin(16 * th);
        s.h += A * g * c;
        s.hx += A * (gp * c * x / rs + g * cp * (-y / (rs * rs)));
        s.hy += A * (gp * c * y / rs + g * cp * (x / (rs * rs)));
    }
    // A "portrait" of Gaussian bumps (centre and size relative to Rc, height in mm).
    static const double bumps[][4] = {{0.0, 0.12, 2.6, 0.22},  {-0.22, -0.26, 1.6, 0.10},
                                      {0.22, -0.26, 1.6, 0.10}, {0.0, -0.48, 1.2, 0.07},
                                      {-0.3, 0.35, 0.9, 0.06},  {0.3, 0.35, 0.9, 0.06}};
    for (const auto& b : bumps) {
        const double cx = b[0] * Rc, cy = b[1] * Rc, sg = b[3] * Rc;
        const double dx = x - cx, dy = y - cy;
        const double g = b[2] * std::exp(-(dx * dx + dy * dy) / (2 * sg * sg));
        s.h += g;
        s.hx += -g * dx / (sg * sg);
        s.hy += -g * dy / (sg * sg);
    }
    if (r < Rc) {
        s.object = true;
        const double k = 0.78 + 0.22 * std::min(1.0, std::max(0.0, (s.h - 1.4) / 2.0));
        s.albedo[0] = float(0.52 * k);
        s.albedo[1] = float(0.37 * k);
        s.albedo[2] = float(0.23 * k);
    } else {
        s.albedo[0] = 0.16f;
        s.albedo[1] = 0.19f;
        s.albedo[2] = 0.24f;
    }
    return s;
}

// A rough stone slab filling the frame, carved with grooves: five octaves of ridged waves
// (fixed pseudo-random directions and phases; 2 to 32 cycles over the frame, amplitude × 0.55
// an octave from 0.7 mm; slopes mostly under 20°, up to ~45°) and five straight grooves 1.2 mm deep, so that grazing light leaves cast
// shadows in the grooves and behind the ridges; a mottled grey-brown albedo. `S` is the frame's
// smaller side in mm.
HeightSample StoneAt(double x, double y, double S) {
    HeightSample s{};
    s.object = true;
    static const double waves[6][3] = {{0.35, 1.1, 0.3}, {1.9, 2.3, 1.7}, {2.8, 0.4, 4.1},
                                       {0.9, 5.2, 2.2}, {4.4, 3.1, 0.8}, {5.6, 1.6, 5.0}};
    for (int k = 0; k < 5; ++k) {
        const double th = waves[k][0], ph = waves[k][1];
        const double f = 2.0 * kPi * (2.0 * std::pow(2.0, k)) / S * (0.8 + 0.1 * waves[k][2]);
        const double a = 0.7 * std::pow(0.55, k);  // mm
        const double u = f * (x * std::cos(th) + y * std::sin(th)) + ph;
        // A ridged wave: a·(1 − |sin u|)-like but smooth: a·(1 − sin²u)^1.5 has a cusp-free crest.
        const double sn = std::sin(u), cs = std::cos(u), c2 = 1.0 - sn * sn;
        s.h += a * std::pow(c2, 1.5);
        const double du = a * 1.5 * std::sqrt(c2) * (-2.0 * sn * cs) * f;
        s.hx += du * std::cos(th);
        s.hy += du * std::sin(th);
    }
    static const double grooves[5][4] = {{-0.38, -0.25, 0.30, -0.22}, {-0.35, 0.02, 0.34, 0.05},
                                         {-0.30, 0.28, 0.22, 0.30},  {-0.10, -0.40, -0.04, 0.40},
                                         {0.18, -0.36, 0.26, 0.38}};
    const double D = 1.2, w = 0.018 * S;
    for (const auto& g : grooves) {
        const double ax = g[0] * S, ay = g[1] * S, bx = g[2] * S, by = g[3] * S;
        const double ex = bx - ax, ey = by - ay, len2 = ex * ex + ey * ey;
        const double t = std::clamp(((x - ax) * ex + (y - ay) * ey) / len2, 0.0, 1.0);
        const double dx = x - (ax + t * ex), dy = y - (ay + t * ey);
        const double e = -D * std::exp(-(dx * dx + dy * dy) / (w * w));
        s.h += e;
        s.hx += e * (-2.0 * dx / (w * w));
        s.hy += e * (-2.0 * dy / (w * w));
    }
    const double m = 0.5 + 0.5 * std::sin(7.3 * x / S + 2.1 * std::sin(5.1 * y / S)) * std::cos(4.7 * y / S);
    const float k = float(0.80 + 0.25 * m);
    s.albedo[0] = 0.50f * k;
    s.albedo[1] = 0.45f * k;
    s.albedo[2] = 0.38f * k;
    return s;
}

// A step: a slab split by a straight crack (x = 0, |y| < L/2) whose right side is lifted by up
// to 2.5 mm at the crack's middle, tapering to nothing at its ends (a cos² profile along it),
// over a dark table; the crack is a sheer wall, which an overhead camera does not see: the
// normals on either side say nothing of it. Around the crack's ends the surface is whole, so
// the step's height is known from the lifted side's slopes along the crack; only an
// integration that lets the surface tear along the crack recovers it (least squares spreads
// the crack's contradiction over the slab). Two low bumps keep the slab from being a plane.
HeightSample StepAt(double x, double y, double S) {
    HeightSample s{};
    const double D = 2.5, L = 0.7 * S;
    if (x > 0.0 && std::fabs(y) < 0.5 * L) {
        const double c = std::cos(kPi * y / L);
        s.h = D * c * c;
        s.hy = -D * 2.0 * c * std::sin(kPi * y / L) * kPi / L;
    }
    static const double bumps[][4] = {{-0.25, 0.1, 0.4, 0.08}, {0.22, -0.2, 0.4, 0.06}};
    for (const auto& b : bumps) {
        const double dx = x - b[0] * S, dy = y - b[1] * S, sg = b[3] * S;
        const double g = b[2] * std::exp(-(dx * dx + dy * dy) / (2 * sg * sg));
        s.h += g;
        s.hx += -g * dx / (sg * sg);
        s.hy += -g * dy / (sg * sg);
    }
    s.object = true;
    const double m = 0.5 + 0.5 * std::sin(5.3 * x / S + 1.7 * std::sin(4.1 * y / S));
    s.albedo[0] = float(0.46 + 0.06 * m);
    s.albedo[1] = float(0.42 + 0.05 * m);
    s.albedo[2] = float(0.36 + 0.04 * m);
    return s;
}

// ---- the cloth of real RTI photographs ----------------------------------------------------------
// Black felt (docs/simulator.md, "Cloth"): albedo ~0.014 with a fibre texture, a random normal per
// pixel (fibres, not a surface: the cloth's height is the plane), and a factor per pixel and light
// that no Lambertian model explains (fibres shadowing and lighting one another). Everything is a
// function of the pixel's integer position: the same cloth at every light and thread count.

uint64_t Mix(uint64_t v) {  // splitmix64's finaliser
    v += 0x9E3779B97F4A7C15ull;
    v = (v ^ (v >> 30)) * 0xBF58476D1CE4E5B9ull;
    v = (v ^ (v >> 27)) * 0x94D049BB133111EBull;
    return v ^ (v >> 31);
}

// A uniform number in [−1, 1) from a lattice point and a stream.
double Hash(int64_t x, int64_t y, uint64_t stream) {
    const uint64_t h = Mix(uint64_t(x) * 0x100000001B3ull ^ Mix(uint64_t(y) ^ (stream << 40)));
    return double(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

// Smooth value noise in [−1, 1] at scale `s` pixels (bilinear over a lattice, smoothstep weights).
double ValueNoise(double x, double y, double s, uint64_t stream) {
    const double fx = x / s, fy = y / s;
    const int64_t x0 = int64_t(std::floor(fx)), y0 = int64_t(std::floor(fy));
    auto sm = [](double t) { return t * t * (3.0 - 2.0 * t); };
    const double ax = sm(fx - double(x0)), ay = sm(fy - double(y0));
    return (1 - ay) * ((1 - ax) * Hash(x0, y0, stream) + ax * Hash(x0 + 1, y0, stream)) +
           ay * ((1 - ax) * Hash(x0, y0 + 1, stream) + ax * Hash(x0 + 1, y0 + 1, stream));
}

// The cloth at pixel (x, y) of mean albedo `albedo`: a faint weave plus fibre mottling (±25 %),
// and the fibres' normal (slopes of about 0.35 rms, correlated over 1.5 px).
void ClothAt(int x, int y, double albedo, HeightSample& s) {
    const double weave = 0.08 * std::sin(2.1 * x) * std::sin(1.9 * y);
    const double mottle = 0.17 * ValueNoise(x, y, 2.0, 11) + 0.08 * ValueNoise(x, y, 9.0, 12);
    const double k = albedo * (1.0 + weave + mottle);
    s.albedo[0] = float(0.93 * k);
    s.albedo[1] = float(0.97 * k);
    s.albedo[2] = float(1.10 * k);
    s.hx += 0.45 * ValueNoise(x, y, 1.5, 13);
    s.hy += 0.45 * ValueNoise(x, y, 1.5, 14);
}

// The fibres' factor for light direction l at pixel (x, y): exp of three random waves over the
// sphere of directions (a period of ~1 rad), 0.3 in log units overall.
double FibreFactor(int x, int y, Vec3 l) {
    double g = 0.0;
    for (int k = 0; k < 3; ++k) {
        const uint64_t st = 20 + uint64_t(k) * 4;
        Vec3 d(Hash(x, y, st), Hash(x, y, st + 1), Hash(x, y, st + 2));
        const double len = Length(d);
        d = len > 1e-6 ? d / len : Vec3(0, 0, 1);
        g += std::cos(6.0 * Dot(d, l) + kPi * Hash(x, y, st + 3));
    }
    return std::exp(0.3 * g / std::sqrt(1.5));
}

// A whole ball of radius R resting on the cloth: its top is the object point (the origin), its
// silhouette (the equator) is R above the cloth, so the cloth is the plane z = −2R and the rim a
// sheer wall of height R that no overhead normal sees.
HeightSample BallAt(double x, double y, double R) {
    HeightSample s{};
    const double r2 = x * x + y * y;
    s.h = -2.0 * R;
    if (r2 < R * R) {
        const double z = std::sqrt(R * R - r2);
        s.h = z - R;
        s.object = true;
        const double hh = std::max(z, 1e-3 * R);
        s.hx = -x / hh;
        s.hy = -y / hh;
        const double phi = std::atan2(y, x);
        s.albedo[0] = float(0.55 + 0.05 * std::sin(2.0 * phi));
        s.albedo[1] = 0.50f;
        s.albedo[2] = float(0.44 + 0.06 * z / R);
    }
    return s;
}

// A rough rock on the cloth, about 15 % of the frame (S the shorter side): an ellipse of
// semi-axes 0.34·S and 0.22·S, a rounded slab T·√(1 − ρ⁴) of T = 0.06·S whose rim
// steepens to a wall, and the stone's ridged texture at half its amplitude on top; a mottled
// brown albedo. The cloth is the plane z = −T (its top under the image centre is the origin).
HeightSample FossilAt(double x, double y, double S) {
    HeightSample s{};
    const double a = 0.34 * S, b = 0.22 * S, T = 0.06 * S;
    const double u = x / a, v = y / b, r2 = u * u + v * v;
    const double top = StoneAt(0.0, 0.0, S).h * 0.5;
    s.h = -T;
    if (r2 < 1.0) {
        const double q = std::sqrt(std::max(1e-6, 1.0 - r2 * r2));
        s.h = T * q - T;
        // d/dx of T·√(1 − (u² + v²)²) = −T·2(u² + v²)·2u/(a·2q)
        s.hx = -T * 2.0 * r2 * u / (a * q);
        s.hy = -T * 2.0 * r2 * v / (b * q);
        HeightSample st = StoneAt(x, y, S);
        const double fade = std::min(1.0, 4.0 * (1.0 - r2));  // the texture fades out at the rim
        s.h += 0.5 * fade * (st.h - top);
        s.hx += 0.5 * fade * st.hx;
        s.hy += 0.5 * fade * st.hy;
        s.object = true;
        const double m = 0.5 + 0.5 * std::sin(9.1 * x / S + 1.3 * std::sin(6.7 * y / S)) * std::cos(5.3 * y / S);
        const float k = float(0.75 + 0.35 * m);
        s.albedo[0] = 0.26f * k;
        s.albedo[1] = 0.20f * k;
        s.albedo[2] = 0.14f * k;
    }
    return s;
}


// A worn bimetallic coin on black felt (the relief's design, radius Rc): a darker nickel-silver
// core (r < 0.6·Rc) in a bright brass ring, both metals — a dark diffuse part and a coloured lobe
// (a metal's highlight has its colour, so no dichromatic trick removes it) — whose exponent varies
// with wear (the high points polished, the fields duller, the rim polished: 400), and scratches:
// shallow grooves (0.025 mm) across the face, rougher and a little lighter than the metal.
HeightSample CoinAt(double x, double y, double Rc) {
    HeightSample s = ReliefAt(x, y, Rc);
    if (!s.object)
        return s;
    const double r = std::sqrt(x * x + y * y);
    // Scratches: fixed segments (centre, direction, half length, all relative to Rc).
    static const double scratches[][4] = {{-0.20, 0.10, 0.35, 0.55}, {0.15, -0.30, 2.10, 0.40},
                                          {0.40, 0.25, 1.20, 0.30},  {-0.45, -0.35, 0.80, 0.25},
                                          {0.05, 0.45, 2.70, 0.45},  {-0.05, -0.05, 1.75, 0.60},
                                          {0.55, -0.15, 0.20, 0.20}};
    double groove = 0.0;  // 0..1: how much of a scratch this point is in
    for (const auto& sc : scratches) {
        const double ux = std::cos(sc[2]), uy = std::sin(sc[2]);
        const double dx = x - sc[0] * Rc, dy = y - sc[1] * Rc;
        const double along = dx * ux + dy * uy, across = -dx * uy + dy * ux;
        const double half = sc[3] * Rc, w = 0.006 * Rc;
        if (std::abs(along) > half || std::abs(across) > 4.0 * w)
            continue;
        const double taper = 1.0 - std::pow(along / half, 2);  // fades out at the ends
        const double g = std::exp(-std::pow(across / w, 2)), A = 0.025 * taper;
        s.h -= A * g;
        const double dg = A * g * 2.0 * across / (w * w);  // ∂(−A·g)/∂across
        s.hx += dg * -uy;
        s.hy += dg * ux;
        groove = std::max(groove, g * taper);
    }
    const bool centre = r < 0.6 * Rc, rim = r > 0.86 * Rc;
    // Wear: the high points (the portrait, the beads) polished, the low fields duller; the rim
    // polished by handling. Small, very bright highlights, as a real coin's.
    const double hi = std::min(1.0, std::max(0.0, (s.h - 1.4) / 2.0));
    const double mottle = 0.5 + 0.5 * std::sin(7.3 * x / Rc + 2.1 * std::sin(5.1 * y / Rc)) * std::cos(4.7 * y / Rc);
    double e = rim ? 400.0 : (centre ? 90.0 : 150.0) * (0.7 + 0.6 * hi) * (0.85 + 0.3 * mottle);
    e = e * (1.0 - 0.8 * groove);
    // A darker core (nickel-silver) in a bright ring (brass).
    const float base_d[2][3] = {{0.040f, 0.040f, 0.038f}, {0.080f, 0.055f, 0.022f}};
    const float base_s[2][3] = {{0.30f, 0.30f, 0.28f}, {0.70f, 0.52f, 0.25f}};
    const int m = centre ? 0 : 1;
    const double dull = 0.85 + 0.15 * mottle;
    for (int c = 0; c < 3; ++c) {
        s.albedo[c] = float(base_d[m][c] * (1.0 + 1.5 * groove));
        s.spec[c] = float(base_s[m][c] * dull * (1.0 - 0.5 * groove));
    }
    s.spec[3] = float(e);
    return s;
}

}  // namespace

Scene::Scene(SceneKind kind, const CameraSpec& cam)
    : m_cam(cam), m_w(cam.width_px), m_h(cam.height_px),
      m_pixel_mm(cam.field_width_mm / cam.width_px) {
    const size_t n = size_t(m_w) * m_h;
    m_height.resize(n);
    m_normal.resize(n);
    m_albedo.resize(n * 3);
    m_object.resize(n);
    const double size = std::min(cam.field_width_mm, cam.FieldHeightMm());
    // The object point (the origin the plan computes the lights at) is the object's surface
    // under the image centre (docs/capture.md): the relief is lowered by its height there.
    const double lift = kind == SceneKind::Relief || kind == SceneKind::Coin ? ReliefAt(0.0, 0.0, 0.42 * size).h
                        : kind == SceneKind::Stone ? StoneAt(0.0, 0.0, size).h
                        : kind == SceneKind::Step  ? StepAt(-1.0, 0.0, size).h
                        : kind == SceneKind::Fossil ? FossilAt(0.0, 0.0, size).h
                                                   : 0.0;
    const bool cloth = kind == SceneKind::Ball || kind == SceneKind::Fossil || kind == SceneKind::Coin;
    // The ball covers 5 % of the frame, as the real photometric-stereo benchmark's does.
    const double ball_r = std::sqrt(0.05 * cam.field_width_mm * cam.FieldHeightMm() / kPi);
    for (int y = 0; y < m_h; ++y)
        for (int x = 0; x < m_w; ++x) {
            const Vec3 p = Position(x, y);
            HeightSample s = kind == SceneKind::Sphere   ? SphereAt(p.x, p.y, 0.4 * size)
                             : kind == SceneKind::Relief ? ReliefAt(p.x, p.y, 0.42 * size)
                             : kind == SceneKind::Step   ? StepAt(p.x, p.y, size)
                             : kind == SceneKind::Ball   ? BallAt(p.x, p.y, ball_r)
                             : kind == SceneKind::Fossil ? FossilAt(p.x, p.y, size)
                             : kind == SceneKind::Coin   ? CoinAt(p.x, p.y, 0.42 * size)
                                                         : StoneAt(p.x, p.y, size);
            if (cloth && !s.object)  // black velvet under the ball, as the benchmark's; felt under the rock
                ClothAt(x, y, kind == SceneKind::Ball ? 0.002 : 0.011, s);
            const size_t i = size_t(y) * m_w + x;
            m_height[i] = float(s.h - lift);
            m_normal[i] = Normalize(Vec3(-s.hx, -s.hy, 1.0));
            std::copy(s.albedo, s.albedo + 3, &m_albedo[i * 3]);
            m_object[i] = s.object ? 1 : cloth ? 2 : 0;
            if (s.spec[3] > 0.0f) {
                if (m_spec.empty())
                    m_spec.assign(n * 4, -1.0f);
                std::copy(s.spec, s.spec + 4, &m_spec[i * 4]);
            }
        }
    BuildHorizon();
}

void Scene::PlaceGrayCard(const GrayCardSpec& card, const std::string& source) {
    const int x0 = card.roi[0], y0 = card.roi[1], x1 = x0 + card.roi[2], y1 = y0 + card.roi[3];
    if (x0 < 0 || y0 < 0 || x1 > m_w || y1 > m_h || x1 <= x0 || y1 <= y0)
        throw Error(source + ": gray_card.roi_px: not inside the " + std::to_string(m_w) + "x" + std::to_string(m_h) +
                    " camera image");
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) {
            const size_t i = size_t(y) * m_w + x;
            if (m_object[i] == 1)
                throw Error(source + ": gray_card.roi_px: the card would cover the object (pixel " + std::to_string(x) +
                            "," + std::to_string(y) + "); put it on the table beside it");
            std::fill(&m_albedo[i * 3], &m_albedo[i * 3] + 3, float(card.reflectance));
            m_object[i] = 0;            // a flat card, also on the cloth
            m_normal[i] = Vec3(0, 0, 1);
        }
}

Vec3 Scene::Position(int x, int y) const {
    const double px = (x + 0.5) * m_pixel_mm - 0.5 * m_cam.field_width_mm;
    const double py = 0.5 * m_cam.FieldHeightMm() - (y + 0.5) * m_pixel_mm;
    const double h = m_height.empty() ? 0.0 : m_height[size_t(y) * m_w + x];
    return {px, py, h};
}

void Scene::BuildHorizon() {
    m_horizon.assign(size_t(m_w) * m_h * kAzimuths, -1e9f);
    m_horizon_max.assign(size_t(m_w) * m_h, -1e9f);
    const float hmax = *std::max_element(m_height.begin(), m_height.end());
    auto height_at = [&](double fx, double fy) {
        // Bilinear on pixel centres; outside the image the border continues.
        int x0 = int(std::floor(fx)), y0 = int(std::floor(fy));
        double ax = fx - x0, ay = fy - y0;
        auto H = [&](int x, int y) {
            return m_height[size_t(std::clamp(y, 0, m_h - 1)) * m_w + std::clamp(x, 0, m_w - 1)];
        };
        return (1 - ay) * ((1 - ax) * H(x0, y0) + ax * H(x0 + 1, y0)) +
               ay * ((1 - ax) * H(x0, y0 + 1) + ax * H(x0 + 1, y0 + 1));
    };
    const double maxt = 2.0 * std::max(m_w, m_h);
    // What rises above the lowest ground: its bounding box, two pixels wider for the bilinear
    // samples. Beyond the box a ray sees nothing higher than the ground outside it, so a pixel
    // on flat cloth stops marching once its ray has left the box (exact: only ties are skipped).
    const float hmin = *std::min_element(m_height.begin(), m_height.end());
    int bx0 = m_w, by0 = m_h, bx1 = -1, by1 = -1;
    for (int y = 0; y < m_h; ++y)
        for (int x = 0; x < m_w; ++x)
            if (m_height[size_t(y) * m_w + x] > hmin) {
                bx0 = std::min(bx0, x), bx1 = std::max(bx1, x);
                by0 = std::min(by0, y), by1 = std::max(by1, y);
            }
    bx0 -= 2, by0 -= 2, bx1 += 2, by1 += 2;
    float hout = hmin;
    for (int y = 0; y < m_h; ++y)
        for (int x = 0; x < m_w; ++x)
            if (x < bx0 || x > bx1 || y < by0 || y > by1)
                hout = std::max(hout, m_height[size_t(y) * m_w + x]);
    // The last t at which the ray from (x, y) along (dc, dr) is inside the box (-1: never).
    auto box_exit = [&](double x, double y, double dc, double dr) {
        double lo = 0.0, hi = maxt;
        const double o[2] = {x, y}, d[2] = {dc, dr}, b0[2] = {double(bx0), double(by0)},
                     b1[2] = {double(bx1), double(by1)};
        for (int k = 0; k < 2; ++k) {
            if (std::abs(d[k]) < 1e-12) {
                if (o[k] < b0[k] || o[k] > b1[k])
                    return -1.0;
                continue;
            }
            double t0 = (b0[k] - o[k]) / d[k], t1 = (b1[k] - o[k]) / d[k];
            if (t0 > t1)
                std::swap(t0, t1);
            lo = std::max(lo, t0), hi = std::min(hi, t1);
        }
        return lo <= hi ? hi : -1.0;
    };
    ParallelFor(int64_t(0), int64_t(m_h), [&](int64_t y) {
        for (int x = 0; x < m_w; ++x) {
            const size_t i = size_t(y) * m_w + x;
            const double h0 = m_height[i];
            for (int a = 0; a < kAzimuths; ++a) {
                const double phi = 2.0 * kPi * a / kAzimuths;
                const double dc = std::cos(phi), dr = -std::sin(phi);  // image rows grow downwards
                const double t_exit = box_exit(double(x), double(y), dc, dr);
                double best = -1e9;
                for (double t = 0.75; t < maxt; t = t * 1.04 + 0.5) {
                    const double dist = t * m_pixel_mm;
                    // Nothing further can rise above the current horizon: the highest ground
                    // still ahead, seen from here (below h0 it looks highest from farthest).
                    const double top = t > t_exit ? hout : hmax;
                    const double bound = top >= h0 ? (top - h0) / dist : (top - h0) / (maxt * m_pixel_mm);
                    if (bound < best || (t > t_exit && bound <= best))
                        break;
                    const double fx = x + dc * t, fy = y + dr * t;
                    if (fx < -1 || fy < -1 || fx > m_w || fy > m_h)
                        break;
                    best = std::max(best, (height_at(fx, fy) - h0) / dist);
                }
                m_horizon[i * kAzimuths + a] = float(best);
                m_horizon_max[i] = std::max(m_horizon_max[i], float(best));
            }
        }
    });
}

bool Scene::Visible(int x, int y, Vec3 dir) const {
    const double hor = std::sqrt(dir.x * dir.x + dir.y * dir.y);
    if (hor < 1e-12)
        return dir.z > 0;
    double phi = std::atan2(dir.y, dir.x);
    if (phi < 0)
        phi += 2.0 * kPi;
    const double f = phi / (2.0 * kPi) * kAzimuths;
    const int a0 = int(f) % kAzimuths, a1 = (a0 + 1) % kAzimuths;
    const double t = f - std::floor(f);
    const float* hz = &m_horizon[(size_t(y) * m_w + x) * kAzimuths];
    const double horizon = (1 - t) * hz[a0] + t * hz[a1];
    return dir.z / hor >= horizon;
}

// ---------------------------------------------------------------------------------

Simulator::Simulator(const CapturePlan& plan, SceneKind scene, Material material, SimulateOptions opt)
    : m_plan(plan), m_scene(std::make_unique<Scene>(scene, plan.config.camera)), m_material(material),
      m_opt(opt) {
    if (material.albedo_scale != 1.0)
        m_scene->ScaleObjectAlbedo(material.albedo_scale);
    if (plan.config.gray_card.present)
        m_scene->PlaceGrayCard(plan.config.gray_card, plan.config.source);
    for (const Monitor& mon : plan.config.monitors)
        if (mon.black_level > 0.0)
            m_black_emitters.push_back(
                {mon.ScreenCorners(), mon.black_level, mon.profile_exponent, {mon.white_rgb[0], mon.white_rgb[1], mon.white_rgb[2]}});
}

Simulator::~Simulator() = default;

void Simulator::Shade(const std::vector<Emitter>& emitters, Image& img) const {
    static constexpr int kN = 8;
    std::vector<double> t, w;
    GaussLegendre01(kN, t, w);
    const Scene& sc = *m_scene;
    const bool glossy_material = m_material.kind == MaterialKind::Glossy;
    const double gain = 1.0 / m_plan.irradiance_unit;
    const Vec3 view(0, 0, 1);
    ParallelFor(int64_t(0), int64_t(sc.Height()), [&](int64_t y) {
        for (int x = 0; x < sc.Width(); ++x) {
            const Vec3 P = sc.Position(x, int(y));
            const Vec3 n = sc.Normal(x, int(y));
            const float* rho = sc.Albedo(x, int(y));
            const bool glossy = glossy_material && sc.OnObject(x, int(y));
            double ks[3] = {0, 0, 0}, e = 1.0;
            if (glossy)
                sc.Lobe(x, int(y), m_material, ks, e);
            const double spec_norm = (e + 8.0) / (8.0 * kPi);
            // Below this n·h the lobe (n·h)^e is under 1e-7 of its peak: skip the pow().
            const double nh_min = glossy ? std::pow(1e-7, 1.0 / e) : 1.0;
            // ∫ L cos dω / π  and  ∫ L cos f_s dω, per channel (the emitters' tint)
            double diffuse[3] = {0, 0, 0}, specular[3] = {0, 0, 0};
            for (const Emitter& em : emitters) {
                const Quad& q = em.quad;
                const Vec3 e1 = q[1] - q[0], e2 = q[3] - q[0];
                const double area = Length(Cross(e1, e2));
                const Vec3 nm = QuadNormalTowards(q, P);
                bool all_visible = true, above = true;
                // The lowest elevation over a planar patch is at a corner (z/ρ is
                // quasi-concave along each edge), so corners above the horizon mean
                // the whole patch is unshadowed.
                double min_tan = 1e30;
                for (const Vec3& c : q) {
                    const Vec3 r = c - P;
                    above = above && Dot(n, r) > 0.0;
                    const double hor = std::sqrt(r.x * r.x + r.y * r.y);
                    min_tan = std::min(min_tan, hor > 0.0 ? r.z / hor : 1e30);
                }
                const bool unshadowed = min_tan > sc.MaxHorizon(x, int(y)) + 1e-6;
                if (unshadowed && above && !glossy && em.profile_exponent == 0.0) {
                    const double d = Dot(n, QuadVectorIrradiance(q, P, em.radiance)) / kPi;  // exact
                    for (int c = 0; c < 3; ++c)
                        diffuse[c] += d * em.rgb[c];
                    continue;
                }
                double dsum = 0.0, ssum = 0.0;
                for (int i = 0; i < kN; ++i)
                    for (int j = 0; j < kN; ++j) {
                        const Vec3 Q = q[0] + e1 * t[i] + e2 * t[j];
                        const Vec3 r = Q - P;
                        const double d2 = Dot(r, r);
                        const Vec3 om = r / std::sqrt(d2);
                        const double cos_e = -Dot(nm, om);
                        const double cos_r = Dot(n, om);
                        if (cos_e <= 0.0 || cos_r <= 0.0)
                            continue;
                        if (!unshadowed && !sc.Visible(x, int(y), om)) {
                            all_visible = false;
                            continue;
                        }
                        double L = em.radiance;
                        if (em.profile_exponent != 0.0)
                            L *= std::pow(cos_e, em.profile_exponent);
                        const double wgt = w[i] * w[j] * area * L * cos_e / d2 * cos_r;  // dE
                        dsum += wgt;
                        if (glossy) {
                            const double nh = Dot(n, Normalize(om + view));
                            if (nh > nh_min)
                                ssum += wgt * spec_norm * std::pow(nh, e);
                        }
                    }
                if (all_visible && above && em.profile_exponent == 0.0)
                    dsum = Dot(n, QuadVectorIrradiance(q, P, em.radiance));  // exact
                for (int c = 0; c < 3; ++c) {
                    diffuse[c] += dsum / kPi * em.rgb[c];
                    specular[c] += glossy ? ssum * ks[c] * em.rgb[c] : 0.0;
                }
            }
            if (sc.OnCloth(x, int(y)) && !emitters.empty()) {
                // The fibres' factor for the light's mean direction (the patches are small).
                Vec3 c0;
                for (const Emitter& em : emitters)
                    for (const Vec3& c : em.quad)
                        c0 += c;
                const double f = FibreFactor(x, int(y), Normalize(c0 / double(4 * emitters.size()) - P));
                for (double& d : diffuse)
                    d *= f;
            }
            for (int c = 0; c < 3; ++c) {
                const double v = gain * (rho[c] * diffuse[c] + specular[c]) + m_opt.ambient * rho[c];
                img.at(x, int(y), c) = float(v);
            }
        }
    });
}

namespace {

// A separable Gaussian of σ pixels (the kernel to 3σ, the edge repeated), in place.
void BlurGaussian(Image& img, double sigma) {
    const int r = std::max(1, int(std::ceil(3.0 * sigma)));
    std::vector<float> k(size_t(2 * r + 1));
    double sum = 0.0;
    for (int i = -r; i <= r; ++i)
        sum += k[size_t(i + r)] = float(std::exp(-0.5 * i * i / (sigma * sigma)));
    for (float& v : k)
        v = float(v / sum);
    const int w = img.width, h = img.height, c = img.channels;
    std::vector<float> tmp(img.pixels.size());
    ParallelFor(int64_t(0), int64_t(h), [&](int64_t y) {  // rows into tmp
        const float* src = &img.pixels[size_t(y) * w * c];
        float* dst = &tmp[size_t(y) * w * c];
        for (int x = 0; x < w; ++x)
            for (int ch = 0; ch < c; ++ch) {
                float acc = 0.0f;
                for (int i = -r; i <= r; ++i)
                    acc += k[size_t(i + r)] * src[size_t(std::clamp(x + i, 0, w - 1)) * c + ch];
                dst[size_t(x) * c + ch] = acc;
            }
    });
    ParallelFor(int64_t(0), int64_t(h), [&](int64_t y) {  // columns back
        float* dst = &img.pixels[size_t(y) * w * c];
        for (int x = 0; x < w * c; ++x) {
            float acc = 0.0f;
            for (int i = -r; i <= r; ++i)
                acc += k[size_t(i + r)] * tmp[size_t(std::clamp(int(y) + i, 0, h - 1)) * w * c + x];
            dst[x] = acc;
        }
    });
}

}  // namespace

void Simulator::ApplyCamera(Image& img, uint64_t stream) const {
    const SimulateOptions& o = m_opt;
    if (o.vignetting > 0.0 || o.black_level > 0.0 || o.flare > 0.0 || o.noise_sigma > 0.0 || o.shot_noise > 0.0) {
        double offset = o.black_level;
        if (o.flare > 0.0) {
            double sum = 0.0;
            for (float v : img.pixels)
                sum += v;
            offset += o.flare * sum / double(std::max<size_t>(1, img.pixels.size()));
        }
        const double cx = 0.5 * img.width, cy = 0.5 * img.height, r2c = cx * cx + cy * cy;
        ParallelFor(int64_t(0), int64_t(img.height), [&](int64_t y) {
            // One generator per (seed, image, row): identical results for any thread count.
            std::seed_seq seq{uint32_t(o.seed), uint32_t(o.seed >> 32), uint32_t(stream), uint32_t(y)};
            std::mt19937_64 rng(seq);
            std::normal_distribution<float> nd(0.0f, 1.0f);
            float* row = &img.pixels[size_t(y) * img.width * img.channels];
            const double dy = y + 0.5 - cy;
            for (int x = 0; x < img.width; ++x) {
                const double dx = x + 0.5 - cx;
                const float gain = float(1.0 - o.vignetting * (dx * dx + dy * dy) / r2c);
                for (int c = 0; c < img.channels; ++c) {
                    float& v = row[size_t(x) * img.channels + c];
                    v = v * gain + float(offset);
                    const double var = o.noise_sigma * o.noise_sigma + o.shot_noise * std::max(0.0f, v);
                    if (var > 0.0)
                        v += float(std::sqrt(var)) * nd(rng);
                }
            }
        });
    }
    if (o.blur_px > 0.0)  // the lens, the demosaicing and the camera's noise reduction: scene and noise alike
        BlurGaussian(img, o.blur_px);
    if (o.quantize8)
        for (float& v : img.pixels)
            v = std::round(std::clamp(v, 0.0f, 1.0f) * 255.0f) / 255.0f;
}

Image Simulator::RenderShot(size_t i) const {
    const Shot& shot = m_plan.shots.at(i);
    const Monitor& mon = m_plan.config.monitors[shot.patch.monitor];
    std::vector<Emitter> em = m_black_emitters;
    em.push_back({shot.corners_mm, mon.PatchRadiance() - mon.black_level, mon.profile_exponent,
                  {mon.white_rgb[0], mon.white_rgb[1], mon.white_rgb[2]}});
    Image img(m_scene->Width(), m_scene->Height(), 3);
    Shade(em, img);
    if (shot.exposure != 1.0)  // a longer exposure: more signal, the same read noise
        for (float& v : img.pixels)
            v = float(v * shot.exposure);
    ApplyCamera(img, i + 1);
    return img;
}

Image Simulator::RenderBlack() const {
    Image img(m_scene->Width(), m_scene->Height(), 3);
    Shade(m_black_emitters, img);
    ApplyCamera(img, 0);
    return img;
}

Image Simulator::RenderDistant(Vec3 l) const {
    if (!IsFinite(l) || Length(l) < 1e-9)
        throw Error("light direction must be a non-zero vector");
    l = Normalize(l);
    const Scene& sc = *m_scene;
    Image img(sc.Width(), sc.Height(), 3);
    const Vec3 hv = Normalize(l + Vec3(0, 0, 1));
    ParallelFor(int64_t(0), int64_t(sc.Height()), [&](int64_t y) {
        for (int x = 0; x < sc.Width(); ++x) {
            const Vec3 n = sc.Normal(x, int(y));
            const double cos_r = Dot(n, l);
            double spec[3] = {0, 0, 0}, shade = 0.0;
            if (cos_r > 0.0 && sc.Visible(x, int(y), l)) {
                shade = cos_r;
                if (m_material.kind == MaterialKind::Glossy && sc.OnObject(x, int(y))) {
                    double ks[3], e;
                    sc.Lobe(x, int(y), m_material, ks, e);
                    const double lobe = (e + 8.0) / 8.0 * std::pow(std::max(0.0, Dot(n, hv)), e) * cos_r;
                    for (int c = 0; c < 3; ++c)
                        spec[c] = ks[c] * lobe;
                }
            }
            if (shade > 0.0 && sc.OnCloth(x, int(y)))
                shade *= FibreFactor(x, int(y), l);
            const float* rho = sc.Albedo(x, int(y));
            for (int c = 0; c < 3; ++c)
                img.at(x, int(y), c) = float(rho[c] * shade + spec[c]);
        }
    });
    return img;
}

Image Simulator::RenderDistantPhoto(Vec3 l, double intensity, uint64_t stream) const {
    if (!(intensity > 0.0) || !std::isfinite(intensity))
        throw Error("light intensity must be positive");
    Image img = RenderDistant(l);
    const float k = float(intensity), amb = float(m_opt.ambient);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x)
            for (int c = 0; c < 3; ++c)
                img.at(x, y, c) = img.at(x, y, c) * k + amb * m_scene->Albedo(x, y)[c];
    ApplyCamera(img, stream);
    return img;
}

Image Simulator::NormalMap() const {
    Image img(m_scene->Width(), m_scene->Height(), 3);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x) {
            Vec3 n = m_scene->Normal(x, y);
            img.at(x, y, 0) = float(n.x);
            img.at(x, y, 1) = float(n.y);
            img.at(x, y, 2) = float(n.z);
        }
    return img;
}

void Scene::Lobe(int x, int y, const Material& m, double ks[3], double& e) const {
    const float* v = m_spec.empty() ? nullptr : &m_spec[(size_t(y) * m_w + x) * 4];
    if (v && v[3] > 0.0f) {
        for (int c = 0; c < 3; ++c)
            ks[c] = v[c];
        e = v[3];
        return;
    }
    ks[0] = ks[1] = ks[2] = m.specular;
    e = m.shininess;
}

void Scene::ScaleObjectAlbedo(double k) {
    for (size_t i = 0; i < m_object.size(); ++i)
        if (m_object[i] == 1)
            for (int c = 0; c < 3; ++c)
                m_albedo[i * 3 + c] = float(m_albedo[i * 3 + c] * k);
}

Image Simulator::AlbedoMap() const {
    Image img(m_scene->Width(), m_scene->Height(), 3);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x)
            for (int c = 0; c < 3; ++c)
                img.at(x, y, c) = m_scene->Albedo(x, y)[c];
    return img;
}

Image Simulator::HeightMap() const {
    Image img(m_scene->Width(), m_scene->Height(), 1);
    for (int y = 0; y < img.height; ++y)
        for (int x = 0; x < img.width; ++x)
            img.at(x, y, 0) = m_scene->HeightMm(x, y);
    return img;
}

}  // namespace screenlit
