// SPDX-License-Identifier: MIT
#include "screenlit/render.h"

#include <algorithm>

namespace screenlit {

void RelightRegion(const RexrHeader& h, const RexrBand& band, Vec3 l, RelightMode mode, const ModeParams& params,
                   double intensity, float* rgb) {
    if (!IsEnhancement(mode))
        return RelightBand(h, band, l, mode, intensity, rgb);
    RegionMaps maps;
    maps.width = band.width;
    maps.height = band.rows;
    maps.normal = band.normal.empty() ? nullptr : band.normal.data();
    maps.albedo = band.albedo.empty() ? nullptr : band.albedo.data();
    Enhance(h, maps, l, mode, params, intensity,
            [&](Vec3 light, float* out) { RelightBand(h, band, light, RelightMode::Relit, 1.0, out); }, rgb);
}

Image RelightFile(RelightableReader& reader, Vec3 l, RelightMode mode, double intensity, const ModeParams& params) {
    const RexrHeader& h = reader.Header();
    Image img(h.width, h.height, 3);
    if (IsEnhancement(mode)) {
        // Neighbourhoods and several lights: the whole file's parts at once.
        RexrBand whole;
        reader.ReadBand(0, h.height, whole, RelightParts(h, l, mode));
        RelightRegion(h, whole, l, mode, params, intensity, img.pixels.data());
        return img;
    }
    const int band_rows = 64;
    RexrBand band;
    const unsigned parts = RelightParts(h, l, mode);
    for (int y0 = 0; y0 < h.height; y0 += band_rows) {
        const int rows = std::min(band_rows, h.height - y0);
        reader.ReadBand(y0, rows, band, parts);
        RelightBand(h, band, l, mode, intensity, &img.pixels[size_t(y0) * h.width * 3]);
    }
    return img;
}

}  // namespace screenlit
