// SPDX-License-Identifier: MIT
#include "screenlit/light_field.h"

#include <algorithm>
#include <cmath>

#include "screenlit/capture_plan.h"

namespace screenlit {

LightField::LightField(const LightSet& set, int width, int height, int nodes_x, int nodes_y,
                       const std::function<double(double, double)>& height_mm)
    : m_w(width), m_h(height), m_lights(set.lights.size()) {
    const LightGeometry* g = set.geometry.get();
    if (!g || nodes_x < 2 || nodes_y < 2) {
        m_vec.resize(m_lights);
        for (size_t i = 0; i < m_lights; ++i)
            m_vec[i] = set.lights[i].direction;
        return;
    }
    m_nx = nodes_x;
    m_ny = nodes_y;
    m_vec.resize(size_t(m_nx) * m_ny * m_lights);
    for (size_t i = 0; i < m_lights; ++i)
        for (int iy = 0; iy < m_ny; ++iy)
            for (int ix = 0; ix < m_nx; ++ix) {
                const double px = double(ix) / (m_nx - 1) * width, py = double(iy) / (m_ny - 1) * height;
                const Vec3 p = PixelToObject(g->config.camera, width, height, px, py, height_mm ? height_mm(px, py) : 0.0);
                m_vec[(size_t(iy) * m_nx + ix) * m_lights + i] = LightVectorAt(set, i, p);
            }
}

Vec3 PixelToObject(const CameraSpec& cam, int width, int height, double px, double py, double z_mm) {
    const double fw = cam.field_width_mm, fh = fw * height / width;
    return Vec3(px / width * fw - fw / 2, fh / 2 - py / height * fh, z_mm);
}

Vec3 LightVectorAt(const LightSet& set, size_t i, Vec3 p) {
    const LightGeometry* g = set.geometry.get();
    if (!g)
        return set.lights.at(i).direction;
    if (!g->point_mm.empty()) {  // an isotropic point: direction and 1/d² about the origin's
        const Vec3 x = g->point_mm.at(i), s = x - p;
        return Normalize(Normalize(s) + (set.lights[i].direction - Normalize(x))) * (Dot(x, x) / Dot(s, s));
    }
    const Monitor& mon = g->config.monitors[size_t(g->monitor.at(i))];
    const Vec3 s0 = PatchLightVector(mon, g->corners_mm[i], Vec3(), g->config.light_model);
    const double len0 = Length(s0);
    // Keep the declared light at the object point (it may have been calibrated): add only
    // the geometric change of direction and the relative intensity.
    const Vec3 declared = set.lights[i].direction, geo0 = s0 / len0;
    const Vec3 s = PatchLightVector(mon, g->corners_mm[i], p, g->config.light_model);
    return Normalize(Normalize(s) + (declared - geo0)) * (Length(s) / len0);
}

void LightField::Weights(double x, double y, int idx[4], double w[4]) const {
    if (!NearField()) {
        idx[0] = idx[1] = idx[2] = idx[3] = 0;
        w[0] = 1;
        w[1] = w[2] = w[3] = 0;
        return;
    }
    const double fx = std::clamp(x / m_w * (m_nx - 1), 0.0, double(m_nx - 1));
    const double fy = std::clamp(y / m_h * (m_ny - 1), 0.0, double(m_ny - 1));
    const int x0 = std::min(int(fx), m_nx - 2), y0 = std::min(int(fy), m_ny - 2);
    const double ax = fx - x0, ay = fy - y0;
    idx[0] = y0 * m_nx + x0;
    idx[1] = y0 * m_nx + x0 + 1;
    idx[2] = (y0 + 1) * m_nx + x0;
    idx[3] = (y0 + 1) * m_nx + x0 + 1;
    w[0] = (1 - ax) * (1 - ay);
    w[1] = ax * (1 - ay);
    w[2] = (1 - ax) * ay;
    w[3] = ax * ay;
}

void LightField::VectorsAt(double x, double y, std::vector<Vec3>& out) const {
    int idx[4];
    double w[4];
    Weights(x, y, idx, w);
    out.assign(m_lights, Vec3());
    for (int k = 0; k < 4; ++k) {
        if (w[k] == 0.0)
            continue;
        const Vec3* v = &m_vec[size_t(idx[k]) * m_lights];
        for (size_t i = 0; i < m_lights; ++i)
            out[i] += v[i] * w[k];
    }
}

std::function<double(double, double)> HeightGridFunction(std::vector<float> grid, int gx, int gy, int W, int H) {
    if (grid.empty() || gx < 1 || gy < 1 || grid.size() != size_t(gx) * size_t(gy))
        return nullptr;
    return [grid = std::move(grid), gx, gy, W, H](double px, double py) {
        const double fx = std::clamp(px / W * gx - 0.5, 0.0, gx - 1.0), fy = std::clamp(py / H * gy - 0.5, 0.0, gy - 1.0);
        const int x0 = std::min(int(fx), std::max(0, gx - 2)), y0 = std::min(int(fy), std::max(0, gy - 2));
        const int x1 = std::min(x0 + 1, gx - 1), y1 = std::min(y0 + 1, gy - 1);
        const double ax = fx - x0, ay = fy - y0;
        auto z = [&](int x, int y) { return double(grid[size_t(y) * gx + x]); };
        return (1 - ay) * ((1 - ax) * z(x0, y0) + ax * z(x1, y0)) + ay * ((1 - ax) * z(x0, y1) + ax * z(x1, y1));
    };
}

}  // namespace screenlit
