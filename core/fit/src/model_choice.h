// SPDX-License-Identifier: MIT
// screenlit (private) — the fit's first stage: the pixels it looks at before fitting, and the
// choice of HSH order, ridge λ and Lambert prior μ made on them (docs/format.md, "Choosing").
#pragma once

#include <cstddef>
#include <vector>

#include "screenlit/photometric_stereo.h"
#include "screenlit/vec3.h"

namespace screenlit {

/// Samples of every photo at a set of pixels, black frame subtracted and ÷ intensity:
/// values[i·3·n + j·3 + c] for light i, pixel j, channel c.
struct PixelSamples {
    size_t lights = 0, n = 0;
    std::vector<float> values;
    std::vector<int> x, y;       ///< the pixels' positions
    void Resize(size_t lights_, size_t n_) {
        lights = lights_;
        n = n_;
        values.assign(lights * n * 3, 0.0f);
        x.assign(n, 0);
        y.assign(n, 0);
    }
    const float* Pixel(size_t i, size_t j) const { return &values[(i * n + j) * 3]; }
};

struct ModelChoice {
    int order = 0;
    double lambda = 0.0, mu = 0.0;
    double loocv = 0.0;           ///< leave-one-out RMSE of the choice, in linear units
    /// Photometric stereo of every choice pixel under the declared lights (the prior's lobe).
    std::vector<LambertPixel> lambert;
};

/// The (order, λ, μ) of least leave-one-out error (for each μ), then the μ of least
/// √(LOO² + edge²); `order`/`lambda`/`mu` ≥ 0 (order > 0) fix those. `samples` are the choice
/// pixels under `dirs`.
ModelChoice ChooseModel(const std::vector<Vec3>& dirs, const PixelSamples& samples, int order, double lambda,
                        double mu);

/// The pixels of `samples` that hold a signal above the photos' noise floor: whose luminance
/// albedo (photometric stereo under the declared lights) gives NormalConfidence(0, ρ, floor) ≥
/// kMaskConfidence (ρ ≥ 9.5·floor), not a dark cloth's noise. All of them when fewer than
/// `min_count` (or every one) are.
PixelSamples SignalPixels(const std::vector<Vec3>& dirs, const PixelSamples& samples, double noise_floor,
                          size_t min_count);

/// The photos' noise floor (the units of `samples`): the lower of two lower quartiles over the
/// pixels, of the residual standard deviation of a plain least-squares HSH fit of `order` (order 1
/// when the lights leave too few degrees of freedom), √(RSS/(3(N − T))), and of a robust scale of
/// what their Lambertian fit leaves, 1.4826·median |I_c − ρ_c·max(0, n·l)| over the samples and
/// channels (photometric stereo under `dirs`). Each is the noise plus its model's error (a dome's
/// highlights and cast shadows for the HSH, a monitor's lobes in most samples for the median), so
/// each an upper bound — the noise where a model fits, at the darkest and flattest pixels a
/// capture has. What a pixel's albedo is compared with.
double NoiseFloor(const std::vector<Vec3>& dirs, const PixelSamples& samples, int order);

}  // namespace screenlit
