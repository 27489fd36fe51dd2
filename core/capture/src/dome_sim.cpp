// SPDX-License-Identifier: MIT
// screenlit — the highlight-RTI rig of simulator.h: a ray tracer of spheres on a table.
#include "screenlit/simulator.h"

#include "json_reader.h"
#include "parallel.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "screenlit/error.h"

namespace screenlit {

namespace {

struct Ray {
    Vec3 o, d;  // d unit
};

// The camera ray through image position (px, py) (pixel centres at i + 0.5).
Ray CameraRay(const DomeCamera& c, double px, double py) {
    if (!c.Perspective()) {
        const double fw = c.field_width_mm, fh = fw * c.height_px / c.width_px;
        return {Vec3(px / c.width_px * fw - fw / 2, fh / 2 - py / c.height_px * fh, c.distance_mm), Vec3(0, 0, -1)};
    }
    const double F = c.focal_mm * c.width_px / c.sensor_mm;
    return {Vec3(0, 0, c.distance_mm),
            Normalize(Vec3((px - c.width_px / 2.0) / F, -(py - c.height_px / 2.0) / F, -1.0))};
}

Vec3 BallCentre(const DomeBall& b) { return Vec3(b.x_mm, b.y_mm, b.radius_mm); }

// Nearest positive hit of the ray with the ball, or -1.
double HitBall(const Ray& r, const DomeBall& b) {
    const Vec3 oc = r.o - BallCentre(b);
    const double bq = Dot(oc, r.d), c = Dot(oc, oc) - b.radius_mm * b.radius_mm;
    const double disc = bq * bq - c;
    if (disc < 0.0)
        return -1.0;
    const double t = -bq - std::sqrt(disc);
    return t > 1e-9 ? t : -1.0;
}

bool Shadowed(const DomeScene& s, Vec3 p, Vec3 to_light, double max_t, int skip) {
    for (size_t k = 0; k < s.balls.size(); ++k) {
        if (int(k) == skip)
            continue;
        const double t = HitBall({p, to_light}, s.balls[k]);
        if (t > 0.0 && t < max_t)
            return true;
    }
    return false;
}

float TableAlbedo(const DomeScene& s, Vec3 p) {
    if (s.label && std::abs(p.x - s.label_mm[0]) <= s.label_mm[2] / 2 && std::abs(p.y - s.label_mm[1]) <= s.label_mm[3] / 2)
        return 0.92f;
    return float(0.38 * (1.0 + 0.15 * std::sin(p.x / 7.0) * std::sin(p.y / 9.0)));
}

// A smooth disc of angular radius `radius` (radians) around `axis`, seen along `dir`.
double Disc(Vec3 dir, Vec3 axis, double radius) {
    // Beyond 1.1 radius (the edge ends at 1.075): 1 − cos a > (1.1 r)²/2 ≥ 1 − cos 1.1 r, no acos.
    const double c = Dot(dir, axis);
    if (1.0 - c > 0.605 * radius * radius)
        return 0.0;
    const double a = std::acos(std::clamp(c, -1.0, 1.0));
    const double edge = 0.15 * radius;
    return std::clamp((radius - a) / edge + 0.5, 0.0, 1.0);
}

// The mount's torus: lying on the table around the ball, major radius 1.55 R, minor 0.4 R.
constexpr double kRingMajor = 1.55, kRingMinor = 0.4;

// Nearest positive hit of the ray with the ball's mount, by sphere tracing the torus's distance
// field inside its bounding sphere; -1 if none. `n`: the outward normal there.
double HitRing(const Ray& r, const DomeBall& b, Vec3& n) {
    const double a = kRingMajor * b.radius_mm, m = kRingMinor * b.radius_mm;
    const Vec3 c(b.x_mm, b.y_mm, m);
    const Vec3 oc = r.o - c;
    const double bq = Dot(oc, r.d), disc = bq * bq - (Dot(oc, oc) - (a + m) * (a + m));
    if (disc < 0.0)
        return -1.0;
    double t = std::max(0.0, -bq - std::sqrt(disc));
    const double t1 = -bq + std::sqrt(disc), eps = 1e-4 * b.radius_mm;
    for (int i = 0; i < 200 && t < t1; ++i) {
        const Vec3 p = r.o + r.d * t - c;
        const double rho = std::sqrt(p.x * p.x + p.y * p.y), q = rho - a;
        const double d = std::sqrt(q * q + p.z * p.z) - m;
        if (d < eps) {
            n = Normalize(Vec3(rho > 0 ? p.x / rho * q : q, rho > 0 ? p.y / rho * q : 0.0, p.z));
            return t;
        }
        t += d;
    }
    return -1.0;
}

// The light's disc radius (radians) seen from p.
double SourceRadius(const DomeScene& s, const DomeLight& L, Vec3 p) {
    return L.point ? std::atan(s.source_mm / Length(L.vec - p)) : s.source_deg * kPi / 180.0;
}

// What an 80 % mirror at p (normal n, seen along d) reflects: the lit light's disc (unless
// shadowed), the rig's unlit lights (dim static discs), the lamp, the table or the dim room.
double Mirror(const DomeScene& s, const DomeLight& L, Vec3 p, Vec3 n, Vec3 d, int self) {
    const Vec3 m = d - n * (2.0 * Dot(d, n));
    const Vec3 l = DomeLightDirection(L, p);
    const double dist = L.point ? Length(L.vec - p) : 1e300;
    const double E = L.intensity * (L.point ? Dot(L.vec, L.vec) / (dist * dist) : 1.0);
    const bool shadowed = Shadowed(s, p, l, dist, self);
    double Lr = m.z < 0.0 ? 0.06 : 0.03;  // the table, or a dim room
    const double radius = SourceRadius(s, L, p);
    if (!shadowed && (Dot(n, l) > 0.0 || Dot(m, l) > 0.0))  // a disc of this radius gives E at normal incidence
        Lr += E / (kPi * std::sin(radius) * std::sin(radius)) * Disc(m, l, radius);
    if (s.unlit_led > 0.0 && m.z > 0.0)
        for (const DomeLight& o : s.lights) {
            if (&o == &L)
                continue;
            // Cheap rejection first (41 lights per mirror sample): the disc's radius is at most
            // source/distance, and it is nothing beyond 1.1 radius (Disc).
            const Vec3 v = o.point ? o.vec - p : o.vec;
            const double len = Length(v), c = Dot(m, v) / len;
            const double rmax = o.point ? s.source_mm / len : s.source_deg * kPi / 180.0;
            if (1.0 - c > 0.605 * rmax * rmax)
                continue;
            Lr += s.unlit_led * Disc(m, v / len, SourceRadius(s, o, p));
        }
    if (s.lamp)
        Lr += 3.0 * Disc(m, Normalize(s.lamp_direction), 4.0 * kPi / 180.0);
    return 0.8 * Lr;
}

// Radiance (in units of the irradiance the light gives at the origin) along camera ray r.
double Shade(const DomeScene& s, const DomeLight& L, const Ray& r) {
    double best = 1e300;
    int ball = -1, ring = -1;
    Vec3 ring_n;
    for (size_t k = 0; k < s.balls.size(); ++k) {
        const double t = HitBall(r, s.balls[k]);
        if (t > 0.0 && t < best) {
            best = t;
            ball = int(k);
        }
        Vec3 n;
        const double tr = s.balls[k].mount ? HitRing(r, s.balls[k], n) : -1.0;
        if (tr > 0.0 && tr < best) {
            best = tr;
            ball = -1;
            ring = int(k);
            ring_n = n;
        }
    }
    if (ring >= 0)
        return Mirror(s, L, r.o + r.d * best, ring_n, r.d, -1);
    if (ball < 0) {  // the table
        if (r.d.z >= 0.0)
            return 0.0;
        const double t = -r.o.z / r.d.z;
        const Vec3 p = r.o + r.d * t;
        const Vec3 l = DomeLightDirection(L, p);
        const double dist = L.point ? Length(L.vec - p) : 1e300;
        double E = L.intensity * std::max(0.0, l.z);
        if (L.point)
            E *= Dot(L.vec, L.vec) / (dist * dist);
        if (E > 0.0 && Shadowed(s, p, l, dist, -1))
            E = 0.0;
        return TableAlbedo(s, p) * E;
    }
    const DomeBall& b = s.balls[size_t(ball)];
    const Vec3 p = r.o + r.d * best;
    const Vec3 n = (p - BallCentre(b)) / b.radius_mm;
    if (b.kind == BallKind::Chrome)
        return Mirror(s, L, p, n, r.d, ball);
    const Vec3 v = -r.d;
    const double e = b.shininess;
    // Glossy black: diffuse 0.03 and a normalised Blinn–Phong lobe, under the lit light and,
    // dimly, the unlit ones (a disc of radiance unlit_led: irradiance π sin²(radius) of it).
    auto lobe = [&](Vec3 l) {
        const double nh = Dot(n, Normalize(l + v));
        return nh > 0.0 ? (e + 8.0) / (8.0 * kPi) * std::pow(nh, e) : 0.0;
    };
    double out = 0.0;
    if (s.unlit_led > 0.0)
        for (const DomeLight& o : s.lights)
            if (&o != &L) {
                const Vec3 l = DomeLightDirection(o, p);
                const double sr = std::sin(SourceRadius(s, o, p));
                if (Dot(n, l) > 0.0)
                    out += s.unlit_led * kPi * sr * sr * Dot(n, l) * lobe(l);
            }
    const Vec3 l = DomeLightDirection(L, p);
    const double dist = L.point ? Length(L.vec - p) : 1e300;
    const double E = L.intensity * (L.point ? Dot(L.vec, L.vec) / (dist * dist) : 1.0);
    if (Dot(n, l) > 0.0 && !Shadowed(s, p, l, dist, ball))
        out += E * Dot(n, l) * (0.03 + lobe(l));
    return out;
}

}  // namespace

Vec3 DomeLightDirection(const DomeLight& light, Vec3 p) {
    return light.point ? Normalize(light.vec - p) : Normalize(light.vec);
}

Image RenderDome(const DomeScene& s, const DomeLight& L, uint64_t stream) {
    const DomeCamera& c = s.camera;
    Image img(c.width_px, c.height_px, 3);
    // Pixels near a sphere's silhouette in the image get 4×4 samples.
    struct Box {
        int x0, y0, x1, y1, samples;
    };
    std::vector<Box> boxes;  // 4×4 on the balls, 2×2 on their mounts' rings
    for (const DomeBall& b : s.balls) {
        const Vec3 C = BallCentre(b);
        double cx, cy, rad;
        const double px_mm = c.TableWidthMm() / c.width_px;
        if (c.Perspective()) {
            const double F = c.focal_mm * c.width_px / c.sensor_mm, depth = c.distance_mm - C.z;
            cx = c.width_px / 2.0 + C.x / depth * F;
            cy = c.height_px / 2.0 - C.y / depth * F;
            rad = b.radius_mm / depth * F * 1.3 + 2;
        } else {
            cx = (C.x + c.field_width_mm / 2) / px_mm;
            cy = (c.field_width_mm * c.height_px / c.width_px / 2 - C.y) / px_mm;
            rad = b.radius_mm / px_mm + 2;
        }
        boxes.push_back({int(cx - rad), int(cy - rad), int(cx + rad) + 1, int(cy + rad) + 1, 4});
        if (b.mount) {
            const double ring = (rad - 2) / (c.Perspective() ? 1.3 : 1.0) * 2.1 + 2;
            boxes.push_back({int(cx - ring), int(cy - ring), int(cx + ring) + 1, int(cy + ring) + 1, 2});
        }
    }
    ParallelFor(0, c.height_px, [&](int64_t y) {
        for (int x = 0; x < c.width_px; ++x) {
            int S = 1;
            for (const Box& bx : boxes)
                if (x >= bx.x0 && x <= bx.x1 && y >= bx.y0 && y <= bx.y1)
                    S = std::max(S, bx.samples);
            double sum[3] = {0, 0, 0};
            for (int j = 0; j < S; ++j)
                for (int i = 0; i < S; ++i) {
                    const Ray r = CameraRay(c, x + (i + 0.5) / S, double(y) + (j + 0.5) / S);
                    const double v = Shade(s, L, r);
                    for (int ch = 0; ch < 3; ++ch)
                        sum[ch] += v;
                }
            const double rx = (x + 0.5) / c.width_px - 0.5, ry = (y + 0.5) / c.height_px - 0.5;
            const double rc = 0.25 * (1.0 + double(c.height_px) * c.height_px / (double(c.width_px) * c.width_px));
            const double vig = 1.0 - s.vignetting * (rx * rx + ry * ry * c.height_px * c.height_px / (double(c.width_px) * c.width_px)) / rc;
            for (int ch = 0; ch < 3; ++ch)
                img.at(x, int(y), ch) = float(sum[ch] / (S * S) * s.gain * vig);
        }
    });
    std::mt19937_64 rng(s.seed * 0x9E3779B97F4A7C15ull + stream);
    std::normal_distribution<float> g(0.0f, float(s.noise_sigma));
    for (float& v : img.pixels) {
        if (s.noise_sigma > 0.0)
            v += g(rng);
        v = std::clamp(v, 0.0f, 1.0f);
        if (s.quantize8)
            v = std::round(v * 255.0f) / 255.0f;
    }
    return img;
}

DomeScene LoadDomeScene(const std::string& path) {
    nlohmann::json j = JsonReader::ParseFile(path);
    JsonReader r(j, path);
    r.CheckKeys({"camera", "spheres", "label", "lamp", "lights", "noise", "quantize", "gain", "seed", "unlit_led",
                 "vignetting"});
    DomeScene s;
    if (r.Has("camera")) {
        JsonReader c = r.At("camera");
        c.CheckKeys({"resolution", "distance_mm", "focal_mm", "sensor_mm", "field_width_mm"});
        if (c.Has("resolution")) {
            auto res = c.At("resolution").Numbers<2>(16, 16384);
            s.camera.width_px = int(res[0]);
            s.camera.height_px = int(res[1]);
        }
        s.camera.distance_mm = c.Number("distance_mm", s.camera.distance_mm, 10, 1e5);
        s.camera.focal_mm = c.Number("focal_mm", 0.0, 0.0, 2000);
        s.camera.sensor_mm = c.Number("sensor_mm", s.camera.sensor_mm, 1, 100);
        s.camera.field_width_mm = c.Number("field_width_mm", s.camera.field_width_mm, 1, 1e5);
    }
    JsonReader balls = r.At("spheres");
    if (balls.Size() > 16)
        balls.Fail("at most 16 spheres");
    for (size_t i = 0; i < balls.Size(); ++i) {
        JsonReader b = balls.At(i);
        b.CheckKeys({"center_mm", "radius_mm", "material", "shininess", "mount"});
        DomeBall ball;
        auto c = b.At("center_mm").Numbers<2>(-1e5, 1e5);
        ball.x_mm = c[0];
        ball.y_mm = c[1];
        ball.radius_mm = b.Number("radius_mm", ball.radius_mm, 0.1, 1e4);
        const std::string m = b.String("material", "black");
        if (m != "black" && m != "chrome")
            b.At("material").Fail("expected \"black\" or \"chrome\"");
        ball.kind = m == "chrome" ? BallKind::Chrome : BallKind::Black;
        ball.shininess = b.Number("shininess", ball.shininess, 1, 1e5);
        ball.mount = b.Bool("mount", false);
        s.balls.push_back(ball);
    }
    if (r.Has("label")) {
        JsonReader l = r.At("label");
        l.CheckKeys({"rect_mm"});
        auto a = l.At("rect_mm").Numbers<4>(-1e5, 1e5);
        std::copy(a.begin(), a.end(), s.label_mm);
        s.label = true;
    }
    if (r.Has("lamp")) {
        if (r.Raw()["lamp"].is_boolean()) {
            s.lamp = r.At("lamp").Bool();
        } else {
            JsonReader l = r.At("lamp");
            l.CheckKeys({"direction"});
            s.lamp_direction = Normalize(l.At("direction").Vector3());
        }
    }
    s.noise_sigma = r.Number("noise", 0.0, 0.0, 0.5);
    s.quantize8 = r.Bool("quantize", false);
    s.gain = r.Number("gain", 1.0, 1e-3, 1e3);
    s.unlit_led = r.Number("unlit_led", 0.0, 0.0, 10.0);
    s.vignetting = r.Number("vignetting", 0.0, 0.0, 0.9);
    s.seed = uint64_t(r.Int("seed", 1, 0, 1 << 30));
    JsonReader L = r.At("lights");
    L.CheckKeys({"list", "count", "zenith_deg", "distance_mm", "source_mm", "source_deg", "seed"});
    const double dist = L.Number("distance_mm", 0.0, 0.0, 1e5);
    s.source_mm = L.Number("source_mm", s.source_mm, 0.01, 1e3);
    s.source_deg = L.Number("source_deg", s.source_deg, 0.01, 20);
    if (L.Has("list")) {
        JsonReader list = L.At("list");
        if (list.Size() < 1 || list.Size() > 10000)
            list.Fail("expected 1 to 10000 lights");
        for (size_t i = 0; i < list.Size(); ++i) {
            const Vec3 d = list.At(i).Vector3();
            if (!(Length(d) > 1e-9) || d.z <= 0.0)
                list.At(i).Fail("a light above the table (z > 0) expected");
            s.lights.push_back({dist > 0 ? Normalize(d) * dist : Normalize(d), dist > 0, 1.0});
        }
    } else {
        const int n = L.Int("count", 40, 1, 10000);
        auto z = L.Has("zenith_deg") ? L.At("zenith_deg").Numbers<2>(0, 89.9) : std::array<double, 2>{10, 80};
        if (z[1] < z[0])
            L.At("zenith_deg").Fail("expected [min, max]");
        std::mt19937_64 rng(uint64_t(L.Int("seed", 3, 0, 1 << 30)));
        std::uniform_real_distribution<double> jit(-0.5, 0.5);
        for (int i = 0; i < n; ++i) {
            // A spiral over the zenith range, evenly spread in azimuth (golden angle), jittered.
            const double t = n == 1 ? 0.5 : (i + 0.5 + 0.6 * jit(rng)) / n;
            const double th = (z[0] + (z[1] - z[0]) * std::clamp(t, 0.0, 1.0)) * kPi / 180.0;
            const double ph = i * 2.399963229728653 + 0.3 * jit(rng);
            const Vec3 d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
            s.lights.push_back({dist > 0 ? d * dist : d, dist > 0, 1.0});
        }
    }
    return s;
}

}  // namespace screenlit
