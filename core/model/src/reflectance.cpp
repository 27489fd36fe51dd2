// SPDX-License-Identifier: MIT
// The reflectance layer's per-pixel fit (reflectance.h).
#include "screenlit/reflectance.h"

#include <Eigen/Dense>
#include <Imath/half.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "screenlit/error.h"

namespace screenlit {

namespace {

// The model's two columns at normal n and exponent e: D_i = k_i·max(0, n·d̂_i) and
// S_i = k_i·lobe_i(e), from lg_i = log(n·ĥ_i) (a large negative value where the lobe is off) and
// nd_i = n·d̂_i. The exponential (and the logarithm in Geometry) in single precision, four a step
// with SSE2 (Eigen's pexp, plog1p; a relative error of ~1e-7, far below any photo's noise): a glossy
// pixel's fit evaluates these a few dozen times, and in double they took a third of its time.
// On its own, not inside a select(): Eigen evaluates a select's terms one element at a time.
void Columns(GlossyWorkspace& ws, size_t N, double e, std::vector<double>& D, std::vector<double>& S,
             const std::vector<double>& nd, const std::vector<double>& lg) {
    using AF = Eigen::Array<float, Eigen::Dynamic, 1>;
    ws.f0.resize(N);
    ws.f1.resize(N);
    // exp(−40) is below any sample's precision; the clamp keeps exp away from denormals.
    for (size_t i = 0; i < N; ++i) {
        D[i] = ws.k[i] * std::max(0.0, nd[i]);
        ws.f0[i] = float(std::max(e * lg[i], -80.0));
    }
    Eigen::Map<AF>(ws.f1.data(), Eigen::Index(N)) = Eigen::Map<const AF>(ws.f0.data(), Eigen::Index(N)).exp();
    const double c = (e + 8.0) / 8.0;
    for (size_t i = 0; i < N; ++i)
        S[i] = nd[i] > 0.0 && ws.f0[i] > -40.0f ? ws.k[i] * c * double(ws.f1[i]) * nd[i] : 0.0;
}

// n·d̂_i and log(n·ĥ_i) of every light (−1000 where n·ĥ ≤ 0: the lobe is off there); the logarithm as
// log1p(n·ĥ − 1), which keeps its relative precision in single precision where the lobe is sharp
// (n·ĥ near 1).
void Geometry(GlossyWorkspace& ws, size_t N, Vec3 n, std::vector<double>& nd, std::vector<double>& lg) {
    using AF = Eigen::Array<float, Eigen::Dynamic, 1>;
    nd.resize(N);
    lg.resize(N);
    ws.f0.resize(N);
    ws.f1.resize(N);
    for (size_t i = 0; i < N; ++i) {
        nd[i] = Dot(n, ws.dir[i]);
        lg[i] = Dot(n, ws.half[i]);  // n·ĥ for now
        ws.f0[i] = float(std::max(lg[i], 1e-30) - 1.0);
    }
    Eigen::Map<AF>(ws.f1.data(), Eigen::Index(N)) = Eigen::Map<const AF>(ws.f0.data(), Eigen::Index(N)).log1p();
    for (size_t i = 0; i < N; ++i)
        lg[i] = lg[i] > 1e-30 ? double(ws.f1[i]) : -1000.0;
}

// Non-negative least squares of v ≈ a·D + b·S over the samples in use (b = 0 when !lobe; b at most
// kLobeMaxSpecular, and pulled towards b0 by the pseudo-residual √wb·(b − b0)). A clipped sample
// says only "at least v": where the model reaches it, it costs nothing and is left out of the
// solve. Returns the cost Σ r² over the samples in use (clipped ones: max(0, v − model)²) and the
// residuals into res.
double SolveAB(const std::vector<double>& v, const std::vector<double>& D, const std::vector<double>& S,
               const std::vector<unsigned char>& use, const std::vector<unsigned char>& clipped, bool lobe,
               double& a, double& b, std::vector<double>& res, double wb = 0.0, double b0 = 0.0) {
    const size_t N = v.size();
    a = b = 0.0;
    // The sums of the unclipped samples once; the censored loss Σ r² (clipped: max(0, r)²) is
    // convex in (a, b): an active-set solve that starts with every clipped sample out and takes in
    // those the model leaves below their value (at most 5 rounds, over the clipped samples only).
    // The normal equations' sums of the samples taken in.
    struct Sums {
        double dd = 0, ds = 0, ss = 0, dv = 0, sv = 0;
        void Add(double d, double s, double x) {
            dd += d * d;
            ds += d * s;
            ss += s * s;
            dv += d * x;
            sv += s * x;
        }
    } base;
    size_t clipped_n = 0;
    size_t cl[64];
    for (size_t i = 0; i < N; ++i) {
        if (!use[i])
            continue;
        if (clipped[i]) {
            if (clipped_n < 64)
                cl[clipped_n] = i;
            ++clipped_n;
            continue;
        }
        base.Add(D[i], S[i], v[i]);
    }
    const bool list = clipped_n <= 64;
    const int rounds = clipped_n ? 5 : 1;
    for (int round = 0; round < rounds; ++round) {
        Sums t = base;
        if (round > 0) {
            auto take = [&](size_t i) {
                if (a * D[i] + b * S[i] < v[i])
                    t.Add(D[i], S[i], v[i]);
            };
            if (list)
                for (size_t k = 0; k < clipped_n; ++k)
                    take(cl[k]);
            else
                for (size_t i = 0; i < N; ++i)
                    if (use[i] && clipped[i])
                        take(i);
        }
        double dd = t.dd, ds = t.ds, ss = t.ss, dv = t.dv, sv = t.sv;
        if (!lobe)
            ds = ss = sv = 0.0;
        else {  // the prior's pseudo-residual √wb·(b − b0)
            ss += wb;
            sv += wb * b0;
        }
        double na = 0.0, nb = 0.0;
        const double det = dd * ss - ds * ds;
        const bool inner = lobe && det > 1e-12 * std::max(1e-300, dd * ss);
        if (inner) {
            na = (ss * dv - ds * sv) / det;
            nb = (dd * sv - ds * dv) / det;
        }
        if (!inner || na < 0.0 || nb < 0.0) {
            // The boundary: the better of diffuse alone and lobe alone.
            const double a1 = dd > 0.0 ? std::max(0.0, dv / dd) : 0.0;
            const double b1 = lobe && ss > 0.0 ? std::max(0.0, sv / ss) : 0.0;
            const double c1 = -2.0 * a1 * dv + a1 * a1 * dd, c2 = -2.0 * b1 * sv + b1 * b1 * ss;
            if (!lobe || c1 <= c2) {
                na = a1;
                nb = 0.0;
            } else {
                na = 0.0;
                nb = b1;
            }
        }
        if (nb > kLobeMaxSpecular) {  // energy: a normalised lobe reflects at most all the light
            nb = kLobeMaxSpecular;
            na = dd > 0.0 ? std::max(0.0, (dv - nb * ds) / dd) : 0.0;
        }
        const bool changed = round == 0 || na != a || nb != b;
        a = na;
        b = nb;
        if (!changed)
            break;
    }
    res.resize(N);
    double cost = lobe ? wb * (b - b0) * (b - b0) : 0.0;
    for (size_t i = 0; i < N; ++i) {
        double r = v[i] - a * D[i] - b * S[i];
        if (clipped[i] && r < 0.0)
            r = 0.0;
        res[i] = r;
        if (use[i])
            cost += r * r;
    }
    return cost;
}

// The Jacobian ∂r/∂θ of the residuals r = v − a·D − b·S with a, b re-solved at every θ
// (variable projection, Golub and Pereyra's full derivative), θ = (u, v, ln e) about the current
// normal n(u, v) = normalise(n + u·t1 + v·t2), with the current point's geometry (nd, lg), columns
// (D, S), solution (a, b) and residuals r as SolveAB left them. Piecewise exact: on the current
// active set (the samples in use, a clipped one while the model is below it; a, b free where they
// are inside their bounds, b fixed at 0 or at kLobeMaxSpecular). What three re-evaluations of the
// columns by finite differences gave (to their truncation error), at the cost of one pass without
// a transcendental: the lobe fit's Levenberg–Marquardt steps spent most of their time there.
// jac: N×3 (0 for samples out of the fit); prow: the b prior's pseudo-residual row √wb·(b0 − b)
// (0 unless b is free).
void Jacobian(GlossyWorkspace& ws, size_t N, Vec3 n, Vec3 t1, Vec3 t2, double e, double a, double b, double wb,
              const std::vector<double>& nd, const std::vector<double>& lg, const std::vector<double>& D,
              const std::vector<double>& S, const std::vector<double>& r, double prow[3]) {
    ws.jac.assign(N * 3, 0.0);
    const bool fa = a > 0.0, fb = b > 0.0 && b < kLobeMaxSpecular;
    // ∂D, ∂S per sample, the held-solution derivative g = −(a·∂D + b·∂S) (into jac), and the
    // normal equations of the free coefficients' change: M·δx = A_Fᵀ·g + ∂A_Fᵀ·r.
    double mdd = 0.0, mds = 0.0, mss = fb ? wb : 0.0, ra[3] = {0, 0, 0}, rb[3] = {0, 0, 0};
    for (size_t i = 0; i < N; ++i) {
        if (!ws.use[i] || (ws.clipped[i] && !(r[i] > 0.0)))
            continue;
        double dd[3] = {0, 0, 0}, ds[3] = {0, 0, 0};  // ∂D, ∂S (this pass alone needs them)
        const double td[2] = {Dot(t1, ws.dir[i]), Dot(t2, ws.dir[i])};
        if (nd[i] > 0.0) {
            dd[0] = ws.k[i] * td[0];
            dd[1] = ws.k[i] * td[1];
        }
        if (S[i] > 0.0) {  // S = k·c·(n·ĥ)^e·(n·d̂), n·d̂ > 0 and n·ĥ > 0 there
            const double nh = Dot(n, ws.half[i]), sf = S[i] / nd[i];
            const double th[2] = {Dot(t1, ws.half[i]), Dot(t2, ws.half[i])};
            ds[0] = sf * (e * th[0] / nh * nd[i] + td[0]);
            ds[1] = sf * (e * th[1] / nh * nd[i] + td[1]);
            ds[2] = S[i] * (e / (e + 8.0) + e * lg[i]);
        }
        double* g = &ws.jac[i * 3];
        for (int p = 0; p < 3; ++p) {
            g[p] = -(a * dd[p] + b * ds[p]);
            ra[p] += D[i] * g[p] + dd[p] * r[i];
            rb[p] += S[i] * g[p] + ds[p] * r[i];
        }
        mdd += D[i] * D[i];
        mds += D[i] * S[i];
        mss += S[i] * S[i];
    }
    double da[3] = {0, 0, 0}, db[3] = {0, 0, 0};
    if (fa && fb) {
        const double det = mdd * mss - mds * mds;
        if (det > 1e-12 * std::max(1e-300, mdd * mss))
            for (int p = 0; p < 3; ++p) {
                da[p] = (mss * ra[p] - mds * rb[p]) / det;
                db[p] = (mdd * rb[p] - mds * ra[p]) / det;
            }
    } else if (fa && mdd > 0.0) {
        for (int p = 0; p < 3; ++p)
            da[p] = ra[p] / mdd;
    } else if (fb && mss > 0.0) {
        for (int p = 0; p < 3; ++p)
            db[p] = rb[p] / mss;
    }
    for (size_t i = 0; i < N; ++i) {
        if (!ws.use[i] || (ws.clipped[i] && !(r[i] > 0.0)))
            continue;
        double* g = &ws.jac[i * 3];
        for (int p = 0; p < 3; ++p)
            g[p] -= D[i] * da[p] + S[i] * db[p];
    }
    const double sw = fb ? std::sqrt(wb) : 0.0;
    for (int p = 0; p < 3; ++p)
        prow[p] = -sw * db[p];
}

// The lights' intensities, directions and half vectors, once per set of lights (every pixel of a
// band shares them; their square roots and divisions were a tenth of a glossy capture's fit).
void SetLights(GlossyWorkspace& ws, const std::vector<Vec3>& lights) {
    const size_t N = lights.size();
    const bool same = ws.lights.size() == N && std::equal(lights.begin(), lights.end(), ws.lights.begin(), [](Vec3 p, Vec3 q) {
                          return p.x == q.x && p.y == q.y && p.z == q.z;
                      });
    if (same)
        return;
    ws.lights = lights;
    ws.k.resize(N);
    ws.dir.resize(N);
    ws.half.resize(N);
    for (size_t i = 0; i < N; ++i) {
        ws.k[i] = Length(lights[i]);
        ws.dir[i] = ws.k[i] > 0.0 ? lights[i] / ws.k[i] : Vec3(0, 0, 1);
        ws.half[i] = Normalize(ws.dir[i] + Vec3(0, 0, 1));
    }
}

Vec3 Tangent(Vec3 n) { return Normalize(std::fabs(n.x) < 0.9 ? Cross(n, Vec3(1, 0, 0)) : Cross(n, Vec3(0, 1, 0))); }

}  // namespace

GlossyPixel FitGlossy(const std::vector<Vec3>& lights, const float* rgb, const float* clip, const LambertPixel& lp,
                      double noise, GlossyWorkspace& ws, const LobePrior& lobe_prior, const GlossyPixel* hint) {
    const double prior_exponent = lobe_prior.exponent;
    GlossyPixel out;
    const size_t N = lights.size();
    if (!lp.ok || N < 6)
        return out;
    const double rho = (double(lp.albedo[0]) + lp.albedo[1] + lp.albedo[2]) / 3.0;
    // The deviation a model is held to: the photos' noise, and at least 1 % of the pixel's mean
    // sample (JPEG, the light's calibration, the model itself: no photo is better), so that a
    // noise-free capture does not read every small model error as a highlight.
    double mean_y = 0.0;
    for (size_t i = 0; i < N; ++i)
        mean_y += (double(rgb[i * 3]) + rgb[i * 3 + 1] + rgb[i * 3 + 2]) / (3.0 * double(N));
    const double sigma = std::max({noise, 0.01 * mean_y, 1e-6});
    ws.y.resize(N);
    ws.use.assign(N, 1);
    ws.clipped.assign(N, 0);
    SetLights(ws, lights);
    // The gate: a sample well above the Lambertian prediction (a highlight), or no lobe.
    bool highlight = false;
    for (size_t i = 0; i < N; ++i) {
        const float* p = &rgb[i * 3];
        ws.y[i] = (double(p[0]) + p[1] + p[2]) / 3.0;
        ws.clipped[i] = clip && (p[0] >= clip[i] || p[1] >= clip[i] || p[2] >= clip[i]);
        const double lam = rho * std::max(0.0, Dot(lp.normal, lights[i]));
        highlight |= ws.y[i] - lam > 0.25 * rho * ws.k[i] + 5.0 * sigma;
    }
    if (!highlight)
        return out;
    std::vector<double>& nd = ws.res;  // n·d̂_i at the last geometry evaluated
    std::vector<double> &D = ws.d, &S = ws.s, &lg = ws.lg;
    D.resize(N);
    S.resize(N);
    std::vector<double>& res = ws.scratch;  // the residuals' magnitudes (the shadows' scale)
    double a = 0.0, b = 0.0;  // the luminance's diffuse and specular albedo at the last cost_at
    // The exponent's prior: a pseudo-residual of kPriorSigmas noise deviations per octave from the
    // capture's typical exponent, so that lobes the samples cannot resolve (one clipped sample in a
    // sharp highlight fits any lobe above it) take the capture's, and lobes they resolve their own.
    const bool prior = prior_exponent >= kLobeMinExponent && prior_exponent <= kLobeMaxExponent;
    const double pw = kPriorSigmas * sigma / std::log(2.0), le0 = prior ? std::log(prior_exponent) : 0.0;
    auto prior_sq = [&](double e) {
        const double d = prior ? pw * (std::log(e) - le0) : 0.0;
        return d * d;
    };
    // The specular albedo's prior, likewise: a deviation by the capture's typical k_s costs
    // kPriorSigmas noise deviations. What decides k_s where the highlight is clipped (it only has to
    // reach the clip) and only its faint tail is seen, instead of the tail's noise.
    const double b0 = lobe_prior.specular, wb = b0 > 0.0 ? std::pow(kPriorSigmas * sigma / b0, 2) : 0.0;
    // Cost of (n, e) with its priors; the geometry, the columns D, S and a, b left as they were there.
    auto cost_at = [&](Vec3 n, double e, bool lobe) {
        Geometry(ws, N, n, nd, lg);
        Columns(ws, N, e, D, S, nd, lg);
        return SolveAB(ws.y, D, S, ws.use, ws.clipped, lobe, a, b, ws.model, wb, b0) + prior_sq(e);
    };
    // The Lambertian model's cost at n (b = 0): only n·d̂ and D (S is left as it was, finite, and
    // weighs 0), into nd, D and the residuals; no exponential or logarithm.
    auto lambert_at = [&](Vec3 nn) {
        for (size_t i = 0; i < N; ++i) {
            nd[i] = Dot(nn, ws.dir[i]);
            D[i] = ws.k[i] * std::max(0.0, nd[i]);
        }
        double al = 0.0, bl = 0.0;
        return SolveAB(ws.y, D, S, ws.use, ws.clipped, false, al, bl, ws.model);
    };
    // The samples' own square residuals (no prior) at the last cost_at.
    auto sse = [&] {
        double s = 0.0;
        for (size_t i = 0; i < N; ++i)
            s += ws.use[i] ? ws.model[i] * ws.model[i] : 0.0;
        return s;
    };
    // Starts: the Lambertian normal and the half vectors of the three brightest samples (per unit
    // of light) and their mean; exponents by octaves.
    Vec3 starts[5];
    int ns = 0;
    starts[ns++] = lp.normal;
    {
        size_t best[3] = {N, N, N};
        for (size_t i = 0; i < N; ++i) {
            const double q = ws.y[i] / std::max(ws.k[i], 1e-12);
            for (int j = 0; j < 3; ++j)
                if (best[j] == N || q > ws.y[best[j]] / std::max(ws.k[best[j]], 1e-12)) {
                    for (int m = 2; m > j; --m)
                        best[m] = best[m - 1];
                    best[j] = i;
                    break;
                }
        }
        Vec3 mean;
        for (size_t j : best)
            if (j < N)
                mean += ws.half[j] * ws.y[j];
        if (best[0] < N)
            starts[ns++] = ws.half[best[0]];
        if (Length(mean) > 0.0)
            starts[ns++] = Normalize(mean);
    }
    Vec3 n = lp.normal;
    double e = 32.0, best = std::numeric_limits<double>::infinity();
    // The Lambertian model's cost on the same samples (b = 0): what a lobe must beat.
    nd.resize(N);
    std::fill(S.begin(), S.end(), 0.0);
    const double lam = lambert_at(lp.normal);
    // current: the last evaluation was at the best start (n, e), whose state refine starts from.
    bool current = false;
    auto try_start = [&](Vec3 sn, double se) {
        if (!(sn.z > 0.02))
            return;
        const double c = cost_at(sn, se, true);
        current = c < best;
        if (c < best) {
            best = c;
            n = sn;
            e = se;
        }
    };
    // A neighbour's lobe (the previous pixel of the span): where it already explains this pixel
    // well (half of Lambert's square residuals), the grid is skipped.
    bool warm = false;
    if (hint && hint->fitted) {
        // The Lambertian normal first: the neighbour's is usually the better, and its state then
        // the current one.
        try_start(lp.normal, hint->fit_exponent);
        try_start(hint->normal, hint->fit_exponent);
        warm = best < 0.5 * lam;
    }
    for (int s = 0; s < ns && !warm; ++s) {
        if (!(starts[s].z > 0.02))
            continue;
        Geometry(ws, N, starts[s], nd, lg);
        for (double ee = kLobeMinFitExponent; ee <= 2048.0; ee *= 4.0) {  // by two octaves: the refinement does the rest
            Columns(ws, N, ee, D, S, nd, lg);
            const double c = SolveAB(ws.y, D, S, ws.use, ws.clipped, true, a, b, ws.model, wb, b0) + prior_sq(ee);
            current = c < best;
            if (c < best) {
                best = c;
                n = starts[s];
                e = ee;
            }
        }
    }
    // Levenberg–Marquardt on (u, v, log e) about the current normal: n(u, v) = normalise(n + u·t1 + v·t2).
    // at_best: the last evaluation was at (n, e) and cost `best` (no need to evaluate it again).
    auto refine = [&](int iterations, bool at_best) {
        double lambda = 1e-2;
        double cur = at_best ? best : cost_at(n, e, true);
        for (int it = 0; it < iterations; ++it) {
            const Vec3 t1 = Tangent(n), t2 = Cross(n, t1);
            ws.r0.assign(ws.model.begin(), ws.model.end());  // residuals at the current point
            const std::vector<double>& r0 = ws.r0;
            double prow[3];
            Jacobian(ws, N, n, t1, t2, e, a, b, wb, nd, lg, D, S, r0, prow);
            double JJ[3][3] = {{0}}, Jr[3] = {0};
            for (size_t i = 0; i < N; ++i) {
                if (!ws.use[i])
                    continue;
                const double* j = &ws.jac[i * 3];
                for (int p = 0; p < 3; ++p) {
                    Jr[p] += j[p] * r0[i];
                    for (int q = 0; q < 3; ++q)
                        JJ[p][q] += j[p] * j[q];
                }
            }
            {  // the specular albedo's prior row: its pseudo-residual √wb·(b0 − b)
                const double rp = std::sqrt(wb) * (b0 - b);
                for (int p = 0; p < 3; ++p) {
                    Jr[p] += prow[p] * rp;
                    for (int q = 0; q < 3; ++q)
                        JJ[p][q] += prow[p] * prow[q];
                }
            }
            if (prior) {  // the pseudo-residual pw·(ln e − ln e₀)/… in t = ln e
                JJ[2][2] += pw * pw;
                Jr[2] += pw * pw * (std::log(e) - le0);
            }
            bool improved = false, at_current = false;  // the last cost_at was at (n, e)
            for (int tries = 0; tries < 6 && !improved; ++tries) {
                double A[3][3];
                for (int p = 0; p < 3; ++p)
                    for (int q = 0; q < 3; ++q)
                        A[p][q] = JJ[p][q] + (p == q ? lambda * (JJ[p][p] + 1e-12) : 0.0);
                // The step δ = −A⁻¹·Jᵀr (J = ∂r/∂θ, r = v − model), by cofactors (A is symmetric).
                const double c00 = A[1][1] * A[2][2] - A[1][2] * A[2][1], c01 = A[0][2] * A[2][1] - A[0][1] * A[2][2],
                             c02 = A[0][1] * A[1][2] - A[0][2] * A[1][1];
                const double det = A[0][0] * c00 + A[1][0] * c01 + A[2][0] * c02;
                if (!(std::fabs(det) > 1e-300))
                    break;
                const double c11 = A[0][0] * A[2][2] - A[0][2] * A[2][0], c12 = A[0][2] * A[1][0] - A[0][0] * A[1][2];
                const double c22 = A[0][0] * A[1][1] - A[0][1] * A[1][0];
                const double d0 = -(c00 * Jr[0] + c01 * Jr[1] + c02 * Jr[2]) / det;
                const double d1 = -(c01 * Jr[0] + c11 * Jr[1] + c12 * Jr[2]) / det;
                const double d2 = -(c02 * Jr[0] + c12 * Jr[1] + c22 * Jr[2]) / det;
                Vec3 nn = Normalize(n + t1 * d0 + t2 * d1);
                if (nn.z < 0.02)
                    nn = Normalize(Vec3(nn.x, nn.y, 0.02));
                const double en = std::clamp(e * std::exp(std::clamp(d2, -2.0, 2.0)), kLobeMinFitExponent, kLobeMaxExponent);
                const double c = cost_at(nn, en, true);
                at_current = c < cur;
                if (c < cur) {
                    // Converged below that: a relative 1e-5, or a hundredth of one noise variance
                    // (a change in the sum of squares no test could tell from noise).
                    improved = cur - c > std::max(1e-5 * cur, 0.01 * sigma * sigma);
                    n = nn;
                    e = en;
                    cur = c;
                    lambda = std::max(1e-6, lambda / 3.0);
                    if (!improved)
                        tries = 6;
                } else {
                    lambda *= 8.0;
                }
            }
            if (!at_current)
                cost_at(n, e, true);  // leave the current point's residuals in ws.model
            if (!improved)
                break;
        }
        return cur;
    };
    // A pixel the best start leaves far from the acceptance (half Lambert's square residuals) is a
    // Lambertian one with a bright outlier: no refinement (the luminance's Lambert fit, b = 0).
    if (!(best < 0.8 * lam))
        return out;
    refine(warm ? 4 : 6, current);
    // Cast shadows: samples far below the model (3 robust deviations, at least 3 noise
    // deviations), or below kLobeShadowFraction of it (and 3 noise deviations), are left out,
    // and the fit refined again. The second test holds where shadows are most of the samples (a
    // groove under a dome's low lights): the robust deviation is then the shadows' own.
    {
        res.clear();  // refine left the solution's residuals in ws.model
        for (size_t i = 0; i < N; ++i)
            if (ws.use[i])
                res.push_back(std::fabs(ws.model[i]));
        std::nth_element(res.begin(), res.begin() + ptrdiff_t(res.size() / 2), res.end());
        const double scale = std::max(1.4826 * res[res.size() / 2], sigma);
        bool any = false;
        for (size_t i = 0; i < N; ++i) {
            const double pred = ws.y[i] - ws.model[i];
            if (ws.model[i] < -3.0 * scale ||
                (ws.use[i] && ws.y[i] < kLobeShadowFraction * pred && ws.model[i] < -3.0 * sigma)) {
                ws.use[i] = 0;
                any = true;
            }
        }
        if (any)
            refine(4, false);
    }
    size_t used = 0;
    for (size_t i = 0; i < N; ++i)
        used += ws.use[i];
    if (used < 6)
        return out;
    // The state here is the solution's (refine leaves it so; the shadows' check only reads it): kept
    // (geometry, columns, residuals) while Lambert is evaluated on the same samples, and restored.
    const double sse_lobe = sse();
    const double a_y = a, b_y = b;
    ws.keep_nd.assign(nd.begin(), nd.end());
    ws.keep_lg.assign(lg.begin(), lg.end());
    ws.keep_d.assign(D.begin(), D.end());
    ws.keep_s.assign(S.begin(), S.end());
    ws.r0.assign(ws.model.begin(), ws.model.end());  // the solution's residuals
    // The same samples under Lambert alone at the photometric-stereo normal.
    const double sse_lambert = lambert_at(lp.normal);
    out.sse_lambert = sse_lambert;
    out.sse_lobe = sse_lobe;
    if (!(b_y > 0.0) || !(sse_lobe < 0.5 * sse_lambert) || !(sse_lambert - sse_lobe > 20.0 * sigma * sigma))
        return out;
    auto restore = [&] {
        nd.assign(ws.keep_nd.begin(), ws.keep_nd.end());
        lg.assign(ws.keep_lg.begin(), ws.keep_lg.end());
        D.assign(ws.keep_d.begin(), ws.keep_d.end());
        S.assign(ws.keep_s.begin(), ws.keep_s.end());
    };
    // The normal's standard error from the Jacobian at the solution.
    {
        restore();
        const std::vector<double>& r0 = ws.r0;
        const Vec3 t1 = Tangent(n), t2 = Cross(n, t1);
        double JJ[3][3] = {{0}}, prow[3];
        Jacobian(ws, N, n, t1, t2, e, a_y, b_y, wb, nd, lg, D, S, r0, prow);
        for (size_t i = 0; i < N; ++i)
            for (int p = 0; p < 3; ++p)
                for (int q = 0; q < 3; ++q)
                    JJ[p][q] += ws.jac[i * 3 + size_t(p)] * ws.jac[i * 3 + size_t(q)];
        const double c00 = JJ[1][1] * JJ[2][2] - JJ[1][2] * JJ[2][1], c01 = JJ[0][2] * JJ[2][1] - JJ[0][1] * JJ[2][2],
                     c02 = JJ[0][1] * JJ[1][2] - JJ[0][2] * JJ[1][1];
        const double det = JJ[0][0] * c00 + JJ[1][0] * c01 + JJ[2][0] * c02;
        const double c11 = JJ[0][0] * JJ[2][2] - JJ[0][2] * JJ[2][0];
        double deg = 90.0;
        if (used > 5 && det > 1e-300) {
            const double s2 = sse_lobe / double(used - 5);
            deg = std::sqrt(std::max(0.0, s2 * (c00 + c11) / det)) * (180.0 / kPi);
        }
        out.sigma_deg = float(std::min(90.0, deg));
    }
    // Each channel's diffuse and specular albedo at the fitted normal and exponent (the columns are
    // still the solution's: the Jacobian only reads them).
    std::vector<double>& v = lg;  // the geometry is no longer needed
    std::vector<unsigned char>& clip_c = ws.clip_c;
    clip_c.resize(N);
    for (int c = 0; c < 3; ++c) {
        v.resize(N);
        for (size_t i = 0; i < N; ++i) {
            v[i] = rgb[i * 3 + size_t(c)];
            clip_c[i] = clip && rgb[i * 3 + size_t(c)] >= clip[i];
        }
        double ac = 0.0, bc = 0.0;
        SolveAB(v, D, S, ws.use, clip_c, true, ac, bc, ws.model, wb, b_y);  // towards the pixel's own k_s
        out.diffuse[c] = float(ac);
        out.specular[c] = float(bc);
    }
    for (size_t i = 0; i < N; ++i) {  // the columns are the solution's still (SolveAB leaves them)
        out.clipped_lobe |= ws.use[i] && ws.clipped[i] && b_y * S[i] > a_y * D[i];
        out.lobe_samples += ws.use[i] && b_y * S[i] > 3.0 * sigma + 0.1 * a_y * D[i];
    }
    out.fitted = true;
    out.fit_exponent = float(e);
    out.lobe = out.lobe_samples >= kLobeMinSamples;
    out.normal = n;
    // The lobe as it predicts other lights: its width and the normal's uncertainty added (per axis,
    // in the half vector's angle: (n·h)^e ≈ exp(−e·θ²/2), variance 1/e, and σ²/2 per axis of a normal
    // of standard error σ), the energy kept by the normalisation. A lobe seen by one sharp
    // highlight places the highlight between lights only as well as its normal is known.
    const double sr = double(out.sigma_deg) * (kPi / 180.0);
    out.exponent = float(std::max(kLobeMinExponent, 1.0 / (1.0 / e + 0.5 * sr * sr)));
    return out;
}

void LobeResiduals(const std::vector<Vec3>& lights, const std::vector<double>& y,
                   const std::vector<unsigned char>& clipped, Vec3 n, Vec3 t1, Vec3 t2, double e, double wb, double b0,
                   GlossyWorkspace& ws, double& a, double& b, std::vector<double>& r, std::vector<double>* jac,
                   double prior_row[3]) {
    const size_t N = lights.size();
    if (y.size() != N || clipped.size() != N)
        throw Error("internal error: LobeResiduals needs one sample and one clip flag per light");
    SetLights(ws, lights);
    ws.y = y;
    ws.use.assign(N, 1);
    ws.clipped = clipped;
    ws.d.resize(N);
    ws.s.resize(N);
    Geometry(ws, N, n, ws.res, ws.lg);
    Columns(ws, N, e, ws.d, ws.s, ws.res, ws.lg);
    SolveAB(ws.y, ws.d, ws.s, ws.use, ws.clipped, true, a, b, ws.model, wb, b0);
    r = ws.model;
    if (jac) {
        double prow[3];
        Jacobian(ws, N, n, t1, t2, e, a, b, wb, ws.res, ws.lg, ws.d, ws.s, ws.model, prow);
        *jac = ws.jac;
        if (prior_row)
            std::copy(prow, prow + 3, prior_row);
    }
}

void SanitiseLobes(float* planes, size_t pixels) {
    for (size_t p = 0; p < pixels; ++p) {
        float* v[4] = {&planes[p], &planes[pixels + p], &planes[2 * pixels + p], &planes[3 * pixels + p]};
        const bool ok = *v[3] >= kLobeMinExponent && *v[3] <= kLobeMaxExponent && std::isfinite(*v[0]) &&
                        std::isfinite(*v[1]) && std::isfinite(*v[2]);
        for (int c = 0; c < 4; ++c)
            *v[c] = !ok ? 0.0f : c < 3 ? std::clamp(*v[c], 0.0f, float(kLobeMaxSpecular)) : *v[c];
    }
}

void QuantizeLobe(float specular[3], float& exponent, float step) {
    if (!(exponent >= kLobeMinExponent && exponent <= kLobeMaxExponent)) {
        exponent = 0.0f;
        specular[0] = specular[1] = specular[2] = 0.0f;
        return;
    }
    // As a half holds them (the file's type), so that what the fit subtracts is what readers add.
    exponent = float(Imath::half(float(std::clamp(std::exp2(std::round(8.0 * std::log2(double(exponent))) / 8.0),
                                                  kLobeMinExponent, kLobeMaxExponent))));
    for (int c = 0; c < 3; ++c) {
        float v = std::isfinite(specular[c]) ? std::clamp(specular[c], 0.0f, float(kLobeMaxSpecular)) : 0.0f;
        if (step > 0.0f)
            v = std::round(v / step) * step;
        specular[c] = float(Imath::half(v));
    }
}

}  // namespace screenlit
