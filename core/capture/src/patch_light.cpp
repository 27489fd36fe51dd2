// SPDX-License-Identifier: MIT
#include "screenlit/patch_light.h"

#include <cmath>
#include <stdexcept>

namespace screenlit {

Vec3 PolygonVectorIrradiance(const std::vector<Vec3>& corners, Vec3 o, double radiance) {
    // Lambert (1760): each edge contributes the angle it subtends times the unit
    // normal of the plane through o and the edge.
    const size_t n = corners.size();
    Vec3 s;
    Vec3 centroid;
    for (size_t i = 0; i < n; ++i) {
        Vec3 a = Normalize(corners[i] - o);
        Vec3 b = Normalize(corners[(i + 1) % n] - o);
        Vec3 c = Cross(a, b);
        double len = Length(c);
        if (len > 0.0) {
            double theta = std::atan2(len, Dot(a, b));
            s += c * (theta / len);
        }
        centroid += corners[i];
    }
    s = s * (0.5 * radiance);
    // Orientation: S must point from o towards the emitter.
    if (Dot(s, centroid / double(n) - o) < 0.0)
        s = -s;
    return s;
}

Vec3 QuadVectorIrradiance(const Quad& q, Vec3 o, double radiance) {
    return PolygonVectorIrradiance({q[0], q[1], q[2], q[3]}, o, radiance);
}

Vec3 ParallelRectangleVectorIrradiance(double x1, double x2, double y1, double y2, double h,
                                       double radiance) {
    // The exact vector irradiance of a uniform rectangle (Clark, "Photometric stereo using LCD
    // displays", Image and Vision Computing, doi 10.1016/j.imavis.2008.10.011): integrate h·x/d⁴, h·y/d⁴ and h²/d⁴ over it.
    auto H = [](double X, double Y) {
        double r = std::sqrt(1.0 + X * X);
        return std::atan(Y / r) / r;
    };
    auto G = [](double X, double Y) {
        double rx = std::sqrt(1.0 + X * X), ry = std::sqrt(1.0 + Y * Y);
        return X / rx * std::atan(Y / rx) + Y / ry * std::atan(X / ry);
    };
    const double X1 = x1 / h, X2 = x2 / h, Y1 = y1 / h, Y2 = y2 / h;
    const double L2 = radiance / 2.0;
    Vec3 s;
    s.x = L2 * ((H(X1, Y2) - H(X1, Y1)) - (H(X2, Y2) - H(X2, Y1)));
    s.y = L2 * ((H(Y1, X2) - H(Y1, X1)) - (H(Y2, X2) - H(Y2, X1)));
    s.z = L2 * (G(X2, Y2) - G(X1, Y2) - G(X2, Y1) + G(X1, Y1));
    return s;
}

Vec3 QuadNormalTowards(const Quad& q, Vec3 o) {
    Vec3 nrm = Normalize(Cross(q[1] - q[0], q[3] - q[0]));
    return Dot(nrm, o - QuadCentroid(q)) < 0.0 ? -nrm : nrm;
}

double QuadArea(const Quad& q) {
    // Two triangles; exact for any planar convex quad.
    return 0.5 * (Length(Cross(q[1] - q[0], q[2] - q[0])) + Length(Cross(q[2] - q[0], q[3] - q[0])));
}

Vec3 QuadCentroid(const Quad& q) { return (q[0] + q[1] + q[2] + q[3]) / 4.0; }

void GaussLegendre01(int n, std::vector<double>& nodes, std::vector<double>& weights) {
    if (n < 1 || n > 64)
        throw std::invalid_argument("GaussLegendre01: n out of range");
    nodes.assign(n, 0.0);
    weights.assign(n, 0.0);
    // Newton iteration on P_n from the Chebyshev guesses (Numerical Recipes gauleg).
    for (int i = 0; i < (n + 1) / 2; ++i) {
        double z = std::cos(kPi * (i + 0.75) / (n + 0.5));
        double pp = 1.0;
        for (int it = 0; it < 100; ++it) {
            double p1 = 1.0, p2 = 0.0;
            for (int j = 1; j <= n; ++j) {
                double p3 = p2;
                p2 = p1;
                p1 = ((2.0 * j - 1.0) * z * p2 - (j - 1.0) * p3) / j;
            }
            pp = n * (z * p1 - p2) / (z * z - 1.0);
            double z1 = z;
            z = z1 - p1 / pp;
            if (std::fabs(z - z1) < 1e-15)
                break;
        }
        double w = 2.0 / ((1.0 - z * z) * pp * pp);
        // Map [-1,1] → [0,1].
        nodes[i] = 0.5 * (1.0 - z);
        nodes[n - 1 - i] = 0.5 * (1.0 + z);
        weights[i] = weights[n - 1 - i] = 0.5 * w;
    }
}

Vec3 QuadratureVectorIrradiance(const Quad& q, Vec3 o, double radiance, double profile_exponent,
                                int n) {
    std::vector<double> t, w;
    GaussLegendre01(n, t, w);
    const Vec3 e1 = q[1] - q[0], e2 = q[3] - q[0];
    const double area = Length(Cross(e1, e2));  // parallelogram
    const Vec3 nm = QuadNormalTowards(q, o);
    Vec3 s;
    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
            Vec3 p = q[0] + e1 * t[i] + e2 * t[j];
            Vec3 r = p - o;
            double d2 = Dot(r, r), d = std::sqrt(d2);
            Vec3 om = r / d;
            double cos_e = -Dot(nm, om);
            if (cos_e <= 0.0)
                continue;
            double L = radiance * (profile_exponent == 0.0 ? 1.0 : std::pow(cos_e, profile_exponent));
            s += om * (w[i] * w[j] * area * L * cos_e / d2);
        }
    return s;
}

Vec3 ClarkVectorIrradiance(const Quad& q, Vec3 o, double radiance, double profile_exponent) {
    Vec3 c = QuadCentroid(q);
    Vec3 r = c - o;
    double d2 = Dot(r, r), d = std::sqrt(d2);
    Vec3 om = r / d;
    double cos_e = -Dot(QuadNormalTowards(q, o), om);
    if (cos_e <= 0.0)
        return {};
    double L = radiance * (profile_exponent == 0.0 ? 1.0 : std::pow(cos_e, profile_exponent));
    return om * (L * QuadArea(q) * cos_e / d2);
}

}  // namespace screenlit
