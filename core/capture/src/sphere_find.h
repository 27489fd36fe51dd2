// SPDX-License-Identifier: MIT
// screenlit (private to capture) — finding glossy spheres in a stack of photos (sphere_find.cpp)
// for the lights' estimation (sphere_lights.cpp): the luminance images, the camera, the sphere's
// normal at a pixel, the circle (or, in a pinhole camera, the cone) fitted to a silhouette, and
// the trails of highlights that say where a sphere is.
#pragma once

#include <algorithm>
#include <string>
#include <vector>

#include "screenlit/sphere_lights.h"

namespace screenlit {
namespace spheres {

struct Gray {
    int w = 0, h = 0;
    std::vector<float> v;
    float At(int x, int y) const { return v[size_t(y) * w + x]; }
    // Bilinear at continuous position (pixel centres at i + 0.5), clamped to the image.
    float Sample(double x, double y) const {
        const double fx = std::clamp(x - 0.5, 0.0, double(w - 1)), fy = std::clamp(y - 0.5, 0.0, double(h - 1));
        const int x0 = std::min(int(fx), w - 2 < 0 ? 0 : w - 2), y0 = std::min(int(fy), h - 2 < 0 ? 0 : h - 2);
        const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
        const float ax = float(fx - x0), ay = float(fy - y0);
        return (At(x0, y0) * (1 - ax) + At(x1, y0) * ax) * (1 - ay) + (At(x0, y1) * (1 - ax) + At(x1, y1) * ax) * ay;
    }
};

inline float Luma(const float* p) { return 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2]; }

std::string Fmt(const char* f, double a, double b, double c = 0);

// The camera: orthographic, or a pinhole of F pixels at the image centre looking down −z.
struct Camera {
    int W = 0, H = 0;
    double F = 0.0;  // 0: orthographic
    bool Persp() const { return F > 0.0; }
    Vec3 Ray(double px, double py) const { return Normalize(Vec3((px - W / 2.0) / F, -(py - H / 2.0) / F, -1.0)); }
    void Project(Vec3 d, double& px, double& py) const {
        px = W / 2.0 + F * d.x / -d.z;
        py = H / 2.0 - F * d.y / -d.z;
    }
};

// The sphere's normal and the view vector (towards the camera) at image position (px, py);
// false outside the silhouette. Perspective: the sphere in units of its centre's distance.
bool NormalAt(const SphereFit& s, const Camera& cam, double px, double py, Vec3& n, Vec3& v);

struct Pt {
    double x, y;
};

// ---- detection ---------------------------------------------------------------------------

struct Candidate {
    SphereCircle guess;
    double search = 0.0;
    std::vector<Pt> trail;
    int polarity = 1;  ///< of the circle's step on the static image: +1 darker inside, −1 lighter
};

/// The candidate spheres: clusters of pixels bright in one photo and dark on average (the trails
/// of the highlights), each with the circle to search around it.
/// S: the static image (StaticImage), on which the silhouettes are searched.
std::vector<Candidate> FindTrails(const Gray& M, const Gray& A, const Gray& S, size_t n_photos);

/// The ball among the circles of centre in [cx0, cx1] × [cy0, cy1] and radius in [rmin, rmax]
/// (grid `step`): the strongest step on S (a rim lighter than its surroundings counts half)
/// whose interior holds at least a fifth of the trail and next to none of it in its outer band
/// (beyond 0.85 r), as a sphere's highlights do and a mount's ring's do not. Returns the step
/// (≤ 0: none) and its polarity.
double BallCircle(const Gray& S, const std::vector<Pt>& trail, double cx0, double cx1, double cy0, double cy1,
                  double rmin, double rmax, double step, SphereCircle& out, int& polarity);
/// The highlight pixels (bright in one photo, dark on average) inside circle c.
std::vector<Pt> TrailInside(const Gray& M, const Gray& A, size_t n_photos, SphereCircle c);

/// The maximum image M without what moves: the highlights' pixels (bright in one photo, dark on
/// average; dilated by 2 px) take the mean A. What remains is what a silhouette is seen on: the
/// table lit in some photo, a sphere's rim and a mount's ring in none — the ring's and the
/// ball's own highlights no longer step across every circle drawn through them.
Gray StaticImage(const Gray& M, const Gray& A, size_t n_photos);

/// The sphere's silhouette near `guess`, searched within `search_px` on the static image S and
/// fitted sub-pixel to edge points along rays (a circle; a cone of rays in a pinhole camera).
/// `polarity` +1: only circles darker inside than out (a sphere's rim is lit in no photo, the
/// table around it in some: not the inner edge of a mount's ring), −1 only lighter, 0 either.
SphereFit RefineSphere(const Gray& S, const Camera& cam, SphereCircle guess, double search_px, int polarity = 0);

// A pixel of a sphere's crop inside its silhouette: its index in the crop, the sphere's normal
// and the view vector there, and whether it lies within 1.5 px of the silhouette.
struct DiskPx {
    int idx;
    Vec3 n, v;
    bool rim;
};

}  // namespace spheres
}  // namespace screenlit
