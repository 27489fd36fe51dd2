// SPDX-License-Identifier: MIT
#include "screenlit/compact.h"

#include <Imath/half.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "parallel.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/photometric_stereo.h"
#include "screenlit/reflectance.h"
#include "screenlit/relight.h"

namespace screenlit {

float NearestPowerOfTwo(double v) {
    if (!(v > 0.0) || !std::isfinite(v))
        throw Error("internal error: a quantisation step must be a positive number");
    return float(std::exp2(std::round(std::log2(v))));
}

float QuantizeToStepSlow(float v, float step) {
    constexpr float kHalfMax = 65504.0f;
    constexpr double kRound = 6755399441055744.0;
    float q = v;
    if (step > 0.0f) {
        const double x = std::clamp(double(v) / step, -1e15, 1e15);
        const double n = (x + kRound) - kRound;
        q = float(n * step);
        // n·step with |n| < 2048 and a power-of-two step of at least 2⁻²⁴ is a half already.
        if (std::fabs(n) < 2048.0 && step >= 0x1p-24f && std::fabs(q) <= kHalfMax)
            return q;
    }
    q = std::clamp(q, -kHalfMax, kHalfMax);
    return float(Imath::half(q));
}

float NormalStepForConfidence(float confidence, float base) {
    constexpr float kCoarsest = 0.125f;
    if (!(base > 0.0f))
        return 0.0f;
    if (!(confidence > 0.0f))
        return std::max(base, kCoarsest);
    if (confidence >= 1.0f)
        return base;
    const double sigma = kNormalErrorFloorDeg * (kPi / 180.0) * std::sqrt(1.0 / double(confidence) - 1.0);
    const float s = float(std::exp2(std::floor(std::log2(std::max(0.5 * sigma, 1e-30)))));
    return std::clamp(s, base, std::max(base, kCoarsest));
}

void QuantizeNormal(float n[3], float step, float base) {
    if (!(step > base)) {
        for (int a = 0; a < 3; ++a)
            n[a] = QuantizeToStep(n[a], base);
        return;
    }
    // x and y on the coarse lattice (towards zero where the nearest points would leave the unit
    // disc: a normal near the horizon), z the unit vector's, its sign kept. Rounding the result
    // again changes nothing: x and y are lattice points inside the disc.
    float x = QuantizeToStep(n[0], step), y = QuantizeToStep(n[1], step);
    if (double(x) * x + double(y) * y > 1.0) {
        x = std::trunc(n[0] / step) * step;
        y = std::trunc(n[1] / step) * step;
    }
    n[0] = x;
    n[1] = y;
    const double rest = 1.0 - double(n[0]) * n[0] - double(n[1]) * n[1];
    n[2] = QuantizeToStep(std::copysign(float(std::sqrt(std::max(0.0, rest))), n[2]), base);
}

void ValidateCompactModel(const RexrHeader& h, const std::string& source) {
    const CompactModel& cm = h.compact;
    const int T = h.Terms();
    const int kmax = std::min(3 * T, kRexrMaxComponents);
    if (cm.components < 1 || cm.components > kmax)
        throw Error(source + ": screenlit:compactComponents " + std::to_string(cm.components) + " is outside 1.." +
                    std::to_string(kmax) + " (3 x " + std::to_string(T) + " terms, at most " +
                    std::to_string(kRexrMaxComponents) + ")");
    if (cm.mean.size() != size_t(3 * T))
        throw Error(source + ": screenlit:compactMean has " + std::to_string(cm.mean.size()) + " values, not 3 x " +
                    std::to_string(T) + " terms");
    if (cm.basis.size() != size_t(cm.components) * size_t(3 * T))
        throw Error(source + ": screenlit:compactBasis has " + std::to_string(cm.basis.size()) + " values, not " +
                    std::to_string(cm.components) + " components x 3 x " + std::to_string(T) + " terms");
    auto bad = [](float v) { return !std::isfinite(v) || std::fabs(v) > 1e6f; };
    if (std::any_of(cm.mean.begin(), cm.mean.end(), bad) || std::any_of(cm.basis.begin(), cm.basis.end(), bad))
        throw Error(source + ": screenlit:compactMean/compactBasis hold a value that is not finite or beyond 1e6");
    auto step_ok = [](float s, bool zero_ok) { return std::isfinite(s) && s <= 1.0f && (s > 0.0f || (zero_ok && s == 0.0f)); };
    if (!step_ok(cm.step, false))
        throw Error(source + ": screenlit:compactStep " + std::to_string(cm.step) + " is outside (0, 1]");
    if (!step_ok(cm.albedo_step, true) || !step_ok(cm.normal_step, true))
        throw Error(source + ": screenlit:albedoStep/normalStep outside [0, 1]");
    if (!(cm.chroma_epsilon > 0.0f && cm.chroma_epsilon <= 1.0f))
        throw Error(source + ": screenlit:chromaEpsilon " + std::to_string(cm.chroma_epsilon) + " is outside (0, 1]");
}

void CompactLightWeights(const CompactModel& cm, int terms, const double* w, double* b, double* m) {
    const int K = cm.components, D = 3 * terms;
    for (int c = 0; c < 3; ++c) {
        double s = 0.0;
        for (int t = 0; t < terms; ++t)
            s += w[t] * cm.mean[size_t(t) * 3 + c];
        m[c] = s;
    }
    for (int k = 0; k < K; ++k)
        for (int c = 0; c < 3; ++c) {
            double s = 0.0;
            const float* e = &cm.basis[size_t(k) * D];
            for (int t = 0; t < terms; ++t)
                s += w[t] * e[t * 3 + c];
            b[k * 3 + c] = s;
        }
}

void ExpandCompactBand(const RexrHeader& h, RexrBand& b) {
    const CompactModel& cm = h.compact;
    const int T = h.Terms(), K = cm.components, D = 3 * T;
    const size_t px = b.Pixels();
    if (b.components != K || b.planes.size() != size_t(K) * px || b.albedo.size() != 3 * px)
        throw Error("internal error: a compact band without its planes and albedo");
    b.terms = T;
    b.coeff.resize(size_t(D) * px);
    ParallelFor(0, b.rows, [&](int64_t r) {
        std::vector<float> z(static_cast<size_t>(D));
        for (int x = 0; x < b.width; ++x) {
            const size_t p = size_t(r) * b.width + x;
            std::copy(cm.mean.begin(), cm.mean.end(), z.begin());
            for (int k = 0; k < K; ++k) {
                const float pk = b.planes[size_t(k) * px + p];
                const float* e = &cm.basis[size_t(k) * D];
                for (int j = 0; j < D; ++j)
                    z[size_t(j)] += pk * e[j];
            }
            float chi[3];
            ChromaFactors(b.albedo[p], b.albedo[px + p], b.albedo[2 * px + p], cm.chroma_epsilon, chi);
            for (int t = 0; t < T; ++t)
                for (int c = 0; c < 3; ++c)
                    b.coeff[(size_t(t) * 3 + c) * px + p] = chi[c] * z[size_t(t) * 3 + c];
        }
    });
}

void FinishCompactBand(const RexrHeader& h, RexrBand& b, bool quantized) {
    const CompactModel& cm = h.compact;
    const int T = h.Terms(), K = cm.components;
    const size_t px = b.Pixels();
    if (b.components != K || b.planes.size() != size_t(K) * px || b.albedo.size() != 3 * px ||
        b.normal.size() != 3 * px || b.preview.size() != 3 * px)
        throw Error("internal error: an incomplete compact band");
    std::vector<double> w(static_cast<size_t>(T)), bw(size_t(K) * 3);
    double m[3];
    ModelBasis(h, h.default_light, w.data());
    CompactLightWeights(cm, T, w.data(), bw.data(), m);
    const bool conf = b.confidence.size() == px;  // normals rounded by their confidence
    const bool lobes = h.has_reflectance && b.reflectance.size() == 4 * px;
    ParallelFor(0, b.rows, [&](int64_t r) {
        for (int x = 0; x < b.width; ++x) {
            const size_t p = size_t(r) * b.width + x;
            if (!quantized) {
                float n[3] = {b.normal[p], b.normal[px + p], b.normal[2 * px + p]};
                // A pixel with a lobe keeps the finest step: its highlight moves twice as far as its normal.
                const bool lobe = lobes && b.reflectance[3 * px + p] > 0.0f;
                const float step =
                    conf && !lobe ? NormalStepForConfidence(b.confidence[p], cm.normal_step) : cm.normal_step;
                QuantizeNormal(n, step, cm.normal_step);
                for (int a = 0; a < 3; ++a) {
                    b.normal[size_t(a) * px + p] = n[a];
                    b.albedo[size_t(a) * px + p] = QuantizeToStep(b.albedo[size_t(a) * px + p], cm.albedo_step);
                }
            }
            double v[3] = {m[0], m[1], m[2]};
            for (int k = 0; k < K; ++k) {
                float& pk = b.planes[size_t(k) * px + p];
                if (!quantized)
                    pk = QuantizeToStep(pk, cm.step);
                for (int c = 0; c < 3; ++c)
                    v[c] += pk * bw[size_t(k) * 3 + c];
            }
            float chi[3];
            ChromaFactors(b.albedo[p], b.albedo[px + p], b.albedo[2 * px + p], cm.chroma_epsilon, chi);
            float add[3] = {0, 0, 0};
            if (lobes) {  // the preview is relit: the lobe too, as stored
                if (!quantized) {
                    float ks[3] = {b.reflectance[p], b.reflectance[px + p], b.reflectance[2 * px + p]};
                    float e = b.reflectance[3 * px + p];
                    QuantizeLobe(ks, e, cm.albedo_step);
                    for (int c = 0; c < 3; ++c)
                        b.reflectance[size_t(c) * px + p] = ks[c];
                    b.reflectance[3 * px + p] = e;
                }
                AddLobe(b, p, h.default_light, 1.0, add);
            }
            for (int c = 0; c < 3; ++c)
                b.preview[size_t(c) * px + p] = float(chi[c] * v[c]) + add[c];
        }
    });
}

}  // namespace screenlit
