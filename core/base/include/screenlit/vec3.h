// SPDX-License-Identifier: MIT
// screenlit — a small 3-vector for geometry (light directions, monitor corners).
// The object/camera frame: x = image right, y = image up, z = towards the camera.
#pragma once

#include <cmath>

namespace screenlit {

struct Vec3 {
    double x = 0, y = 0, z = 0;
    constexpr Vec3() = default;
    constexpr Vec3(double x_, double y_, double z_) : x(x_), y(y_), z(z_) {}
    constexpr double operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
};

constexpr Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
constexpr Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
constexpr Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
constexpr Vec3 operator*(Vec3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
constexpr Vec3 operator*(double s, Vec3 a) { return a * s; }
constexpr Vec3 operator/(Vec3 a, double s) { return {a.x / s, a.y / s, a.z / s}; }
inline Vec3& operator+=(Vec3& a, Vec3 b) { a = a + b; return a; }
constexpr double Dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
constexpr Vec3 Cross(Vec3 a, Vec3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline double Length(Vec3 a) { return std::sqrt(Dot(a, a)); }
inline Vec3 Normalize(Vec3 a) { return a / Length(a); }
inline bool IsFinite(Vec3 a) { return std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z); }

/// Angle between two vectors in degrees, robust near 0 (atan2 of |a×b| and a·b).
inline double AngleDeg(Vec3 a, Vec3 b) {
    return std::atan2(Length(Cross(a, b)), Dot(a, b)) * 180.0 / 3.14159265358979323846;
}

/// Zenith angle θ (degrees) of a direction: the angle from +z.
inline double ZenithDeg(Vec3 d) { return AngleDeg(d, Vec3(0, 0, 1)); }

constexpr double kPi = 3.14159265358979323846;

}  // namespace screenlit
