// SPDX-License-Identifier: MIT
// screenlit (private) — a fit's cast shadows (docs/format.md, "Cast shadows"): the horizon of the
// height integrated from the trusted normals only, and the check of those shadows against the
// fit's own photos at its lowest sampled lights. What the fit hands to the .rexr writer.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "screenlit/rexr.h"
#include "screenlit/vec3.h"

namespace screenlit {

/// Where the check looks: the pixels (x, y) with x and y multiples of `stride` (at most
/// kShadowCheckPixels of them, on the horizon grid's lattice), at the sampled lights of lowest
/// elevation (`lights`: a fifth of them, at least 4 and at most 8).
struct ShadowCheckPlan {
    int stride = 0;
    std::vector<int> lights;
    bool Row(int y) const { return stride > 0 && y % stride == 0; }
    int PerRow(int width) const { return stride > 0 ? (width + stride - 1) / stride : 0; }
};
constexpr int64_t kShadowCheckPixels = int64_t(1) << 17;
/// The plan of a file with this header (its size, horizon level, sampled lights); none (stride 0)
/// when the header asks for no shadows.
ShadowCheckPlan MakeShadowCheckPlan(const RexrHeader& hdr);

/// One check pixel at one of the plan's lights: the photo's luminance (as fitted: black frame
/// off, ÷ intensity), the Lambertian prediction without shadows ρ_Y·max(0, n·v), and the light's
/// direction at the pixel.
struct ShadowSample {
    float photo = 0.0f, lambert = 0.0f;
    float dir[3] = {0.0f, 0.0f, 1.0f};
};

/// What a fit decided: the horizon grid's codes (empty: none stored) and why.
struct CastShadows {
    std::vector<uint8_t> codes;
    std::string note;
    double error_with = 0.0, error_without = 0.0;  ///< RMS (0–255) over the check's shadowed samples
    size_t shadowed = 0;                           ///< check samples the horizon darkens
    double object_fraction = 0.0;                  ///< of the horizon grid: the trusted height's
};

/// Gathers a fit's bands in row order (their normals and confidences, as fitted, and the check's
/// samples of their rows) and makes the cast shadows after the last one.
class CastShadowBuilder {
public:
    explicit CastShadowBuilder(const RexrHeader& hdr);
    /// Rows [band.y0, band.y0 + band.rows) (normal and confidence parts); `samples` holds those
    /// rows' check samples, row by row, plan.PerRow(width) pixels × plan.lights.size() each.
    void AddBand(const RexrBand& band, const std::vector<ShadowSample>& samples);
    const ShadowCheckPlan& Plan() const { return m_plan; }
    /// The horizon of the trusted height (ConfidenceMask, IntegrateNormals weighted by the
    /// confidence, the background the objects' plane) and the check: none when the shadows raise
    /// the error at the check's lights by more than twice its standard error; stored when they
    /// lower it, or when the photos cannot tell (fewer than 30 shadowed samples, or a difference
    /// within twice its standard error): then the trusted height decides.
    CastShadows Finish();

private:
    RexrHeader m_hdr;
    ShadowCheckPlan m_plan;
    int m_gw = 0, m_gh = 0, m_next = 0;
    std::vector<float> m_nsum, m_csum;      // the grid's Σ c·n per axis, Σ c
    std::vector<uint16_t> m_count;          // pixels per cell
    std::vector<ShadowSample> m_samples;    // every check sample, in row order
    std::vector<float> m_check_conf;        // every check pixel's confidence, in row order
};

}  // namespace screenlit
