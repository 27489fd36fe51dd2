// SPDX-License-Identifier: MIT
// screenlit calibrate --config RIG.json --capture DIR -o RIG_calibrated.json [--sphere x,y,r] [--sphere-mm D]
#include <cstdio>
#include <filesystem>
#include <memory>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/calibrate.h"
#include "screenlit/error.h"
#include "screenlit/parse.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace fs = std::filesystem;

namespace {

struct CalibrateCmd {
    std::string config, capture, output;
    std::vector<std::string> spheres;
    bool exact = false, force = false;
    double sphere_mm = 0.0, max_residual = 0.5;
};

int RunCalibrate(const CalibrateCmd& a) {
    std::string manifest = a.capture;
    if (fs::is_directory(manifest))
        manifest = (fs::path(manifest) / "capture.json").string();
    if (!fs::exists(manifest))
        throw Error(manifest + ": no such file (the calibration shoot's capture.json, or its folder)");
    RefuseToOverwriteInput(a.output, {a.config, manifest});
    if (!a.force && fs::exists(a.output))
        throw Error(a.output + ": exists (use --force to replace it)");
    const CaptureConfig cfg = LoadCaptureConfig(a.config);
    CalibrateOptions opt;
    for (const std::string& s : a.spheres) {
        const Vec3 v = ParseVec3(s, "--sphere");
        opt.lights.spheres.push_back({v.x, v.y, v.z});
    }
    opt.lights.exact = a.exact;
    opt.lights.sphere_diameter_mm = a.sphere_mm;
    opt.max_rms_deg = a.max_residual;
    CalibrateResult r;
    {
        ProgressBar bar("calibrate");
        r = CalibrateRig(cfg, manifest, opt, [&](size_t d, size_t t) { bar.Update(d, t); });
    }
    std::printf("sphere: centre (%.2f, %.2f) radius %.2f px, rim residual %.2f px\n", r.sphere.circle.x, r.sphere.circle.y,
                r.sphere.circle.r, r.sphere.edge_rms_px);
    for (size_t k = 0; k < r.photos.size(); ++k)
        std::printf("  %-40s %6.2f deg -> %5.2f deg\n", fs::path(r.photos[k]).filename().string().c_str(),
                    r.residual_before_deg[k], r.residual_deg[k]);
    std::printf("residual: %.2f deg RMS as configured -> %.3f deg RMS (worst %.3f) calibrated, %d iterations\n",
                r.rms_before_deg, r.rms_deg, r.max_deg, r.iterations);
    for (size_t m = 0; m < r.monitors.size(); ++m) {
        const MonitorChange& c = r.monitors[m];
        std::printf("monitor %zu: centre (%.1f, %.1f, %.1f) -> (%.1f, %.1f, %.1f) mm (moved %.1f mm), normal turned %.2f deg, "
                    "up %.2f deg\n",
                    m, c.center_before.x, c.center_before.y, c.center_before.z, c.center_after.x, c.center_after.y,
                    c.center_after.z, c.center_moved_mm, c.normal_turned_deg, c.up_turned_deg);
    }
    std::printf("camera field width: %.2f -> %.2f mm (%s)\n", r.field_before_mm, r.field_after_mm,
                r.field_measured ? "from the sphere's diameter" : "as configured: --sphere-mm measures it");
    WriteTextFile(a.output, r.json);
    std::printf("wrote %s\n", a.output.c_str());
    return 0;
}

}  // namespace

RunFn SetupCalibrate(CLI::App& cmd) {
    auto a = std::make_shared<CalibrateCmd>();
    cmd.add_option("--config", a->config, "the rig's configuration as measured (JSON)")->required();
    cmd.add_option("--capture", a->capture,
                   "the calibration shoot: a folder with its capture.json (planned from this rig), a glossy sphere at "
                   "the object point")
        ->required();
    cmd.add_option("-o,--output", a->output, "the calibrated configuration to write")->required();
    cmd.add_option("--sphere", a->spheres, "the sphere's circle x,y,r in pixels (a hint; default: found)");
    cmd.add_flag("--sphere-exact", a->exact, "use --sphere as given");
    cmd.add_option("--sphere-mm", a->sphere_mm,
                   "the sphere's diameter: the camera's field width measured from it (else kept as configured)")
        ->check(CLI::Range(0.1, 10000.0));
    cmd.add_option("--max-residual", a->max_residual, "refuse a calibration whose RMS residual (deg) is above this")
        ->check(CLI::Range(0.01, 90.0))->capture_default_str();
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a] { return RunCalibrate(*a); };
}

}  // namespace screenlit::cli
