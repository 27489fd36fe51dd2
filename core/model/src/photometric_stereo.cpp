// SPDX-License-Identifier: MIT
// Lambertian photometric stereo with shadow/highlight rejection and the specular-free
// refit for shiny pixels (photometric_stereo.h).
#include "screenlit/photometric_stereo.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace screenlit {

namespace {

// The values of ranks r1 and r2 (ascending, 0-based) among y[0..N): what nth_element gives,
// exactly, found by counting in float for every element how many lie below it (branch-free,
// four lanes; 2.2x faster than two nth_element on 41 values, whose mispredicted branches
// dominate). Ties are common (8-bit photos); a float tie between doubles that differ makes it
// fall back to nth_element on the doubles.
void RankValues(const std::vector<double>& y, size_t r1, size_t r2, std::vector<double>& scratch, double& v1,
                double& v2) {
    const size_t N = y.size();
    if (N <= 64) {
        float f[64];
        for (size_t i = 0; i < N; ++i)
            f[i] = float(y[i]);
        bool found1 = false, found2 = false, tie = false;
        for (size_t i = 0; i < N && !(found1 && found2); ++i) {  // both found: the rest cannot change them
            const float fi = f[i];
            int less = 0, leq = 0;
            for (size_t j = 0; j < N; ++j) {
                less += f[j] < fi;
                leq += f[j] <= fi;
            }
            const bool at1 = size_t(less) <= r1 && r1 < size_t(leq), at2 = size_t(less) <= r2 && r2 < size_t(leq);
            if (!at1 && !at2)
                continue;
            if (leq - less > 1)  // equal floats: their doubles must be equal too
                for (size_t j = 0; j < N; ++j)
                    tie |= f[j] == fi && y[j] != y[i];
            if (at1) {
                v1 = y[i];
                found1 = true;
            }
            if (at2) {
                v2 = y[i];
                found2 = true;
            }
        }
        if (found1 && found2 && !tie)
            return;
    }
    scratch.assign(y.begin(), y.end());
    std::nth_element(scratch.begin(), scratch.begin() + long(r1), scratch.end());
    v1 = scratch[r1];
    // The upper order statistic lies in [r1, N): select within that part only.
    std::nth_element(scratch.begin() + long(r1), scratch.begin() + long(r2), scratch.end());
    v2 = scratch[r2];
}

// What depends on the lights alone, kept while consecutive pixels share them (a span of a row
// in the fit): each light's facing bound 0.05·|l| and its outer product l·lᵀ.
void PrepareLights(const std::vector<Vec3>& L, PsWorkspace& ws) {
    const size_t N = L.size();
    if (ws.lights.size() == N && std::equal(L.begin(), L.end(), ws.lights.begin(), [](const Vec3& a, const Vec3& b) {
            return a.x == b.x && a.y == b.y && a.z == b.z;
        }))
        return;
    ws.lights = L;
    ws.facing.resize(N);
    ws.outer.resize(N * 6);
    for (size_t i = 0; i < N; ++i) {
        const Vec3& l = L[i];
        ws.facing[i] = 0.05 * Length(l);
        double* o = &ws.outer[i * 6];
        o[0] = l.x * l.x; o[1] = l.x * l.y; o[2] = l.x * l.z;
        o[3] = l.y * l.y; o[4] = l.y * l.z; o[5] = l.z * l.z;
    }
    // The Gram matrix of all the lights, summed in SolveG's order (the same bits): every
    // pixel's first fit uses it.
    std::fill(std::begin(ws.gram_all), std::end(ws.gram_all), 0.0);
    for (size_t i = 0; i < N; ++i)
        for (int k = 0; k < 6; ++k)
            ws.gram_all[k] += ws.outer[i * 6 + size_t(k)];
}

// The solve of SolveG from the Gram sums g and the right-hand side b over `count` samples.
bool SolveGram(const double gs[6], double b0, double b1, double b2, size_t count, Vec3& n, double& rho) {
    const double g00 = gs[0], g01 = gs[1], g02 = gs[2], g11 = gs[3], g12 = gs[4], g22 = gs[5];
    // Symmetric 3×3 solve by cofactors (Cramer), in double precision.
    const double c00 = g11 * g22 - g12 * g12, c01 = g02 * g12 - g01 * g22, c02 = g01 * g12 - g02 * g11;
    const double det = g00 * c00 + g01 * c01 + g02 * c02;
    const double scale = g00 * g11 * g22;
    if (count < 3 || !(std::fabs(det) > 1e-10 * std::max(scale, 1e-300)))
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

// Least squares g = argmin Σ (Y_i − g·l_i)² over `keep`; false if degenerate.
bool SolveG(const std::vector<Vec3>& L, const std::vector<double>& Y, const std::vector<size_t>& keep,
            const PsWorkspace& ws, Vec3& n, double& rho) {
    double g[6] = {0, 0, 0, 0, 0, 0}, b0 = 0, b1 = 0, b2 = 0;
    for (size_t i : keep) {
        const Vec3& l = L[i];
        const double* o = &ws.outer[i * 6];
        for (int k = 0; k < 6; ++k)
            g[k] += o[k];
        b0 += l.x * Y[i]; b1 += l.y * Y[i]; b2 += l.z * Y[i];
    }
    return SolveGram(g, b0, b1, b2, keep.size(), n, rho);
}

// SolveG over every sample, from the lights' Gram matrix.
bool SolveAll(const std::vector<Vec3>& L, const std::vector<double>& Y, const PsWorkspace& ws, Vec3& n, double& rho) {
    double b0 = 0, b1 = 0, b2 = 0;
    for (size_t i = 0; i < L.size(); ++i) {
        const Vec3& l = L[i];
        b0 += l.x * Y[i]; b1 += l.y * Y[i]; b2 += l.z * Y[i];
    }
    return SolveGram(ws.gram_all, b0, b1, b2, L.size(), n, rho);
}

// Of the samples facing n (n·l > 0.05·|l|), how many, and how many above the cast shadows' level
// (Y_i ≥ dark·0.05·|l_i|).
void CountLit(const std::vector<Vec3>& lights, const std::vector<double>& Y, const PsWorkspace& ws, Vec3 n, double dark,
              size_t& facing, size_t& lit) {
    facing = lit = 0;
    for (size_t i = 0; i < lights.size(); ++i)
        if (Dot(n, lights[i]) > ws.facing[i]) {
            ++facing;
            lit += Y[i] >= dark * ws.facing[i];
        }
}

// The robust path: rank trimming, then iterated re-selection. With `about` (the first robust
// fit's normal), the cast shadows are left out of the first fit too (photometric_stereo.h,
// kCastShadowLevel), when at least half the samples facing `about` are above their level and 5 of
// the rank-trimmed ones are; else it returns false with `tried` false. Then false too where the
// fit is not lit under half the samples facing it. Leaves the inliers in ws.keep; false if the
// system is degenerate.
bool RobustLambert(const std::vector<Vec3>& lights, const std::vector<double>& Y, double mean_y, PsWorkspace& ws,
                   Vec3& n, double& rho, const Vec3* about, bool* tried) {
    const size_t N = lights.size();
    std::vector<size_t>& keep = ws.keep;
    // Rank trimming: drop the darkest 20 % (shadows) and brightest 10 % (highlights),
    // keeping the samples between those two order statistics.
    keep.clear();
    if (tried)
        *tried = false;
    double dark = 0.0;  // the cast shadows' level per unit of 0.05·|l| (with `about`)
    if (N >= 10) {
        const size_t lo = size_t(std::floor(0.2 * N)), hi = N - size_t(std::floor(0.1 * N));
        double ylo = 0.0, yhi = 0.0;
        RankValues(Y, lo, hi - 1, ws.res, ylo, yhi);
        if (about) {
            double fmax = 0.0;
            for (size_t i = 0; i < N; ++i)
                fmax = std::max(fmax, ws.facing[i]);
            dark = kCastShadowLevel * yhi / std::max(fmax, 1e-300);
            size_t lit = 0, facing = 0, facing_lit = 0;
            for (size_t i = 0; i < N; ++i)
                lit += Y[i] >= dark * ws.facing[i] && Y[i] >= ylo && Y[i] <= yhi;
            CountLit(lights, Y, ws, *about, dark, facing, facing_lit);
            if (lit < std::min<size_t>(N, 5) || 2 * facing_lit < facing || facing_lit == facing)
                return false;
            *tried = true;
        }
        for (size_t i = 0; i < N; ++i)
            if (Y[i] >= ylo && Y[i] <= yhi && Y[i] >= dark * ws.facing[i])
                keep.push_back(i);
    } else {
        if (about)
            return false;
        for (size_t i = 0; i < N; ++i)
            keep.push_back(i);
    }
    const size_t min_keep = std::min<size_t>(N, 5);
    if (!SolveG(lights, Y, keep, ws, n, rho))
        return false;
    for (int pass = 0; pass < 4; ++pass) {
        // Re-select from all samples: attached shadows (n·l ≤ 0.05) carry no information;
        // samples far from the Lambertian prediction (highlights above, cast shadows
        // below) are outliers. Robust scale of the inliers' residuals: σ ≈ 1.2533·mean|r|
        // (Gaussian), which needs no selection; the trimming removed the gross outliers.
        std::vector<double>& nl = ws.res;  // n·l of every sample, once per pass
        nl.resize(N);
        for (size_t i = 0; i < N; ++i)
            nl[i] = Dot(n, lights[i]);
        double abs_sum = 0.0;
        for (size_t i : keep)
            abs_sum += std::fabs(Y[i] - rho * nl[i]);
        const double tol = 3.0 * 1.2533 * abs_sum / double(keep.size()) + 1e-3 * mean_y + 1e-9;
        ws.next.clear();
        for (size_t i = 0; i < N; ++i)
            if (nl[i] > ws.facing[i] && std::fabs(Y[i] - rho * nl[i]) <= tol)
                ws.next.push_back(i);
        if (ws.next.size() < min_keep || ws.next == keep)
            break;
        Vec3 n2;
        double rho2;
        if (!SolveG(lights, Y, ws.next, ws, n2, rho2))
            break;
        keep.swap(ws.next);
        n = n2;
        rho = rho2;
    }
    if (about) {
        // The fit without them must also be lit under most of the lights that face it: else its
        // few bright samples were a lobe's (a metal's highlight), fitted by a grazing-lit surface.
        size_t facing = 0, facing_lit = 0;
        CountLit(lights, Y, ws, n, dark, facing, facing_lit);
        if (2 * facing_lit < facing)
            return false;
    }
    return true;
}

// The normal's standard error (photometric_stereo.h) of the fit g = ρn of signal v over `keep`:
// with s² the residual variance, M = Σ l lᵀ and Q = M⁻¹ restricted to the plane ⊥ n, least
// squares' covariance of g gives √(s²·tr Q)/ρ.
float NormalSigmaDeg(const std::vector<Vec3>& L, const std::vector<double>& v, const std::vector<size_t>& keep,
                     const PsWorkspace& ws, Vec3 n, double rho) {
    if (keep.size() < 5 || !(rho > 0.0))
        return 90.0f;
    double m[6] = {0, 0, 0, 0, 0, 0}, rss = 0.0;
    for (size_t i : keep) {
        const double* o = &ws.outer[i * 6];
        for (int k = 0; k < 6; ++k)
            m[k] += o[k];
        const double r = v[i] - rho * Dot(n, L[i]);
        rss += r * r;
    }
    // M = [[m0 m1 m2] [m1 m3 m4] [m2 m4 m5]]; M⁻¹ = C / det by cofactors.
    const double c00 = m[3] * m[5] - m[4] * m[4], c01 = m[2] * m[4] - m[1] * m[5], c02 = m[1] * m[4] - m[2] * m[3];
    const double c11 = m[0] * m[5] - m[2] * m[2], c12 = m[1] * m[2] - m[0] * m[4], c22 = m[0] * m[3] - m[1] * m[1];
    const double det = m[0] * c00 + m[1] * c01 + m[2] * c02;
    if (!(det > 1e-12 * std::max(1e-300, m[0] * m[3] * m[5])))
        return 90.0f;
    auto minv = [&](Vec3 a, Vec3 b) {
        return (a.x * (c00 * b.x + c01 * b.y + c02 * b.z) + a.y * (c01 * b.x + c11 * b.y + c12 * b.z) +
                a.z * (c02 * b.x + c12 * b.y + c22 * b.z)) / det;
    };
    // An orthonormal basis t1, t2 of the plane ⊥ n.
    const Vec3 t1 = Normalize(std::fabs(n.x) < 0.9 ? Cross(n, Vec3(1, 0, 0)) : Cross(n, Vec3(0, 1, 0)));
    const Vec3 t2 = Cross(n, t1);
    const double tr = minv(t1, t1) + minv(t2, t2);  // tr Q
    const double s2 = rss / double(keep.size() - 3);
    const double var = s2 * std::max(0.0, tr);
    const double deg = std::sqrt(var) / rho * (180.0 / kPi);
    return float(std::min(90.0, deg));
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
    // A sample faces the normal when n·l > 0.05·|l|: the bounds (and the outer products of the
    // 3×3 solves) once for the lights, not per pass.
    PrepareLights(lights, ws);
    // Fast path: a plain fit on every sample is accepted when all samples face the light,
    // none stands out (max |residual| ≤ 3.5 × RMS residual, as for pure noise) and none is a
    // cast shadow (below kCastShadowLevel of the fit's prediction where n·l > 0.25·|l|: many
    // shadows raise the RMS until none stands out) — the common matte, unshadowed pixel needs
    // no trimming or iteration.
    // The robust path; then, where it leaves samples facing its normal below the cast shadows'
    // level (photometric_stereo.h, kCastShadowLevel), again with them left out of the first fit.
    // That second fit is kept where RobustLambert finds it lit under half the samples facing it
    // and it faces the camera (n·v > 0: every visible surface does; else the samples left were a
    // lobe's, not a lit Lambertian surface's).
    auto RobustFit = [&](const std::vector<double>& v, double mean, Vec3& nn, double& rr) {
        if (!RobustLambert(lights, v, mean, ws, nn, rr, nullptr, nullptr))
            return false;
        ws.keep_first.assign(ws.keep.begin(), ws.keep.end());
        const Vec3 n0 = nn;
        Vec3 n1;
        double r1 = 0.0;
        bool tried = false;
        if (RobustLambert(lights, v, mean, ws, n1, r1, &n0, &tried) && tried && n1.z > 0.0) {
            nn = n1;
            rr = r1;
        } else {
            ws.keep.swap(ws.keep_first);  // the first fit's inliers, as its normal
        }
        return true;
    };
    std::vector<size_t>& keep = ws.keep;
    keep.resize(N);
    std::iota(keep.begin(), keep.end(), size_t(0));
    Vec3 n;
    double rho = 0.0;
    bool accepted = false;
    double sq = 0.0;  // the accepted plain fit's square residuals over all (facing) samples
    if (SolveAll(lights, Y, ws, n, rho)) {
        double worst = 0.0;
        bool facing = true, shadow = false;
        for (size_t i = 0; i < N && facing; ++i) {
            const double nl = Dot(n, lights[i]);
            facing = nl > ws.facing[i];
            const double r = std::fabs(Y[i] - rho * nl);
            sq += r * r;
            worst = std::max(worst, r);
            shadow |= nl > 5.0 * ws.facing[i] && Y[i] < kCastShadowLevel * rho * nl;
        }
        accepted = facing && !shadow && worst <= 3.5 * std::sqrt(sq / double(N)) + 1e-4 * mean_y;
    }
    if (!accepted && !RobustFit(Y, mean_y, n, rho))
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
                if (d <= ws.facing[i])
                    continue;
                const double r = v[i] - rr * d;
                sq += r * r;
                ++k;
            }
            return k ? std::sqrt(sq / double(k)) / mean : 1e30;
        };
        // Only a luminance fit that leaves more than 3 % (relative RMS) unexplained is
        // questioned: matte pixels, the common case, skip the second fit.
        const double rel_y = !(mean_y > 0.0) ? 0.0 : accepted ? std::sqrt(sq / double(N)) / mean_y : rel_rms(Y, n, rho, mean_y);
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
        bool try_s = rel_y > 0.03 && mean_s > 0.05 * 3.0 * mean_y + 3e-3;
        // Gate: one plain least-squares fit of S on the luminance fit's inliers. Where S is
        // Lambertian (a highlight in Y, not in S) it already explains S far better than Y;
        // where it leaves S at least half as unexplained as Y — 2.5× the acceptance bound —
        // the robust S fit (trimming, up to four passes) is not tried. On a noisy capture
        // nearly every coloured pixel clears the 3 % bar on noise alone and the S fit is
        // rejected: the gate skips 98 % of those fits (a 12 MP dome capture: 11.7 M of 11.9 M)
        // and, on the simulator's glossy and matte scenes and the lion, never one that would
        // have been accepted even at a bound of 0.25 (so the output is unchanged there).
        if (try_s) {
            Vec3 n0;
            double r0 = 0.0;
            try_s = SolveG(lights, S, keep, ws, n0, r0) && rel_rms(S, n0, r0, mean_s) < 0.5 * rel_y;
        }
        if (try_s)
            ws.keep_l.assign(keep.begin(), keep.end());  // RobustLambert reuses ws.keep
        if (try_s && RobustFit(S, mean_s, ns, rhos)) {
            if (rel_rms(S, ns, rhos, mean_s) < 0.2 * rel_y) {
                // Albedo: per channel the mean of I_c/(n·l) over the S fit's inliers (cast shadows
                // left out) ranked 5–25 % by Y/(n·l), below the highlights (positive). A
                // lobe broad enough to reach every light still biases it up (+4–8 % on the
                // simulated glossy relief, from ×4–7 with the luminance fit).
                std::vector<std::pair<double, size_t>>& q = ws.q;
                q.clear();
                for (size_t i : ws.keep) {  // the S fit's inliers: no cast shadows
                    const double d = Dot(ns, lights[i]);
                    if (d > 2.0 * ws.facing[i])  // 0.1·|l|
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
                    out.sigma_deg = NormalSigmaDeg(lights, S, ws.keep, ws, ns, rhos);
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
    out.sigma_deg = NormalSigmaDeg(lights, Y, keep, ws, n, rho);
    out.ok = true;
    return out;
}

}  // namespace

LambertPixel PhotometricStereo(const std::vector<Vec3>& lights, const float* rgb, PsWorkspace& ws) {
    return PhotometricStereoWs(lights, rgb, ws);
}

LambertPixel PhotometricStereo(const std::vector<Vec3>& lights, const float* rgb) {
    PsWorkspace ws;
    return PhotometricStereoWs(lights, rgb, ws);
}

}  // namespace screenlit
