// SPDX-License-Identifier: MIT
#include "screenlit/hsh.h"

#include <cmath>

namespace screenlit {

namespace {

// Gautron's H_l^m in the RTI convention, for any l ≤ kMaxHshOrder, from the associated
// Legendre functions (std::assoc_legendre has no Condon–Shortley phase).
double GeneralTerm(int l, int m, double ct, double phi) {
    const int am = std::abs(m);
    double fact = 1.0;  // (l−|m|)! / (l+|m|)!
    for (int k = l - am + 1; k <= l + am; ++k)
        fact /= k;
    const double K = std::sqrt((2 * l + 1) * fact / (2.0 * kPi));
    const double P = std::assoc_legendre(unsigned(l), unsigned(am), 2.0 * ct - 1.0);
    if (m == 0)
        return K * P;
    const double trig = m < 0 ? std::cos(am * phi) : std::sin(am * phi);
    const double sign = (am % 2 == 0) ? -1.0 : 1.0;  // −(−1)^|m|
    return sign * std::sqrt(2.0) * K * trig * P;
}

}  // namespace

double HshTermGeneral(int l, int m, Vec3 dir) {
    dir = Normalize(dir);
    double phi = std::atan2(dir.y, dir.x);
    if (phi < 0)
        phi += 2.0 * kPi;
    return GeneralTerm(l, m, dir.z, phi);
}

void HshBasis(int order, Vec3 l, double* out) {
    l = Normalize(l);
    // Clamp θ to π/2 − 0.04 (RTIViewer): keeps cosθ > 0.
    constexpr double kMinCos = 0.039989334186634;  // cos(π/2 − 0.04)
    double lz = l.z;
    if (lz < kMinCos) {
        const double hor = std::sqrt(l.x * l.x + l.y * l.y);
        const double s = std::sqrt(1.0 - kMinCos * kMinCos) / (hor > 0 ? hor : 1.0);
        l = Vec3(hor > 0 ? l.x * s : std::sqrt(1.0 - kMinCos * kMinCos), l.y * s, kMinCos);
        lz = kMinCos;
    }
    const double lx = l.x, ly = l.y;
    const double q = lz / (1.0 + lz), sz = std::sqrt(q);
    const double x = lz, t = 2.0 * lz - 1.0;
    out[0] = 1.0 / std::sqrt(2.0 * kPi);
    if (order < 1)
        return;
    out[1] = std::sqrt(6.0 / kPi) * lx * sz;
    out[2] = std::sqrt(3.0 / (2.0 * kPi)) * t;
    out[3] = std::sqrt(6.0 / kPi) * ly * sz;
    if (order < 2)
        return;
    const double c30 = std::sqrt(30.0 / kPi);
    out[4] = -c30 * (lx * lx - ly * ly) * q;
    out[5] = c30 * lx * t * sz;
    out[6] = std::sqrt(5.0 / (2.0 * kPi)) * (6 * x * x - 6 * x + 1);
    out[7] = c30 * ly * t * sz;
    out[8] = -2.0 * c30 * lx * ly * q;
    if (order < 3)
        return;
    const double q15 = q * sz, c35 = 2.0 * std::sqrt(35.0 / kPi), c210 = std::sqrt(210.0 / kPi),
                 c21 = 2.0 * std::sqrt(21.0 / kPi);
    out[9] = c35 * (lx * lx * lx - 3 * lx * ly * ly) * q15;
    out[10] = -c210 * (lx * lx - ly * ly) * t * q;
    out[11] = c21 * lx * sz * (5 * x * x - 5 * x + 1);
    out[12] = std::sqrt(7.0 / (2.0 * kPi)) * (20 * x * x * x - 30 * x * x + 12 * x - 1);
    out[13] = c21 * ly * sz * (5 * x * x - 5 * x + 1);
    out[14] = -2.0 * c210 * lx * ly * t * q;
    out[15] = c35 * (3 * lx * lx * ly - ly * ly * ly) * q15;
    if (order < 4)
        return;
    double phi = std::atan2(ly, lx);
    if (phi < 0)
        phi += 2.0 * kPi;
    for (int L = 4; L <= order && L <= kMaxHshOrder; ++L)
        for (int m = -L; m <= L; ++m)
            out[L * (L + 1) + m] = GeneralTerm(L, m, x, phi);
}

}  // namespace screenlit
