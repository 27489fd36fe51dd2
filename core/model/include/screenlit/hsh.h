// SPDX-License-Identifier: MIT
// screenlit — Hemispherical Harmonics (Gautron et al. 2004) in the convention of the RTI
// tools (RTIViewer getHSH, hshfitter, relight): index k = l(l+1)+m, cos(|m|φ) for m < 0,
// sin(mφ) for m > 0, and the signs of RTIViewer's getHSH (util.h), which relight's lightWeightsHsh
// and hshfitter's make_hsh_matrix share (Gautron et al., EGSR 2004, with cos and sin swapped).
#pragma once

#include "screenlit/vec3.h"

namespace screenlit {

constexpr int kMaxHshOrder = 5;  ///< highest supported order n ((n+1)² terms)

inline int HshTerms(int order) { return (order + 1) * (order + 1); }

/// Evaluates the (order+1)² basis functions at light direction `l` (normalised here)
/// into `out`. Orders 1–3 (4, 9, 16 terms) are the RTIViewer table verbatim, in its
/// Cartesian form; orders 4–5 extend it with the same rule: for m ≠ 0 the RTI function
/// is −(−1)^|m| × Gautron's function without the Condon–Shortley phase, with cos and
/// sin swapped. θ is clamped below π/2 (as RTIViewer does, by 0.04 rad) so that lights
/// at or beyond the horizon evaluate finitely.
void HshBasis(int order, Vec3 l, double* out);

/// One term from the general rule (associated Legendre functions), without the clamp:
/// the reference HshBasis is checked against for orders 1–3.
double HshTermGeneral(int l, int m, Vec3 dir);

}  // namespace screenlit
