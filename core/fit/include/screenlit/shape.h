// SPDX-License-Identifier: MIT
// screenlit — shape from the normals: height maps by integrating a normal field, the
// background mask, and meshes (docs/shape.md has the formulas and the measurements).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "screenlit/progress.h"

namespace screenlit {

enum class ShapeMethod {
    Poisson,  ///< least squares over the whole grid, solved exactly by a DCT (Neumann boundary)
    Robust,   ///< reweighted least squares whose edges compete (as bilateral normal integration): depth discontinuities tear
};
ShapeMethod ParseShapeMethod(const std::string& name);  ///< Error on unknown names
const char* ShapeMethodName(ShapeMethod m);

/// A normal field on a W × H pixel grid: unit normals planar [axis][pixel], x to the right, y up
/// (image rows run down), z towards the camera — the .rexr's convention.
struct NormalField {
    int width = 0, height = 0;
    std::vector<float> n;  ///< 3·W·H
};

struct ShapeOptions {
    ShapeMethod method = ShapeMethod::Poisson;
    double max_slope = 6.0;    ///< slopes |∂z/∂x| are capped here (6: 80.5°), as a camera sees a wall
    int reweightings = 40;     ///< Robust: reweighting passes after the Poisson start
    int cg_iterations = 15;    ///< Robust: conjugate-gradient steps per pass (at most; warm-started, so few)
    double cg_tolerance = 1e-4;///< Robust: relative residual that ends a pass
    /// Poisson over a mask or with confidences: the relative residual that ends the conjugate gradients.
    double poisson_tolerance = 1e-4;  ///< 0.003 px RMS from the exact solve on the simulated ball
    double tear_k_start = 1e-3;///< Robust: the sharpness of the edge competition at the first pass …
    double tear_k = 0.1;       ///< … and at the last (residuals measured in units of the slope noise)
    /// Per-pixel confidence in [0, 1] (empty = from the normals alone: 1, a grazing normal 0.05):
    /// each edge weighs the harmonic mean of its pixels' (inverse variance), in both methods.
    std::vector<float> confidence;
    /// The object: 1 = integrate (empty = every pixel). Each 4-connected component of the mask is
    /// integrated alone, with the natural boundary condition at its edge (no slope crosses it),
    /// and its zero is the median height of its boundary ring; the pixels outside get
    /// `background` (0: the plane the objects stand on; NaN: no height).
    std::vector<uint8_t> mask;
    float background = 0.0f;
    ProgressFn progress;       ///< (pass done, passes), if set
};

struct ShapeReport {
    int passes = 0, cg_steps = 0;
    double rms_residual = 0.0;      ///< of the final edges against the slopes (pixels of height per pixel)
    double torn_fraction = 0.0;     ///< edges whose weight the reweighting cut below 0.1
    double capped_fraction = 0.0;   ///< pixels whose slope hit max_slope (grazing or NaN normals)
    double slope_noise = 0.0;       ///< Robust: the slopes' noise the residuals are judged on
};

/// Integrates the normals into a height map in pixels (W·H values, row-major, top row first):
/// z such that z(x+1) − z(x) ≈ −n_x/n_z and z(row+1) − z(row) ≈ +n_y/n_z. Without a mask the
/// constant is free: the result has zero mean; with one, see ShapeOptions::mask. Non-finite
/// normals (and n_z ≤ 0) carry no slope and no weight. Without a mask and confidences the
/// Poisson method is one DCT solve; otherwise conjugate gradients preconditioned by it (on the
/// mask's bounding box). Throws Error if the field is empty or has no usable normal (inside the mask).
std::vector<float> IntegrateNormals(const NormalField& f, const ShapeOptions& opt, ShapeReport* report = nullptr);

/// The background mask from the albedo (planar RGB) and height (`f` gives the size only):
/// 1 = object. The background is what touches the image border and matches the border's median
/// albedo and height; holes in the object are filled. `note` says how it was found or why it fell back
/// (an empty mask = no object distinct from the border: the caller keeps everything).
std::vector<uint8_t> AutoMask(const NormalField& f, const std::vector<float>& albedo, const std::vector<float>& z,
                              std::string* note);

/// The object's mask from the normals' confidence (a fit's confidence part, W·H values in
/// [0, 1]): the pixels whose normal is trusted (confidence ≥ kMaskConfidence), specks under
/// 0.5 % of the image dropped, holes filled, grown by two pixels (a ball's grazing rim belongs to
/// it). Empty when no object is distinct (everything or nothing trusted): the caller keeps every
/// pixel. `note` says which.
constexpr float kMaskConfidence = 0.1f;
std::vector<uint8_t> ConfidenceMask(const std::vector<float>& confidence, int W, int H, std::string* note);

/// Subtracts the least-squares plane of z over the pixels where `where` is non-zero (every
/// pixel if `where` is empty): levels a tilted table.
void SubtractPlane(std::vector<float>& z, int W, int H, const std::vector<uint8_t>& where);

/// Writes `out`: the .rexr `in` with a height part (one float channel Z, `units` "mm" or "px")
/// added or replaced; every other part is copied value for value (docs/format.md). Atomically.
/// Error if `in` is not a .rexr (an .rti/.ptm is converted first) or the sizes differ.
void StoreHeight(const std::string& in, const std::string& out, const std::vector<float>& height,
                 const std::string& units, bool force);

/// A triangle mesh of the height field on a regular sub-grid (step chosen so that the triangles
/// are at most max_triangles), triangles with any vertex outside `mask` dropped (empty = keep
/// all). Positions in `unit_per_px` units (x right, y up, z up), colours from the albedo
/// (linear → sRGB 8-bit). Written as binary PLY (vertex colours) or OBJ + MTL + PNG texture,
/// by the extension; atomically. Returns the number of triangles written.
size_t WriteHeightMesh(const std::string& path, const std::vector<float>& z, int W, int H, double unit_per_px,
                       const std::vector<float>& albedo, const std::vector<uint8_t>& mask, size_t max_triangles,
                       bool force);

}  // namespace screenlit
