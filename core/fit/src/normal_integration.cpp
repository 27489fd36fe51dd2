// SPDX-License-Identifier: MIT
// Normal integration (shape.h): discrete least-squares integration of a normal field on the pixel
// grid, over the whole image or over a mask, weighted by the normals' confidence.
//
// Unknown z on the W × H grid; every pair of 4-neighbours (i, j), j right of or below i, is an
// edge with target slope g_ij (the mean of the two pixels' slopes) and weight w_ij. The height
// minimises E(z) = Σ w_ij (z_j − z_i − g_ij)², whose normal equations are A z = b with
// (A z)_i = Σ_j w_ij (z_i − z_j) and b_i = Σ_{edges into i} w g − Σ_{edges out of i} w g.
//  * Poisson, no mask, no confidence: every w = 1; A is then the Neumann Laplacian of the grid,
//    which the 2-D DCT-II diagonalises exactly (eigenvalues 4 sin²(πk/2W) + 4 sin²(πl/2H)): one
//    forward and one inverse transform (FFTW's REDFT10 / REDFT01) solve it.
//  * Poisson over a mask, or with confidences: the edges leaving the mask have no weight (the
//    natural boundary condition at its edge: no slope crosses it, as in the non-rectangular
//    formulation of Quéau, Durou & Aujol, "Normal integration: a survey", JMIV 2018), the others
//    the harmonic mean of their pixels' confidences (the inverse of the mean slope's variance);
//    solved by conjugate gradients preconditioned with the DCT solve of the mask's bounding box.
//  * Robust: reweighted least squares in the manner of bilateral normal integration (Cao et al.,
//    ECCV 2022): at every pass each pixel splits a unit weight between its two edges along
//    each axis by how well each one continues the surface, σ(k·(r_back² − r_fwd²)/noise²), so
//    an edge that the slopes cannot explain (a depth discontinuity) is left with no weight and
//    the surface tears there instead of bending around it. Each pass is solved by conjugate
//    gradients preconditioned with the Poisson solve (scaled by the mean weight), warm-started
//    from the last; k rises geometrically over the passes (a continuation), and the residuals
//    are judged against the slopes' own noise. Grazing, NaN or back-facing normals start with
//    little weight.
#include "screenlit/shape.h"

#include <fftw3.h>

#include <algorithm>
#include <cmath>
#include <mutex>
#include <numeric>
#include <thread>

#include "parallel.h"
#include "raster.h"
#include "screenlit/error.h"

namespace screenlit {

ShapeMethod ParseShapeMethod(const std::string& name) {
    if (name == "poisson") return ShapeMethod::Poisson;
    if (name == "robust") return ShapeMethod::Robust;
    throw Error("unknown shape method '" + name + "' (known: poisson, robust)");
}

const char* ShapeMethodName(ShapeMethod m) { return m == ShapeMethod::Poisson ? "poisson" : "robust"; }

namespace {

// FFTW's planner is not thread-safe; plans are made under one lock, with FFTW's own threads.
std::mutex& PlannerMutex() {
    static std::mutex m;
    return m;
}

// The DCT-II Poisson solver of one grid size: Solve(b) overwrites b with the zero-mean z of
// L z = b (L the Neumann Laplacian); b must sum to zero (the normal equations' right side does).
// The plans are in place and alignment-free (FFTW_UNALIGNED), so they run on the caller's
// vector: no buffer of their own, no copies.
class DctPoisson {
public:
    DctPoisson(int W, int H) : m_w(W), m_h(H) {
        std::lock_guard<std::mutex> lock(PlannerMutex());
        static bool threads = [] {
            fftwf_make_planner_thread_safe();
            return fftwf_init_threads() != 0;
        }();
        if (threads)
            fftwf_plan_with_nthreads(int(std::max(1u, std::thread::hardware_concurrency())));
        // FFTW_ESTIMATE plans without touching the array it is given.
        std::vector<float> shape_only(size_t(W) * H);
        float* p = shape_only.data();
        m_fwd = fftwf_plan_r2r_2d(H, W, p, p, FFTW_REDFT10, FFTW_REDFT10, FFTW_ESTIMATE | FFTW_UNALIGNED);
        m_inv = fftwf_plan_r2r_2d(H, W, p, p, FFTW_REDFT01, FFTW_REDFT01, FFTW_ESTIMATE | FFTW_UNALIGNED);
        if (!m_fwd || !m_inv)
            throw Error("cannot plan a " + std::to_string(W) + "x" + std::to_string(H) + " DCT");
        m_ex.resize(size_t(W));
        m_ey.resize(size_t(H));
        for (int k = 0; k < W; ++k)
            m_ex[size_t(k)] = float(4.0 * std::pow(std::sin(M_PI * k / (2.0 * W)), 2));
        for (int l = 0; l < H; ++l)
            m_ey[size_t(l)] = float(4.0 * std::pow(std::sin(M_PI * l / (2.0 * H)), 2));
    }
    ~DctPoisson() {
        std::lock_guard<std::mutex> lock(PlannerMutex());
        fftwf_destroy_plan(m_fwd);
        fftwf_destroy_plan(m_inv);
    }
    DctPoisson(const DctPoisson&) = delete;
    DctPoisson& operator=(const DctPoisson&) = delete;

    void Solve(std::vector<float>& b) {
        if (b.size() != size_t(m_w) * m_h)
            throw Error("internal error: a DCT of the wrong size");
        fftwf_execute_r2r(m_fwd, b.data(), b.data());
        const float scale = 1.0f / (4.0f * float(m_w) * float(m_h));
        ParallelFor(0, m_h, [&](int64_t l) {
            float* row = &b[size_t(l) * m_w];
            for (int k = 0; k < m_w; ++k) {
                const float e = m_ex[size_t(k)] + m_ey[size_t(l)];
                row[k] = e > 0.0f ? row[k] * scale / e : 0.0f;
            }
        });
        fftwf_execute_r2r(m_inv, b.data(), b.data());
    }

private:
    int m_w, m_h;
    std::vector<float> m_ex, m_ey;
    fftwf_plan m_fwd = nullptr, m_inv = nullptr;
};

// The slopes of a normal field: s.px[i] = ∂z/∂x = −n_x/n_z, s.py[i] = ∂z/∂row = +n_y/n_z (rows
// run down, y up), capped; conf 1 for a usable normal, 0.05 for a capped one, 0 for none.
struct Slopes {
    std::vector<float> px, py, conf;
    size_t capped = 0;
};

Slopes ComputeSlopes(const NormalField& f, double cap) {
    const size_t n = size_t(f.width) * f.height;
    Slopes s;
    s.px.assign(n, 0.0f);
    s.py.assign(n, 0.0f);
    s.conf.assign(n, 0.0f);
    const float c = float(cap);
    for (size_t i = 0; i < n; ++i) {
        const float nx = f.n[i], ny = f.n[n + i], nz = f.n[2 * n + i];
        if (!std::isfinite(nx) || !std::isfinite(ny) || !std::isfinite(nz) || nz <= 0.0f) {
            ++s.capped;
            continue;
        }
        float a = -nx / nz, b = ny / nz;
        const bool over = std::fabs(a) > c || std::fabs(b) > c;
        s.px[i] = std::clamp(a, -c, c);
        s.py[i] = std::clamp(b, -c, c);
        s.conf[i] = over ? 0.05f : 1.0f;
        s.capped += over ? 1 : 0;
    }
    return s;
}

// The edges: horizontal (x, y)→(x+1, y) stored at pixel (x, y), x < W−1; vertical (x, y)→(x, y+1)
// at (x, y), y < H−1. Targets g and weights w per edge (0 on the non-edges at the last column/row).
struct Edges {
    int W = 0, H = 0;
    std::vector<float> gx, gy, wx, wy;
};

Edges MakeEdges(const Slopes& s, int W, int H) {
    Edges e;
    e.W = W;
    e.H = H;
    const size_t n = size_t(W) * H;
    e.gx.assign(n, 0.0f);
    e.gy.assign(n, 0.0f);
    e.wx.assign(n, 0.0f);
    e.wy.assign(n, 0.0f);
    ParallelFor(0, H, [&](int64_t y) {
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            // The mean of the two pixels' slopes; the one usable slope where the other pixel has none.
            auto target = [&](const std::vector<float>& sl, size_t a, size_t b) {
                const bool ua = s.conf[a] > 0.0f, ub = s.conf[b] > 0.0f;
                return ua == ub ? 0.5f * (sl[a] + sl[b]) : ua ? sl[a] : sl[b];
            };
            if (x + 1 < W) {
                e.gx[i] = target(s.px, i, i + 1);
                e.wx[i] = 1.0f;
            }
            if (y + 1 < H) {
                e.gy[i] = target(s.py, i, i + W);
                e.wy[i] = 1.0f;
            }
        }
    });
    return e;
}

// b = right side of the normal equations for weights w (gather form, parallel over rows).
void RightSide(const Edges& e, std::vector<float>& b) {
    const int W = e.W, H = e.H;
    b.assign(size_t(W) * H, 0.0f);
    ParallelFor(0, H, [&](int64_t y) {
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            double v = 0.0;
            if (x + 1 < W) v -= double(e.wx[i]) * e.gx[i];
            if (x > 0) v += double(e.wx[i - 1]) * e.gx[i - 1];
            if (y + 1 < H) v -= double(e.wy[i]) * e.gy[i];
            if (y > 0) v += double(e.wy[i - W]) * e.gy[i - W];
            b[i] = float(v);
        }
    });
}

// out = A z (gather form).
void ApplyA(const Edges& e, const std::vector<float>& z, std::vector<float>& out) {
    const int W = e.W, H = e.H;
    ParallelFor(0, H, [&](int64_t y) {
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            const float zi = z[i];
            float v = 0.0f;
            if (x + 1 < W) v += e.wx[i] * (zi - z[i + 1]);
            if (x > 0) v += e.wx[i - 1] * (zi - z[i - 1]);
            if (y + 1 < H) v += e.wy[i] * (zi - z[i + W]);
            if (y > 0) v += e.wy[i - W] * (zi - z[i - W]);
            out[i] = v;
        }
    });
}

double Dot(const std::vector<float>& a, const std::vector<float>& b) {
    // Per-row partial sums in double, then summed in order: the same result on any thread count.
    const size_t n = a.size(), chunk = 1 << 16, parts = (n + chunk - 1) / chunk;
    std::vector<double> part(parts, 0.0);
    ParallelFor(0, int64_t(parts), [&](int64_t k) {
        double s = 0.0;
        const size_t end = std::min(n, size_t(k + 1) * chunk);
        for (size_t i = size_t(k) * chunk; i < end; ++i)
            s += double(a[i]) * b[i];
        part[size_t(k)] = s;
    });
    return std::accumulate(part.begin(), part.end(), 0.0);
}

// Removes the mean over the pixels `inside` (every pixel if it is empty); the others stay 0.
void RemoveMean(std::vector<float>& v, const std::vector<uint8_t>& inside) {
    double sum = 0.0;
    size_t n = 0;
    for (size_t i = 0; i < v.size(); ++i)
        if (inside.empty() || inside[i]) {
            sum += v[i];
            ++n;
        }
    const double m = n ? sum / double(n) : 0.0;
    for (size_t i = 0; i < v.size(); ++i)
        v[i] = inside.empty() || inside[i] ? float(v[i] - m) : 0.0f;
}

// Conjugate gradients on A z = b over the pixels `inside` (every pixel if it is empty; the
// others keep z = 0), preconditioned by the grid's Poisson solve / the mean weight of the edges
// that carry one, restricted to the inside: an SPD preconditioner of the masked problem (a
// fictitious-domain one), exact for the whole grid with unit weights.
int SolveWeighted(const Edges& e, const std::vector<float>& b, std::vector<float>& z, DctPoisson& poisson, int iters,
                  double tol, const std::vector<uint8_t>& inside = {}) {
    const size_t n = z.size();
    double wsum = 0.0;
    size_t wn = 0;
    for (size_t i = 0; i < n; ++i) {
        if (int(i % e.W) + 1 < e.W && e.wx[i] > 0.0f) { wsum += e.wx[i]; ++wn; }
        if (int(i / e.W) + 1 < e.H && e.wy[i] > 0.0f) { wsum += e.wy[i]; ++wn; }
    }
    const float wmean = float(std::max(1e-6, wsum / double(std::max<size_t>(1, wn))));
    std::vector<float> r(n), s(n), d(n), Ad(n);
    ApplyA(e, z, Ad);
    for (size_t i = 0; i < n; ++i)
        r[i] = b[i] - Ad[i];
    RemoveMean(r, inside);
    const double bnorm = std::sqrt(std::max(1e-30, Dot(b, b)));
    auto precond = [&](const std::vector<float>& in, std::vector<float>& out) {
        std::copy(in.begin(), in.end(), out.begin());
        poisson.Solve(out);
        const float inv = 1.0f / wmean;
        for (size_t i = 0; i < n; ++i)
            out[i] = inside.empty() || inside[i] ? out[i] * inv : 0.0f;
    };
    precond(r, s);
    d = s;
    double rs = Dot(r, s);
    int k = 0;
    for (; k < iters; ++k) {
        if (std::sqrt(Dot(r, r)) <= tol * bnorm)
            break;
        ApplyA(e, d, Ad);
        const double dAd = Dot(d, Ad);
        if (!(dAd > 0.0))
            break;
        const float a = float(rs / dAd);
        for (size_t i = 0; i < n; ++i) {
            z[i] += a * d[i];
            r[i] -= a * Ad[i];
        }
        precond(r, s);
        const double rs2 = Dot(r, s);
        const float beta = float(rs2 / rs);
        rs = rs2;
        for (size_t i = 0; i < n; ++i)
            d[i] = s[i] + beta * d[i];
    }
    return k;
}

// The noise of the edge slopes: 1.4826·median |g_{i+1} − g_i| / √2 over neighbouring edges of
// both axes (robust: the surface's own curvature and its discontinuities are rare), floored.
constexpr double kMinSlopeNoise = 1.0 / 512.0;

double SlopeNoise(const Edges& e) {
    std::vector<float> d;
    const int W = e.W, H = e.H;
    const size_t stride = std::max<size_t>(1, size_t(W) * H / 1000000);
    for (size_t i = 0; i < size_t(W) * H; i += stride) {
        const int x = int(i % W), y = int(i / W);
        if (x + 2 < W)
            d.push_back(std::fabs(e.gx[i + 1] - e.gx[i]));
        if (y + 2 < H)
            d.push_back(std::fabs(e.gy[i + W] - e.gy[i]));
    }
    if (d.empty())
        return kMinSlopeNoise;
    std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
    // Floored at the normal quantisation of a .rexr (1/512): exact synthetic normals would
    // otherwise make every residual look like a tear from the first pass.
    return std::max(kMinSlopeNoise, 1.4826 * d[d.size() / 2] / std::sqrt(2.0));
}


// The weight of an edge between pixels of confidences a and b: the harmonic mean, the inverse
// of the variance of the mean of two slopes whose variances go as 1/a and 1/b.
inline float Harmonic(float a, float b) { return a + b > 0.0f ? 2.0f * a * b / (a + b) : 0.0f; }

constexpr int kMaskedPoissonSteps = 3000;     // CG steps at most for the Poisson method over a mask

// The solve on one grid (the whole image, or a mask's bounding box): the height of every pixel
// `inside` (all if empty), zero-mean over them; 0 elsewhere.
std::vector<float> Integrate(const NormalField& f, const std::vector<uint8_t>& inside,
                             const std::vector<float>& confidence, const ShapeOptions& opt, ShapeReport& rep) {
    const int W = f.width, H = f.height;
    const size_t n = size_t(W) * H;
    Slopes s = ComputeSlopes(f, opt.max_slope);
    size_t pixels = 0, usable = 0, capped = 0;
    for (size_t i = 0; i < n; ++i) {
        if (!inside.empty() && !inside[i]) {
            s.conf[i] = 0.0f;
            continue;
        }
        ++pixels;
        usable += s.conf[i] == 1.0f ? 1 : 0;
        capped += s.conf[i] < 1.0f ? 1 : 0;
        if (!confidence.empty())
            s.conf[i] *= std::clamp(confidence[i], 0.0f, 1.0f);
    }
    if (usable == 0)
        throw Error(std::string("the normal field has no usable normal (all missing, NaN, facing away or grazing)") +
                    (inside.empty() ? "" : " inside the mask"));
    rep.capped_fraction = double(capped) / double(pixels);
    Edges e = MakeEdges(s, W, H);
    s.px = {};
    s.py = {};
    const std::vector<float>& conf = s.conf;
    auto in = [&](size_t i) { return inside.empty() || inside[i] != 0; };
    // Every edge's base weight: none across the mask's edge, else the harmonic mean of its
    // pixels' confidences, floored so that no part of the object is cut loose entirely.
    auto base_x = [&](size_t i) { return in(i) && in(i + 1) ? std::max(1e-3f, Harmonic(conf[i], conf[i + 1])) : 0.0f; };
    auto base_y = [&](size_t i) { return in(i) && in(i + W) ? std::max(1e-3f, Harmonic(conf[i], conf[i + W])) : 0.0f; };
    const bool plain = inside.empty() && confidence.empty();
    auto set_base = [&] {
        ParallelFor(0, H, [&](int64_t y) {
            for (int x = 0; x < W; ++x) {
                const size_t i = size_t(y) * W + x;
                e.wx[i] = x + 1 < W ? base_x(i) : 0.0f;
                e.wy[i] = y + 1 < H ? base_y(i) : 0.0f;
            }
        });
    };
    DctPoisson poisson(W, H);
    std::vector<float> z;
    if (plain) {
        RightSide(e, z);
        poisson.Solve(z);
    } else {
        set_base();
        std::vector<float> b;
        RightSide(e, b);
        z.assign(n, 0.0f);
        rep.cg_steps += SolveWeighted(e, b, z, poisson, kMaskedPoissonSteps, opt.poisson_tolerance, inside);
    }
    rep.passes = 1;
    const size_t total = opt.method == ShapeMethod::Robust ? size_t(opt.reweightings) + 2 : 1;
    if (opt.progress)
        opt.progress(1, total);
    if (opt.method == ShapeMethod::Robust) {
        set_base();
        // The scale a residual is judged on: the slopes' own noise.
        const double noise = SlopeNoise(e), s2 = noise * noise;
        rep.slope_noise = noise;
        auto res_x = [&](size_t i) { return z[i + 1] - z[i] - e.gx[i]; };
        auto res_y = [&](size_t i) { return z[i + W] - z[i] - e.gy[i]; };
        std::vector<float> b;
        for (int pass = 0; pass <= opt.reweightings; ++pass) {
            RightSide(e, b);
            rep.cg_steps += SolveWeighted(e, b, z, poisson, opt.cg_iterations, opt.cg_tolerance, inside);
            b = {};
            ++rep.passes;
            if (opt.progress)
                opt.progress(size_t(rep.passes), total);
            if (pass == opt.reweightings)
                break;
            // Each pixel splits a unit weight between its two edges along an axis by how well
            // each continues the surface (σ(k·(r_back² − r_fwd²)/noise²)); an edge's weight is the
            // sum of its two pixels' shares: 1 where both sides agree, → 0 across a tear. The
            // sharpness k rises geometrically over the passes, so that the largest contradictions
            // tear first (a continuation: a sharp k from the start locks in wrong tears). An edge
            // with no neighbour on one side (the image's or the mask's edge) takes half.
            const double k = opt.reweightings > 1
                                 ? opt.tear_k_start * std::pow(opt.tear_k / opt.tear_k_start,
                                                               double(pass) / double(opt.reweightings - 1))
                                 : opt.tear_k;
            auto share = [&](float keep, float other) {
                return 1.0 / (1.0 + std::exp(-k * (double(other) * other - double(keep) * keep) / s2));
            };
            ParallelFor(0, H, [&](int64_t y) {
                for (int x = 0; x < W; ++x) {
                    const size_t i = size_t(y) * W + x;
                    if (x + 1 < W) {
                        const float bx = base_x(i);
                        if (bx > 0.0f) {
                            const float r = res_x(i);
                            const double fwd_i = x > 0 && base_x(i - 1) > 0.0f ? share(r, res_x(i - 1)) : 0.5;
                            const double back_j = x + 2 < W && base_x(i + 1) > 0.0f ? share(r, res_x(i + 1)) : 0.5;
                            e.wx[i] = float(bx * (fwd_i + back_j));
                        } else {
                            e.wx[i] = 0.0f;
                        }
                    }
                    if (y + 1 < H) {
                        const float by = base_y(i);
                        if (by > 0.0f) {
                            const float r = res_y(i);
                            const double fwd_i = y > 0 && base_y(i - W) > 0.0f ? share(r, res_y(i - W)) : 0.5;
                            const double back_j = y + 2 < H && base_y(i + W) > 0.0f ? share(r, res_y(i + W)) : 0.5;
                            e.wy[i] = float(by * (fwd_i + back_j));
                        } else {
                            e.wy[i] = 0.0f;
                        }
                    }
                }
            });
        }
        size_t torn = 0, edges = 0;
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const size_t i = size_t(y) * W + x;
                if (x + 1 < W && base_x(i) > 0.0f) { ++edges; torn += e.wx[i] < 0.1f * base_x(i) ? 1 : 0; }
                if (y + 1 < H && base_y(i) > 0.0f) { ++edges; torn += e.wy[i] < 0.1f * base_y(i) ? 1 : 0; }
            }
        rep.torn_fraction = edges ? double(torn) / double(edges) : 0.0;
    }
    RemoveMean(z, inside);
    double sq = 0.0;
    size_t cnt = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            if (x + 1 < W && in(i) && in(i + 1)) { const double r = z[i + 1] - z[i] - e.gx[i]; sq += r * r; ++cnt; }
            if (y + 1 < H && in(i) && in(i + W)) { const double r = z[i + W] - z[i] - e.gy[i]; sq += r * r; ++cnt; }
        }
    rep.rms_residual = std::sqrt(sq / double(std::max<size_t>(1, cnt)));
    return z;
}

// The smallest n' ≥ n whose prime factors are 2, 3, 5 and 7: sizes FFTW transforms fast (a
// bounding box of prime side costs it ten times as much).
int SmoothSize(int n) {
    for (int m = std::max(n, 2);; ++m) {
        int r = m;
        for (int p : {2, 3, 5, 7})
            while (r % p == 0)
                r /= p;
        if (r == 1)
            return m;
    }
}

// Each 4-connected component of `mask` (W × H) gets its own zero: the median height of its
// boundary ring (its pixels with a 4-neighbour outside the mask), or of all its pixels when it
// has none (a mask reaching the image's edge only).
void ZeroComponents(std::vector<float>& z, const std::vector<uint8_t>& mask, int W, int H) {
    const size_t n = size_t(W) * H;
    std::vector<int> comp(n, -1);
    std::vector<size_t> stack, members;
    int id = 0;
    for (size_t s0 = 0; s0 < n; ++s0) {
        if (!mask[s0] || comp[s0] >= 0)
            continue;
        comp[s0] = id;
        stack.assign(1, s0);
        members.clear();
        Flood(stack, W, H, false,
              [&](size_t j) {
                  if (!mask[j] || comp[j] >= 0)
                      return false;
                  comp[j] = id;
                  return true;
              },
              [&](size_t i) { members.push_back(i); });
        std::vector<float> ring, all;
        for (size_t i : members) {
            const int x = int(i % size_t(W)), y = int(i / size_t(W));
            const bool edge = (x > 0 && !mask[i - 1]) || (x + 1 < W && !mask[i + 1]) || (y > 0 && !mask[i - W]) ||
                              (y + 1 < H && !mask[i + W]);
            (edge ? ring : all).push_back(z[i]);
        }
        const float zero = Median(ring.empty() ? all : ring);
        for (size_t i : members)
            z[i] -= zero;
        ++id;
    }
}

}  // namespace

std::vector<float> IntegrateNormals(const NormalField& f, const ShapeOptions& opt, ShapeReport* report) {
    const int W = f.width, H = f.height;
    if (W < 2 || H < 2 || f.n.size() != size_t(3) * W * H)
        throw Error("the normal field is empty or not " + std::to_string(W) + "x" + std::to_string(H));
    const size_t n = size_t(W) * H;
    if (!opt.confidence.empty() && opt.confidence.size() != n)
        throw Error("the confidence map is not the normal field's size");
    if (!opt.mask.empty() && opt.mask.size() != n)
        throw Error("the mask is not the normal field's size");
    ShapeReport rep;
    std::vector<float> z;
    if (opt.mask.empty()) {
        z = Integrate(f, {}, opt.confidence, opt, rep);
    } else {
        // The mask's bounding box (at least 2 × 2): the solve runs on it alone.
        int x0 = W, x1 = -1, y0 = H, y1 = -1;
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
                if (opt.mask[size_t(y) * W + x]) {
                    x0 = std::min(x0, x);
                    x1 = std::max(x1, x);
                    y0 = std::min(y0, y);
                    y1 = std::max(y1, y);
                }
        if (x1 < 0)
            throw Error("the mask marks no pixel as object");
        // The box padded to sizes FFTW transforms fast (at least 2 a side); padding past the
        // image is outside the mask like the rest of the box.
        const int bw = SmoothSize(x1 - x0 + 1), bh = SmoothSize(y1 - y0 + 1);
        const size_t bn = size_t(bw) * bh;
        NormalField crop;
        crop.width = bw;
        crop.height = bh;
        crop.n.assign(3 * bn, std::nanf(""));
        std::vector<uint8_t> inside(bn, 0);
        std::vector<float> conf(opt.confidence.empty() ? 0 : bn, 0.0f);
        for (int y = 0; y < bh && y + y0 < H; ++y)
            for (int x = 0; x < bw && x + x0 < W; ++x) {
                const size_t i = size_t(y + y0) * W + size_t(x + x0), j = size_t(y) * bw + x;
                for (int a = 0; a < 3; ++a)
                    crop.n[size_t(a) * bn + j] = f.n[size_t(a) * n + i];
                inside[j] = opt.mask[i] ? 1 : 0;
                if (!conf.empty())
                    conf[j] = opt.confidence[i];
            }
        std::vector<float> zc = Integrate(crop, inside, conf, opt, rep);
        crop = NormalField();
        ZeroComponents(zc, inside, bw, bh);
        z.assign(n, opt.background);
        for (int y = 0; y < bh && y + y0 < H; ++y)
            for (int x = 0; x < bw && x + x0 < W; ++x)
                if (inside[size_t(y) * bw + x])
                    z[size_t(y + y0) * W + size_t(x + x0)] = zc[size_t(y) * bw + x];
    }
    if (report)
        *report = rep;
    return z;
}

}  // namespace screenlit
