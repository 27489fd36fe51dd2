// SPDX-License-Identifier: MIT
// screenlit — the compact layout's coefficient model (CompactModel in rexr.h): what a
// reader needs to turn the stored planes back into coefficients or relit values, and what a
// writer applies so that the bands it writes hold exactly what the file will hold. Building
// the basis from a capture is the fitter's (and convert's) business: compact_basis.h.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>

#include "screenlit/relightable.h"

namespace screenlit {

/// The power of two nearest to v on a log scale (v > 0, within a factor √2): the steps of the
/// compact layout, whose multiples half floats hold exactly.
float NearestPowerOfTwo(double v);

/// v rounded to the nearest multiple of `step` (0: not rounded), then to half precision:
/// exactly the value a half channel of the file holds. Idempotent. Inline: the fit calls it
/// K + 6 times a pixel; the values half cannot hold exactly take the call.
float QuantizeToStepSlow(float v, float step);
inline float QuantizeToStep(float v, float step) {
    // Round half to even, as nearbyint in the default mode, without a library call: adding and
    // taking away 1.5·2⁵² leaves the nearest integer of any |x| < 2⁵¹ (and v/step is exact).
    constexpr double kRound = 6755399441055744.0;
    if (step >= 0x1p-24f && step <= 1.0f) {
        const double x = double(v) / step;
        if (std::fabs(x) < 2048.0) {  // n·step, |n| ≤ 2048, a power-of-two step in [2⁻²⁴, 1]: a half already
            const double n = (x + kRound) - kRound;
            return float(n * step);
        }
    }
    return QuantizeToStepSlow(v, step);
}

/// The step a compact file rounds a pixel's normal to, from its stored confidence C (the
/// normal's error σ = θ₀·√(1/C − 1), photometric_stereo.h): the largest power of two at most σ/2,
/// within [base, 2⁻³]. Rounding x and y to s (QuantizeNormal) adds s²·(1 + 1/z²)/12 to the
/// angular variance, at most σ²/24 facing the camera (the standard error grows by 2 %), 5 % at
/// 60° of tilt. C ≥ 1: base; C not above 0 (NaN included): 2⁻³; base 0: 0 (not rounded).
float NormalStepForConfidence(float confidence, float base);

/// A unit normal as a compact file stores it at step s (NormalStepForConfidence): s = base, each
/// component rounded to base (QuantizeToStep); a coarser s, x and y rounded to s (towards zero
/// where the nearest would leave the unit disc) and z the unit vector's (its sign kept) rounded
/// to base, so that the stored normal stays unit within base (no reader renormalises) and z, a
/// function of x and y, costs few bits. Idempotent.
void QuantizeNormal(float n[3], float step, float base);

/// χ of a pixel from its stored albedo (rexr.h, CompactModel). Inline: the relight's per-pixel
/// step; encoder and decoder use this one function.
inline void ChromaFactors(float r, float g, float b, float epsilon, float chi[3]) {
    const float p[3] = {std::max(r, 0.0f), std::max(g, 0.0f), std::max(b, 0.0f)};
    const float inv = 1.0f / (std::sqrt((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) * (1.0f / 3.0f)) + epsilon);
    for (int c = 0; c < 3; ++c)
        chi[c] = (p[c] + epsilon) * inv;
}

/// Checks a compact model against its header before anything uses it: K in 1..64 and ≤ 3T,
/// the sizes of mean and basis, every value finite and within ±1e6, steps in (0, 1].
/// Throws Error "SOURCE: …".
void ValidateCompactModel(const RexrHeader& h, const std::string& source);

/// Relighting weights of the model for HSH basis weights w[0..T): b[k·3 + c] = Σ_t w_t ·
/// basis_{k,t,c} (K·3 values) and m[c] = Σ_t w_t · mean_{t,c}; then the HSH value of channel c
/// at a pixel is χ_c · (m[c] + Σ_k p_k · b[k·3 + c]).
void CompactLightWeights(const CompactModel& cm, int terms, const double* w, double* b, double* m);

/// Fills band.coeff (every term) from band.planes and band.albedo.
void ExpandCompactBand(const RexrHeader& h, RexrBand& band);

/// Makes a compact band what the file will hold: quantises the normal, albedo and planes to
/// the model's steps (idempotent; skipped when the caller has, `quantized`), then fills the
/// preview from the stored values (the HSH model under the default light, as RelightBand gives it).
void FinishCompactBand(const RexrHeader& h, RexrBand& band, bool quantized = false);

}  // namespace screenlit
