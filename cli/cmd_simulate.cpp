// SPDX-License-Identifier: MIT
// screenlit simulate --config CFG --scene S --material M --out DIR
// screenlit simulate --config CFG --scene S --material M --light x,y,z -o F.exr
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/error.h"
#include "screenlit/light_set.h"
#include "screenlit/simulator.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace {

struct SimulateArgs {
    std::string dome, config, scene = "relief", material = "glossy", out, output, light, lights, camera = "ideal",
        photo_format = "exr";
    double noise = 0.0, shot_noise = 0.0, black_level = 0.0, flare = 0.0, vignetting = 0.0, blur = 0.0, ambient = 0.0, specular = 0.35,
           shininess = 60.0, albedo_scale = 1.0;
    int jpeg_quality = 92;
    bool quantize = false, force = false;
    uint64_t seed = 1;
    // Which camera options were given (they override the --camera preset's).
    bool given_noise = false, given_shot = false, given_black = false, given_flare = false, given_vignetting = false, given_blur = false,
         given_format = false;
};

// The camera: the preset, then every option given on the command line.
SimulateOptions CameraOptions(SimulateArgs& a) {
    SimulateOptions o;
    if (a.camera == "dslr-jpeg") {
        o = DslrJpegCamera();
        if (!a.given_format)
            a.photo_format = "jpg";
    }
    if (a.given_noise || a.camera == "ideal") o.noise_sigma = a.noise;
    if (a.given_shot || a.camera == "ideal") o.shot_noise = a.shot_noise;
    if (a.given_black || a.camera == "ideal") o.black_level = a.black_level;
    if (a.given_flare || a.camera == "ideal") o.flare = a.flare;
    if (a.given_vignetting || a.camera == "ideal") o.vignetting = a.vignetting;
    if (a.given_blur || a.camera == "ideal") o.blur_px = a.blur;
    o.quantize8 = a.quantize;
    o.ambient = a.ambient;
    o.seed = a.seed;
    return o;
}

// A highlight-RTI rig (spheres on a table, lights nobody measured): the photos as a camera
// writes them and the truth (lights.lp at the table's origin, lights_truth.json with the
// positions and the spheres' circles in pixels).
int RunSimulateDome(const SimulateArgs& a) {
    if (a.out.empty())
        throw UsageError("simulate --dome: give --out DIR");
    DomeScene s = LoadDomeScene(a.dome);
    if (a.noise > 0.0)
        s.noise_sigma = a.noise;
    s.quantize8 = s.quantize8 || a.quantize || a.photo_format != "exr";
    RefuseToOverwriteInput(a.out, {a.dome});
    StagedDir dir(a.out, a.force);
    namespace fs = std::filesystem;
    fs::create_directories(fs::path(dir.Path()) / "images");
    const bool srgb8 = a.photo_format != "exr";
    nlohmann::json shots = nlohmann::json::array();
    std::string lp = std::to_string(s.lights.size()) + "\n";
    {
        ProgressBar bar("simulate");
        for (size_t i = 0; i < s.lights.size(); ++i) {
            char name[64];
            std::snprintf(name, sizeof name, "images/%03zu.%s", i, a.photo_format.c_str());
            const Image img = RenderDome(s, s.lights[i], i + 1);
            if (srgb8)
                WriteImageSrgb8(dir.Path() + "/" + name, img, a.jpeg_quality);
            else
                WriteImage(dir.Path() + "/" + name, img, PixelType::Float);
            const Vec3 d = DomeLightDirection(s.lights[i], Vec3());
            char line[256];
            std::snprintf(line, sizeof line, "%s %.9f %.9f %.9f\n", name, d.x, d.y, d.z);
            lp += line;
            nlohmann::json shot = {{"file", name}, {"direction", {d.x, d.y, d.z}}};
            if (s.lights[i].point)
                shot["position_mm"] = {s.lights[i].vec.x, s.lights[i].vec.y, s.lights[i].vec.z};
            shots.push_back(shot);
            bar.Update(i + 1, s.lights.size());
        }
    }
    // The spheres' silhouettes as the camera sees them (orthographic: exact circles).
    nlohmann::json balls = nlohmann::json::array();
    const DomeCamera& c = s.camera;
    for (const DomeBall& b : s.balls) {
        nlohmann::json jb = {{"center_mm", {b.x_mm, b.y_mm, b.radius_mm}}, {"radius_mm", b.radius_mm},
                             {"material", b.kind == BallKind::Chrome ? "chrome" : "black"}};
        if (!c.Perspective()) {
            const double mm = c.field_width_mm / c.width_px;
            jb["circle_px"] = {(b.x_mm + c.field_width_mm / 2) / mm, (c.field_width_mm * c.height_px / c.width_px / 2 - b.y_mm) / mm,
                               b.radius_mm / mm};
        }
        balls.push_back(jb);
    }
    WriteTextFile(dir.Path() + "/lights.lp", lp);
    nlohmann::json truth = {{"dome_file", a.dome},
                            {"camera", {{"resolution", {c.width_px, c.height_px}}, {"distance_mm", c.distance_mm},
                                        {"focal_mm", c.focal_mm}, {"sensor_mm", c.sensor_mm},
                                        {"table_width_mm", c.TableWidthMm()}}},
                            {"spheres", balls},
                            {"shots", shots}};
    WriteTextFile(dir.Path() + "/lights_truth.json", truth.dump(2) + "\n");
    dir.Commit();
    std::printf("simulated %zu photos of %zu sphere(s) (%dx%d px, %s camera)\n", s.lights.size(), s.balls.size(),
                c.width_px, c.height_px, c.Perspective() ? "pinhole" : "orthographic");
    std::printf("wrote %s/{images/, lights.lp, lights_truth.json}\n", a.out.c_str());
    return 0;
}

// The truth a capture folder carries: normals, albedo, height, and what made it.
void WriteTruth(const SimulateArgs& a, const CaptureConfig& cfg, const Simulator& sim, const SimulateOptions& opt,
                double irradiance_unit, const std::string& dir) {
    WriteImage(dir + "/truth/normal.exr", sim.NormalMap(), PixelType::Float);
    WriteImage(dir + "/truth/albedo.exr", sim.AlbedoMap(), PixelType::Float);
    WriteImage(dir + "/truth/height.exr", sim.HeightMap(), PixelType::Float, true, {"Z"},
               {{"screenlit:heightUnits", "mm"},
                {"screenlit:pixelSizeMm", std::to_string(cfg.camera.field_width_mm / cfg.camera.width_px)}});
    nlohmann::json truth = {{"config_file", a.config},
                            {"scene", a.scene},
                            {"material", a.material},
                            {"specular", a.specular},
                            {"albedo_scale", a.albedo_scale},
                            {"shininess", a.shininess},
                            {"camera", a.camera},
                            {"noise", opt.noise_sigma},
                            {"shot_noise", opt.shot_noise},
                            {"black_level", opt.black_level},
                            {"flare", opt.flare},
                            {"vignetting", opt.vignetting},
                            {"blur_px", opt.blur_px},
                            {"quantize8", opt.quantize8},
                            {"ambient", opt.ambient},
                            {"seed", opt.seed},
                            {"irradiance_unit", irradiance_unit},
                            {"photo_format", a.photo_format == "png"   ? "png (8-bit sRGB)"
                                             : a.photo_format == "jpg" ? "jpg (8-bit sRGB JPEG, quality " +
                                                                             std::to_string(a.jpeg_quality) + ")"
                                                                       : "exr (linear float)"},
                            {"relight_command",
                             "screenlit simulate --config " + a.config + " --scene " + a.scene + " --material " +
                                 a.material + " --specular " + std::to_string(a.specular) + " --shininess " +
                                 std::to_string(a.shininess) + " --light X,Y,Z -o truth.exr"}};
    if (!a.lights.empty())
        truth["lights_file"] = a.lights;
    WriteTextFile(dir + "/truth/scene.json", truth.dump(2) + "\n");
}

int RunSimulate(SimulateArgs& a) {
    if (!a.dome.empty())
        return RunSimulateDome(a);
    if (a.config.empty())
        throw UsageError("simulate: give --config CFG (a monitor capture) or --dome SPEC (a highlight-RTI rig)");
    if (a.out.empty() == a.output.empty())
        throw UsageError("simulate: give either --out DIR (a whole capture) or --light x,y,z -o FILE");
    if (!a.output.empty() && a.light.empty())
        throw UsageError("simulate: -o FILE renders a distant-light truth image and needs --light x,y,z");
    if (!a.output.empty() && (a.given_noise || a.given_shot || a.given_black || a.given_flare || a.given_vignetting || a.given_blur || a.quantize ||
                              a.camera != "ideal"))
        throw UsageError("simulate: --light x,y,z -o FILE renders the noise-free truth; the camera's options (--noise, "
                    "--quantize, --camera, ...) apply to captures: --out DIR, or --lights L.lp --out DIR");
    if (!a.lights.empty() && a.out.empty())
        throw UsageError("simulate: --lights L.lp renders a capture: give --out DIR");
    CaptureConfig cfg = LoadCaptureConfig(a.config);
    const SceneKind scene = ParseSceneKind(a.scene);
    Material mat;
    mat.kind = ParseMaterialKind(a.material);
    mat.specular = a.specular;
    mat.shininess = a.shininess;
    mat.albedo_scale = a.albedo_scale;
    const SimulateOptions opt = CameraOptions(a);
    const std::string ext = a.photo_format;
    CapturePlan plan = MakePlan(cfg, ext);
    // A photo as the camera writes it: linear float EXR, or 8-bit sRGB-encoded PNG or JPEG.
    auto write_photo = [&a](const std::string& path, const Image& img) {
        if (a.photo_format == "exr")
            WriteImage(path, img, PixelType::Float);
        else
            WriteImageSrgb8(path, img, a.jpeg_quality);
    };
    if (!a.output.empty()) {
        const Vec3 l = ParseLightDirection(a.light, "--light");
        RefuseToOverwriteInput(a.output, {a.config});
        Simulator sim(plan, scene, mat, opt);
        WriteImage(a.output, sim.RenderDistant(l), PixelType::Float, a.force);
        std::printf("wrote %s (%s %s under light %.4f,%.4f,%.4f)\n", a.output.c_str(), a.material.c_str(),
                    a.scene.c_str(), Normalize(l).x, Normalize(l).y, Normalize(l).z);
        return 0;
    }
    RefuseToOverwriteInput(a.out, a.lights.empty() ? std::vector<std::string>{a.config}
                                                   : std::vector<std::string>{a.config, a.lights});
    namespace fs = std::filesystem;
    if (!a.lights.empty()) {
        // A capture under distant lights (a dome, a photometric-stereo rig): one photo per light
        // of the .lp, as the camera records it, and the .lp naming them.
        LightSet set = ReadLightSet(a.lights);
        StagedDir dir(a.out, a.force);
        fs::create_directories(fs::path(dir.Path()) / "images");
        fs::create_directories(fs::path(dir.Path()) / "truth");
        Simulator sim(plan, scene, mat, opt);
        {
            ProgressBar bar("simulate");
            for (size_t i = 0; i < set.lights.size(); ++i) {
                char name[64];
                std::snprintf(name, sizeof name, "images/%03zu.%s", i, ext.c_str());
                LightSample& l = set.lights[i];
                write_photo(dir.Path() + "/" + name, sim.RenderDistantPhoto(l.direction, l.intensity, i + 1));
                l.file = name;
                bar.Update(i + 1, set.lights.size());
            }
        }
        WriteTextFile(dir.Path() + "/lights.lp", LpText(set));
        // The lights with their intensities (a calibrated rig's): what the fit should read.
        nlohmann::json shots = nlohmann::json::array();
        for (const LightSample& l : set.lights)
            shots.push_back({{"file", l.file},
                             {"light", {{"direction", {l.direction.x, l.direction.y, l.direction.z}},
                                        {"intensity", l.intensity}}}});
        WriteTextFile(dir.Path() + "/capture.json", nlohmann::json{{"shots", shots}}.dump(1) + "\n");
        WriteTruth(a, cfg, sim, opt, plan.irradiance_unit, dir.Path());
        dir.Commit();
        std::printf("simulated %zu photos of a %s %s under the distant lights of %s (%dx%d px)\n", set.lights.size(),
                    a.material.c_str(), a.scene.c_str(), a.lights.c_str(), cfg.camera.width_px, cfg.camera.height_px);
        std::printf("wrote %s/{images/, capture.json, lights.lp, truth/}\n", a.out.c_str());
        return 0;
    }
    StagedDir dir(a.out, a.force);
    fs::create_directories(fs::path(dir.Path()) / "images");
    fs::create_directories(fs::path(dir.Path()) / "truth");
    Simulator sim(plan, scene, mat, opt);
    {
        ProgressBar bar("simulate");
        const size_t total = plan.shots.size() + (plan.black_file.empty() ? 0 : 1);
        for (size_t i = 0; i < plan.shots.size(); ++i) {
            write_photo(dir.Path() + "/" + plan.shots[i].file, sim.RenderShot(i));
            bar.Update(i + 1, total);
        }
        if (!plan.black_file.empty()) {
            write_photo(dir.Path() + "/" + plan.black_file, sim.RenderBlack());
            bar.Update(total, total);
        }
    }
    WritePlanFiles(plan, dir.Path(), false);
    WriteTruth(a, cfg, sim, opt, plan.irradiance_unit, dir.Path());
    dir.Commit();
    std::printf("simulated %zu shots of a %s %s (%dx%d px)\n", plan.shots.size(), a.material.c_str(),
                a.scene.c_str(), cfg.camera.width_px, cfg.camera.height_px);
    std::printf("wrote %s/{images/, capture.json, lights.lp, truth/}\n", a.out.c_str());
    return 0;
}

}  // namespace

RunFn SetupSimulate(CLI::App& cmd) {
    auto a = std::make_shared<SimulateArgs>();
    cmd.add_option("--config", a->config, "capture configuration (JSON)");
    cmd.add_option("--dome", a->dome,
                   "instead: a highlight-RTI rig (JSON: camera, glossy black or chrome spheres, lights; docs/simulator.md)");
    cmd.add_option("--scene", a->scene, "scene: sphere | relief | stone (a rough carved slab with cast shadows) | step (a "
                                        "slab split by a crack, one side lifted by up to 2.5 mm) | ball (a ball on dark "
                                        "cloth) | fossil (a rough rock on dark cloth) | coin (a worn bimetallic coin with scratches on dark cloth; "
                                        "glossy: its two metals' own coloured lobes, not --specular/--shininess)")->capture_default_str();
    cmd.add_option("--material", a->material, "material: matte | glossy")->capture_default_str();
    cmd.add_option("--out", a->out, "write a whole capture into this folder");
    cmd.add_option("--light", a->light, "with -o: render the truth under a distant light x,y,z (z >= 0)")
        ->check(LightDirectionCheck());
    cmd.add_option("-o,--output", a->output, "with --light: the truth image to write (EXR)");
    cmd.add_option("--lights", a->lights,
                   "with --out: a capture under the distant lights of this .lp or capture.json (a dome, a "
                   "photometric-stereo rig; the JSON's intensities too) instead of the config's monitor patches");
    cmd.add_option("--camera", a->camera,
                   "ideal (no noise, no offset) | dslr-jpeg (a DSLR's JPEGs: read and shot noise, a black level, "
                   "flare, vignetting, quality-92 JPEG; the options below override its values)")
        ->check(CLI::IsMember({"ideal", "dslr-jpeg"}))->capture_default_str();
    cmd.add_option("--noise", a->noise, "read noise: Gaussian sigma, linear units (1 = white)")
        ->check(CLI::Range(0.0, 1.0))->capture_default_str()->each([a](const std::string&) { a->given_noise = true; });
    cmd.add_option("--shot-noise", a->shot_noise, "photon noise: variance per unit of signal")
        ->check(CLI::Range(0.0, 1.0))->capture_default_str()->each([a](const std::string&) { a->given_shot = true; });
    cmd.add_option("--black-level", a->black_level, "an offset added to every photo (a camera's black level, flare), linear")
        ->check(CLI::Range(0.0, 0.5))->capture_default_str()->each([a](const std::string&) { a->given_black = true; });
    cmd.add_option("--flare", a->flare, "veiling glare: this fraction of each photo's mean added to it")
        ->check(CLI::Range(0.0, 0.5))->capture_default_str()->each([a](const std::string&) { a->given_flare = true; });
    cmd.add_option("--vignetting", a->vignetting, "the lens's fall-off: gain 1 - v*r^2, r = 1 at the corners")
        ->check(CLI::Range(0.0, 0.9))->capture_default_str()->each([a](const std::string&) { a->given_vignetting = true; });
    cmd.add_option("--blur", a->blur, "the lens, demosaicing and noise reduction: a Gaussian blur of this sigma in pixels, after the noise")
        ->check(CLI::Range(0.0, 8.0))->capture_default_str()->each([a](const std::string&) { a->given_blur = true; });
    cmd.add_flag("--quantize", a->quantize, "quantise the linear values to 8 bits");
    cmd.add_option("--photo-format", a->photo_format,
                   "exr (linear float), png or jpg (8-bit sRGB-encoded, as a camera writes)")
        ->check(CLI::IsMember({"exr", "png", "jpg"}))->capture_default_str()
        ->each([a](const std::string&) { a->given_format = true; });
    cmd.add_option("--jpeg-quality", a->jpeg_quality, "jpg: the JPEG quality")->check(CLI::Range(1, 100))
        ->capture_default_str();
    cmd.add_option("--ambient", a->ambient, "ambient light, in units of the capture's intensity")
        ->check(CLI::Range(0.0, 10.0))->capture_default_str();
    cmd.add_option("--specular", a->specular, "glossy: specular weight ks")->check(CLI::Range(0.0, 1.0))
        ->capture_default_str();
    cmd.add_option("--shininess", a->shininess, "glossy: Blinn-Phong exponent")
        ->check(CLI::Range(1.0, 10000.0))->capture_default_str();
    cmd.add_option("--albedo-scale", a->albedo_scale,
                   "the object's albedo times this (e.g. --scene sphere --albedo-scale 0.04 --specular 1: a glossy "
                   "black calibration sphere)")
        ->check(CLI::Range(0.0, 1.0))->capture_default_str();
    cmd.add_option("--seed", a->seed, "noise seed")->capture_default_str();
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a] { return RunSimulate(*a); };
}

}  // namespace screenlit::cli
