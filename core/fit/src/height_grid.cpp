// SPDX-License-Identifier: MIT
// The object's height on a coarse grid, from photometric stereo under the plane's light
// field (height_grid.h).
#include "height_grid.h"

#include <Eigen/Sparse>

#include <algorithm>
#include <cmath>

#include "screenlit/photometric_stereo.h"

namespace screenlit {

// The object's height (mm above the plane z = 0) on a gx × gy grid of pixels, from the
// normals of photometric stereo under the plane's light field: least-squares integration of
// the slopes −n_x/n_z, −n_y/n_z (capped at 6, i.e. 80°; pixels where PS fails carry no
// weight), anchored at z = 0 at the image centre, where the plan put the object point.
std::vector<double> EstimateHeights(const LightField& plane, const std::vector<float>& grid, size_t N, int gx, int gy,
                                    int W, int H, double pixel_mm) {
    const size_t G = size_t(gx) * gy;
    std::vector<double> sx(G, 0.0), sy(G, 0.0), ok(G, 0.0);
    PsWorkspace ws;
    std::vector<Vec3> lights;
    std::vector<float> rgb(N * 3);
    for (int k = 0; k < gy; ++k)
        for (int j = 0; j < gx; ++j) {
            const size_t g = size_t(k) * gx + j;
            plane.VectorsAt((j + 0.5) * W / gx, (k + 0.5) * H / gy, lights);
            for (size_t i = 0; i < N; ++i)
                for (int c = 0; c < 3; ++c)
                    rgb[i * 3 + c] = grid[(i * G + g) * 3 + c];
            const LambertPixel lp = PhotometricStereo(lights, rgb.data(), ws);
            if (!lp.ok || lp.normal.z < 0.05)
                continue;
            ok[g] = 1.0;
            sx[g] = std::clamp(-lp.normal.x / lp.normal.z, -6.0, 6.0);  // dz/dx (mm/mm)
            sy[g] = std::clamp(-lp.normal.y / lp.normal.z, -6.0, 6.0);  // dz/dy, y up
        }
    const double dx = pixel_mm * W / gx, dy = pixel_mm * H / gy;
    std::vector<Eigen::Triplet<double>> t;
    std::vector<double> rhs;
    auto eq = [&](size_t a, size_t b, double d, double w) {  // w·(z_b − z_a − d) = 0
        const int r = int(rhs.size());
        t.emplace_back(r, int(b), w);
        t.emplace_back(r, int(a), -w);
        rhs.push_back(w * d);
    };
    for (int k = 0; k < gy; ++k)
        for (int j = 0; j < gx; ++j) {
            const size_t g = size_t(k) * gx + j;
            if (j + 1 < gx) {
                const double w = ok[g] * ok[g + 1];
                if (w > 0)
                    eq(g, g + 1, 0.5 * (sx[g] + sx[g + 1]) * dx, w);
            }
            if (k + 1 < gy) {  // one grid row down is dy lower in y
                const double w = ok[g] * ok[g + gx];
                if (w > 0)
                    eq(g, g + gx, -0.5 * (sy[g] + sy[g + gx]) * dy, w);
            }
        }
    // Weak ties to zero keep cells cut off by failed pixels defined; the anchor fixes the level.
    for (size_t g = 0; g < G; ++g) {
        const int r = int(rhs.size());
        t.emplace_back(r, int(g), 1e-3);
        rhs.push_back(0.0);
    }
    const size_t centre = size_t(gy / 2) * gx + size_t(gx / 2);
    {
        const int r = int(rhs.size());
        t.emplace_back(r, int(centre), 10.0);
        rhs.push_back(0.0);
    }
    Eigen::SparseMatrix<double> A(Eigen::Index(rhs.size()), Eigen::Index(G));
    A.setFromTriplets(t.begin(), t.end());
    const Eigen::SparseMatrix<double> AtA = A.transpose() * A;
    const Eigen::VectorXd Atb = A.transpose() * Eigen::Map<const Eigen::VectorXd>(rhs.data(), Eigen::Index(rhs.size()));
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(AtA);
    std::vector<double> z(G, 0.0);
    if (solver.info() == Eigen::Success) {
        const Eigen::VectorXd sol = solver.solve(Atb);
        for (size_t g = 0; g < G; ++g)
            z[g] = std::isfinite(sol(Eigen::Index(g))) ? sol(Eigen::Index(g)) : 0.0;
    }
    return z;
}


}  // namespace screenlit
