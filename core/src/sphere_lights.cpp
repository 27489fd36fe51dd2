// SPDX-License-Identifier: MIT
// screenlit — light directions from glossy spheres in the photos (sphere_lights.h,
// docs/lights.md).
//
//  1. One pass over the stack: the per-pixel maximum M and mean A of the luminance.
//  2. Spheres (auto): pixels bright in one photo and dark on average ((M − A)/A large) are
//     highlights; clustered, each cluster is the trail of one sphere's highlight. The circle
//     around it is searched on M (the table around a sphere is lit in some photo, the sphere's
//     rim in none), then fitted sub-pixel to edge points found along rays (robust circle fit;
//     in a pinhole camera a cone of rays, whose image is an ellipse).
//  3. A second pass reads each sphere's crop from every photo. What does not move (a chrome
//     ball's reflections of the camera, a lamp, the room) is the per-pixel median; the light's
//     highlight is the compact blob above it, at half its peak. Its centre is the mean normal
//     of the blob per solid angle: exact for any lobe symmetric about the half vector,
//     clipped or not (an image-space centroid is biased towards the sphere's centre by
//     foreshortening, ~0.4° for a clipped highlight at 40°).
//  4. The direction is the mirror reflection of the view ray at that normal.
#include "screenlit/sphere_lights.h"

#include "parallel.h"
#include "raster.h"

#include <Eigen/Dense>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <cstdio>
#include <mutex>
#include <numeric>

#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"

namespace screenlit {

namespace {

struct Gray {
    int w = 0, h = 0;
    std::vector<float> v;
    float At(int x, int y) const { return v[size_t(y) * w + x]; }
    // Bilinear at continuous position (pixel centres at i + 0.5), clamped to the image.
    float Sample(double x, double y) const {
        const double fx = std::clamp(x - 0.5, 0.0, double(w - 1)), fy = std::clamp(y - 0.5, 0.0, double(h - 1));
        const int x0 = std::min(int(fx), w - 2 < 0 ? 0 : w - 2), y0 = std::min(int(fy), h - 2 < 0 ? 0 : h - 2);
        const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
        const float ax = float(fx - x0), ay = float(fy - y0);
        return (At(x0, y0) * (1 - ax) + At(x1, y0) * ax) * (1 - ay) + (At(x0, y1) * (1 - ax) + At(x1, y1) * ax) * ay;
    }
};

inline float Luma(const float* p) { return 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2]; }

std::string Fmt(const char* f, double a, double b, double c = 0) {
    char buf[160];
    std::snprintf(buf, sizeof buf, f, a, b, c);
    return buf;
}

// The camera: orthographic, or a pinhole of F pixels at the image centre looking down −z.
struct Camera {
    int W = 0, H = 0;
    double F = 0.0;  // 0: orthographic
    bool Persp() const { return F > 0.0; }
    Vec3 Ray(double px, double py) const { return Normalize(Vec3((px - W / 2.0) / F, -(py - H / 2.0) / F, -1.0)); }
    void Project(Vec3 d, double& px, double& py) const {
        px = W / 2.0 + F * d.x / -d.z;
        py = H / 2.0 - F * d.y / -d.z;
    }
};

// The sphere's normal and the view vector (towards the camera) at image position (px, py);
// false outside the silhouette. Perspective: the sphere in units of its centre's distance.
bool NormalAt(const SphereFit& s, const Camera& cam, double px, double py, Vec3& n, Vec3& v) {
    if (!cam.Persp()) {
        const double nx = (px - s.circle.x) / s.circle.r, ny = -(py - s.circle.y) / s.circle.r;
        const double q = 1.0 - nx * nx - ny * ny;
        if (q <= 0.0)
            return false;
        n = Vec3(nx, ny, std::sqrt(q));
        v = Vec3(0, 0, 1);
        return true;
    }
    const Vec3 d = cam.Ray(px, py);
    const double b = Dot(d, s.axis), q = s.sin_half * s.sin_half - (1.0 - b * b);
    if (q <= 0.0)
        return false;
    const double t = b - std::sqrt(q);
    n = (d * t - s.axis) / s.sin_half;
    v = -d;
    return true;
}

// ---- circle and cone fits --------------------------------------------------------------

struct Pt {
    double x, y;
};

bool FitCircleKasa(const std::vector<Pt>& p, SphereCircle& c) {
    if (p.size() < 5)
        return false;
    Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
    Eigen::Vector3d b = Eigen::Vector3d::Zero();
    const double mx = std::accumulate(p.begin(), p.end(), 0.0, [](double s, Pt q) { return s + q.x; }) / p.size();
    const double my = std::accumulate(p.begin(), p.end(), 0.0, [](double s, Pt q) { return s + q.y; }) / p.size();
    for (const Pt& q : p) {
        const double x = q.x - mx, y = q.y - my;
        const Eigen::Vector3d row(x, y, 1.0);
        A += row * row.transpose();
        b += row * -(x * x + y * y);
    }
    const Eigen::Vector3d s = A.ldlt().solve(b);
    const double cx = -s[0] / 2, cy = -s[1] / 2, r2 = cx * cx + cy * cy - s[2];
    if (!(r2 > 0.0))
        return false;
    c = {cx + mx, cy + my, std::sqrt(r2)};
    return true;
}

// Geometric circle fit (Gauss–Newton from `c`) with outliers beyond 3 robust sigmas
// (at least 0.5 px) dropped; returns the inliers' RMS residual.
double FitCircleRobust(std::vector<Pt> p, SphereCircle& c, int& used) {
    double rms = 0.0;
    for (int round = 0; round < 4; ++round) {
        for (int it = 0; it < 8; ++it) {
            Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
            Eigen::Vector3d Jtr = Eigen::Vector3d::Zero();
            for (const Pt& q : p) {
                const double dx = q.x - c.x, dy = q.y - c.y, d = std::max(1e-9, std::hypot(dx, dy));
                const Eigen::Vector3d J(-dx / d, -dy / d, -1.0);
                const double r = d - c.r;
                JtJ += J * J.transpose();
                Jtr += J * r;
            }
            const Eigen::Vector3d step = JtJ.ldlt().solve(-Jtr);
            c.x += step[0];
            c.y += step[1];
            c.r += step[2];
            if (step.norm() < 1e-6)
                break;
        }
        std::vector<double> res;
        for (const Pt& q : p)
            res.push_back(std::abs(std::hypot(q.x - c.x, q.y - c.y) - c.r));
        const double mad = Median(res) * 1.4826;
        const double lim = std::max(0.5, 3.0 * mad);
        std::vector<Pt> keep;
        double ss = 0.0;
        for (size_t i = 0; i < p.size(); ++i)
            if (res[i] <= lim) {
                keep.push_back(p[i]);
                ss += res[i] * res[i];
            }
        rms = keep.empty() ? 1e9 : std::sqrt(ss / keep.size());
        const bool done = keep.size() == p.size();
        p.swap(keep);
        if (done || p.size() < 8)
            break;
    }
    used = int(p.size());
    return rms;
}

// A cone of rays (axis a, half angle asin(sin_half)) through the rays of the edge points.
void FitCone(const std::vector<Pt>& p, const Camera& cam, SphereFit& s) {
    std::vector<Vec3> rays;
    for (const Pt& q : p)
        rays.push_back(cam.Ray(q.x, q.y));
    Vec3 a = cam.Ray(s.circle.x, s.circle.y);
    double beta = 0.0;
    for (const Vec3& d : rays)
        beta += std::acos(std::clamp(Dot(d, a), -1.0, 1.0)) / rays.size();
    for (int round = 0; round < 3; ++round) {
        for (int it = 0; it < 10; ++it) {
            // Tangent basis at a.
            const Vec3 e1 = Normalize(Cross(a, std::abs(a.x) < 0.9 ? Vec3(1, 0, 0) : Vec3(0, 1, 0)));
            const Vec3 e2 = Cross(a, e1);
            Eigen::Matrix3d JtJ = Eigen::Matrix3d::Zero();
            Eigen::Vector3d Jtr = Eigen::Vector3d::Zero();
            for (const Vec3& d : rays) {
                const double c = std::clamp(Dot(d, a), -1.0, 1.0), ang = std::acos(c);
                const double sn = std::max(1e-9, std::sin(ang));
                // d ang / d u = −(d·e1)/sin(ang) for a → a + u e1.
                const Eigen::Vector3d J(-Dot(d, e1) / sn, -Dot(d, e2) / sn, -1.0);
                const double r = ang - beta;
                JtJ += J * J.transpose();
                Jtr += J * r;
            }
            const Eigen::Vector3d st = JtJ.ldlt().solve(-Jtr);
            a = Normalize(a + e1 * st[0] + e2 * st[1]);
            beta += st[2];
            if (st.norm() < 1e-10)
                break;
        }
        std::vector<double> res;
        for (const Vec3& d : rays)
            res.push_back(std::abs(std::acos(std::clamp(Dot(d, a), -1.0, 1.0)) - beta));
        const double lim = std::max(0.5 / cam.F, 3.0 * 1.4826 * Median(res));
        std::vector<Vec3> keep;
        for (size_t i = 0; i < rays.size(); ++i)
            if (res[i] <= lim)
                keep.push_back(rays[i]);
        const bool done = keep.size() == rays.size();
        rays.swap(keep);
        if (done || rays.size() < 8)
            break;
    }
    s.axis = a;
    s.sin_half = std::sin(beta);
    double px, py;
    cam.Project(a, px, py);
    double rsum = 0.0, ss = 0.0;
    std::vector<double> rs;
    for (const Vec3& d : rays) {
        double qx, qy;
        cam.Project(d, qx, qy);
        rs.push_back(std::hypot(qx - px, qy - py));
        const double r = (std::acos(std::clamp(Dot(d, a), -1.0, 1.0)) - beta) * cam.F;
        ss += r * r;
    }
    for (double r : rs)
        rsum += r;
    s.circle = {px, py, rs.empty() ? s.circle.r : rsum / rs.size()};
    s.edge_rms_px = rays.empty() ? 1e9 : std::sqrt(ss / rays.size());
    s.edge_points = int(rays.size());
}

// The silhouette's distance from the projected centre along direction (ux, uy), for a cone.
double ConeRadiusAlong(const SphereFit& s, const Camera& cam, double ux, double uy) {
    const double beta = std::asin(s.sin_half);
    double lo = 0.2 * s.circle.r, hi = 3.0 * s.circle.r;
    for (int i = 0; i < 50; ++i) {
        const double t = 0.5 * (lo + hi);
        const Vec3 d = cam.Ray(s.circle.x + t * ux, s.circle.y + t * uy);
        (std::acos(std::clamp(Dot(d, s.axis), -1.0, 1.0)) < beta ? lo : hi) = t;
    }
    return 0.5 * (lo + hi);
}

// Edge points of the silhouette on M along rays from the centre, each within ±w of the
// expected radius, at the strongest step of the expected polarity (sub-pixel, parabola).
std::vector<Pt> EdgePoints(const Gray& M, const SphereFit& s, const Camera& cam, double pol, double& strength) {
    const SphereCircle& c = s.circle;
    const int K = std::clamp(int(2 * kPi * c.r), 64, 1440);
    const double w = std::max(3.0, 0.12 * c.r), step = 0.25, h = 0.75;
    std::vector<Pt> pts;
    std::vector<double> peaks;
    std::vector<double> g;
    for (int k = 0; k < K; ++k) {
        const double th = 2 * kPi * (k + 0.5) / K, ux = std::cos(th), uy = std::sin(th);
        const double t0 = cam.Persp() && s.sin_half > 0.0 ? ConeRadiusAlong(s, cam, ux, uy) : c.r;
        const int n = int(2 * w / step) + 1;
        g.assign(size_t(n), 0.0);
        int best = -1;
        for (int i = 0; i < n; ++i) {
            const double t = t0 - w + i * step;
            g[size_t(i)] = pol * (M.Sample(c.x + (t + h) * ux, c.y + (t + h) * uy) - M.Sample(c.x + (t - h) * ux, c.y + (t - h) * uy));
            if (best < 0 || g[size_t(i)] > g[size_t(best)])
                best = i;
        }
        if (best <= 0 || best >= n - 1 || g[size_t(best)] <= 0.0)
            continue;
        const double a = g[size_t(best - 1)], b = g[size_t(best)], d = g[size_t(best + 1)];
        const double den = a - 2 * b + d;
        const double off = den < 0.0 ? std::clamp(0.5 * (a - d) / den, -0.5, 0.5) : 0.0;
        const double t = t0 - w + (best + off) * step;
        pts.push_back({c.x + t * ux, c.y + t * uy});
        peaks.push_back(b);
    }
    // Keep the points whose step is a real edge (not noise where a shadow hides it).
    const double med = Median(peaks);
    std::vector<Pt> keep;
    for (size_t i = 0; i < pts.size(); ++i)
        if (peaks[i] >= 0.3 * med)
            keep.push_back(pts[i]);
    strength = med;
    return keep;
}

double CircleScore(const Gray& M, double cx, double cy, double r, double delta, double* pol = nullptr) {
    constexpr int K = 64;
    double s = 0.0;
    for (int k = 0; k < K; ++k) {
        const double th = 2 * kPi * (k + 0.5) / K, ux = std::cos(th), uy = std::sin(th);
        s += M.Sample(cx + (r + delta) * ux, cy + (r + delta) * uy) - M.Sample(cx + (r - delta) * ux, cy + (r - delta) * uy);
    }
    if (pol)
        *pol = s >= 0.0 ? 1.0 : -1.0;
    return std::abs(s) / K;
}

// Refines a circle (a detection or a hint) to the silhouette: search, then sub-pixel fit.
SphereFit RefineSphere(const Gray& M, const Camera& cam, SphereCircle guess, double search_px) {
    SphereCircle best = guess;
    double bscore = -1.0;
    for (int level = 0; level < 2; ++level) {
        const double g = level == 0 ? std::max(1.0, search_px / 10.0) : std::max(0.25, search_px / 40.0);
        const double span = level == 0 ? search_px : 2 * std::max(1.0, search_px / 10.0);
        const SphereCircle c0 = best;
        for (double dx = -span; dx <= span + 1e-9; dx += g)
            for (double dy = -span; dy <= span + 1e-9; dy += g)
                for (double dr = -span; dr <= span + 1e-9; dr += g) {
                    const double r = c0.r + dr;
                    if (r < 4.0)
                        continue;
                    const double sc = CircleScore(M, c0.x + dx, c0.y + dy, r, std::max(1.5, g));
                    if (sc > bscore) {
                        bscore = sc;
                        best = {c0.x + dx, c0.y + dy, r};
                    }
                }
    }
    SphereFit s;
    s.circle = best;
    double pol = 1.0;
    CircleScore(M, best.x, best.y, best.r, 1.5, &pol);
    for (int iter = 0; iter < 3; ++iter) {
        double strength = 0.0;
        std::vector<Pt> pts = EdgePoints(M, s, cam, pol, strength);
        if (pts.size() < 16) {
            s.edge_points = int(pts.size());
            s.edge_rms_px = 1e9;
            return s;
        }
        if (cam.Persp()) {
            if (iter == 0) {
                SphereCircle c = s.circle;
                FitCircleKasa(pts, c);
                int used = 0;
                FitCircleRobust(pts, c, used);
                s.circle = c;
            }
            FitCone(pts, cam, s);
        } else {
            SphereCircle c = s.circle;
            if (!FitCircleKasa(pts, c))
                break;
            s.edge_rms_px = FitCircleRobust(pts, c, s.edge_points);
            s.circle = c;
        }
    }
    return s;
}

// ---- detection ---------------------------------------------------------------------------

struct Candidate {
    SphereCircle guess;
    double search = 0.0;
    std::vector<Pt> trail;
};

std::vector<Candidate> FindTrails(const Gray& M, const Gray& A, size_t n_photos) {
    const int W = M.w, H = M.h;
    const float mmax = *std::max_element(M.v.begin(), M.v.end());
    const float floor = 0.01f * mmax;
    const double need = std::max(3.0, double(n_photos) / 8.0);
    const int f = std::max(1, int(std::lround(std::max(W, H) / 256.0)));
    const int cw = (W + f - 1) / f, ch = (H + f - 1) / f;
    std::vector<uint8_t> cell(size_t(cw) * ch, 0);
    std::vector<Pt> spiky;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float m = M.At(x, y), a = A.At(x, y);
            if (m > 0.25f * mmax && (m - a) / (a + floor) > need) {
                cell[size_t(y / f) * cw + x / f] = 1;
                spiky.push_back({x + 0.5, y + 0.5});
            }
        }
    // Dilate by two cells, then 8-connected components.
    std::vector<uint8_t> dil(cell.size(), 0);
    for (int y = 0; y < ch; ++y)
        for (int x = 0; x < cw; ++x)
            if (cell[size_t(y) * cw + x])
                for (int dy = -2; dy <= 2; ++dy)
                    for (int dx = -2; dx <= 2; ++dx) {
                        const int xx = x + dx, yy = y + dy;
                        if (xx >= 0 && yy >= 0 && xx < cw && yy < ch)
                            dil[size_t(yy) * cw + xx] = 1;
                    }
    std::vector<int> label(dil.size(), -1);
    int nlab = 0;
    for (size_t i = 0; i < dil.size(); ++i) {
        if (!dil[i] || label[i] >= 0)
            continue;
        std::vector<size_t> stack{i};
        label[i] = nlab;
        Flood(stack, cw, ch, true, [&](size_t k) { return dil[k] && label[k] < 0 ? (label[k] = nlab, true) : false; });
        ++nlab;
    }
    std::vector<std::vector<Pt>> groups(static_cast<size_t>(nlab));
    for (const Pt& p : spiky)
        groups[size_t(label[size_t(int(p.y) / f) * cw + int(p.x) / f])].push_back(p);
    std::vector<Candidate> out;
    for (auto& g : groups) {
        if (g.size() < 3)
            continue;
        std::vector<double> xs, ys;
        for (const Pt& p : g) {
            xs.push_back(p.x);
            ys.push_back(p.y);
        }
        std::sort(xs.begin(), xs.end());
        std::sort(ys.begin(), ys.end());
        auto q = [](const std::vector<double>& v, double t) { return v[size_t(t * (v.size() - 1))]; };
        const double x0 = q(xs, 0.02), x1 = q(xs, 0.98), y0 = q(ys, 0.02), y1 = q(ys, 0.98);
        const double s = std::max({x1 - x0, y1 - y0, 4.0});
        // Coarse search: the circle around the trail that M shows as an edge.
        const double g_step = std::max(1.0, s / 20.0);
        double best = -1.0;
        SphereCircle bc;
        std::vector<Pt> sample;
        for (size_t i = 0; i < g.size(); i += std::max<size_t>(1, g.size() / 200))
            sample.push_back(g[i]);
        const double rmax = std::min(3.0 * s + 10.0, std::min(W, H) / 2.0);
        for (double cx = x0 - 0.6 * s; cx <= x1 + 0.6 * s; cx += g_step)
            for (double cy = y0 - 0.6 * s; cy <= y1 + 0.6 * s; cy += g_step)
                for (double r = std::max(5.0, s / 1.5); r <= rmax; r += g_step) {
                    size_t outside = 0;
                    for (const Pt& p : sample)
                        outside += std::hypot(p.x - cx, p.y - cy) > r;
                    if (outside * 20 > sample.size())
                        continue;
                    const double sc = CircleScore(M, cx, cy, r, std::max(1.5, g_step));
                    if (sc > best) {
                        best = sc;
                        bc = {cx, cy, r};
                    }
                }
        if (best <= 0.0)
            continue;
        out.push_back(Candidate{bc, g_step, std::move(g)});
    }
    return out;
}

// A pixel of a sphere's crop inside its silhouette: its index in the crop, the sphere's normal
// and the view vector there, and whether it lies within 1.5 px of the silhouette.
struct DiskPx {
    int idx;
    Vec3 n, v;
    bool rim;
};

}  // namespace

SphereLightsResult EstimateLights(const std::vector<std::string>& photos, const SphereLightsOptions& opt,
                                  const ProgressFn& progress) {
    if (photos.empty())
        throw Error("lights: no photos");
    PhotoStack stack(photos, opt.encoding, opt.decode);
    const int W = stack.Width(), H = stack.Height();
    const size_t N = stack.Count();
    Camera cam{W, H, 0.0};
    if (opt.focal_mm > 0.0 && opt.sensor_mm > 0.0)
        cam.F = opt.focal_mm * W / opt.sensor_mm;
    SphereLightsResult res;
    res.width = W;
    res.height = H;
    const size_t total = 2 * N;
    std::atomic<size_t> done{0};
    auto tick = [&] {
        const size_t d = ++done;
        if (progress)
            progress(d, total);
    };

    // 1. The maximum and the mean of the luminance.
    Gray M{W, H, std::vector<float>(size_t(W) * H, 0.0f)}, A{W, H, std::vector<float>(size_t(W) * H, 0.0f)};
    {
        std::mutex mu;
        const int band = 128;
        ParallelFor(0, int64_t(N), [&](int64_t i) {
            std::vector<float> buf;
            std::vector<float> y;
            for (int y0 = 0; y0 < H; y0 += band) {
                const int rows = std::min(band, H - y0);
                buf.resize(size_t(rows) * W * 3);
                stack.ReadRows(size_t(i), y0, rows, buf.data());
                y.resize(size_t(rows) * W);
                for (size_t k = 0; k < y.size(); ++k)
                    y[k] = Luma(&buf[k * 3]);
                std::lock_guard<std::mutex> lock(mu);
                float* m = &M.v[size_t(y0) * W];
                float* a = &A.v[size_t(y0) * W];
                for (size_t k = 0; k < y.size(); ++k) {
                    m[k] = std::max(m[k], y[k]);
                    a[k] += y[k] / float(N);
                }
            }
            tick();
        });
    }

    // 2. The spheres.
    std::vector<SphereFit> spheres;
    std::vector<std::string> rejected;
    if (!opt.spheres.empty()) {
        for (const SphereCircle& c : opt.spheres) {
            if (!(c.r >= 4.0))
                throw Error(Fmt("--sphere %.1f,%.1f,%.1f: the radius must be at least 4 pixels", c.x, c.y, c.r));
            SphereFit s;
            s.circle = c;
            if (!opt.exact)
                s = RefineSphere(M, cam, c, std::max(2.0, 0.15 * c.r));
            else if (cam.Persp()) {
                s.axis = cam.Ray(c.x, c.y);
                s.sin_half = std::sin(std::atan(c.r / cam.F));
            }
            spheres.push_back(s);
        }
    } else {
        if (N < 4)
            throw Error("lights: finding the spheres needs at least 4 photos (" + std::to_string(N) +
                        " given); give the circle with --sphere x,y,r");
        for (const Candidate& c : FindTrails(M, A, N)) {
            SphereFit s = RefineSphere(M, cam, c.guess, 2.0 * c.search);
            const double tol = std::max(1.0, 0.03 * s.circle.r);
            if (s.edge_points < 32 || s.edge_rms_px > tol || s.circle.r < 8.0) {
                // (Under 8 px a "circle" is the edge of a highlight itself, and a sphere that
                // small would give directions no better than a few degrees.)
                rejected.push_back(Fmt("(%.0f, %.0f)", c.guess.x, c.guess.y) + ": no round silhouette around its highlights");
                continue;
            }
            // Two trails on one sphere (two monitors flanking the camera light its two sides):
            // the same circle twice; the better fit stays.
            bool same = false;
            for (SphereFit& o : spheres)
                if (std::hypot(o.circle.x - s.circle.x, o.circle.y - s.circle.y) < 0.5 * std::min(o.circle.r, s.circle.r) &&
                    std::abs(o.circle.r - s.circle.r) < 0.2 * std::max(o.circle.r, s.circle.r)) {
                    same = true;
                    if (s.edge_rms_px < o.edge_rms_px)
                        o = s;
                }
            if (!same)
                spheres.push_back(s);
        }
        if (spheres.empty())
            throw Error(photos[0] + " (and the other " + std::to_string(N - 1) +
                        " photos): no sphere found — looked for compact highlights that move from photo to photo inside "
                        "a round silhouette" +
                        (rejected.empty() ? std::string(" and found no moving highlight")
                                          : "; rejected " + rejected[0]) +
                        "; give it with --sphere x,y,r (pixels)");
    }
    for (const SphereFit& s : spheres) {
        const SphereCircle& c = s.circle;
        if (c.x - c.r < 1.0 || c.y - c.r < 1.0 || c.x + c.r > W - 1.0 || c.y + c.r > H - 1.0)
            throw Error(photos[0] + Fmt(": the sphere at (%.1f, %.1f) of radius %.1f px", c.x, c.y, c.r) +
                        " crosses the image edge (" + std::to_string(W) + "x" + std::to_string(H) +
                        "): its rim cannot be fitted; frame the sphere whole");
        if (!opt.exact && !opt.spheres.empty() && (s.edge_points < 16 || s.edge_rms_px > std::max(1.5, 0.05 * c.r)))
            throw Error(photos[0] + Fmt(": no round silhouette near the --sphere circle (%.1f, %.1f, r %.1f)", c.x, c.y, c.r) +
                        "; check the circle, or give it as it is with --sphere-exact");
    }

    // 3. Each sphere's crop from every photo (and the intensity region's mean).
    struct Crop {
        int x0, y0, w, h;
        std::vector<float> y;  // N × h × w
    };
    std::vector<Crop> crops;
    int ya = H, yb = 0;
    for (const SphereFit& s : spheres) {
        Crop c;
        c.x0 = std::max(0, int(std::floor(s.circle.x - s.circle.r * 1.02 - 2)));
        c.y0 = std::max(0, int(std::floor(s.circle.y - s.circle.r * 1.02 - 2)));
        const int x1 = std::min(W, int(std::ceil(s.circle.x + s.circle.r * 1.02 + 2)));
        const int y1 = std::min(H, int(std::ceil(s.circle.y + s.circle.r * 1.02 + 2)));
        c.w = x1 - c.x0;
        c.h = y1 - c.y0;
        if (double(c.w) * c.h * N > 3e8)
            throw Error(photos[0] + Fmt(": a sphere of radius %.0f px in %.0f photos is more than this command holds (1.2 GB of crops)", s.circle.r, double(N)));
        c.y.assign(size_t(c.w) * c.h * N, 0.0f);
        ya = std::min(ya, c.y0);
        yb = std::max(yb, y1);
        crops.push_back(std::move(c));
    }
    const bool roi = opt.intensity_roi[2] > 0 && opt.intensity_roi[3] > 0;
    if (roi) {
        const int* r = opt.intensity_roi;
        if (r[0] < 0 || r[1] < 0 || r[0] + r[2] > W || r[1] + r[3] > H)
            throw Error(photos[0] + ": the intensity region leaves the " + std::to_string(W) + "x" + std::to_string(H) + " image");
        ya = std::min(ya, r[1]);
        yb = std::max(yb, r[1] + r[3]);
    }
    std::vector<double> roi_mean(N, 0.0);
    ParallelFor(0, int64_t(N), [&](int64_t i) {
        std::vector<float> buf;
        const int band = 128;
        double rsum = 0.0;
        for (int y0 = ya; y0 < yb; y0 += band) {
            const int rows = std::min(band, yb - y0);
            buf.resize(size_t(rows) * W * 3);
            stack.ReadRows(size_t(i), y0, rows, buf.data());
            for (Crop& c : crops)
                for (int y = std::max(y0, c.y0); y < std::min(y0 + rows, c.y0 + c.h); ++y)
                    for (int x = 0; x < c.w; ++x)
                        c.y[(size_t(i) * c.h + (y - c.y0)) * c.w + x] = Luma(&buf[(size_t(y - y0) * W + c.x0 + x) * 3]);
            if (roi) {
                const int* r = opt.intensity_roi;
                for (int y = std::max(y0, r[1]); y < std::min(y0 + rows, r[1] + r[3]); ++y)
                    for (int x = r[0]; x < r[0] + r[2]; ++x)
                        rsum += Luma(&buf[(size_t(y - y0) * W + x) * 3]);
            }
        }
        if (roi)
            roi_mean[size_t(i)] = rsum / (double(opt.intensity_roi[2]) * opt.intensity_roi[3]);
        tick();
    });

    // 4. The highlights.
    const float clip = *std::max_element(M.v.begin(), M.v.end());
    res.highlights.assign(N, std::vector<PhotoHighlight>(spheres.size()));
    for (size_t si = 0; si < spheres.size(); ++si) {
        const SphereFit& s = spheres[si];
        const Crop& c = crops[si];
        // The disk: pixels whose centre is inside the silhouette, with their normal and weight.
        std::vector<DiskPx> disk;
        std::vector<int> where(size_t(c.w) * c.h, -1);
        for (int y = 0; y < c.h; ++y)
            for (int x = 0; x < c.w; ++x) {
                const double px = c.x0 + x + 0.5, py = c.y0 + y + 0.5;
                Vec3 n, v;
                if (!NormalAt(s, cam, px, py, n, v))
                    continue;
                // Within 1.5 px of the silhouette: a blob that reaches it is cut off.
                Vec3 n2, v2;
                const double dx = px - s.circle.x, dy = py - s.circle.y, d = std::max(1e-9, std::hypot(dx, dy));
                const bool rim = !NormalAt(s, cam, px + 1.5 * dx / d, py + 1.5 * dy / d, n2, v2);
                where[size_t(y) * c.w + x] = int(disk.size());
                disk.push_back({y * c.w + x, n, v, rim});
            }
        if (disk.size() < 9)
            throw Error(photos[0] + Fmt(": the sphere at (%.1f, %.1f) of radius %.1f px covers too few pixels", s.circle.x, s.circle.y, s.circle.r));
        // What does not move: the second-darkest value per pixel, not the median: a broad
        // highlight (a large monitor patch, a soft lobe) covers a pixel in most photos of a
        // shoot. The second, so that one photo whose light did not fire leaves it as it is.
        std::vector<float> med(disk.size());
        {
            std::vector<float> vals(N);
            const size_t q = N >= 6 ? 1 : 0;
            for (size_t k = 0; k < disk.size(); ++k) {
                for (size_t i = 0; i < N; ++i)
                    vals[i] = c.y[i * c.w * c.h + size_t(disk[k].idx)];
                std::nth_element(vals.begin(), vals.begin() + long(q), vals.end());
                med[k] = vals[q];
            }
        }
        std::vector<double> peaks(N, 0.0);
        ParallelFor(0, int64_t(N), [&](int64_t i) {
            PhotoHighlight& hl = res.highlights[size_t(i)][si];
            const float* img = &c.y[size_t(i) * c.w * c.h];
            std::vector<double> D(disk.size());
            for (size_t k = 0; k < disk.size(); ++k)
                D[k] = double(img[disk[k].idx]) - med[k];
            std::vector<double> absd(D.size());
            for (size_t k = 0; k < D.size(); ++k)
                absd[k] = std::abs(D[k]);
            const double sigma = 1.4826 * Median(absd);
            const size_t pk = size_t(std::max_element(D.begin(), D.end()) - D.begin());
            const double peak = D[pk];
            peaks[size_t(i)] = peak;
            if (!(peak > std::max(10.0 * sigma, 0.02))) {
                hl.problem = "no highlight";
                return;
            }
            const double tau = 0.5 * peak;
            // Components above half the peak.
            std::vector<int> comp(disk.size(), -1);
            std::vector<double> comp_peak;
            std::vector<size_t> comp_size, comp_at;
            for (size_t k0 = 0; k0 < disk.size(); ++k0) {
                if (D[k0] <= tau || comp[k0] >= 0)
                    continue;
                const int id = int(comp_peak.size());
                comp_peak.push_back(D[k0]);
                comp_size.push_back(0);
                comp_at.push_back(k0);
                comp[k0] = id;
                // Over the crop's grid; where[] maps it to the disk (−1 outside the silhouette).
                std::vector<size_t> stack{size_t(disk[k0].idx)};
                Flood(
                    stack, c.w, c.h, true,
                    [&](size_t j) {
                        const int k = where[j];
                        return k >= 0 && comp[size_t(k)] < 0 && D[size_t(k)] > tau ? (comp[size_t(k)] = id, true) : false;
                    },
                    [&](size_t j) {
                        const size_t k = size_t(where[j]);
                        ++comp_size[size_t(id)];
                        if (D[k] > comp_peak[size_t(id)]) {
                            comp_peak[size_t(id)] = D[k];
                            comp_at[size_t(id)] = k;
                        }
                    });
            }
            const int main = comp[pk];
            for (size_t id = 0; id < comp_peak.size(); ++id) {
                if (int(id) == main || (comp_size[id] < 2 && comp_peak[id] < 0.8 * peak))
                    continue;
                const DiskPx& a = disk[pk];
                const DiskPx& b = disk[comp_at[id]];
                hl.problem = "two highlights, at (" + Fmt("%.0f, %.0f", c.x0 + a.idx % c.w + 0.5, c.y0 + a.idx / c.w + 0.5) +
                             ") and (" + Fmt("%.0f, %.0f", c.x0 + b.idx % c.w + 0.5, c.y0 + b.idx / c.w + 0.5) + ")";
                return;
            }
            // The blob's extent for its centre: grown from the half-peak component down to a
            // fifth of the peak (or 4 sigma), so that the partly lit pixels at its edge, which
            // place a small blob to a fraction of a pixel, count with their values.
            const double tau2 = std::max(0.2 * peak, 4.0 * sigma);
            std::vector<uint8_t> in(disk.size(), 0);
            std::vector<size_t> seeds;
            for (size_t k = 0; k < disk.size(); ++k)
                if (comp[k] == main) {
                    in[k] = 1;
                    seeds.push_back(size_t(disk[k].idx));
                }
            Flood(seeds, c.w, c.h, true, [&](size_t j) {
                const int k = where[j];
                return k >= 0 && !in[size_t(k)] && D[size_t(k)] > tau2 ? (in[size_t(k)] = 1, true) : false;
            });
            Vec3 acc;
            size_t at_clip = 0;
            bool rim = false;
            for (size_t k = 0; k < disk.size(); ++k) {
                if (!in[k])
                    continue;
                rim = rim || disk[k].rim;
                at_clip += img[disk[k].idx] >= 0.995f * clip;
                // Per solid angle of normals: the image area of a pixel is cos(n, v) of it.
                acc += disk[k].n * ((D[k] - tau2) / std::max(0.1, Dot(disk[k].n, disk[k].v)));
            }
            if (rim) {
                hl.problem = "highlight on the rim";
                return;
            }
            hl.normal = Normalize(acc);
            // The view vector at that normal's surface point.
            Vec3 v(0, 0, 1), P;
            if (cam.Persp()) {
                P = s.axis + hl.normal * s.sin_half;
                v = -Normalize(P);
                cam.Project(P, hl.x, hl.y);
            } else {
                hl.x = s.circle.x + hl.normal.x * s.circle.r;
                hl.y = s.circle.y - hl.normal.y * s.circle.r;
            }
            hl.direction = Normalize(MirrorLight(hl.normal, v));
            hl.clipped = at_clip >= 3;
            if (hl.direction.z <= 0.02) {
                hl.problem = "highlight gives a light at or below the horizon";
                return;
            }
            hl.ok = true;
        });
        // A photo whose highlight is a small fraction of the others' is a reflection, not the light.
        const double pm = Median(peaks);
        for (size_t i = 0; i < N; ++i)
            if (res.highlights[i][si].ok && peaks[i] < 0.05 * pm) {
                res.highlights[i][si].ok = false;
                res.highlights[i][si].problem = "no highlight (faint)";
            }
    }
    // Auto detection: a "sphere" with few good highlights was something else.
    if (opt.spheres.empty()) {
        std::vector<SphereFit> keep;
        std::vector<std::vector<PhotoHighlight>> hk(N);
        for (size_t si = 0; si < spheres.size(); ++si) {
            size_t ok = 0;
            for (size_t i = 0; i < N; ++i)
                ok += res.highlights[i][si].ok;
            if (ok * 2 < N) {
                rejected.push_back(Fmt("(%.0f, %.0f)", spheres[si].circle.x, spheres[si].circle.y) +
                                   ": a single clean highlight in " + std::to_string(ok) + " of " + std::to_string(N) + " photos");
                continue;
            }
            keep.push_back(spheres[si]);
            for (size_t i = 0; i < N; ++i)
                hk[i].push_back(res.highlights[i][si]);
        }
        if (keep.empty())
            throw Error(photos[0] + " (and the other " + std::to_string(N - 1) + " photos): no sphere found; rejected " +
                        rejected[0] + "; give it with --sphere x,y,r (pixels)");
        spheres.swap(keep);
        res.highlights.swap(hk);
    }

    // 5. The object frame's scale and the spheres' centres.
    const double R = opt.sphere_diameter_mm / 2.0;
    if (R > 0.0) {
        if (cam.Persp()) {
            double dc = 0.0;
            for (SphereFit& s : spheres) {
                const double dist = R / s.sin_half;
                dc += (-s.axis.z * dist + R) / spheres.size();
            }
            res.camera_distance_mm = dc;
            res.field_width_mm = opt.sensor_mm * dc / opt.focal_mm;
            for (SphereFit& s : spheres)
                s.center_mm = s.axis * (R / s.sin_half) + Vec3(0, 0, dc);
        } else {
            double rp = 0.0;
            for (const SphereFit& s : spheres)
                rp += s.circle.r / spheres.size();
            const double mm = R / rp;
            res.field_width_mm = W * mm;
            for (SphereFit& s : spheres)
                s.center_mm = Vec3((s.circle.x - W / 2.0) * mm, (H / 2.0 - s.circle.y) * mm, R);
        }
    }

    // 6. Per photo: the direction, the spheres' disagreement, the position.
    res.directions.assign(N, Vec3());
    res.problems.assign(N, "");
    res.disagreement_deg.assign(N, std::nan(""));
    res.positions_mm.assign(N, Vec3());
    res.intensities.assign(N, 1.0);
    const bool want_pos = R > 0.0 && spheres.size() >= 2;
    res.has_positions = want_pos;
    if (R > 0.0 && spheres.size() < 2)
        res.positions_note = "one sphere: positions need two";
    for (size_t i = 0; i < N; ++i) {
        Vec3 sum;
        std::vector<size_t> ok;
        std::string why;
        for (size_t si = 0; si < spheres.size(); ++si) {
            const PhotoHighlight& h = res.highlights[i][si];
            if (h.ok) {
                sum += h.direction;
                ok.push_back(si);
            } else {
                why += (why.empty() ? "" : "; ") + (spheres.size() > 1 ? "sphere " + std::to_string(si + 1) + ": " : "") + h.problem;
            }
        }
        if (ok.empty()) {
            res.problems[i] = why;
            res.has_positions = false;
            continue;
        }
        res.directions[i] = Normalize(sum);
        if (ok.size() >= 2) {
            double worst = 0.0;
            for (size_t a = 0; a < ok.size(); ++a)
                for (size_t b = a + 1; b < ok.size(); ++b)
                    worst = std::max(worst, AngleDeg(res.highlights[i][ok[a]].direction, res.highlights[i][ok[b]].direction));
            res.disagreement_deg[i] = worst;
        }
        if (!want_pos)
            continue;
        if (ok.size() < 2) {
            res.has_positions = false;
            if (res.positions_note.empty())
                res.positions_note = photos[i] + ": a highlight on one sphere only";
            continue;
        }
        // The point nearest to every sphere's reflected ray.
        Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
        Eigen::Vector3d b = Eigen::Vector3d::Zero();
        std::vector<std::pair<Vec3, Vec3>> rays;
        for (size_t si : ok) {
            const Vec3 P = spheres[si].center_mm + res.highlights[i][si].normal * R;
            const Vec3 l = res.highlights[i][si].direction;
            const Eigen::Vector3d le(l.x, l.y, l.z), pe(P.x, P.y, P.z);
            const Eigen::Matrix3d Pm = Eigen::Matrix3d::Identity() - le * le.transpose();
            S += Pm;
            b += Pm * pe;
            rays.push_back({P, l});
        }
        const Eigen::Vector3d X = S.ldlt().solve(b);
        const Vec3 x(X[0], X[1], X[2]);
        // Rays too close to parallel (a light far away for the spheres' spacing) fix no point.
        const double cond = S.eigenvalues().real().minCoeff();
        bool front = true;
        for (auto& [P, l] : rays)
            front = front && Dot(x - P, l) > 0.0;
        if (!(cond > 1e-4) || !front || !IsFinite(x) || x.z <= 0.0) {
            res.has_positions = false;
            if (res.positions_note.empty())
                res.positions_note = photos[i] + ": the spheres' rays do not meet in front of them (a light too far for their spacing)";
            continue;
        }
        res.positions_mm[i] = x;
        res.directions[i] = Normalize(x);  // the light at the object point
        // Near lights: the spheres see different directions; their disagreement is how far each
        // sphere's ray passes from the triangulated point.
        double worst = 0.0;
        for (auto& [P, l] : rays)
            worst = std::max(worst, AngleDeg(l, x - P));
        res.disagreement_deg[i] = worst;
    }
    if (!res.has_positions)
        res.positions_mm.assign(N, Vec3());

    // 7. Relative intensities from the matte region (its normal +z).
    if (roi) {
        const int* r = opt.intensity_roi;
        const double px = r[0] + r[2] / 2.0, py = r[1] + r[3] / 2.0;
        Vec3 p_roi;
        if (res.field_width_mm > 0.0) {
            if (cam.Persp()) {
                const Vec3 d = cam.Ray(px, py);
                p_roi = d * (res.camera_distance_mm / -d.z) + Vec3(0, 0, res.camera_distance_mm);
            } else {
                const double mm = res.field_width_mm / W;
                p_roi = Vec3((px - W / 2.0) * mm, (H / 2.0 - py) * mm, 0.0);
            }
        }
        std::vector<double> vals;
        for (size_t i = 0; i < N; ++i) {
            if (res.directions[i].z <= 0.0)
                continue;
            double k = res.directions[i].z;
            if (res.has_positions) {
                const Vec3 s = res.positions_mm[i] - p_roi;
                k = Normalize(s).z * Dot(res.positions_mm[i], res.positions_mm[i]) / Dot(s, s);
            }
            res.intensities[i] = roi_mean[i] / std::max(1e-6, k);
            vals.push_back(res.intensities[i]);
        }
        const double m = Median(vals);
        if (!(m > 0.0))
            throw Error(photos[0] + ": the intensity region is black in every photo");
        for (size_t i = 0; i < N; ++i)
            res.intensities[i] = res.directions[i].z > 0.0 ? res.intensities[i] / m : 1.0;
    }
    res.spheres = spheres;
    return res;
}

namespace {

void Put(Image& img, int x, int y, const float rgb[3]) {
    if (x < 0 || y < 0 || x >= img.width || y >= img.height)
        return;
    for (int c = 0; c < 3; ++c)
        img.at(x, y, c) = rgb[c];
}

void DrawCircle(Image& img, double cx, double cy, double r, const float rgb[3]) {
    const int K = std::max(64, int(8 * r));
    for (int k = 0; k < K; ++k) {
        const double t = 2 * kPi * k / K;
        Put(img, int(std::floor(cx + r * std::cos(t))), int(std::floor(cy + r * std::sin(t))), rgb);
    }
}

void DrawCross(Image& img, double cx, double cy, int arm, const float rgb[3]) {
    for (int d = -arm; d <= arm; ++d) {
        if (std::abs(d) < 2)
            continue;  // leave the highlight itself visible
        Put(img, int(std::floor(cx)) + d, int(std::floor(cy)), rgb);
        Put(img, int(std::floor(cx)), int(std::floor(cy)) + d, rgb);
    }
}

std::string Stem(const std::string& path) { return std::filesystem::path(path).stem().string(); }

}  // namespace

void WriteLightsDebug(const SphereLightsResult& res, const std::vector<std::string>& photos,
                      const SphereLightsOptions& opt, const std::string& dir) {
    namespace fs = std::filesystem;
    fs::create_directories(dir);
    const float green[3] = {0.1f, 1.0f, 0.1f}, red[3] = {1.0f, 0.1f, 0.1f}, blue[3] = {0.2f, 0.5f, 1.0f};
    PhotoStack stack(photos, opt.encoding, opt.decode);
    const int W = res.width, H = res.height;
    // Each sphere in each photo.
    for (size_t i = 0; i < photos.size(); ++i) {
        Image full(W, H, 3);
        stack.ReadRows(i, 0, H, full.pixels.data());
        for (size_t si = 0; si < res.spheres.size(); ++si) {
            const SphereCircle& c = res.spheres[si].circle;
            const int x0 = std::max(0, int(c.x - 1.2 * c.r)), y0 = std::max(0, int(c.y - 1.2 * c.r));
            const int x1 = std::min(W, int(c.x + 1.2 * c.r) + 1), y1 = std::min(H, int(c.y + 1.2 * c.r) + 1);
            // Crops of small spheres are enlarged (nearest) to at least 240 pixels.
            const int z = std::max(1, 240 / std::max(1, x1 - x0));
            Image crop((x1 - x0) * z, (y1 - y0) * z, 3);
            for (int y = 0; y < crop.height; ++y)
                for (int x = 0; x < crop.width; ++x)
                    for (int ch = 0; ch < 3; ++ch)
                        crop.at(x, y, ch) = full.at(x0 + x / z, y0 + y / z, ch);
            DrawCircle(crop, (c.x - x0) * z, (c.y - y0) * z, c.r * z, green);
            const PhotoHighlight& h = res.highlights[i][si];
            if (h.ok)
                DrawCross(crop, (h.x - x0) * z, (h.y - y0) * z, 8, red);
            WriteImageSrgb8(dir + "/sphere" + std::to_string(si + 1) + "_" + Stem(photos[i]) + ".png", crop);
        }
    }
    // The per-pixel maximum is not kept: the first photo with every circle and highlight trail.
    {
        Image img(W, H, 3);
        stack.ReadRows(0, 0, H, img.pixels.data());
        for (const SphereFit& s : res.spheres)
            DrawCircle(img, s.circle.x, s.circle.y, s.circle.r, green);
        for (size_t i = 0; i < photos.size(); ++i)
            for (size_t si = 0; si < res.spheres.size(); ++si)
                if (res.highlights[i][si].ok)
                    Put(img, int(res.highlights[i][si].x), int(res.highlights[i][si].y), red);
        WriteImageSrgb8(dir + "/spheres.png", img);
    }
    // Polar plot: zenith as radius (0° centre, 90° rim), azimuth as angle, x right, y up.
    {
        const int S = 600;
        const double C = S / 2.0, Rr = S / 2.0 - 20;
        Image img(S, S, 3);
        for (float& v : img.pixels)
            v = 0.02f;
        const float grey[3] = {0.25f, 0.25f, 0.25f};
        for (int zdeg = 30; zdeg <= 90; zdeg += 30)
            DrawCircle(img, C, C, Rr * zdeg / 90.0, grey);
        for (int d = -int(Rr); d <= int(Rr); ++d) {
            Put(img, int(C) + d, int(C), grey);
            Put(img, int(C), int(C) + d, grey);
        }
        for (size_t i = 0; i < photos.size(); ++i) {
            const Vec3 l = res.directions[i];
            if (!(l.z > 0.0))
                continue;
            const double th = ZenithDeg(l) / 90.0 * Rr, ph = std::atan2(l.y, l.x);
            const double px = C + th * std::cos(ph), py = C - th * std::sin(ph);
            for (int dy = -3; dy <= 3; ++dy)
                for (int dx = -3; dx <= 3; ++dx)
                    if (dx * dx + dy * dy <= 9)
                        Put(img, int(px) + dx, int(py) + dy, res.disagreement_deg.empty() || !(res.disagreement_deg[i] > 1.0) ? blue : red);
        }
        WriteImageSrgb8(dir + "/lights_polar.png", img);
    }
}

std::vector<std::string> CollectPhotos(const std::vector<std::string>& args) {
    namespace fs = std::filesystem;
    static const char* kExt[] = {".jpg", ".jpeg", ".png", ".tif", ".tiff", ".exr", ".hdr", ".webp", ".dpx"};
    auto is_image = [](const fs::path& p) {
        std::string e = p.extension().string();
        std::transform(e.begin(), e.end(), e.begin(), [](unsigned char ch) { return char(std::tolower(ch)); });
        return std::any_of(std::begin(kExt), std::end(kExt), [&](const char* k) { return e == k; });
    };
    std::vector<std::string> out;
    for (const std::string& a : args) {
        std::error_code ec;
        if (fs::is_directory(a, ec)) {
            std::vector<std::string> found;
            for (const auto& e : fs::directory_iterator(a, ec))
                if (e.is_regular_file(ec) && is_image(e.path()))
                    found.push_back(e.path().string());
            if (found.empty())
                throw Error(a + ": a folder without photos (looked for " + std::string(kExt[0]) + ", .png, .tif, .exr …)");
            std::sort(found.begin(), found.end());
            out.insert(out.end(), found.begin(), found.end());
            continue;
        }
        if (!fs::exists(a, ec))
            throw Error(a + ": no such file or folder");
        std::string e = fs::path(a).extension().string();
        if (e == ".lp" || e == ".json") {
            const LightSet set = ReadLightSet(a);
            for (const LightSample& l : set.lights)
                out.push_back(set.Resolve(l.file));
            continue;
        }
        if (!is_image(a))
            throw Error(a + ": not a photo (by its extension), a folder, an .lp or a capture.json");
        out.push_back(a);
    }
    if (out.size() > kMaxLights)
        throw Error("lights: more than " + std::to_string(kMaxLights) + " photos");
    return out;
}

bool ExifCamera(const std::string& photo, double& focal_mm, double& sensor_mm) {
    auto in = OIIO::ImageInput::open(photo);
    if (!in)
        return false;
    const OIIO::ImageSpec& s = in->spec();
    const float f = s.get_float_attribute("Exif:FocalLength", 0.0f);
    const float f35 = s.get_float_attribute("Exif:FocalLengthIn35mmFilm", 0.0f);
    const float xres = s.get_float_attribute("Exif:FocalPlaneXResolution", 0.0f);
    const int unit = s.get_int_attribute("Exif:FocalPlaneResolutionUnit", 2);
    in->close();
    if (!(f > 0.0f && f < 5000.0f))
        return false;
    // The focal plane resolution is per inch (2) or per centimetre (3) of the full sensor.
    const int width = s.get_int_attribute("Exif:PixelXDimension", s.width);
    if (xres > 0.0f && (unit == 2 || unit == 3) && width > 0) {
        sensor_mm = width / xres * (unit == 2 ? 25.4 : 10.0);
        focal_mm = f;
        return sensor_mm > 1.0 && sensor_mm < 100.0;
    }
    if (f35 > 0.0f && f35 < 5000.0f) {  // the 35 mm equivalent: a 36 mm wide sensor
        focal_mm = f35;
        sensor_mm = 36.0;
        return true;
    }
    return false;
}

}  // namespace screenlit
