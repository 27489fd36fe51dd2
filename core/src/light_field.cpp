// SPDX-License-Identifier: MIT
#include "screenlit/light_field.h"

#include <algorithm>
#include <cmath>

#include "screenlit/plan.h"

namespace screenlit {

LightField::LightField(const LightSet& set, int width, int height, int nodes_x, int nodes_y)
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
    // Pixel → object plane: the camera's field of view, with the photos' aspect.
    const double fw = g->config.camera.field_width_mm, fh = fw * height / width;
    for (size_t i = 0; i < m_lights; ++i) {
        const Monitor& mon = g->config.monitors[size_t(g->monitor[i])];
        const Vec3 s0 = PatchLightVector(mon, g->corners_mm[i], Vec3(), g->config.light_model);
        const double len0 = Length(s0);
        // Keep the declared light at the object point (it may have been calibrated):
        // add only the geometric change of direction and the relative intensity.
        const Vec3 declared = set.lights[i].direction, geo0 = s0 / len0;
        for (int iy = 0; iy < m_ny; ++iy)
            for (int ix = 0; ix < m_nx; ++ix) {
                const double px = double(ix) / (m_nx - 1) * width, py = double(iy) / (m_ny - 1) * height;
                const Vec3 p(px / width * fw - fw / 2, fh / 2 - py / height * fh, 0.0);
                const Vec3 s = PatchLightVector(mon, g->corners_mm[i], p, g->config.light_model);
                const Vec3 dir = Normalize(Normalize(s) + (declared - geo0));
                m_vec[(size_t(iy) * m_nx + ix) * m_lights + i] = dir * (Length(s) / len0);
            }
    }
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

}  // namespace screenlit
