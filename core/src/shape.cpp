// SPDX-License-Identifier: MIT
// Shape from the normals (shape.h): discrete least-squares integration on the pixel grid.
//
// Unknown z on the W × H grid; every pair of 4-neighbours (i, j), j right of or below i, is an
// edge with target slope g_ij (the mean of the two pixels' slopes) and weight w_ij. The height
// minimises E(z) = Σ w_ij (z_j − z_i − g_ij)², whose normal equations are A z = b with
// (A z)_i = Σ_j w_ij (z_i − z_j) and b_i = Σ_{edges into i} w g − Σ_{edges out of i} w g.
//  * Poisson: every w = 1; A is then the Neumann Laplacian of the grid, which the 2-D DCT-II
//    diagonalises exactly (eigenvalues 4 sin²(πk/2W) + 4 sin²(πl/2H)): one forward and one
//    inverse transform (FFTW's REDFT10 / REDFT01) solve it.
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
#include <cstdio>
#include <fstream>
#include <mutex>
#include <numeric>
#include <thread>

#include "parallel.h"
#include "raster.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/rexr.h"
#include "screenlit/staged_output.h"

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
    size_t usable = 0;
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
        usable += over ? 0 : 1;
    }
    if (usable == 0)
        throw Error("the normal field has no usable normal (all missing, NaN, facing away or grazing)");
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

void RemoveMean(std::vector<float>& v) {
    const double m = std::accumulate(v.begin(), v.end(), 0.0) / double(v.size());
    for (float& x : v)
        x = float(x - m);
}

// Conjugate gradients on A z = b, preconditioned by the Poisson solve / mean weight.
int SolveWeighted(const Edges& e, const std::vector<float>& b, std::vector<float>& z, DctPoisson& poisson, int iters,
                  double tol) {
    const size_t n = z.size();
    double wsum = 0.0;
    size_t wn = 0;
    for (size_t i = 0; i < n; ++i) {
        if (int(i % e.W) + 1 < e.W) { wsum += e.wx[i]; ++wn; }
        if (int(i / e.W) + 1 < e.H) { wsum += e.wy[i]; ++wn; }
    }
    const float wmean = float(std::max(1e-6, wsum / double(std::max<size_t>(1, wn))));
    std::vector<float> r(n), s(n), d(n), Ad(n);
    ApplyA(e, z, Ad);
    for (size_t i = 0; i < n; ++i)
        r[i] = b[i] - Ad[i];
    RemoveMean(r);
    const double bnorm = std::sqrt(std::max(1e-30, Dot(b, b)));
    auto precond = [&](const std::vector<float>& in, std::vector<float>& out) {
        std::copy(in.begin(), in.end(), out.begin());
        poisson.Solve(out);
        const float inv = 1.0f / wmean;
        for (float& v : out)
            v *= inv;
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

}  // namespace

std::vector<float> IntegrateNormals(const NormalField& f, const ShapeOptions& opt, ShapeReport* report) {
    const int W = f.width, H = f.height;
    if (W < 2 || H < 2 || f.n.size() != size_t(3) * W * H)
        throw Error("the normal field is empty or not " + std::to_string(W) + "x" + std::to_string(H));
    const size_t n = size_t(W) * H;
    Slopes s = ComputeSlopes(f, opt.max_slope);
    if (!opt.confidence.empty()) {
        if (opt.confidence.size() != n)
            throw Error("the confidence map is not the normal field's size");
        for (size_t i = 0; i < n; ++i)
            s.conf[i] *= std::clamp(opt.confidence[i], 0.0f, 1.0f);
    }
    ShapeReport rep;
    rep.capped_fraction = double(s.capped) / double(n);
    Edges e = MakeEdges(s, W, H);
    s.px = {};
    s.py = {};
    DctPoisson poisson(W, H);
    std::vector<float> z;
    RightSide(e, z);
    poisson.Solve(z);
    rep.passes = 1;
    const size_t total = opt.method == ShapeMethod::Robust ? size_t(opt.reweightings) + 2 : 1;
    if (opt.progress)
        opt.progress(1, total);
    if (opt.method == ShapeMethod::Robust) {
        // Every edge's confidence: the product of its pixels', floored so that no part of the
        // grid is cut loose entirely. Computed where needed, as the residuals are (12 MP: each
        // plane kept is 48 MB).
        const std::vector<float>& conf = s.conf;
        auto base_x = [&](size_t i) { return std::max(1e-3f, conf[i] * conf[i + 1]); };
        auto base_y = [&](size_t i) { return std::max(1e-3f, conf[i] * conf[i + W]); };
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const size_t i = size_t(y) * W + x;
                e.wx[i] = x + 1 < W ? base_x(i) : 0.0f;
                e.wy[i] = y + 1 < H ? base_y(i) : 0.0f;
            }
        // The scale a residual is judged on: the slopes' own noise.
        const double noise = SlopeNoise(e), s2 = noise * noise;
        rep.slope_noise = noise;
        auto res_x = [&](size_t i) { return z[i + 1] - z[i] - e.gx[i]; };
        auto res_y = [&](size_t i) { return z[i + W] - z[i] - e.gy[i]; };
        std::vector<float> b;
        for (int pass = 0; pass <= opt.reweightings; ++pass) {
            RightSide(e, b);
            rep.cg_steps += SolveWeighted(e, b, z, poisson, opt.cg_iterations, opt.cg_tolerance);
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
            // tear first (a continuation: a sharp k from the start locks in wrong tears).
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
                        const float r = res_x(i);
                        const double fwd_i = x > 0 ? share(r, res_x(i - 1)) : 0.5;
                        const double back_j = x + 2 < W ? share(r, res_x(i + 1)) : 0.5;
                        e.wx[i] = float(base_x(i) * (fwd_i + back_j));
                    }
                    if (y + 1 < H) {
                        const float r = res_y(i);
                        const double fwd_i = y > 0 ? share(r, res_y(i - W)) : 0.5;
                        const double back_j = y + 2 < H ? share(r, res_y(i + W)) : 0.5;
                        e.wy[i] = float(base_y(i) * (fwd_i + back_j));
                    }
                }
            });
        }
        size_t torn = 0, edges = 0;
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const size_t i = size_t(y) * W + x;
                if (x + 1 < W) { ++edges; torn += e.wx[i] < 0.1f * base_x(i) ? 1 : 0; }
                if (y + 1 < H) { ++edges; torn += e.wy[i] < 0.1f * base_y(i) ? 1 : 0; }
            }
        rep.torn_fraction = edges ? double(torn) / double(edges) : 0.0;
    }
    RemoveMean(z);
    double sq = 0.0;
    size_t cnt = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            if (x + 1 < W) { const double r = z[i + 1] - z[i] - e.gx[i]; sq += r * r; ++cnt; }
            if (y + 1 < H) { const double r = z[i + W] - z[i] - e.gy[i]; sq += r * r; ++cnt; }
        }
    rep.rms_residual = std::sqrt(sq / double(std::max<size_t>(1, cnt)));
    if (report)
        *report = rep;
    return z;
}

// ---------------------------------------------------------------------------------------------

std::vector<uint8_t> AutoMask(const NormalField& f, const std::vector<float>& albedo, const std::vector<float>& z,
                              std::string* note) {
    const int W = f.width, H = f.height;
    const size_t n = size_t(W) * H;
    if (albedo.size() != 3 * n || z.size() != n)
        throw Error("internal error: AutoMask sizes");
    // The border's statistics: what the background looks like.
    std::vector<size_t> border;
    for (int x = 0; x < W; ++x) {
        border.push_back(size_t(x));
        border.push_back(size_t(H - 1) * W + x);
    }
    for (int y = 1; y + 1 < H; ++y) {
        border.push_back(size_t(y) * W);
        border.push_back(size_t(y) * W + W - 1);
    }
    float med_a[3], mad_z;
    for (int c = 0; c < 3; ++c) {
        std::vector<float> v;
        for (size_t i : border)
            v.push_back(albedo[c * n + i]);
        med_a[c] = Median(v);
    }
    std::vector<float> bz;
    for (size_t i : border)
        bz.push_back(z[i]);
    const float med_z = Median(bz);
    for (float& v : bz)
        v = std::fabs(v - med_z);
    mad_z = 1.4826f * Median(bz);
    // Object-like: an albedo unlike the border's (by a quarter of its level, at least 0.04), or
    // standing above it by more than 5 robust deviations of the border's height (and a pixel).
    const float la = (med_a[0] + med_a[1] + med_a[2]) / 3.0f;
    const float ta = std::max(0.04f, 0.25f * la), tz = std::max(1.0f, 5.0f * mad_z);
    std::vector<uint8_t> like(n, 0);
    for (size_t i = 0; i < n; ++i) {
        float d = 0.0f;
        for (int c = 0; c < 3; ++c)
            d = std::max(d, std::fabs(albedo[c * n + i] - med_a[c]));
        like[i] = (d > ta || z[i] - med_z > tz) ? 1 : 0;
    }
    // The background: flood fill from the border through pixels that are not object-like; the
    // object is everything else (so holes in it are filled).
    std::vector<uint8_t> mask(n, 1);
    std::vector<size_t> stack;
    for (size_t i : border)
        if (!like[i] && mask[i]) {
            mask[i] = 0;
            stack.push_back(i);
        }
    Flood(stack, W, H, false, [&](size_t j) {
        if (!mask[j] || like[j])
            return false;
        mask[j] = 0;
        return true;
    });
    // Keep the object's components of at least 0.5 % of the image: specks of texture are not objects.
    std::vector<int> comp(n, -1);
    std::vector<size_t> sizes;
    for (size_t s0 = 0; s0 < n; ++s0) {
        if (!mask[s0] || comp[s0] >= 0)
            continue;
        const int id = int(sizes.size());
        stack.assign(1, s0);
        comp[s0] = id;
        sizes.push_back(Flood(stack, W, H, false, [&](size_t j) {
            if (!mask[j] || comp[j] >= 0)
                return false;
            comp[j] = id;
            return true;
        }));
    }
    size_t kept = 0;
    const size_t min_size = std::max<size_t>(16, n / 200);
    for (size_t i = 0; i < n; ++i) {
        mask[i] = mask[i] && sizes[size_t(comp[i])] >= min_size ? 1 : 0;
        kept += mask[i];
    }
    char buf[200];
    if (kept == 0 || kept > n - n / 200) {
        std::snprintf(buf, sizeof buf, "auto mask: no object distinct from the image border (%s); keeping every pixel",
                      kept == 0 ? "nothing differs from it" : "everything differs from it");
        if (note)
            *note = buf;
        return {};
    }
    std::snprintf(buf, sizeof buf, "auto mask: object %.1f %% of the image (albedo unlike the border's or above its height)",
                  100.0 * double(kept) / double(n));
    if (note)
        *note = buf;
    return mask;
}

void SubtractPlane(std::vector<float>& z, int W, int H, const std::vector<uint8_t>& where) {
    // Least squares z ≈ a + b·u + c·v over the selected pixels, u and v centred and scaled.
    double M[3][3] = {}, r[3] = {};
    const double cx = 0.5 * (W - 1), cy = 0.5 * (H - 1), s = 1.0 / std::max(W, H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            if (!where.empty() && !where[i])
                continue;
            const double v[3] = {1.0, (x - cx) * s, (y - cy) * s};
            for (int a = 0; a < 3; ++a) {
                r[a] += v[a] * z[i];
                for (int b = 0; b < 3; ++b)
                    M[a][b] += v[a] * v[b];
            }
        }
    // Cramer's rule on the 3×3 system.
    auto det3 = [](double m[3][3]) {
        return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
               m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    };
    const double d = det3(M);
    if (!(std::fabs(d) > 1e-12))
        throw Error("cannot level the height map: too few pixels to fit a plane to");
    double coef[3];
    for (int k = 0; k < 3; ++k) {
        double T[3][3];
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                T[a][b] = b == k ? r[a] : M[a][b];
        coef[k] = det3(T) / d;
    }
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            z[size_t(y) * W + x] -= float(coef[0] + coef[1] * (x - cx) * s + coef[2] * (y - cy) * s);
}

// ---------------------------------------------------------------------------------------------

size_t WriteHeightMesh(const std::string& path, const std::vector<float>& z, int W, int H, double unit_per_px,
                       const std::vector<float>& albedo, const std::vector<uint8_t>& mask, size_t max_triangles,
                       bool force) {
    const size_t n = size_t(W) * H;
    if (z.size() != n || albedo.size() != 3 * n || (!mask.empty() && mask.size() != n))
        throw Error("internal error: WriteHeightMesh sizes");
    const std::string ext = path.size() > 4 ? path.substr(path.size() - 4) : "";
    const bool ply = ext == ".ply" || ext == ".PLY", obj = ext == ".obj" || ext == ".OBJ";
    if (!ply && !obj)
        throw Error(path + ": a mesh is written as .ply or .obj");
    if (max_triangles < 2)
        throw Error("--max-triangles must be at least 2");
    int step = 1;
    auto tris = [&](int s) { return 2.0 * double((W - 1 + s - 1) / s) * double((H - 1 + s - 1) / s); };
    while (tris(step) > double(max_triangles))
        ++step;
    // The sub-grid: columns 0, s, 2s, … and the last column; rows the same.
    std::vector<int> xs, ys;
    for (int x = 0; x < W - 1; x += step) xs.push_back(x);
    xs.push_back(W - 1);
    for (int y = 0; y < H - 1; y += step) ys.push_back(y);
    ys.push_back(H - 1);
    const int gw = int(xs.size()), gh = int(ys.size());
    auto inside = [&](int gx, int gy) { return mask.empty() || mask[size_t(ys[size_t(gy)]) * W + xs[size_t(gx)]]; };
    std::vector<int> index(size_t(gw) * gh, -1);
    std::vector<int> faces;
    for (int gy = 0; gy + 1 < gh; ++gy)
        for (int gx = 0; gx + 1 < gw; ++gx) {
            const int a = gy * gw + gx, b = a + 1, c = a + gw, d = c + 1;
            const bool ia = inside(gx, gy), ib = inside(gx + 1, gy), ic = inside(gx, gy + 1), id = inside(gx + 1, gy + 1);
            // Counter-clockwise seen from +z (rows run down the image, y up in space).
            if (ia && ic && ib) faces.insert(faces.end(), {a, c, b});
            if (ib && ic && id) faces.insert(faces.end(), {b, c, d});
        }
    if (faces.empty())
        throw Error(path + ": no triangle left inside the mask");
    int nv = 0;
    for (int& v : faces) {
        if (index[size_t(v)] < 0)
            index[size_t(v)] = nv++;
        v = index[size_t(v)];
    }
    struct Vertex {
        float x, y, z, u, v;
        uint8_t rgb[3];
    };
    std::vector<Vertex> verts(static_cast<size_t>(nv));
    for (int gy = 0; gy < gh; ++gy)
        for (int gx = 0; gx < gw; ++gx) {
            const int k = index[size_t(gy) * gw + gx];
            if (k < 0)
                continue;
            const int x = xs[size_t(gx)], y = ys[size_t(gy)];
            const size_t i = size_t(y) * W + x;
            Vertex& v = verts[size_t(k)];
            v.x = float((x - 0.5 * (W - 1)) * unit_per_px);
            v.y = float((0.5 * (H - 1) - y) * unit_per_px);
            v.z = float(z[i] * unit_per_px);
            v.u = float((x + 0.5) / W);
            v.v = float(1.0 - (y + 0.5) / H);
            for (int c = 0; c < 3; ++c)
                v.rgb[c] = uint8_t(std::lround(255.0f * LinearToSrgb(std::max(0.0f, albedo[c * n + i]))));
        }
    const size_t nf = faces.size() / 3;
    if (ply) {
        StagedFile out(path, force);
        std::ofstream o(out.Path(), std::ios::binary);
        o << "ply\nformat binary_little_endian 1.0\ncomment screenlit shape: height from the normals\n"
          << "element vertex " << nv << "\nproperty float x\nproperty float y\nproperty float z\n"
          << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
          << "element face " << nf << "\nproperty list uchar int vertex_indices\nend_header\n";
        for (const Vertex& v : verts) {
            const float p[3] = {v.x, v.y, v.z};
            o.write(reinterpret_cast<const char*>(p), sizeof p);
            o.write(reinterpret_cast<const char*>(v.rgb), 3);
        }
        for (size_t t = 0; t < nf; ++t) {
            const uint8_t three = 3;
            o.write(reinterpret_cast<const char*>(&three), 1);
            o.write(reinterpret_cast<const char*>(&faces[t * 3]), 3 * sizeof(int));
        }
        o.close();
        if (!o)
            throw Error(path + ": cannot write the mesh" + WriteFailureReason(out.Path()));
        out.Commit();
        return nf;
    }
    // OBJ + MTL + the albedo as a PNG texture (at most 4096 px wide: block averages).
    const std::string stem = path.substr(0, path.size() - 4);
    const std::string base = stem.substr(stem.find_last_of('/') == std::string::npos ? 0 : stem.find_last_of('/') + 1);
    const int f = std::max(1, (std::max(W, H) + 4095) / 4096);
    const int tw = W / f, th = H / f;
    std::vector<uint8_t> tex(size_t(tw) * th * 3);
    for (int y = 0; y < th; ++y)
        for (int x = 0; x < tw; ++x)
            for (int c = 0; c < 3; ++c) {
                float s = 0.0f;
                for (int dy = 0; dy < f; ++dy)
                    for (int dx = 0; dx < f; ++dx)
                        s += albedo[c * n + size_t(y * f + dy) * W + x * f + dx];
                tex[(size_t(y) * tw + x) * 3 + c] = uint8_t(std::lround(255.0f * LinearToSrgb(std::max(0.0f, s / float(f * f)))));
            }
    if (!force)
        for (const std::string& p : {path, stem + ".mtl", stem + "_albedo.png"})
            if (FILE* fp = std::fopen(p.c_str(), "rb")) {
                std::fclose(fp);
                throw Error(p + ": exists (use --force to replace it)");
            }
    WriteImageU8(stem + "_albedo.png", tw, th, 3, tex);
    WriteTextFile(stem + ".mtl", "# screenlit shape\nnewmtl albedo\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd " +
                                     base + "_albedo.png\n");
    StagedFile out(path, true);
    {
        std::FILE* o = std::fopen(out.Path().c_str(), "w");
        if (!o)
            throw Error(path + ": cannot write the mesh");
        std::fprintf(o, "# screenlit shape: height from the normals\nmtllib %s.mtl\nusemtl albedo\n", base.c_str());
        for (const Vertex& v : verts)
            std::fprintf(o, "v %.6g %.6g %.6g\n", v.x, v.y, v.z);
        for (const Vertex& v : verts)
            std::fprintf(o, "vt %.6f %.6f\n", v.u, v.v);
        for (size_t t = 0; t < nf; ++t)
            std::fprintf(o, "f %d/%d %d/%d %d/%d\n", faces[t * 3] + 1, faces[t * 3] + 1, faces[t * 3 + 1] + 1,
                         faces[t * 3 + 1] + 1, faces[t * 3 + 2] + 1, faces[t * 3 + 2] + 1);
        const bool bad = std::ferror(o) != 0;
        if (std::fclose(o) != 0 || bad)
            throw Error(path + ": cannot write the mesh" + WriteFailureReason(out.Path()));
    }
    out.Commit();
    return nf;
}

// ---------------------------------------------------------------------------------------------

void StoreHeight(const std::string& in, const std::string& out, const std::vector<float>& height,
                 const std::string& units, bool force) {
    if (!IsExrFile(in))
        throw Error(in + ": --store adds a layer to a .rexr (convert an .rti or .ptm to .rexr first)");
    if (units != "mm" && units != "px")
        throw Error("internal error: height units '" + units + "'");
    RexrReader reader(in);
    RexrHeader h = reader.Header();
    if (height.size() != size_t(h.width) * h.height)
        throw Error(in + ": internal error: the height map is not the file's size");
    h.has_height = true;
    h.height_units = units;
    // What the file stores, as it stores it: a compact file's planes (not their expansion).
    const unsigned parts = (h.Compact() ? kPartPlanes : kPartCoefficients) | kPartNormal | kPartAlbedo | kPartPreview;
    RexrWriter writer(out, h, force);
    RexrBand band;
    for (int y0 = 0; y0 < h.height; y0 += 64) {
        const int rows = std::min(64, h.height - y0);
        reader.ReadBand(y0, rows, band, parts);
        const size_t off = size_t(y0) * h.width;
        band.height.assign(height.begin() + std::ptrdiff_t(off), height.begin() + std::ptrdiff_t(off + band.Pixels()));
        writer.WriteBand(band);
    }
    writer.SetFitRmse(h.fit_rmse);
    writer.SetCompactRmse(h.compact.rmse_added);
    writer.Finish();
}

}  // namespace screenlit
