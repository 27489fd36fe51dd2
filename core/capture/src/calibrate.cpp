// SPDX-License-Identifier: MIT
// screenlit — a monitor rig's pose from a glossy sphere's highlights (calibrate.h).
//
// The sphere: its silhouette (sphere_lights) gives its centre and radius in pixels; the camera's
// field width w turns them into millimetres (S = the pixel centre on the object plane, with its
// top at the object point: S.z = −R), measured when the sphere's diameter is given, as
// configured otherwise. Shot k lit patch k; its highlight has normal n_k, the surface point P_k = S + R n_k,
// and the light seen there l_k (the mirror direction). The model's light at P_k is the exact
// vector irradiance of patch k of the monitor in pose (c, R(ω)·normal, R(ω)·up), which is what
// an area light's highlight centres on to second order in the patch size. The unknowns — each
// monitor's centre and rotation — minimise Σ_k |l_k × d_k|² (d_k the model's unit
// direction), by Levenberg–Marquardt with Marquardt's diagonal scaling and central differences.
#include "screenlit/calibrate.h"

#include "json_reader.h"

#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "screenlit/error.h"
#include "screenlit/light_set.h"
#include "screenlit/capture_plan.h"

namespace screenlit {

namespace {

struct ShotObs {
    int monitor = 0;
    PixelRect rect;
    Vec3 n, l;  // the highlight's normal and the light there (observed)
};

// Rodrigues: v rotated by the rotation vector w.
Vec3 Rotate(Vec3 v, Vec3 w) {
    const double a = Length(w);
    if (a < 1e-15)
        return v + Cross(w, v);
    const Vec3 k = w / a;
    return v * std::cos(a) + Cross(k, v) * std::sin(a) + k * (Dot(k, v) * (1 - std::cos(a)));
}

struct Model {
    const CaptureConfig* cfg;
    const std::vector<ShotObs>* obs;
    SphereCircle circle;
    int W, H;
    double field;  // the camera's field width (mm)
    int Params() const { return int(cfg->monitors.size()) * 6; }

    void Apply(const Eigen::VectorXd& x, std::vector<Monitor>& mons) const {
        mons = cfg->monitors;
        for (size_t m = 0; m < mons.size(); ++m) {
            const double* p = x.data() + 6 * m;
            const Vec3 w(p[3], p[4], p[5]);
            mons[m].center_mm = cfg->monitors[m].center_mm + Vec3(p[0], p[1], p[2]);
            mons[m].normal = Normalize(Rotate(cfg->monitors[m].normal, w));
            mons[m].up = Normalize(Rotate(cfg->monitors[m].up, w));
        }
    }

    // The model's light direction at shot k's highlight.
    Vec3 Direction(const std::vector<Monitor>& mons, const ShotObs& o) const {
        const double mm = field / W;
        const double R = circle.r * mm;
        const Vec3 S((circle.x - W / 2.0) * mm, (H / 2.0 - circle.y) * mm, -R);
        const Vec3 P = S + o.n * R;
        const Monitor& mon = mons[size_t(o.monitor)];
        return Normalize(PatchLightVector(mon, mon.RectCorners(o.rect), P, LightModel::Exact));
    }

    Eigen::VectorXd Residuals(const Eigen::VectorXd& x) const {
        std::vector<Monitor> mons;
        Apply(x, mons);
        Eigen::VectorXd r(3 * obs->size());
        for (size_t k = 0; k < obs->size(); ++k) {
            const Vec3 c = Cross((*obs)[k].l, Direction(mons, (*obs)[k]));
            r[3 * k] = c.x;
            r[3 * k + 1] = c.y;
            r[3 * k + 2] = c.z;
        }
        return r;
    }

    std::vector<double> AnglesDeg(const Eigen::VectorXd& x) const {
        std::vector<Monitor> mons;
        Apply(x, mons);
        std::vector<double> a;
        for (const ShotObs& o : *obs)
            a.push_back(AngleDeg(o.l, Direction(mons, o)));
        return a;
    }
};

double Rms(const std::vector<double>& v) {
    double s = 0.0;
    for (double x : v)
        s += x * x;
    return v.empty() ? 0.0 : std::sqrt(s / v.size());
}

}  // namespace

CalibrateResult CalibrateRig(const CaptureConfig& cfg, const std::string& capture_json, const CalibrateOptions& opt,
                             const ProgressFn& progress) {
    // The shoot: its photos and which patch each lit.
    nlohmann::json j = JsonReader::ParseFile(capture_json);
    JsonReader r(j, capture_json);
    const LightSet set = ReadCaptureJson(capture_json);
    JsonReader shots = r.At("shots");
    std::vector<ShotObs> obs;
    CalibrateResult res;
    std::vector<int> per_monitor(cfg.monitors.size(), 0);
    for (size_t i = 0; i < shots.Size(); ++i) {
        JsonReader p = shots.At(i).At("patch");
        ShotObs o;
        o.monitor = p.Int("monitor", 0, 0, 1 << 20);
        if (o.monitor >= int(cfg.monitors.size()))
            p.Fail("monitor " + std::to_string(o.monitor) + ": the rig " + cfg.source + " has " +
                   std::to_string(cfg.monitors.size()) + " (a shoot of another rig?)");
        auto rc = p.At("rect_px").Numbers<4>(0, 1 << 20);
        o.rect = {int(rc[0]), int(rc[1]), int(rc[2]), int(rc[3])};
        const Monitor& m = cfg.monitors[size_t(o.monitor)];
        if (o.rect.w < 1 || o.rect.h < 1 || o.rect.x + o.rect.w > m.width_px || o.rect.y + o.rect.h > m.height_px)
            p.At("rect_px").Fail("outside the monitor's " + std::to_string(m.width_px) + "x" + std::to_string(m.height_px) +
                                 " pixels in " + cfg.source + " (a shoot of another rig?)");
        ++per_monitor[size_t(o.monitor)];
        obs.push_back(o);
        res.photos.push_back(set.Resolve(set.lights[i].file));
    }
    for (size_t m = 0; m < per_monitor.size(); ++m)
        if (per_monitor[m] < 6)
            throw Error(capture_json + ": monitor " + std::to_string(m) + " lit " + std::to_string(per_monitor[m]) +
                        " shots; its pose (6 unknowns) needs at least 6, spread over the screen");

    // The highlights.
    SphereLightsOptions lo = opt.lights;
    lo.sphere_diameter_mm = 0.0;  // the scale is the field width's business here
    const SphereLightsResult sl = EstimateLights(res.photos, lo, progress);
    if (sl.spheres.size() != 1)
        throw Error(capture_json + ": " + std::to_string(sl.spheres.size()) +
                    " spheres found; calibration uses one at the object point (give it with --sphere x,y,r)");
    std::string bad;
    for (size_t k = 0; k < obs.size(); ++k) {
        if (!sl.problems[k].empty()) {
            bad += (bad.empty() ? "" : "; ") + res.photos[k] + ": " + sl.problems[k];
            continue;
        }
        obs[k].n = sl.highlights[k][0].normal;
        obs[k].l = sl.highlights[k][0].direction;
    }
    if (!bad.empty())
        throw Error(bad + " (a calibration needs every shot's highlight; nothing written)");
    res.sphere = sl.spheres[0];
    if (sl.width != cfg.camera.width_px || sl.height != cfg.camera.height_px)
        throw Error(res.photos[0] + ": " + std::to_string(sl.width) + "x" + std::to_string(sl.height) + " photos, the rig's camera has " +
                    std::to_string(cfg.camera.width_px) + "x" + std::to_string(cfg.camera.height_px));

    // The field width is not fitted with the poses: one sphere's highlights do not separate it
    // from the monitors' distance (a fit of both on a simulated shoot reached the same 0.01°
    // residual with the field 56 % wide and the monitor 8 mm near). The sphere's diameter
    // measures it; without it the configured one stays.
    Model model{&cfg, &obs, res.sphere.circle, sl.width, sl.height, cfg.camera.field_width_mm};
    if (opt.lights.sphere_diameter_mm > 0.0) {
        model.field = opt.lights.sphere_diameter_mm / 2.0 / res.sphere.circle.r * sl.width;
        res.field_measured = true;
    }
    const int np = model.Params();
    Eigen::VectorXd x = Eigen::VectorXd::Zero(np);
    {
        Model as_configured = model;
        as_configured.field = cfg.camera.field_width_mm;
        res.residual_before_deg = as_configured.AnglesDeg(x);
        res.rms_before_deg = Rms(res.residual_before_deg);
    }
    // Levenberg–Marquardt. Steps: 1e-3 mm, 1e-6 rad.
    auto step_of = [](int i) { return i % 6 < 3 ? 1e-3 : 1e-6; };
    Eigen::VectorXd rv = model.Residuals(x);
    double cost = rv.squaredNorm(), lambda = 1e-3;
    for (int it = 0; it < 100; ++it) {
        res.iterations = it + 1;
        Eigen::MatrixXd J(rv.size(), np);
        for (int i = 0; i < np; ++i) {
            Eigen::VectorXd xp = x, xm = x;
            xp[i] += step_of(i);
            xm[i] -= step_of(i);
            J.col(i) = (model.Residuals(xp) - model.Residuals(xm)) / (2 * step_of(i));
        }
        const Eigen::MatrixXd A = J.transpose() * J;
        const Eigen::VectorXd g = J.transpose() * rv;
        bool improved = false;
        for (int tries = 0; tries < 12 && !improved; ++tries) {
            Eigen::MatrixXd Ad = A;
            for (int i = 0; i < np; ++i)
                Ad(i, i) += lambda * std::max(A(i, i), 1e-12);
            const Eigen::VectorXd dx = Ad.ldlt().solve(-g);
            const Eigen::VectorXd xn = x + dx;
            const Eigen::VectorXd rn = model.Residuals(xn);
            if (rn.allFinite() && rn.squaredNorm() < cost) {
                const double gain = cost - rn.squaredNorm();
                x = xn;
                rv = rn;
                cost = rn.squaredNorm();
                lambda = std::max(1e-9, lambda / 3);
                improved = true;
                if (gain < 1e-14 * std::max(1.0, cost) || dx.norm() < 1e-10)
                    it = 1000;  // converged
            } else {
                lambda *= 4;
            }
        }
        if (!improved)
            break;
    }
    res.residual_deg = model.AnglesDeg(x);
    res.rms_deg = Rms(res.residual_deg);
    res.max_deg = *std::max_element(res.residual_deg.begin(), res.residual_deg.end());
    if (!(res.rms_deg <= opt.max_rms_deg)) {
        size_t worst = size_t(std::max_element(res.residual_deg.begin(), res.residual_deg.end()) - res.residual_deg.begin());
        char b[256];
        std::snprintf(b, sizeof b, ": the highlights fit no pose of the rig: residual %.2f deg RMS (worst %.2f deg, ", res.rms_deg,
                      res.max_deg);
        char lim[32];
        std::snprintf(lim, sizeof lim, "%g", opt.max_rms_deg);
        throw Error(capture_json + b + res.photos[worst] + ") above --max-residual " + lim +
                    "; nothing written (a moved sphere, a shoot of another rig, or patches not where the plan put them?)");
    }

    // The calibrated configuration: the input's JSON with the poses and field width replaced.
    std::vector<Monitor> mons;
    model.Apply(x, mons);
    const double field = model.field;
    nlohmann::json cj = JsonReader::ParseText(cfg.json, cfg.source);
    for (size_t m = 0; m < mons.size(); ++m) {
        MonitorChange ch;
        ch.center_before = cfg.monitors[m].center_mm;
        ch.center_after = mons[m].center_mm;
        ch.center_moved_mm = Length(ch.center_after - ch.center_before);
        ch.normal_turned_deg = AngleDeg(cfg.monitors[m].normal, mons[m].normal);
        ch.up_turned_deg = AngleDeg(cfg.monitors[m].up, mons[m].up);
        res.monitors.push_back(ch);
        auto v3 = [](Vec3 v) { return nlohmann::json::array({v.x, v.y, v.z}); };
        cj["monitors"][m]["center_mm"] = v3(mons[m].center_mm);
        cj["monitors"][m]["normal"] = v3(mons[m].normal);
        cj["monitors"][m]["up"] = v3(mons[m].up);
    }
    res.field_before_mm = cfg.camera.field_width_mm;
    res.field_after_mm = field;
    cj["camera"]["field_width_mm"] = field;
    res.json = cj.dump(2) + "\n";
    res.config = ParseCaptureConfig(res.json, cfg.source + " (calibrated)");
    return res;
}

}  // namespace screenlit
