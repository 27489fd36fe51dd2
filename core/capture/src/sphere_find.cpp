// SPDX-License-Identifier: MIT
// screenlit — finding glossy spheres in the photos (sphere_find.h; steps 1–2 of sphere_lights.cpp).
#include "sphere_find.h"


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
namespace spheres {

std::string Fmt(const char* f, double a, double b, double c) {
    char buf[160];
    std::snprintf(buf, sizeof buf, f, a, b, c);
    return buf;
}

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

namespace {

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

// The mean radial step of M across the circle (outside − inside): polarity +1 that step, −1 its
// negative, 0 its magnitude (either polarity); *pol its sign.
double CircleScore(const Gray& M, double cx, double cy, double r, double delta, double* pol = nullptr, int polarity = 0) {
    constexpr int K = 64;
    double s = 0.0;
    for (int k = 0; k < K; ++k) {
        const double th = 2 * kPi * (k + 0.5) / K, ux = std::cos(th), uy = std::sin(th);
        s += M.Sample(cx + (r + delta) * ux, cy + (r + delta) * uy) - M.Sample(cx + (r - delta) * ux, cy + (r - delta) * uy);
    }
    if (pol)
        *pol = s >= 0.0 ? 1.0 : -1.0;
    return (polarity > 0 ? s : polarity < 0 ? -s : std::abs(s)) / K;
}

// A highlight pixel: bright (over a quarter of the brightest) in one photo, dark on average.
struct SpikeTest {
    float mmax = 0.0f, floor = 0.0f;
    double need = 3.0;
    SpikeTest(const Gray& M, size_t n_photos) {
        mmax = *std::max_element(M.v.begin(), M.v.end());
        floor = 0.01f * mmax;
        need = std::max(3.0, double(n_photos) / 8.0);
    }
    bool operator()(float m, float a) const { return m > 0.25f * mmax && (m - a) / (a + floor) > need; }
};

// Refines a circle (a detection or a hint) to the silhouette: search, then sub-pixel fit.
}  // namespace

Gray StaticImage(const Gray& M, const Gray& A, size_t n_photos) {
    const SpikeTest spiky(M, n_photos);
    const int W = M.w, H = M.h;
    std::vector<uint8_t> mask(M.v.size());
    ParallelFor(0, H, [&](int64_t y) {
        for (int x = 0; x < W; ++x)
            mask[size_t(y) * W + x] = spiky(M.At(x, int(y)), A.At(x, int(y)));
    });
    Gray S = M;
    ParallelFor(0, H, [&](int64_t yy) {
        const int y = int(yy);
        for (int x = 0; x < W; ++x) {
            bool near = false;  // within 2 px of a highlight pixel
            for (int v = std::max(0, y - 2); v <= std::min(H - 1, y + 2) && !near; ++v)
                for (int u = std::max(0, x - 2); u <= std::min(W - 1, x + 2) && !near; ++u)
                    near = mask[size_t(v) * W + u];
            if (near)
                S.v[size_t(y) * W + x] = A.At(x, y);
        }
    });
    return S;
}

SphereFit RefineSphere(const Gray& M, const Camera& cam, SphereCircle guess, double search_px, int polarity) {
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
                    const double sc = CircleScore(M, c0.x + dx, c0.y + dy, r, std::max(1.5, g), nullptr, polarity);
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
    if (polarity != 0)
        pol = polarity;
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


double BallCircle(const Gray& S, const std::vector<Pt>& trail, double cx0, double cx1, double cy0, double cy1,
                  double rmin, double rmax, double step, SphereCircle& out, int& polarity) {
    std::vector<Pt> sample;
    for (size_t i = 0; i < trail.size(); i += std::max<size_t>(1, trail.size() / 200))
        sample.push_back(trail[i]);
    // The best circle per radius; then the smallest radius whose best is at least half the best
    // of all: a ball in its mount is the inner of two concentric silhouettes, and the ring's
    // outer one, wholly seen against the table, steps more than the ball's (half hidden by the
    // ring in a pinhole camera's oblique view) where the ring holds few highlights of its own.
    const int nr = int(std::floor((rmax - rmin) / step)) + 1;
    if (nr < 1)
        return -1.0;
    std::vector<double> best_r(size_t(nr), -1.0);
    std::vector<SphereCircle> circles(static_cast<size_t>(nr));
    std::vector<int> pol_r(size_t(nr), 1);
    for (double cx = cx0; cx <= cx1; cx += step)
        for (double cy = cy0; cy <= cy1; cy += step)
            for (int ri = 0; ri < nr; ++ri) {
                const double r = rmin + ri * step;
                // A sphere mirrors a light at normals within 45° of the view: its highlights
                // lie within sin 45° ≈ 0.71 of its radius, few in the outer band beyond
                // 0.85 — what tells the ball from the ring of its mount (whose highlights
                // fill the ring out to its edge) and from the trail's bounding circle. The
                // ball may hold a fifth of the trail only (the ring mirrors more).
                size_t inside = 0, band = 0;
                for (const Pt& p : sample) {
                    const double d = std::hypot(p.x - cx, p.y - cy);
                    inside += d <= r;
                    band += d <= r && d > 0.85 * r;
                }
                if (inside * 5 < sample.size() || inside < 3 || band * 20 > inside)
                    continue;
                // The step across a few pixels (8 % of r; the gap between a ball and its mount's
                // ring is 15 % of its radius). A sphere's rim is lit in no photo, the table around
                // it in some: a rim lighter than its surroundings (possible: a chrome ball
                // mirroring a bright room over black cloth) counts at half its step, so that a
                // ring's inner edge (a lit gap inside it) must step twice as much as the ball's.
                double pol = 1.0;
                const double st = CircleScore(S, cx, cy, r, std::max(1.5, std::min(step, 0.08 * r)), &pol);
                const double sc = pol > 0 ? st : 0.5 * st;
                if (sc > best_r[size_t(ri)]) {
                    best_r[size_t(ri)] = sc;
                    circles[size_t(ri)] = {cx, cy, r};
                    pol_r[size_t(ri)] = int(pol);
                }
            }
    const double top = *std::max_element(best_r.begin(), best_r.end());
    if (!(top > 0.0))
        return top;
    for (int ri = 0; ri < nr; ++ri)
        if (best_r[size_t(ri)] >= 0.5 * top) {
            // The local peak over radius from there (a silhouette's step is spread over a few).
            int k = ri;
            while (k + 1 < nr && best_r[size_t(k + 1)] > best_r[size_t(k)])
                ++k;
            out = circles[size_t(k)];
            polarity = pol_r[size_t(k)];
            return best_r[size_t(k)];
        }
    return top;
}

std::vector<Pt> TrailInside(const Gray& M, const Gray& A, size_t n_photos, SphereCircle c) {
    const SpikeTest is_spike(M, n_photos);
    std::vector<Pt> out;
    const int x0 = std::max(0, int(c.x - c.r)), x1 = std::min(M.w - 1, int(c.x + c.r));
    const int y0 = std::max(0, int(c.y - c.r)), y1 = std::min(M.h - 1, int(c.y + c.r));
    for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x)
            if (std::hypot(x + 0.5 - c.x, y + 0.5 - c.y) <= c.r && is_spike(M.At(x, y), A.At(x, y)))
                out.push_back({x + 0.5, y + 0.5});
    return out;
}

std::vector<Candidate> FindTrails(const Gray& M, const Gray& A, const Gray& S, size_t n_photos) {
    const int W = M.w, H = M.h;
    const SpikeTest is_spike(M, n_photos);
    const int f = std::max(1, int(std::lround(std::max(W, H) / 256.0)));
    const int cw = (W + f - 1) / f, ch = (H + f - 1) / f;
    std::vector<uint8_t> cell(size_t(cw) * ch, 0);
    std::vector<Pt> spiky;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (is_spike(M.At(x, y), A.At(x, y))) {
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
        // Coarse search: the circle around the trail that the static image shows as an edge.
        const double g_step = std::max(1.0, s / 40.0);
        SphereCircle bc;
        const double rmax = std::min(3.0 * s + 10.0, std::min(W, H) / 2.0);
        int polarity = 1;
        const double best = BallCircle(S, g, x0 - 0.6 * s, x1 + 0.6 * s, y0 - 0.6 * s, y1 + 0.6 * s,
                                       std::max(5.0, s / 6.0), rmax, g_step, bc, polarity);
        if (best <= 0.0)
            continue;
        out.push_back(Candidate{bc, g_step, std::move(g), polarity});
    }
    return out;
}


}  // namespace spheres
}  // namespace screenlit
