// SPDX-License-Identifier: MIT
// screenlit — the planes of JPEG-compressed PTMs (PTM_FORMAT_JPEG_LRGB / _RGB): how a reader
// rebuilds them from their references, and the encoder (docs/format.md,
// ../shared/reference/ptm-jpeg.md). The .ptm reader and writer (rti_formats.h) use both.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace screenlit {

/// The coding of a JPEG PTM's planes (docs/format.md): for each plane its decoding step
/// (`order`), the plane it is predicted from (`reference`, −1: none) and the `transform`
/// (0: stored + reference − 128; 1, plane inversion: stored + (255 − reference) − 128; in
/// bytes, mod 256).
struct PtmJpegPlan {
    std::vector<int> order, reference, transform;
};
/// Error "<what>: …" unless every array has n entries, `order` is a permutation of 0..n−1,
/// transforms are 0 or 1 and every reference is decoded before the plane that uses it.
void CheckPtmJpegPlan(const PtmJpegPlan& plan, int n, const std::string& what);
/// plane ← plane + reference − 128 (transform 0) or plane + (255 − reference) − 128 (1), mod 256.
void PredictPtmPlane(std::vector<uint8_t>& plane, const std::vector<uint8_t>& reference, int transform);

/// JPEG-coded PTM planes: what follows a JPEG PTM's bias line.
struct PtmJpegCoded {
    PtmJpegPlan plan;
    std::string header;                          ///< the quality and the seven arrays, a line each
    std::vector<uint8_t> body;                   ///< the streams in plane order, each with its overflow records
    std::vector<std::vector<uint8_t>> decoded;   ///< the planes exactly as a reader rebuilds them
    uint64_t overflow_records = 0;
};
/// Codes 9 (LRGB: a0..a5, R, G, B) or 18 (RGB: R a0..a5, G …, B …) planes of W × H bytes,
/// rows as the file stores them. plan: null = chosen here (greedily: the plane whose best
/// prediction from an already coded plane, direct or inverted, stores under half its own
/// variance, else the first plane left, coded alone); max_error: see PtmWriteOptions.
PtmJpegCoded EncodePtmJpegPlanes(const std::vector<std::vector<uint8_t>>& planes, int W, int H, int quality,
                                 int max_error, const PtmJpegPlan* plan = nullptr);

}  // namespace screenlit
