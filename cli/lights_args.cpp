// SPDX-License-Identifier: MIT
#include "lights_args.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/error.h"
#include "screenlit/light_set.h"
#include "screenlit/parse.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace fs = std::filesystem;

void AddLightsOptions(CLI::App& cmd, LightsArgs& a, const std::string& sphere_option) {
    cmd.add_option(sphere_option, a.spheres,
                   "auto (find the spheres), or a sphere's circle x,y,r in pixels (a hint, refined); repeat for each")
        ->expected(0, -1);
    cmd.add_flag("--sphere-exact", a.exact, "use the " + sphere_option + " circles as given, without refining them");
    cmd.add_option("--camera", a.camera,
                   "auto (EXIF if it says, else orthographic) | ortho | exif | focal_mm=F,sensor_mm=W (a pinhole)")
        ->capture_default_str();
    cmd.add_option("--sphere-mm", a.sphere_mm,
                   "the spheres' diameter (mm): with two spheres, the lights' positions are triangulated")
        ->check(CLI::Range(0.1, 10000.0));
    cmd.add_option("--intensity-roi", a.intensity_roi,
                   "x,y,w,h (pixels) of a flat matte region (or the gray card): relative light intensities from it");
    cmd.add_flag("--drop-bad", a.drop_bad, "leave out the photos without a clean highlight (each said) instead of failing");
    cmd.add_option("--exclude", a.exclude,
                   "N (a photo, 1-based, in the order given) or N:S (sphere S's detection in it only, the other "
                   "spheres' kept): a bad detection to leave out; repeat for each");
    cmd.add_option("--report", a.report,
                   "FILE.tsv: per photo and sphere the highlight found (x, y) or why not, and the spheres' "
                   "disagreement");
}

namespace {

std::string Rel(const std::string& file, const std::string& dir) {
    std::error_code ec;
    const fs::path abs = fs::absolute(file, ec), base = fs::absolute(dir.empty() ? "." : dir, ec);
    const fs::path r = abs.lexically_normal().lexically_relative(base.lexically_normal());
    return r.empty() || r.string().rfind("..", 0) == 0 ? abs.lexically_normal().string() : r.string();
}

SphereLightsOptions MakeOptions(const LightsArgs& a, const std::vector<std::string>& photos, std::string& camera) {
    SphereLightsOptions o;
    for (const std::string& s : a.spheres) {
        if (s == "auto")
            continue;
        const Vec3 v = ParseVec3(s, "--sphere");
        o.spheres.push_back({v.x, v.y, v.z});
    }
    if (a.exact && o.spheres.empty())
        throw UsageError("--sphere-exact: give the circles with --sphere x,y,r");
    o.exact = a.exact;
    o.sphere_diameter_mm = a.sphere_mm;
    camera = "orthographic";
    if (a.camera.rfind("focal_mm=", 0) == 0) {
        const size_t comma = a.camera.find(",sensor_mm=");
        if (comma == std::string::npos)
            throw UsageError("--camera " + a.camera + ": expected focal_mm=F,sensor_mm=W");
        o.focal_mm = ParseNumber(a.camera.substr(9, comma - 9), "--camera focal_mm");
        o.sensor_mm = ParseNumber(a.camera.substr(comma + 11), "--camera sensor_mm");
        if (!(o.focal_mm > 0.5 && o.focal_mm < 5000 && o.sensor_mm > 1 && o.sensor_mm < 100))
            throw UsageError("--camera " + a.camera + ": focal length 0.5-5000 mm and sensor width 1-100 mm expected");
    } else if (a.camera == "auto" || a.camera == "exif") {
        if (ExifCamera(photos.at(0), o.focal_mm, o.sensor_mm)) {
            char b[160];
            std::snprintf(b, sizeof b, "pinhole f=%.1f mm, sensor %.1f mm (from %s's EXIF)", o.focal_mm, o.sensor_mm,
                          fs::path(photos[0]).filename().string().c_str());
            return camera = b, o;
        }
        if (a.camera == "exif")
            throw Error(photos[0] + ": its EXIF gives no focal length and sensor size; give --camera focal_mm=F,sensor_mm=W");
    } else if (a.camera != "ortho") {
        throw UsageError("--camera " + a.camera + ": expected auto, ortho, exif or focal_mm=F,sensor_mm=W");
    }
    if (o.focal_mm > 0.0) {
        char b[128];
        std::snprintf(b, sizeof b, "pinhole f=%.1f mm, sensor %.1f mm", o.focal_mm, o.sensor_mm);
        camera = b;
    }
    for (const std::string& e : a.exclude) {
        unsigned long photo = 0, sphere = 0;
        char tail = 0;
        const int got = std::sscanf(e.c_str(), "%lu:%lu%c", &photo, &sphere, &tail);
        if (!((got == 1 || got == 2) && photo >= 1 && photo <= photos.size() && (got == 1 || (sphere >= 1 && sphere <= 16))) ||
            e.find_first_not_of("0123456789:") != std::string::npos)
            throw UsageError("--exclude " + e + ": expected N or N:S, N a photo 1.." + std::to_string(photos.size()) +
                             ", S a sphere (1-based)");
        o.exclude.push_back({size_t(photo - 1), got == 2 ? int(sphere - 1) : -1});
    }
    if (!a.intensity_roi.empty()) {
        int v[4];
        char tail;
        if (std::sscanf(a.intensity_roi.c_str(), "%d,%d,%d,%d%c", &v[0], &v[1], &v[2], &v[3], &tail) != 4 || v[2] < 1 ||
            v[3] < 1)
            throw UsageError("--intensity-roi " + a.intensity_roi + ": expected x,y,w,h in pixels");
        std::copy(v, v + 4, o.intensity_roi);
    }
    return o;
}

}  // namespace

static void WriteLightsReport(const SphereLightsResult& r, const std::vector<std::string>& photos, const std::string& path) {
    std::string t = "photo\tfile";
    for (size_t s = 0; s < r.spheres.size(); ++s)
        t += "\tsphere" + std::to_string(s + 1);
    t += "\tdisagree_deg\tdirection\n";
    for (size_t i = 0; i < photos.size(); ++i) {
        char b[160];
        t += std::to_string(i + 1) + "\t" + fs::path(photos[i]).filename().string();
        for (const PhotoHighlight& h : r.highlights[i]) {
            if (h.ok)
                std::snprintf(b, sizeof b, "\t%.1f,%.1f%s", h.x, h.y, h.clipped ? " clipped" : "");
            else
                std::snprintf(b, sizeof b, "\t%s", h.problem.c_str());
            t += b;
        }
        if (std::isnan(r.disagreement_deg[i]))
            t += "\t";
        else {
            std::snprintf(b, sizeof b, "\t%.2f", r.disagreement_deg[i]);
            t += b;
        }
        const Vec3 d = r.directions[i];
        if (r.problems[i].empty())
            std::snprintf(b, sizeof b, "\t%.4f %.4f %.4f\n", d.x, d.y, d.z);
        else
            std::snprintf(b, sizeof b, "\tnone\n");
        t += b;
    }
    WriteTextFile(path, t);
}

LightsResult EstimateAndWriteLights(const std::vector<std::string>& photos, const LightsArgs& a,
                                    const std::string& output, const std::string& debug_dir,
                                    const std::vector<std::string>& inputs, bool force) {
    const bool json_out = fs::path(output).extension() == ".json";
    // Both files this may write, checked before any work.
    std::vector<std::string> targets{output};
    if (!json_out)
        targets.push_back(fs::path(output).replace_extension(".json").string());
    if (!a.report.empty())
        targets.insert(targets.begin(), a.report);
    for (const std::string& t : targets) {
        RefuseToOverwriteInput(t, photos);
        RefuseToOverwriteInput(t, inputs);
    }
    if (!force && fs::exists(output))
        throw Error(output + ": exists (use --force to replace it)");
    LightsResult out;
    const SphereLightsOptions opt = MakeOptions(a, photos, out.camera);
    {
        ProgressBar bar("lights");
        out.est = EstimateLights(photos, opt, [&](size_t d, size_t t) { bar.Update(d, t); });
    }
    const SphereLightsResult& r = out.est;
    std::vector<std::string> bad, excluded;
    for (size_t i = 0; i < photos.size(); ++i) {
        bool all_excluded = !r.problems[i].empty();
        for (const PhotoHighlight& h : r.highlights[i])
            all_excluded = all_excluded && h.problem == "excluded (--exclude)";
        if (r.problems[i].empty())
            out.kept.push_back(i);
        else
            (all_excluded ? excluded : bad).push_back(photos[i] + ": " + r.problems[i]);
    }
    for (const std::string& x : excluded)
        std::fprintf(stderr, "screenlit: left out %s\n", x.c_str());
    if (!a.report.empty())
        WriteLightsReport(r, photos, a.report);
    if (!debug_dir.empty())
        WriteLightsDebug(r, photos, opt, debug_dir);
    if (!bad.empty() && !a.drop_bad) {
        std::string msg = bad[0];
        for (size_t k = 1; k < std::min<size_t>(bad.size(), 5); ++k)
            msg += "; " + bad[k];
        if (bad.size() > 5)
            msg += "; and " + std::to_string(bad.size() - 5) + " more";
        throw Error(msg + " (" + std::to_string(bad.size()) + " of " + std::to_string(photos.size()) +
                    " photos without a light; --drop-bad leaves them out" + (debug_dir.empty() ? ", --debug DIR shows them)" : ")"));
    }
    for (const std::string& b : bad)
        std::fprintf(stderr, "screenlit: left out %s\n", b.c_str());
    if (out.kept.size() < 3)
        throw Error(photos[0] + ": only " + std::to_string(out.kept.size()) + " photos with a light; a fit needs at least 3");

    const bool roi = !a.intensity_roi.empty();
    const std::string dir = fs::path(output).parent_path().string();
    if (json_out || r.has_positions || roi) {
        nlohmann::json shots = nlohmann::json::array();
        for (size_t i : out.kept) {
            const Vec3 d = r.directions[i];
            nlohmann::json light = {{"direction", {d.x, d.y, d.z}}, {"intensity", r.intensities[i]}};
            if (r.has_positions)
                light["position_mm"] = {r.positions_mm[i].x, r.positions_mm[i].y, r.positions_mm[i].z};
            nlohmann::json shot = {{"file", Rel(photos[i], dir)}, {"light", light}};
            if (!std::isnan(r.disagreement_deg[i]))
                shot["spheres_disagree_deg"] = r.disagreement_deg[i];
            shots.push_back(shot);
        }
        nlohmann::json spheres = nlohmann::json::array();
        for (const SphereFit& s : r.spheres) {
            nlohmann::json js = {{"circle_px", {s.circle.x, s.circle.y, s.circle.r}}, {"edge_rms_px", s.edge_rms_px}};
            if (a.sphere_mm > 0)
                js["center_mm"] = {s.center_mm.x, s.center_mm.y, s.center_mm.z};
            spheres.push_back(js);
        }
        nlohmann::json j = {{"lights_from", "spheres"}, {"camera_model", out.camera}, {"spheres", spheres}, {"shots", shots}};
        if (r.has_positions) {
            // The object frame of the light field: the camera over the origin (docs/lights.md).
            j["camera"] = {{"resolution", {r.width, r.height}},
                           {"field_width_mm", r.field_width_mm},
                           {"position_mm", {0.0, 0.0, r.camera_distance_mm > 0 ? r.camera_distance_mm : 1000.0}}};
        }
        const std::string path = targets.back();
        if (!force && !json_out && fs::exists(path))
            throw Error(path + ": exists (use --force to replace it); nothing written");
        WriteTextFile(path, j.dump(2) + "\n");
        out.manifest = path;
    }
    if (!json_out) {  // after the manifest, so that a refused manifest leaves no .lp either
        LightSet set;
        for (size_t i : out.kept)
            set.lights.push_back({Rel(photos[i], dir), r.directions[i], 1.0});
        WriteTextFile(output, LpText(set));
        out.lp = output;
    }
    return out;
}

void PrintLightsSummary(const LightsResult& r, const std::vector<std::string>& photos) {
    const SphereLightsResult& e = r.est;
    std::printf("camera: %s\n", r.camera.c_str());
    for (size_t s = 0; s < e.spheres.size(); ++s) {
        const SphereFit& f = e.spheres[s];
        size_t ok = 0, clipped = 0;
        for (size_t i = 0; i < photos.size(); ++i) {
            ok += e.highlights[i][s].ok;
            clipped += e.highlights[i][s].ok && e.highlights[i][s].clipped;
        }
        std::printf("sphere %zu: centre (%.2f, %.2f) radius %.2f px, rim residual %.2f px; highlight in %zu of %zu photos "
                    "(%zu clipped)\n",
                    s + 1, f.circle.x, f.circle.y, f.circle.r, f.edge_rms_px, ok, photos.size(), clipped);
    }
    std::vector<double> dis;
    for (size_t i : r.kept)
        if (!std::isnan(e.disagreement_deg[i]))
            dis.push_back(e.disagreement_deg[i]);
    if (!dis.empty()) {
        std::sort(dis.begin(), dis.end());
        std::printf("spheres disagree by %.2f deg (median), %.2f deg (worst) per photo\n", dis[dis.size() / 2], dis.back());
    }
    if (e.has_positions) {
        std::printf("light positions triangulated: camera %.0f mm above the table, %.0f mm of table across the image\n",
                    e.camera_distance_mm, e.field_width_mm);
        if (!e.positions_note.empty())
            std::printf("  %s\n", e.positions_note.c_str());
    } else if (!e.positions_note.empty())
        std::printf("no light positions: %s\n", e.positions_note.c_str());
    std::printf("wrote %s%s%s (%zu lights)\n", r.lp.c_str(), r.lp.empty() || r.manifest.empty() ? "" : " and ",
                r.manifest.c_str(), r.kept.size());
}

}  // namespace screenlit::cli
