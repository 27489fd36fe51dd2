// SPDX-License-Identifier: MIT
#include "screenlit/fit.h"

#include <Eigen/Dense>
#include <Eigen/Sparse>

#include <algorithm>
#include <atomic>
#include <future>
#include <cmath>
#include <map>
#include <filesystem>
#include <functional>
#include <numeric>

#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/sampled_region.h"
#include "screenlit/light_field.h"
#include "screenlit/rexr.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

Eigen::MatrixXd BasisMatrix(const std::vector<Vec3>& dirs, int order) {
    const int T = HshTerms(order);
    Eigen::MatrixXd A(dirs.size(), T);
    std::vector<double> b(static_cast<size_t>(T));
    for (size_t i = 0; i < dirs.size(); ++i) {
        HshBasis(order, dirs[i], b.data());
        for (int k = 0; k < T; ++k)
            A(Eigen::Index(i), k) = b[size_t(k)];
    }
    return A;
}

// The penalty W = s·(λ·R + μ·I) of the fit: R = diag((l(l+1))²)/(n(n+1))² penalises high
// orders, μ pulls every coefficient; s = tr(AᵀA)/T makes both scale-free. The prior the
// penalty pulls towards is the pixel's Lambertian lobe (see FitCapture).
Eigen::MatrixXd Penalty(const Eigen::MatrixXd& AtA, int order, double lambda, double mu) {
    const int T = int(AtA.cols());
    Eigen::MatrixXd W = Eigen::MatrixXd::Zero(T, T);
    const double s = AtA.trace() / T, top = double(order * (order + 1)) * (order * (order + 1));
    for (int l = 0; l <= order; ++l)
        for (int m = -l; m <= l; ++m)
            W(l * (l + 1) + m, l * (l + 1) + m) = s * (lambda * double(l * (l + 1)) * (l * (l + 1)) / top + mu);
    return W;
}

// P = (AᵀA + W)⁻¹Aᵀ and, optionally, the prior gain Q = (AᵀA + W)⁻¹W: the regularised
// fit is c = P·y + Q·c_prior.
Eigen::MatrixXd Projection(const Eigen::MatrixXd& A, int order, double lambda, double mu = 0.0,
                           Eigen::MatrixXd* prior_gain = nullptr) {
    const Eigen::MatrixXd AtA = A.transpose() * A;
    const Eigen::MatrixXd W = Penalty(AtA, order, lambda, mu);
    // Complete orthogonal decomposition: a stable solve even when AᵀA is near singular.
    const auto dec = (AtA + W).completeOrthogonalDecomposition();
    if (prior_gain)
        *prior_gain = dec.solve(W);
    return dec.solve(A.transpose());
}

// G (T×3): the HSH coefficients of the linear lobe l ↦ n·l over the hemisphere, so that
// a Lambertian pixel ρ·(n·l) has coefficients ρ·G·n (exact for the linear lobe; the
// clamp max(0, n·l) matters only near the horizon opposite a tilted normal).
Eigen::MatrixXd LambertLobe(int order) {
    const int T = HshTerms(order), N = 180;
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(T, 3);
    std::vector<double> b(static_cast<size_t>(T));
    for (int i = 0; i < N; ++i)
        for (int j = 0; j < 2 * N; ++j) {
            const double th = (i + 0.5) * (kPi / 2) / N, ph = (j + 0.5) * kPi / N;
            const double w = std::sin(th) * (kPi / 2 / N) * (kPi / N);
            const Vec3 l(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
            HshBasis(order, l, b.data());
            for (int k = 0; k < T; ++k) {
                G(k, 0) += w * b[size_t(k)] * l.x;
                G(k, 1) += w * b[size_t(k)] * l.y;
                G(k, 2) += w * b[size_t(k)] * l.z;
            }
        }
    return G;
}

int BestFeasibleOrder(size_t n) {
    int o = 0;
    while (o + 1 <= kMaxHshOrder && size_t(HshTerms(o + 1)) <= n)
        ++o;
    return o;
}

}  // namespace

std::vector<double> HshProjection(const std::vector<Vec3>& dirs, int order, double lambda) {
    Eigen::MatrixXd P = Projection(BasisMatrix(dirs, order), order, lambda);
    std::vector<double> out(size_t(P.size()));
    for (Eigen::Index r = 0; r < P.rows(); ++r)
        for (Eigen::Index c = 0; c < P.cols(); ++c)
            out[size_t(r * P.cols() + c)] = P(r, c);
    return out;
}

double HshLoocvRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                    double mu, const float* prior) {
    // Ridge towards a prior c₀ is plain ridge on y − A·c₀: the closed form applies.
    const Eigen::MatrixXd A = BasisMatrix(dirs, order);
    const Eigen::MatrixXd H = A * Projection(A, order, lambda, mu);  // hat matrix, N×N
    const Eigen::Index N = H.rows();
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Y(samples, N, Eigen::Index(cols));
    Eigen::MatrixXd Yd = Y.cast<double>();
    if (prior) {
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> C0(
            prior, Eigen::Index(HshTerms(order)), Eigen::Index(cols));
        Yd -= A * C0.cast<double>();
    }
    const Eigen::MatrixXd E = (Eigen::MatrixXd::Identity(N, N) - H) * Yd;
    double sum = 0.0;
    for (Eigen::Index i = 0; i < N; ++i) {
        const double d = std::max(1e-6, 1.0 - H(i, i));
        sum += E.row(i).squaredNorm() / (d * d);
    }
    return std::sqrt(sum / (double(N) * double(cols)));
}

// Extrapolation error of an (order, λ, μ) fit: fitted to the inner ¾ of the lights (by
// angle from their mean direction), predicting the outer ¼ — the lights at the edge of
// the sampled region, the nearest the data has to lights beyond it. Same units as
// `samples`; < 0 when too few inner lights remain for the order.
static double EdgeHoldoutRmse(const std::vector<Vec3>& dirs, int order, double lambda, const float* samples, size_t cols,
                       double mu, const float* prior) {
    const size_t N = dirs.size(), T = size_t(HshTerms(order));
    Vec3 mean;
    for (const Vec3& d : dirs)
        mean += d;
    const Vec3 c = Normalize(mean);
    std::vector<size_t> idx(N);
    for (size_t i = 0; i < N; ++i)
        idx[i] = i;
    std::stable_sort(idx.begin(), idx.end(), [&](size_t a, size_t b) { return Dot(dirs[a], c) > Dot(dirs[b], c); });
    const size_t inner = N - std::max<size_t>(1, N / 4);
    if (inner < T + 1)
        return -1.0;
    std::vector<Vec3> din, dout;
    for (size_t k = 0; k < N; ++k)
        (k < inner ? din : dout).push_back(dirs[idx[k]]);
    Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> Y(samples, Eigen::Index(N),
                                                                                             Eigen::Index(cols));
    Eigen::MatrixXd Yd = Y.cast<double>();
    if (prior) {
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> C0(
            prior, Eigen::Index(T), Eigen::Index(cols));
        Yd -= BasisMatrix(dirs, order) * C0.cast<double>();
    }
    Eigen::MatrixXd Yin(Eigen::Index(inner), Yd.cols()), Yout(Eigen::Index(N - inner), Yd.cols());
    for (size_t k = 0; k < N; ++k)
        (k < inner ? Yin.row(Eigen::Index(k)) : Yout.row(Eigen::Index(k - inner))) = Yd.row(Eigen::Index(idx[k]));
    const Eigen::MatrixXd Ain = BasisMatrix(din, order);
    const Eigen::MatrixXd E = Yout - BasisMatrix(dout, order) * (Projection(Ain, order, lambda, mu) * Yin);
    return std::sqrt(E.squaredNorm() / (double(E.rows()) * double(cols)));
}

namespace {

// Scratch space of one thread, so that the per-pixel solve allocates nothing.
struct PsWorkspace {
    std::vector<double> y, res, s;
    std::vector<std::pair<double, size_t>> q;
    std::vector<size_t> keep, next, keep_l;
};

// Least squares g = argmin Σ (Y_i − g·l_i)² over `keep`; false if degenerate.
bool SolveG(const std::vector<Vec3>& L, const std::vector<double>& Y, const std::vector<size_t>& keep, Vec3& n,
            double& rho) {
    double g00 = 0, g01 = 0, g02 = 0, g11 = 0, g12 = 0, g22 = 0, b0 = 0, b1 = 0, b2 = 0;
    for (size_t i : keep) {
        const Vec3& l = L[i];
        g00 += l.x * l.x; g01 += l.x * l.y; g02 += l.x * l.z;
        g11 += l.y * l.y; g12 += l.y * l.z; g22 += l.z * l.z;
        b0 += l.x * Y[i]; b1 += l.y * Y[i]; b2 += l.z * Y[i];
    }
    // Symmetric 3×3 solve by cofactors (Cramer), in double precision.
    const double c00 = g11 * g22 - g12 * g12, c01 = g02 * g12 - g01 * g22, c02 = g01 * g12 - g02 * g11;
    const double det = g00 * c00 + g01 * c01 + g02 * c02;
    const double scale = g00 * g11 * g22;
    if (keep.size() < 3 || !(std::fabs(det) > 1e-10 * std::max(scale, 1e-300)))
        return false;
    const double c11 = g00 * g22 - g02 * g02, c12 = g01 * g02 - g00 * g12, c22 = g00 * g11 - g01 * g01;
    const Vec3 g((c00 * b0 + c01 * b1 + c02 * b2) / det, (c01 * b0 + c11 * b1 + c12 * b2) / det,
                 (c02 * b0 + c12 * b1 + c22 * b2) / det);
    rho = Length(g);
    if (!(rho > 1e-12))
        return false;
    n = g / rho;
    return true;
}

// The robust path: rank trimming, then iterated re-selection (see fit.h). Leaves the
// inliers in ws.keep; false if the system is degenerate.
bool RobustLambert(const std::vector<Vec3>& lights, const std::vector<double>& Y, double mean_y, PsWorkspace& ws,
                   Vec3& n, double& rho) {
    const size_t N = lights.size();
    std::vector<size_t>& keep = ws.keep;
    // Rank trimming: drop the darkest 20 % (shadows) and brightest 10 % (highlights),
    // keeping the samples between those two order statistics.
    keep.clear();
    if (N >= 10) {
        ws.res.assign(Y.begin(), Y.end());
        const size_t lo = size_t(std::floor(0.2 * N)), hi = N - size_t(std::floor(0.1 * N));
        std::nth_element(ws.res.begin(), ws.res.begin() + long(lo), ws.res.end());
        const double ylo = ws.res[lo];
        // The upper order statistic lies in [lo, N): select within that part only.
        std::nth_element(ws.res.begin() + long(lo), ws.res.begin() + long(hi - 1), ws.res.end());
        const double yhi = ws.res[hi - 1];
        for (size_t i = 0; i < N; ++i)
            if (Y[i] >= ylo && Y[i] <= yhi)
                keep.push_back(i);
    } else {
        for (size_t i = 0; i < N; ++i)
            keep.push_back(i);
    }
    const size_t min_keep = std::min<size_t>(N, 5);
    if (!SolveG(lights, Y, keep, n, rho))
        return false;
    for (int pass = 0; pass < 4; ++pass) {
        // Re-select from all samples: attached shadows (n·l ≤ 0.05) carry no information;
        // samples far from the Lambertian prediction (highlights above, cast shadows
        // below) are outliers. Robust scale of the inliers' residuals: σ ≈ 1.2533·mean|r|
        // (Gaussian), which needs no selection; the trimming removed the gross outliers.
        double abs_sum = 0.0;
        for (size_t i : keep)
            abs_sum += std::fabs(Y[i] - rho * Dot(n, lights[i]));
        const double tol = 3.0 * 1.2533 * abs_sum / double(keep.size()) + 1e-3 * mean_y + 1e-9;
        ws.next.clear();
        for (size_t i = 0; i < N; ++i) {
            const double nl = Dot(n, lights[i]);
            if (nl > 0.05 * Length(lights[i]) && std::fabs(Y[i] - rho * nl) <= tol)
                ws.next.push_back(i);
        }
        if (ws.next.size() < min_keep || ws.next == keep)
            break;
        Vec3 n2;
        double rho2;
        if (!SolveG(lights, Y, ws.next, n2, rho2))
            break;
        keep.swap(ws.next);
        n = n2;
        rho = rho2;
    }
    return true;
}

LambertPixel PhotometricStereoWs(const std::vector<Vec3>& lights, const float* rgb, PsWorkspace& ws) {
    const size_t N = lights.size();
    LambertPixel out;
    std::vector<double>& Y = ws.y;
    Y.resize(N);
    double mean_y = 0.0;
    for (size_t i = 0; i < N; ++i) {
        Y[i] = (double(rgb[i * 3]) + rgb[i * 3 + 1] + rgb[i * 3 + 2]) / 3.0;
        mean_y += Y[i] / double(N);
    }
    // Fast path: a plain fit on every sample is accepted when all samples face the light
    // and none stands out (max |residual| ≤ 3.5 × RMS residual, as for pure noise) —
    // the common matte, unshadowed pixel needs no trimming or iteration.
    std::vector<size_t>& keep = ws.keep;
    keep.resize(N);
    std::iota(keep.begin(), keep.end(), size_t(0));
    Vec3 n;
    double rho = 0.0;
    bool accepted = false;
    if (SolveG(lights, Y, keep, n, rho)) {
        double sq = 0.0, worst = 0.0;
        bool facing = true;
        for (size_t i = 0; i < N && facing; ++i) {
            const double nl = Dot(n, lights[i]);
            facing = nl > 0.05 * Length(lights[i]);
            const double r = std::fabs(Y[i] - rho * nl);
            sq += r * r;
            worst = std::max(worst, r);
        }
        accepted = facing && worst <= 3.5 * std::sqrt(sq / double(N)) + 1e-4 * mean_y;
    }
    if (!accepted && !RobustLambert(lights, Y, mean_y, ws, n, rho))
        return out;
    // Highlights of dielectrics (varnish, glaze, plastic) have the light's colour — white
    // once white-balanced — so the specular-free signal S_i = Σ_c I_ic − 3·min_c I_ic keeps
    // only the diffuse chroma, which is Lambertian even where a broad lobe covers most of
    // the lights (a shiny, near-flat object under a monitor). On a coloured pixel, when S
    // explains its samples much better than the luminance fit does (under a fifth of its
    // relative RMS, over all samples facing the normal), its normal is taken and the
    // albedo comes from the lower envelope. Gray pixels (S at the noise) keep the luminance fit.
    {
        auto rel_rms = [&](const std::vector<double>& v, Vec3 nn, double rr, double mean) {
            double sq = 0.0;
            size_t k = 0;
            for (size_t i = 0; i < N; ++i) {
                const double d = Dot(nn, lights[i]);
                if (d <= 0.05 * Length(lights[i]))
                    continue;
                const double r = v[i] - rr * d;
                sq += r * r;
                ++k;
            }
            return k ? std::sqrt(sq / double(k)) / mean : 1e30;
        };
        // Only a luminance fit that leaves more than 3 % (relative RMS) unexplained is
        // questioned: matte pixels, the common case, skip the second fit.
        const double rel_y = mean_y > 0.0 ? rel_rms(Y, n, rho, mean_y) : 0.0;
        std::vector<double>& S = ws.s;
        double mean_s = 0.0;
        if (rel_y > 0.03) {
            S.resize(N);
            for (size_t i = 0; i < N; ++i) {
                const float* p = &rgb[i * 3];
                S[i] = double(p[0]) + p[1] + p[2] - 3.0 * std::min({p[0], p[1], p[2]});
                mean_s += S[i] / double(N);
            }
        }
        Vec3 ns;
        double rhos = 0.0;
        const bool try_s = rel_y > 0.03 && mean_s > 0.05 * 3.0 * mean_y + 3e-3;
        if (try_s)
            ws.keep_l.assign(keep.begin(), keep.end());  // RobustLambert reuses ws.keep
        if (try_s && RobustLambert(lights, S, mean_s, ws, ns, rhos)) {
            if (rel_rms(S, ns, rhos, mean_s) < 0.2 * rel_y) {
                // Albedo: per channel the mean of I_c/(n·l) over the S fit's inliers (cast shadows
                // left out) ranked 5–25 % by Y/(n·l), below the highlights (positive). A
                // lobe broad enough to reach every light still biases it up (+4–8 % on the
                // simulated glossy relief, from ×4–7 with the luminance fit).
                std::vector<std::pair<double, size_t>>& q = ws.q;
                q.clear();
                for (size_t i : ws.keep) {  // the S fit's inliers: no cast shadows
                    const double d = Dot(ns, lights[i]);
                    if (d > 0.1 * Length(lights[i]))
                        q.push_back({Y[i] / d, i});
                }
                if (q.size() >= 3) {
                    std::sort(q.begin(), q.end());
                    const size_t a = size_t(std::floor(0.05 * double(q.size())));
                    const size_t b = std::max(a + 1, size_t(std::ceil(0.25 * double(q.size()))));
                    double acc[3] = {0, 0, 0};
                    for (size_t k = a; k < b; ++k) {
                        const size_t i = q[k].second;
                        const double d = Dot(ns, lights[i]);
                        for (int ch = 0; ch < 3; ++ch)
                            acc[ch] += rgb[i * 3 + ch] / d;
                    }
                    out.normal = ns;
                    for (int ch = 0; ch < 3; ++ch)
                        out.albedo[ch] = float(acc[ch] / double(b - a));
                    out.ok = true;
                    return out;
                }
            }
        }
        if (try_s)
            keep.swap(ws.keep_l);
    }
    double den = 0.0, num[3] = {0, 0, 0};
    for (size_t i : keep) {
        const double c = std::max(0.0, Dot(n, lights[i]));
        den += c * c;
        for (int ch = 0; ch < 3; ++ch)
            num[ch] += rgb[i * 3 + ch] * c;
    }
    if (!(den > 0.0))
        return out;
    out.normal = n;
    for (int ch = 0; ch < 3; ++ch)
        out.albedo[ch] = float(num[ch] / den);
    out.ok = true;
    return out;
}

}  // namespace

LambertPixel PhotometricStereo(const std::vector<Vec3>& lights, const float* rgb) {
    PsWorkspace ws;
    return PhotometricStereoWs(lights, rgb, ws);
}

namespace {

// The object's height (mm above the plane z = 0) on a gx × gy grid of pixels, from the
// normals of photometric stereo under the plane's light field: least-squares integration of
// the slopes −n_x/n_z, −n_y/n_z (capped at 6, i.e. 80°; pixels where PS fails carry no
// weight), anchored at z = 0 at the image centre, where the plan put the object point.
std::vector<double> EstimateHeights(const LightField& plane, const std::vector<float>& grid, size_t N, int gx, int gy,
                                    int W, int H, double pixel_mm) {
    const size_t G = size_t(gx) * gy;
    std::vector<double> sx(G, 0.0), sy(G, 0.0), ok(G, 0.0);
    PsWorkspace ws;
    std::vector<Vec3> lights;
    std::vector<float> rgb(N * 3);
    for (int k = 0; k < gy; ++k)
        for (int j = 0; j < gx; ++j) {
            const size_t g = size_t(k) * gx + j;
            plane.VectorsAt((j + 0.5) * W / gx, (k + 0.5) * H / gy, lights);
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = grid[(i * G + g) * 3 + c];
            const LambertPixel lp = PhotometricStereoWs(lights, rgb.data(), ws);
            if (!lp.ok || lp.normal.z < 0.05)
                continue;
            ok[g] = 1.0;
            sx[g] = std::clamp(-lp.normal.x / lp.normal.z, -6.0, 6.0);  // dz/dx (mm/mm)
            sy[g] = std::clamp(-lp.normal.y / lp.normal.z, -6.0, 6.0);  // dz/dy, y up
        }
    const double dx = pixel_mm * W / gx, dy = pixel_mm * H / gy;
    std::vector<Eigen::Triplet<double>> t;
    std::vector<double> rhs;
    auto eq = [&](size_t a, size_t b, double d, double w) {  // w·(z_b − z_a − d) = 0
        const int r = int(rhs.size());
        t.emplace_back(r, int(b), w);
        t.emplace_back(r, int(a), -w);
        rhs.push_back(w * d);
    };
    for (int k = 0; k < gy; ++k)
        for (int j = 0; j < gx; ++j) {
            const size_t g = size_t(k) * gx + j;
            if (j + 1 < gx) {
                const double w = ok[g] * ok[g + 1];
                if (w > 0)
                    eq(g, g + 1, 0.5 * (sx[g] + sx[g + 1]) * dx, w);
            }
            if (k + 1 < gy) {  // one grid row down is dy lower in y
                const double w = ok[g] * ok[g + gx];
                if (w > 0)
                    eq(g, g + gx, -0.5 * (sy[g] + sy[g + gx]) * dy, w);
            }
        }
    // Weak ties to zero keep cells cut off by failed pixels defined; the anchor fixes the level.
    for (size_t g = 0; g < G; ++g) {
        const int r = int(rhs.size());
        t.emplace_back(r, int(g), 1e-3);
        rhs.push_back(0.0);
    }
    const size_t centre = size_t(gy / 2) * gx + size_t(gx / 2);
    {
        const int r = int(rhs.size());
        t.emplace_back(r, int(centre), 10.0);
        rhs.push_back(0.0);
    }
    Eigen::SparseMatrix<double> A(Eigen::Index(rhs.size()), Eigen::Index(G));
    A.setFromTriplets(t.begin(), t.end());
    const Eigen::SparseMatrix<double> AtA = A.transpose() * A;
    const Eigen::VectorXd Atb = A.transpose() * Eigen::Map<const Eigen::VectorXd>(rhs.data(), Eigen::Index(rhs.size()));
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(AtA);
    std::vector<double> z(G, 0.0);
    if (solver.info() == Eigen::Success) {
        const Eigen::VectorXd sol = solver.solve(Atb);
        for (size_t g = 0; g < G; ++g)
            z[g] = std::isfinite(sol(Eigen::Index(g))) ? sol(Eigen::Index(g)) : 0.0;
    }
    return z;
}

}  // namespace

FitReport FitCapture(const LightSet& set, const FitOptions& opt, const std::string& out, const ProgressFn& progress) {
    const size_t N = set.lights.size();
    if (N < 4)
        throw Error(set.source + ": " + std::to_string(N) + " photos; an HSH fit needs at least 4 (order 1)");
    std::vector<Vec3> dirs;
    std::vector<std::string> files;
    for (const LightSample& l : set.lights) {
        dirs.push_back(l.direction);
        files.push_back(set.Resolve(l.file));
    }
    if (opt.order != 0) {
        if (opt.order < 1 || opt.order > kMaxHshOrder)
            throw Error("--order: " + std::to_string(opt.order) + " out of range [1, " + std::to_string(kMaxHshOrder) + "]");
        if (size_t(HshTerms(opt.order)) > N)
            throw Error(set.source + ": order " + std::to_string(opt.order) + " needs at least " +
                        std::to_string(HshTerms(opt.order)) + " photos; this capture has " + std::to_string(N) +
                        " (order " + std::to_string(BestFeasibleOrder(N)) + " fits)");
    }
    // Never overwrite an input.
    {
        std::vector<std::string> inputs = files;
        inputs.push_back(set.source);
        if (!set.black_frame.empty())
            inputs.push_back(set.Resolve(set.black_frame));
        RefuseToOverwriteInput(out, inputs);
    }
    if (!opt.force && std::filesystem::exists(out))
        throw Error(out + ": already exists (use --force to replace it)");

    PhotoStack stack(files, opt.encoding, opt.decode.get());
    std::unique_ptr<PhotoStack> black;
    if (!set.black_frame.empty()) {
        // Decoded exactly as the shots are: the calibration's gains apply to both.
        black = std::make_unique<PhotoStack>(std::vector<std::string>{set.Resolve(set.black_frame)}, opt.encoding,
                                             opt.decode.get());
        if (black->Width() != stack.Width() || black->Height() != stack.Height())
            throw Error(set.Resolve(set.black_frame) + ": black frame size differs from the photos'");
    }
    const int W = stack.Width(), H = stack.Height();
    const int align = std::max(16, stack.RowAlignment());
    int band_rows = int(std::max<size_t>(1, opt.band_bytes / (N * size_t(W) * 3 * sizeof(float))));
    band_rows = std::max(align, band_rows / align * align);
    band_rows = std::min(band_rows, H);

    // Band buffers: samples[light][pixel*3+c]. Two of them: the next band is read (and
    // decoded) while this one is fitted.
    struct SampleBuf {
        std::vector<float> samples, black_rows;
    };
    SampleBuf bufs[2];
    auto read_band_into = [&](SampleBuf& b, int y0, int rows) {
        const size_t cols = size_t(W) * rows * 3;
        b.samples.resize(N * cols);
        if (black) {
            b.black_rows.resize(cols);
            black->ReadRows(0, y0, rows, b.black_rows.data());
        }
        ParallelFor(0, int64_t(N), [&](int64_t i) {
            float* row = &b.samples[size_t(i) * cols];
            stack.ReadRows(size_t(i), y0, rows, row);
            const float inv = float(1.0 / set.lights[size_t(i)].intensity);
            for (size_t k = 0; k < cols; ++k)
                row[k] = (row[k] - (black ? b.black_rows[k] : 0.0f)) * inv;
        });
    };
    read_band_into(bufs[0], 0, band_rows);

    const size_t total_work = size_t(H);
    size_t done_rows = 0;
    if (progress)
        progress(0, total_work);

    // Choose order, λ and μ by leave-one-out cross-validation on a subsample (below).
    FitReport rep;
    rep.width = W;
    rep.height = H;
    rep.photos = N;
    rep.encoding = stack.EncodingName(0);
    double mu = opt.lambert_prior;
    const bool auto_mu = mu < 0.0;
    // The depth grid (near field only): every photo's samples at gy × gx pixels on a regular
    // grid, for the object's height (see EstimateHeights).
    const bool depth = set.geometry != nullptr && opt.depth;
    const int gy = std::min(H, 64), gx = std::min({W, 256, std::max(2, int(std::lround(double(gy) * W / H)))});
    std::vector<float> grid(depth ? N * size_t(gx) * gy * 3 : 0);  // [light][pixel*3+c]
    auto grid_x = [&](int j) { return std::min(W - 1, int((j + 0.5) * W / gx)); };
    auto grid_y = [&](int k) { return std::min(H - 1, int((k + 0.5) * H / gy)); };
    {
        // A subsample of up to 2000 pixels (all three channels) spread over the whole image;
        // with the Lambert prior, each pixel's lobe from photometric stereo (declared lights).
        // When the image is one band it is that band; otherwise 64 rows spread from top to
        // bottom are read first (for JPEG a decode of each photo, in order), so that the
        // choice sees the object and not only the top strip of the frame.
        const size_t want_px = std::min<size_t>(size_t(W) * H, 2000), want = want_px * 3;
        std::vector<float> sub(N * want);
        // Row k of the depth grid, from photo i's row (black frame subtracted, ÷ intensity).
        auto take_grid_row = [&](size_t i, int k, const float* row) {
            for (int j = 0; j < gx; ++j)
                for (int c = 0; c < 3; ++c)
                    grid[(i * size_t(gx) * gy + size_t(k) * gx + j) * 3 + c] = row[size_t(grid_x(j)) * 3 + c];
        };
        if (band_rows >= H) {
            const size_t px_band = size_t(W) * H, cols = px_band * 3;
            const std::vector<float>& samples = bufs[0].samples;
            for (size_t j = 0; j < want_px; ++j) {
                const size_t p = (j * 2654435761u) % px_band;
                for (size_t i = 0; i < N; ++i)
                    for (int c = 0; c < 3; ++c)
                        sub[i * want + j * 3 + c] = samples[i * cols + p * 3 + c];
            }
            if (depth)
                for (size_t i = 0; i < N; ++i)
                    for (int k = 0; k < gy; ++k)
                        take_grid_row(i, k, &samples[i * cols + size_t(grid_y(k)) * W * 3]);
        } else {
            const int nrows = gy;  // the depth grid's rows serve the subsample too
            // Pixel j: row j % nrows, a column spread by a golden-ratio sequence.
            auto column = [&](size_t j) { return int(std::fmod(double(j / nrows) * 0.6180339887 + 0.5 * (j % nrows) / nrows, 1.0) * W); };
            SampleBuf one;  // one row of every photo, read like a band
            for (int k = 0; k < nrows; ++k) {
                read_band_into(one, grid_y(k), 1);
                for (size_t i = 0; i < N; ++i) {
                    const float* row = &one.samples[i * size_t(W) * 3];
                    for (size_t j = size_t(k); j < want_px; j += size_t(nrows))
                        for (int c = 0; c < 3; ++c)
                            sub[i * want + j * 3 + c] = row[size_t(column(j)) * 3 + c];
                    if (depth)
                        take_grid_row(i, k, row);
                }
            }
        }
        std::vector<Vec3> prior_n(want_px);
        std::vector<float> prior_rho(want);
        PsWorkspace ws;
        std::vector<float> rgb(N * 3);
        for (size_t j = 0; j < want_px; ++j) {
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = sub[i * want + j * 3 + c];
            if (mu != 0.0) {
                const LambertPixel lp = PhotometricStereoWs(dirs, rgb.data(), ws);
                prior_n[j] = lp.normal;
                for (int c = 0; c < 3; ++c)
                    prior_rho[j * 3 + c] = lp.albedo[c];
            }
        }
        std::vector<int> orders;
        if (opt.order != 0)
            orders.push_back(opt.order);
        else
            for (int o = 1; o <= BestFeasibleOrder(N); ++o)
                if (size_t(HshTerms(o)) + 2 <= N)  // leave-one-out needs spare lights
                    orders.push_back(o);
        if (orders.empty())
            orders.push_back(1);
        std::vector<double> lambdas = opt.lambda >= 0 ? std::vector<double>{opt.lambda}
                                                      : std::vector<double>{0.0, 1e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0};
        const std::vector<double> mus = auto_mu ? std::vector<double>{0.0, 0.01, 0.03, 0.1, 0.3, 1.0}
                                                : std::vector<double>{mu};
        struct Choice {
            int order = 0;
            double lambda = 0.0, loocv = 1e300, edge = -1.0;
        };
        std::map<double, Choice> per_mu;
        double best = 1e300;
        std::vector<float> prior;
        for (int o : orders) {
            if (auto_mu || mu > 0.0) {  // the prior coefficients ρ_c·G·n of every subsample column
                const Eigen::MatrixXd G = LambertLobe(o);
                const int T = HshTerms(o);
                prior.assign(size_t(T) * want, 0.0f);
                for (size_t j = 0; j < want_px; ++j) {
                    const Eigen::Vector3d n(prior_n[j].x, prior_n[j].y, prior_n[j].z);
                    const Eigen::VectorXd g = G * n;
                    for (int k = 0; k < T; ++k)
                        for (int c = 0; c < 3; ++c)
                            prior[size_t(k) * want + j * 3 + c] = float(g(k) * prior_rho[j * 3 + c]);
                }
            }
            for (double m : mus)
                for (double lam : lambdas) {
                    const double e = HshLoocvRmse(dirs, o, lam, sub.data(), want, m, m > 0.0 ? prior.data() : nullptr);
                    Choice& ch = per_mu[m];
                    if (e < ch.loocv * (1.0 - 1e-3)) {  // prefer the simpler model on ties
                        ch = {o, lam, e, 0.0};
                        if (auto_mu)  // what the prior is for: the edge of the sampled region
                            ch.edge = EdgeHoldoutRmse(dirs, o, lam, sub.data(), want, m, m > 0.0 ? prior.data() : nullptr);
                    }
                }
        }
        // For each μ the (order, λ) of least leave-one-out error; among those, the μ of least
        // combined interpolation (leave-one-out) and edge (extrapolation) error.
        for (const auto& [m, ch] : per_mu) {
            const double score = ch.edge >= 0.0 ? std::hypot(ch.loocv, ch.edge) : ch.loocv;
            if (score < best * (1.0 - 1e-3)) {
                best = score;
                rep.order = ch.order;
                rep.lambda = ch.lambda;
                rep.lambert_prior = m;
                rep.loocv_rmse = ch.loocv * 255.0;
            }
        }
        mu = rep.lambert_prior;
    }

    const int T = HshTerms(rep.order);
    // One projection per node of the light field (one node in the far field). With
    // node lights v_i = k_i·d_i the model is I_i = k_i·HSH(d_i): the node's projection
    // is P(d)·diag(1/k) and its forward matrix diag(k)·A(d). Pixels blend the four
    // nearest nodes bilinearly (the matrices are linear in the blend).
    // Near field: the light at each point of the object, on its estimated surface.
    std::vector<float> heights;
    if (depth) {
        const LightField plane(set, W, H);
        const double pixel_mm = set.geometry->config.camera.field_width_mm / W;
        for (double z : EstimateHeights(plane, grid, N, gx, gy, W, H, pixel_mm))
            heights.push_back(float(z));
        rep.depth_min_mm = *std::min_element(heights.begin(), heights.end());
        rep.depth_max_mm = *std::max_element(heights.begin(), heights.end());
    }
    const auto height_fn = HeightGridFunction(heights, gx, gy, W, H);
    const LightField field(set, W, H, 17, 13, height_fn);
    const int nodes = field.NodesX() * field.NodesY();
    std::vector<Eigen::MatrixXf> node_P(static_cast<size_t>(nodes)), node_A(static_cast<size_t>(nodes)),
        node_QG(static_cast<size_t>(nodes));
    const Eigen::MatrixXd lobe = LambertLobe(rep.order);
    for (int nd = 0; nd < nodes; ++nd) {
        const Vec3* v = field.Node(nd % field.NodesX(), nd / field.NodesX());
        std::vector<Vec3> d(N);
        Eigen::VectorXd k(N);
        for (size_t i = 0; i < N; ++i) {
            k(Eigen::Index(i)) = Length(v[i]);
            d[i] = v[i] / k(Eigen::Index(i));
        }
        const Eigen::MatrixXd A = BasisMatrix(d, rep.order);
        Eigen::MatrixXd Q;
        node_P[size_t(nd)] =
            (Projection(A, rep.order, rep.lambda, mu, &Q) * k.cwiseInverse().asDiagonal()).cast<float>();
        node_A[size_t(nd)] = (k.asDiagonal() * A).cast<float>();
        node_QG[size_t(nd)] = (Q * lobe).cast<float>();  // T×3: prior gain times the Lambert lobe
    }
    // Pixels share a node blend over spans of a row: in the near field at most 64 spans
    // per row (the light changes by well under 0.5° across a span on a 5 cm object at
    // 30 cm); in the far field 256 pixels, so that a span's samples stay in the L2 cache.
    const int span = field.NearField() ? std::max(1, (W + 63) / 64) : std::min(W, 256);

    RexrHeader hdr;
    hdr.width = W;
    hdr.height = H;
    hdr.order = rep.order;
    hdr.light_directions = dirs;
    Vec3 mean;
    double cone = 0;
    for (const Vec3& d : dirs) {
        mean += d;
        cone = std::max(cone, ZenithDeg(d));
    }
    hdr.default_light = Normalize(mean);
    hdr.sampled_cone_deg = cone;
    hdr.sampled_hull = SphericalHull(dirs);
    hdr.blend_width_deg = opt.blend_width_deg;
    hdr.regularization = rep.lambda;
    hdr.lambert_prior = rep.lambert_prior;
    if (!heights.empty()) {
        hdr.height_grid_w = gx;
        hdr.height_grid_h = gy;
        hdr.height_grid_mm = heights;
    }
    hdr.float_coefficients = opt.float_coefficients;
    hdr.color_space = "lin_rec709";
    hdr.input_colorspace = stack.EncodingName(0);
    RexrWriter writer(out, hdr, opt.force);
    std::vector<double> bdef(static_cast<size_t>(T));
    HshBasis(rep.order, hdr.default_light, bdef.data());

    std::atomic<double> sq_sum{0.0};
    // A three-stage pipeline: while band k is fitted, band k+1 is read and decoded and band
    // k-1 is converted and compressed into the file (two sample buffers, two output bands).
    RexrBand bands[2];
    std::future<void> reading, writing;
    int k = 0;
    for (int y0 = 0; y0 < H; y0 += band_rows, ++k) {
        const int rows = std::min(band_rows, H - y0);
        if (reading.valid())
            reading.get();
        const std::vector<float>& samples = bufs[k % 2].samples;
        if (y0 + rows < H) {
            const int y1 = y0 + rows, rows1 = std::min(band_rows, H - y1);
            SampleBuf& nb = bufs[(k + 1) % 2];
            reading = std::async(std::launch::async, [&read_band_into, &nb, y1, rows1] { read_band_into(nb, y1, rows1); });
        }
        RexrBand& band = bands[k % 2];
        const size_t px = size_t(W) * rows, cols = px * 3;
        band.Resize(y0, rows, W, T);
        Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> M(
            samples.data(), Eigen::Index(N), Eigen::Index(cols));
        ParallelFor(0, rows, [&](int64_t r) {
            double local = 0.0;
            // Per-thread workspaces, kept across rows and bands: fresh multi-megabyte
            // buffers per row cost an mmap, page faults and zeroing each time.
            static thread_local std::vector<Vec3> lights;
            static thread_local PsWorkspace ws;
            static thread_local std::vector<float> blk;  // the span's samples, pixel-major: [x][light][channel]
            static thread_local Eigen::MatrixXf Ps, As, QGs, C, R;
            for (int xs = 0; xs < W; xs += span) {
              const int sw = std::min(span, W - xs);
              int idx[4];
              double wt[4];
              const double cx = xs + 0.5 * sw, cy = y0 + r + 0.5;
              field.Weights(cx, cy, idx, wt);
              Ps = node_P[size_t(idx[0])] * float(wt[0]);
              As = node_A[size_t(idx[0])] * float(wt[0]);
              QGs = node_QG[size_t(idx[0])] * float(wt[0]);
              for (int q = 1; q < 4; ++q)
                  if (wt[q] != 0.0) {
                      Ps += node_P[size_t(idx[q])] * float(wt[q]);
                      As += node_A[size_t(idx[q])] * float(wt[q]);
                      QGs += node_QG[size_t(idx[q])] * float(wt[q]);
                  }
              field.VectorsAt(cx, cy, lights);
              const Eigen::Index c0 = (Eigen::Index(r) * W + xs) * 3, nc = Eigen::Index(sw) * 3;
              C.noalias() = Ps * M.middleCols(c0, nc);  // T × (sw·3)
              // Transpose once per span so that each pixel's N samples are contiguous
              // (gathering them from N photo rows per pixel thrashes the cache).
              blk.resize(size_t(sw) * N * 3);
              for (size_t i = 0; i < N; ++i) {
                  const float* src = &samples[i * cols + size_t(c0)];
                  for (int xx = 0; xx < sw; ++xx)
                      for (int c = 0; c < 3; ++c)
                          blk[(size_t(xx) * N + i) * 3 + c] = src[xx * 3 + c];
              }
              for (int xx = 0; xx < sw; ++xx) {
                const int x = xs + xx;
                const size_t p = size_t(r) * W + x;
                const LambertPixel lp = PhotometricStereoWs(lights, &blk[size_t(xx) * N * 3], ws);
                band.normal[0 * px + p] = float(lp.normal.x);
                band.normal[1 * px + p] = float(lp.normal.y);
                band.normal[2 * px + p] = float(lp.normal.z);
                for (int c = 0; c < 3; ++c)
                    band.albedo[size_t(c) * px + p] = lp.albedo[c];
                if (mu > 0.0) {  // the penalty pulls towards the pixel's lobe
                    const Eigen::Vector3f n(float(lp.normal.x), float(lp.normal.y), float(lp.normal.z));
                    static thread_local Eigen::VectorXf g;
                    g.noalias() = QGs * n;
                    for (int c = 0; c < 3; ++c)
                        C.col(xx * 3 + c) += g * lp.albedo[c];
                }
                for (int c = 0; c < 3; ++c) {
                    double pv = 0.0;
                    for (int k = 0; k < T; ++k) {
                        const float v = C(k, xx * 3 + c);
                        band.coeff[(size_t(k) * 3 + c) * px + p] = v;
                        pv += bdef[size_t(k)] * v;
                    }
                    band.preview[size_t(c) * px + p] = float(pv);
                }
              }
              if ((y0 + r) % 4 == 0) {  // the fit RMSE is measured on every 4th row
                  R.noalias() = As * C;
                  R -= M.middleCols(c0, nc);
                  local += R.squaredNorm();
              }
            }
            double cur = sq_sum.load();
            while (!sq_sum.compare_exchange_weak(cur, cur + local)) {
            }
        });
        if (writing.valid())
            writing.get();
        writing = std::async(std::launch::async, [&writer, &band] { writer.WriteBand(band); });
        done_rows += size_t(rows);
        if (progress)
            progress(done_rows, total_work);
    }
    if (writing.valid())
        writing.get();
    const double rmse_rows = double((H + 3) / 4);
    rep.rmse = 255.0 * std::sqrt(sq_sum.load() / (double(N) * W * rmse_rows * 3));
    writer.SetFitRmse(rep.rmse);
    writer.Finish();
    return rep;
}

}  // namespace screenlit
