// SPDX-License-Identifier: MIT
// screenlit — the light each pixel of the object really receives. A monitor is near:
// across a 5 cm object at 30 cm a patch's direction changes by ~10° and its intensity
// by the inverse-square law, so one light per photo is not enough. The field samples
// the exact patch irradiance on a grid of object points (the plane z = 0, mapped to
// the image through the camera's field of view) and interpolates bilinearly.
#pragma once

#include <functional>
#include <vector>

#include "screenlit/light_set.h"

namespace screenlit {

class LightField {
public:
    /// Far field (one node, the declared lights) when `set` has no geometry. `height_mm`
    /// (optional) gives the object's height above the plane z = 0 at a pixel position;
    /// the nodes are then evaluated on that surface instead of the plane.
    LightField(const LightSet& set, int width, int height, int nodes_x = 17, int nodes_y = 13,
               const std::function<double(double px, double py)>& height_mm = nullptr);

    bool NearField() const { return m_nx * m_ny > 1; }
    int NodesX() const { return m_nx; }
    int NodesY() const { return m_ny; }
    size_t Lights() const { return m_lights; }
    /// Light vectors at node (ix, iy): direction × k, where k is the intensity relative
    /// to the declared one (photos are divided by the declared intensity on ingest).
    const Vec3* Node(int ix, int iy) const { return &m_vec[(size_t(iy) * m_nx + ix) * m_lights]; }
    /// Bilinear weights of pixel (x, y): the four nodes (index into nodes) and weights.
    void Weights(double x, double y, int idx[4], double w[4]) const;
    /// The light vectors at pixel (x, y).
    void VectorsAt(double x, double y, std::vector<Vec3>& out) const;

private:
    int m_w, m_h, m_nx = 1, m_ny = 1;
    size_t m_lights;
    std::vector<Vec3> m_vec;
};

/// The point of the object frame (mm) at pixel position (px, py) of a width × height photo
/// and height z: the camera's field of view over the plane z = 0, with the photo's aspect.
Vec3 PixelToObject(const CameraSpec& cam, int width, int height, double px, double py, double z_mm = 0.0);

/// The light vector of light `i` at a point of the object frame (mm), in the units above
/// (direction × intensity relative to the declared one); the declared direction without
/// geometry.
Vec3 LightVectorAt(const LightSet& set, size_t i, Vec3 point_mm);

/// Bilinear interpolation of a gx × gy grid of heights (mm) whose samples sit at the centres
/// of a regular grid over a width × height image; pixel coordinates in, mm out. Empty grid:
/// nullptr (the plane z = 0).
std::function<double(double, double)> HeightGridFunction(std::vector<float> grid, int gx, int gy, int width,
                                                         int height);

}  // namespace screenlit
