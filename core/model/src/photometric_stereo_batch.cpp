// SPDX-License-Identifier: MIT
// Photometric stereo eight pixels at a time (photometric_stereo.h, PhotometricStereoBatch): the
// same fit as PhotometricStereo — the plain fit, the robust path's rank trimming and re-selection,
// the albedo and the normal's standard error — in single precision, one pixel per lane of a GCC
// vector (AVX2 where the processor has it, two SSE2 halves elsewhere: the same results), the
// sample sets as lane masks. Pixels whose coloured highlights pass the specular-free refit's
// gate take PhotometricStereo itself.
#include "screenlit/photometric_stereo.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

namespace screenlit {

namespace {

constexpr int kLanes = 8;
constexpr size_t kMaxBatchLights = 64;
typedef float v8f __attribute__((vector_size(32)));
typedef int32_t v8i __attribute__((vector_size(32)));

// Batcher's odd–even merge sort for n inputs (padded to a power of two; a pair that reaches past n
// compares with +inf and is left out): the compare-exchange pairs, in order.
std::vector<std::pair<uint8_t, uint8_t>> SortingNetwork(size_t n) {
    std::vector<std::pair<uint8_t, uint8_t>> pairs;
    size_t m = 1;
    while (m < n)
        m *= 2;
    for (size_t p = 1; p < m; p *= 2)
        for (size_t k = p; k >= 1; k /= 2) {
            for (size_t j = k % p; j + k < m; j += 2 * k)
                for (size_t i = 0; i < k && i + j + k < m; ++i)
                    if ((i + j) / (2 * p) == (i + j + k) / (2 * p) && i + j + k < n)
                        pairs.emplace_back(uint8_t(i + j), uint8_t(i + j + k));
            if (k == 1)
                break;
        }
    return pairs;
}

// Vectors are never passed by value to a function (clang refuses it across targets, GCC warns):
// the elementwise helpers are macros, the rest take references.
#define SPLAT(x) (v8f{} + (x))
#define SELECT(m, a, b) ((m) ? (a) : (b))
#define VMIN(a, b) ((a) < (b) ? (a) : (b))
#define VMAX(a, b) ((a) < (b) ? (b) : (a))
#define VABS(a) ((a) < 0.0f ? -(a) : (a))

// √max(0, a), lane by lane (a few per pixel).
#define VSQRT(a)                                                 \
    ({                                                           \
        const v8f sq_a_ = (a);                                   \
        v8f sq_r_;                                               \
        for (int sq_k_ = 0; sq_k_ < kLanes; ++sq_k_)             \
            sq_r_[sq_k_] = std::sqrt(std::max(0.0f, sq_a_[sq_k_])); \
        sq_r_;                                                   \
    })
inline __attribute__((always_inline)) bool Any(const v8i& m) {
    for (int k = 0; k < kLanes; ++k)
        if (m[k])
            return true;
    return false;
}

struct Lights {
    std::vector<Vec3> source;  // what the rest was made from
    size_t N = 0;
    float x[kMaxBatchLights], y[kMaxBatchLights], z[kMaxBatchLights], facing[kMaxBatchLights];
    float dark[kMaxBatchLights];  // kCastShadowLevel·|l|/max |l|: times the bright level, a cast shadow's bound
    float o[kMaxBatchLights][6];  // l·lᵀ
    std::vector<std::pair<uint8_t, uint8_t>> network;  // sorts N values (checked against std::sort for N = 1…64)
};

// g = argmin Σ_keep (V_i − g·l_i)² per lane: the 3×3 normal equations by cofactors; ok where the
// system is not degenerate (at least 3 samples) and |g| > 0.
inline __attribute__((always_inline)) void Solve(const Lights& L, const v8f* V, const v8i* keep, v8f& nx, v8f& ny, v8f& nz, v8f& rho, v8i& ok) {
    v8f g[6] = {}, b0 = {}, b1 = {}, b2 = {}, cnt = {};
    const v8f zero = {}, one = SPLAT(1.0f);
    for (size_t i = 0; i < L.N; ++i) {
        const v8i m = keep[i];
        for (int k = 0; k < 6; ++k)
            g[k] += SELECT(m, SPLAT(L.o[i][k]), zero);
        const v8f v = SELECT(m, V[i], zero);
        b0 += L.x[i] * v;
        b1 += L.y[i] * v;
        b2 += L.z[i] * v;
        cnt += SELECT(m, one, zero);
    }
    const v8f c00 = g[3] * g[5] - g[4] * g[4], c01 = g[2] * g[4] - g[1] * g[5], c02 = g[1] * g[4] - g[2] * g[3];
    const v8f c11 = g[0] * g[5] - g[2] * g[2], c12 = g[1] * g[2] - g[0] * g[4], c22 = g[0] * g[3] - g[1] * g[1];
    const v8f det = g[0] * c00 + g[1] * c01 + g[2] * c02;
    const v8f scale = g[0] * g[3] * g[5];
    ok = (cnt >= 3.0f) & (VABS(det) > 1e-7f * VMAX(scale, SPLAT(1e-30f)));
    const v8f sd = SELECT(ok, det, one);
    const v8f gx = (c00 * b0 + c01 * b1 + c02 * b2) / sd, gy = (c01 * b0 + c11 * b1 + c12 * b2) / sd,
              gz = (c02 * b0 + c12 * b1 + c22 * b2) / sd;
    rho = VSQRT(gx * gx + gy * gy + gz * gz);
    ok &= rho > 1e-12f;
    const v8f sr = SELECT(ok, rho, one);
    nx = gx / sr;
    ny = gy / sr;
    nz = gz / sr;
}

// The relative RMS residual of V against rr·(n·l) over the samples facing n (PhotometricStereo's
// rel_rms); 1e30 where none faces.
inline __attribute__((always_inline)) void RelRms(const Lights& L, const v8f* V, const v8f& nx, const v8f& ny,
                                                   const v8f& nz, const v8f& rr, const v8f& mean, v8f& out) {
    v8f sq = {}, k = {};
    const v8f zero = {}, one = SPLAT(1.0f);
    for (size_t i = 0; i < L.N; ++i) {
        const v8f d = nx * L.x[i] + ny * L.y[i] + nz * L.z[i];
        const v8i f = d > L.facing[i];
        const v8f r = V[i] - rr * d;
        sq += SELECT(f, r * r, zero);
        k += SELECT(f, one, zero);
    }
    const v8i any = k > 0.0f;
    out = SELECT(any, VSQRT(sq / SELECT(any, k, one)) / SELECT(mean != 0.0f, mean, one), SPLAT(1e30f));
}

// Of the samples facing n (n·l > 0.05·|l|), how many per lane, and how many above the cast
// shadows' level (kCastShadowLevel of the bright level yhi, per unit of light).
inline __attribute__((always_inline)) void CountLit(const Lights& L, const v8f* Y, const v8f& yhi, const v8f& nx,
                                                     const v8f& ny, const v8f& nz, v8f& facing, v8f& lit) {
    const v8f zero = {}, one = SPLAT(1.0f);
    facing = lit = zero;
    for (size_t i = 0; i < L.N; ++i) {
        const v8i faces = nx * L.x[i] + ny * L.y[i] + nz * L.z[i] > L.facing[i];
        facing += SELECT(faces, one, zero);
        lit += SELECT(faces & (Y[i] >= L.dark[i] * yhi), one, zero);
    }
}

// Lanes m take a fit (x, y, z, r) and its selection `from` into (ox, oy, oz, orho) and `to`.
inline __attribute__((always_inline)) void TakeLanes(const v8i& m, size_t N, const v8i* from, const v8f& x,
                                                      const v8f& y, const v8f& z, const v8f& r, v8i* to, v8f& ox,
                                                      v8f& oy, v8f& oz, v8f& orho) {
    for (size_t i = 0; i < N; ++i)
        to[i] = m ? from[i] : to[i];
    ox = SELECT(m, x, ox);
    oy = SELECT(m, y, oy);
    oz = SELECT(m, z, oz);
    orho = SELECT(m, r, orho);
}

// Eight pixels (lanes); `scalar` marks the lanes PhotometricStereo must redo.
__attribute__((target_clones("avx2", "default"))) void Batch8(const Lights& L, const float* const* px,
                                                              LambertPixel* out, bool* scalar) {
    const size_t N = L.N;
    v8f Y[kMaxBatchLights], S[kMaxBatchLights], nl[kMaxBatchLights];
    v8i keep[kMaxBatchLights], next[kMaxBatchLights];
    const v8f zero = {}, one = SPLAT(1.0f);
    const v8i all = zero == zero;
    v8f mean_y = {};
    for (size_t i = 0; i < N; ++i) {
        for (int k = 0; k < kLanes; ++k) {
            const float* p = px[k] + i * 3;
            Y[i][k] = (p[0] + p[1] + p[2]) * (1.0f / 3.0f);
            S[i][k] = p[0] + p[1] + p[2] - 3.0f * std::min({p[0], p[1], p[2]});
        }
        mean_y += Y[i];
    }
    mean_y /= float(N);
    // The plain fit on every sample, accepted where all face the light, none stands out and none is
    // a cast shadow.
    for (size_t i = 0; i < N; ++i)
        keep[i] = all;
    v8f nx, ny, nz, rho;
    v8i ok;
    Solve(L, Y, keep, nx, ny, nz, rho, ok);
    v8i facing = all, shadow = {};
    v8f sq = {}, worst = {};
    const float cast = float(kCastShadowLevel);
    for (size_t i = 0; i < N; ++i) {
        const v8f d = nx * L.x[i] + ny * L.y[i] + nz * L.z[i];
        facing &= d > L.facing[i];
        const v8f r = VABS(Y[i] - rho * d);
        sq += r * r;
        worst = VMAX(worst, r);
        shadow |= (d > 5.0f * L.facing[i]) & (Y[i] < cast * rho * d);
    }
    const v8i accepted = ok & facing & ~shadow & (worst <= 3.5f * VSQRT(sq / float(N)) + 1e-4f * mean_y);
    v8i valid = accepted;
    if (Any(~accepted)) {
        // The robust path: rank trimming (the darkest 20 % and the brightest 10 % out), then up to
        // four re-selections from all samples.
        const size_t lo = size_t(std::floor(0.2 * double(N))), hi = N - size_t(std::floor(0.1 * double(N)));
        v8f sorted[kMaxBatchLights] = {};
        std::copy_n(Y, N, sorted);
        for (const auto& [a, b] : L.network) {
            const v8f x = sorted[a], y = sorted[b];
            sorted[a] = VMIN(x, y);
            sorted[b] = VMAX(x, y);
        }
        const v8f ylo = sorted[lo], yhi = sorted[hi - 1];
        // A robust fit of `lanes` from the first selection in kp (kept there, re-selected), into
        // (ox, oy, oz, orho) and oval where it succeeds.
        const float min_keep = float(std::min<size_t>(N, 5));
        auto robust = [&](const v8i& lanes, v8i* kp, v8f& ox, v8f& oy, v8f& oz, v8f& orho,
                          v8i& oval) __attribute__((always_inline)) {
            v8f rx, ry, rz, rr;
            v8i rok;
            Solve(L, Y, kp, rx, ry, rz, rr, rok);
            v8i active = lanes & rok;
            oval |= active;
            ox = SELECT(active, rx, ox);
            oy = SELECT(active, ry, oy);
            oz = SELECT(active, rz, oz);
            orho = SELECT(active, rr, orho);
            for (int pass = 0; pass < 4 && Any(active); ++pass) {
                v8f abs_sum = {}, cnt = {};
                for (size_t i = 0; i < N; ++i) {
                    nl[i] = ox * L.x[i] + oy * L.y[i] + oz * L.z[i];
                    abs_sum += SELECT(kp[i], VABS(Y[i] - orho * nl[i]), zero);
                    cnt += SELECT(kp[i], one, zero);
                }
                const v8f tol = 3.0f * 1.2533f * abs_sum / SELECT(cnt > 0.0f, cnt, one) + 1e-3f * mean_y + 1e-9f;
                v8f next_cnt = {};
                v8i differ = {};
                for (size_t i = 0; i < N; ++i) {
                    next[i] = (nl[i] > L.facing[i]) & (VABS(Y[i] - orho * nl[i]) <= tol);
                    next_cnt += SELECT(next[i], one, zero);
                    differ |= next[i] ^ kp[i];
                }
                active &= (next_cnt >= min_keep) & (differ != 0);
                if (!Any(active))
                    break;
                Solve(L, Y, next, rx, ry, rz, rr, rok);
                active &= rok;
                TakeLanes(active, N, next, rx, ry, rz, rr, kp, ox, oy, oz, orho);
            }
        };
        for (size_t i = 0; i < N; ++i)
            keep[i] = accepted ? all : (Y[i] >= ylo) & (Y[i] <= yhi);
        robust(~accepted, keep, nx, ny, nz, rho, valid);
        // Again without the cast shadows, where samples facing the normal lie below their level, at
        // least half of those facing it are above it and 5 of the rank-trimmed ones are
        // (PhotometricStereo).
        v8f lit = {}, facing_n, facing_lit;
        for (size_t i = 0; i < N; ++i)
            lit += SELECT((Y[i] >= L.dark[i] * yhi) & (Y[i] >= ylo) & (Y[i] <= yhi), one, zero);
        CountLit(L, Y, yhi, nx, ny, nz, facing_n, facing_lit);
        const v8i again = ~accepted & valid & (lit >= min_keep) & (2.0f * facing_lit >= facing_n) & (facing_lit < facing_n);
        if (Any(again)) {
            v8i keep2[kMaxBatchLights];
            for (size_t i = 0; i < N; ++i)
                keep2[i] = (Y[i] >= ylo) & (Y[i] <= yhi) & (Y[i] >= L.dark[i] * yhi);
            v8f x2 = nx, y2 = ny, z2 = nz, r2 = rho;
            v8i ok2 = {};
            robust(again, keep2, x2, y2, z2, r2, ok2);
            // Kept where it faces the camera and is lit under half the samples that face it (else
            // its few bright samples were a lobe's: a metal's highlight, fitted by a grazing-lit surface).
            v8f f2, fl2;
            CountLit(L, Y, yhi, x2, y2, z2, f2, fl2);
            const v8i take = again & ok2 & (z2 > 0.0f) & (2.0f * fl2 >= f2);
            TakeLanes(take, N, keep2, x2, y2, z2, r2, keep, nx, ny, nz, rho);
        }
    }
    // The specular-free refit's gate (PhotometricStereo): a coloured pixel the luminance fit leaves
    // more than 3 % unexplained, whose plain S fit on the luminance inliers explains S at least
    // twice as well — those lanes are redone by PhotometricStereo itself.
    v8f rel_rms;
    RelRms(L, Y, nx, ny, nz, rho, mean_y, rel_rms);
    const v8f rel_y = SELECT(mean_y > 0.0f, SELECT(accepted, VSQRT(sq / float(N)) / SELECT(mean_y > 0.0f, mean_y, one), rel_rms),
                             zero);
    v8f mean_s = {};
    for (size_t i = 0; i < N; ++i)
        mean_s += S[i];
    mean_s /= float(N);
    v8i try_s = valid & (rel_y > 0.03f) & (mean_s > 0.05f * 3.0f * mean_y + 3e-3f);
    if (Any(try_s)) {
        v8f sx, sy, sz, sr;
        v8i sok;
        Solve(L, S, keep, sx, sy, sz, sr, sok);
        v8f rel_s;
        RelRms(L, S, sx, sy, sz, sr, mean_s, rel_s);
        try_s &= sok & (rel_s < 0.5f * rel_y);
    }
    // The albedo over the inliers, and the normal's standard error.
    v8f den = {}, num[3] = {}, m[6] = {}, rss = {}, cnt = {};
    for (size_t i = 0; i < N; ++i) {
        const v8f d = nx * L.x[i] + ny * L.y[i] + nz * L.z[i];
        const v8f c = SELECT(keep[i], VMAX(d, zero), zero);
        den += c * c;
        for (int ch = 0; ch < 3; ++ch) {
            v8f v;
            for (int k = 0; k < kLanes; ++k)
                v[k] = px[k][i * 3 + size_t(ch)];
            num[ch] += v * c;
        }
        for (int k = 0; k < 6; ++k)
            m[k] += SELECT(keep[i], SPLAT(L.o[i][k]), zero);
        const v8f r = Y[i] - rho * d;
        rss += SELECT(keep[i], r * r, zero);
        cnt += SELECT(keep[i], one, zero);
    }
    valid &= den > 0.0f;
    const v8f c00 = m[3] * m[5] - m[4] * m[4], c01 = m[2] * m[4] - m[1] * m[5], c02 = m[1] * m[4] - m[2] * m[3];
    const v8f c11 = m[0] * m[5] - m[2] * m[2], c12 = m[1] * m[2] - m[0] * m[4], c22 = m[0] * m[3] - m[1] * m[1];
    const v8f det = m[0] * c00 + m[1] * c01 + m[2] * c02;
    const v8i sig_ok = (cnt >= 5.0f) & (rho > 0.0f) & (det > 1e-9f * VMAX(SPLAT(1e-30f), m[0] * m[3] * m[5]));
    // An orthonormal basis t1, t2 of the plane ⊥ n: n × x̂ (or n × ŷ where |n.x| ≥ 0.9), normalised.
    const v8i use_x = VABS(nx) < 0.9f;
    v8f t1x = SELECT(use_x, zero, -nz), t1y = SELECT(use_x, nz, zero), t1z = SELECT(use_x, -ny, nx);
    const v8f tl = VSQRT(t1x * t1x + t1y * t1y + t1z * t1z), stl = SELECT(tl > 0.0f, tl, one);
    t1x /= stl;
    t1y /= stl;
    t1z /= stl;
    const v8f t2x = ny * t1z - nz * t1y, t2y = nz * t1x - nx * t1z, t2z = nx * t1y - ny * t1x;
#define QUAD(ax, ay, az) \
    ((ax) * (c00 * (ax) + c01 * (ay) + c02 * (az)) + (ay) * (c01 * (ax) + c11 * (ay) + c12 * (az)) + \
     (az) * (c02 * (ax) + c12 * (ay) + c22 * (az)))
    const v8f sd = SELECT(sig_ok, det, one);
    const v8f tr = (QUAD(t1x, t1y, t1z) + QUAD(t2x, t2y, t2z)) / sd;
    const v8f s2 = rss / SELECT(cnt > 3.0f, cnt - 3.0f, one);
    const v8f deg = VSQRT(s2 * VMAX(tr, zero)) / SELECT(rho > 0.0f, rho, one) * float(180.0 / kPi);
    for (int k = 0; k < kLanes; ++k) {
        LambertPixel& o = out[k];
        o = LambertPixel();
        scalar[k] = try_s[k] != 0;
        if (!valid[k] || scalar[k])
            continue;
        o.normal = Normalize(Vec3(nx[k], ny[k], nz[k]));  // unit in double, as PhotometricStereo's
        for (int ch = 0; ch < 3; ++ch)
            o.albedo[ch] = num[ch][k] / den[k];
        o.sigma_deg = sig_ok[k] ? std::min(90.0f, deg[k]) : 90.0f;
        o.ok = true;
    }
}

}  // namespace

void PhotometricStereoBatch(const std::vector<Vec3>& lights, const float* rgb, size_t count, PsWorkspace& ws,
                            LambertPixel* out) {
    const size_t N = lights.size();
    size_t p = 0;
    if (N >= 10 && N <= kMaxBatchLights) {
        static thread_local Lights L;  // kept while consecutive spans share their lights
        const bool same = L.source.size() == N && std::equal(lights.begin(), lights.end(), L.source.begin(),
                                                              [](const Vec3& a, const Vec3& b) {
                                                                  return a.x == b.x && a.y == b.y && a.z == b.z;
                                                              });
        if (!same) {
            L.source = lights;
            if (L.N != N)
                L.network = SortingNetwork(N);
            L.N = N;
            double lmax = 0.0;
            for (const Vec3& l : lights)
                lmax = std::max(lmax, Length(l));
            for (size_t i = 0; i < N; ++i) {
                const Vec3& l = lights[i];
                L.x[i] = float(l.x);
                L.y[i] = float(l.y);
                L.z[i] = float(l.z);
                L.facing[i] = float(0.05 * Length(l));
                L.dark[i] = float(kCastShadowLevel * Length(l) / std::max(lmax, 1e-300));
                const double o[6] = {l.x * l.x, l.x * l.y, l.x * l.z, l.y * l.y, l.y * l.z, l.z * l.z};
                for (int k = 0; k < 6; ++k)
                    L.o[i][k] = float(o[k]);
            }
        }
        for (; p + kLanes <= count; p += kLanes) {
            const float* px[kLanes];
            for (int k = 0; k < kLanes; ++k)
                px[k] = rgb + (p + size_t(k)) * N * 3;
            bool scalar[kLanes];
            Batch8(L, px, out + p, scalar);
            for (int k = 0; k < kLanes; ++k)
                if (scalar[k])
                    out[p + size_t(k)] = PhotometricStereo(lights, px[k], ws);
        }
    }
    for (; p < count; ++p)
        out[p] = PhotometricStereo(lights, rgb + p * N * 3, ws);
}

}  // namespace screenlit
