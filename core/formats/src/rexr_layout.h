// SPDX-License-Identifier: MIT
// screenlit (private to formats) — the .rexr's layout, shared by its writer (rexr_write.cpp),
// its reader (rexr_read.cpp) and the check before OpenEXR opens a file (rexr_check.cpp): the
// parts, the channels each holds, where a channel's values are in a band (docs/format.md).
#pragma once

#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfPixelType.h>
#include <ImfThreading.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "screenlit/relightable.h"

namespace screenlit {
namespace rexr_layout {

const char* const kRGB[3] = {"R", "G", "B"};
const char* const kXYZ[3] = {"X", "Y", "Z"};

// The parts of a version-2 file, in file order (docs/format.md). Part 0 is what a plain EXR
// viewer shows first, and carries the screenlit:* header.
// The height part (written by `screenlit shape --store`) is optional and comes next.
// The horizon (cast shadows, computed by fits and handed to the writer) is optional and comes
// after it. The overview (written for large images) is optional too and comes after them; its
// channels are the model's (not the preview's, the horizon's or the confidence's), with the same
// names and types. The confidence (written by fits) is optional and comes next; the reflectance
// (fits of shiny objects, version 3) last.
enum PartIndex {
    kPreview = 0, kNormal = 1, kAlbedo = 2, kCoefficients = 3, kHeight = 4, kHorizon = 5, kOverview = 6,
    kConfidence = 7, kReflectance = 8, kParts = 9
};
constexpr int kRequiredParts = 4;
const char* const kPartNames[kParts] = {"preview", "normal",   "albedo",     "coefficients", "height",
                                        "horizon", "overview", "confidence", "reflectance"};
// The reflectance part's channels: the lobe's specular albedo per channel and its exponent.
const char* const kReflectanceChannels[4] = {"specular.R", "specular.G", "specular.B", "exponent"};
inline bool HasPart(const RexrHeader& h, int p) {
    return p < kRequiredParts || (p == kHeight && h.has_height) || (p == kHorizon && h.horizon_azimuths > 0) ||
           (p == kOverview && h.overview_level > 0) || (p == kConfidence && h.has_confidence) ||
           (p == kReflectance && h.has_reflectance);
}

// A side of n pixels at level L of a 2×2 pyramid: ceil(n / 2^L) (the overview's and the horizon's grids).
inline int64_t LevelSide(int64_t n, int L) { return (n + (int64_t(1) << L) - 1) >> L; }

inline std::string HorizonChannel(int a) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "H%02d", a);
    return buf;
}

inline std::string CoeffChannel(int k, int c) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "hsh.c%02d.%s", k, kRGB[c]);
    return buf;
}

inline std::string PlaneChannel(int k) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "pca.c%02d", k);
    return buf;
}

// One channel of the layout: its name, the part it lives in and where its values are in a band.
struct ChannelRef {
    std::string name;
    PartIndex part;
    int kind;   // 0 coeff (index = k*3+c), 1 normal, 2 albedo, 3 preview, 4 plane (index = k), 5 height,
                // 6 horizon (index = azimuth), 7 confidence, 8 reflectance (index = channel)
    int index;
};

inline std::vector<ChannelRef> LayoutChannels(const RexrHeader& h) {
    std::vector<ChannelRef> v;
    for (int c = 0; c < 3; ++c)
        v.push_back({kRGB[c], kPreview, 3, c});
    for (int a = 0; a < 3; ++a)
        v.push_back({std::string("N.") + kXYZ[a], kNormal, 1, a});
    for (int c = 0; c < 3; ++c)
        v.push_back({std::string("albedo.") + kRGB[c], kAlbedo, 2, c});
    if (h.Compact()) {
        for (int k = 0; k < h.compact.components; ++k)
            v.push_back({PlaneChannel(k), kCoefficients, 4, k});
    } else {
        for (int k = 0; k < h.Terms(); ++k)
            for (int c = 0; c < 3; ++c)
                v.push_back({CoeffChannel(k, c), kCoefficients, 0, k * 3 + c});
    }
    if (h.has_height)
        v.push_back({"Z", kHeight, 5, 0});
    for (int a = 0; a < h.horizon_azimuths; ++a)
        v.push_back({HorizonChannel(a), kHorizon, 6, a});
    if (h.has_confidence)
        v.push_back({"C", kConfidence, 7, 0});
    if (h.has_reflectance)
        for (int k = 0; k < 4; ++k)
            v.push_back({kReflectanceChannels[k], kReflectance, 8, k});
    return v;
}

// The overview part's channels: the model's, under the same names.
inline std::vector<ChannelRef> OverviewChannels(const std::vector<ChannelRef>& layout) {
    std::vector<ChannelRef> v;
    for (ChannelRef ch : layout)
        if (ch.kind != 3 && ch.kind != 6 && ch.kind != 7 && ch.kind != 8) {
            ch.part = kOverview;
            v.push_back(ch);
        }
    return v;
}

// The file's type of a channel: coefficients half unless asked for float, the height float.
inline Imf::PixelType ChannelType(const RexrHeader& h, const ChannelRef& ch) {
    if (ch.kind == 5 || (ch.kind == 0 && h.float_coefficients && !h.Compact()))
        return Imf::FLOAT;
    return Imf::HALF;
}

inline float* PlaneOf(RexrBand& b, const ChannelRef& ch) {
    const size_t n = b.Pixels();
    switch (ch.kind) {
    case 0: return &b.coeff[size_t(ch.index) * n];
    case 1: return &b.normal[size_t(ch.index) * n];
    case 2: return &b.albedo[size_t(ch.index) * n];
    case 3: return &b.preview[size_t(ch.index) * n];
    case 5: return b.height.data();
    case 6: return &b.horizon[size_t(ch.index) * n];
    case 7: return b.confidence.data();
    case 8: return &b.reflectance[size_t(ch.index) * n];
    default: return &b.planes[size_t(ch.index) * n];
    }
}

// Slice for rows [y0, ...) of a planar array of `T` covering those rows.
template <class T>
Imf::Slice PlaneSlice(Imf::PixelType type, T* plane, int y0, int width) {
    char* base = reinterpret_cast<char*>(plane) - (ptrdiff_t(y0) * width) * ptrdiff_t(sizeof(T));
    return Imf::Slice(type, base, sizeof(T), sizeof(T) * size_t(width));
}

inline Imf::FloatVectorAttribute Flat(const std::vector<Vec3>& v) {  // x0 y0 z0 x1 …
    std::vector<float> f;
    for (const Vec3& d : v)
        f.insert(f.end(), {float(d.x), float(d.y), float(d.z)});
    return Imf::FloatVectorAttribute(f);
}

inline void SetThreadsIfUnset() {
    // Compress and decompress on all cores (OpenEXR's own pool), unless the host program
    // (e.g. OIIO) has set a count.
    if (Imf::globalThreadCount() == 0)
        Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
}

/// Reads every part's header of the file at `path` with bounded reads and seeks only and checks
/// that OpenEXR can open it without allocating more than the file can hold (docs/format.md,
/// "Before OpenEXR opens the file"). Throws Error naming the file.
void CheckExrHeaderBeforeOpening(const std::string& path);

}  // namespace rexr_layout
}  // namespace screenlit
