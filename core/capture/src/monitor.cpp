// SPDX-License-Identifier: MIT
#include "screenlit/monitor.h"

#include <cmath>

namespace screenlit {

double Monitor::PatchRadiance() const { return std::pow(white_level / 255.0, display_gamma); }

Vec3 Monitor::PixelToMm(double px, double py) const {
    const double u = (px / width_px - 0.5) * width_mm;
    const double v = (0.5 - py / height_px) * height_mm;
    return center_mm + Right() * u + up * v;
}

Quad Monitor::RectCorners(const PixelRect& r) const {
    return {PixelToMm(r.x, r.y), PixelToMm(r.x + r.w, r.y), PixelToMm(r.x + r.w, r.y + r.h),
            PixelToMm(r.x, r.y + r.h)};
}

}  // namespace screenlit
