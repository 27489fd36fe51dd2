// SPDX-License-Identifier: MIT
#include "screenlit/capture_plan.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <cmath>

#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/light_set.h"
#include "screenlit/staged_output.h"

namespace screenlit {

Vec3 PatchLightVector(const Monitor& mon, const Quad& corners, Vec3 point, LightModel model) {
    const double radiance = mon.PatchRadiance() - mon.black_level;
    Vec3 S;
    if (model == LightModel::Clark)
        S = ClarkVectorIrradiance(corners, point, radiance, mon.profile_exponent);
    else if (mon.profile_exponent == 0.0)
        S = QuadVectorIrradiance(corners, point, radiance);
    else
        S = QuadratureVectorIrradiance(corners, point, radiance, mon.profile_exponent, 16);
    return S / kPi;
}

namespace {

std::string Num3(int i) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "%03d", i);
    return buf;
}

std::vector<std::string> PatternNames(const std::string& stem, size_t monitors) {
    if (monitors == 1)
        return {"patterns/" + stem + ".png"};
    std::vector<std::string> v;
    for (size_t m = 0; m < monitors; ++m)
        v.push_back("patterns/" + stem + "_m" + std::to_string(m) + ".png");
    return v;
}

nlohmann::json ToJson(Vec3 v) { return nlohmann::json::array({v.x, v.y, v.z}); }

}  // namespace

CapturePlan MakePlan(const CaptureConfig& cfg, const std::string& photo_extension) {
    CapturePlan plan;
    plan.config = cfg;
    const std::string ext = photo_extension.empty() ? cfg.photo_extension : photo_extension;
    std::vector<Vec3> vectors;
    for (size_t i = 0; i < cfg.patches.size(); ++i) {
        const PatchSpec& ps = cfg.patches[i];
        const Monitor& mon = cfg.monitors[ps.monitor];
        Shot shot;
        shot.index = int(i);
        shot.file = "images/" + Num3(int(i)) + "." + ext;
        shot.patterns = PatternNames(Num3(int(i)), cfg.monitors.size());
        shot.patch = ps;
        shot.corners_mm = mon.RectCorners(ps.rect);
        Vec3 s = PatchLightVector(mon, shot.corners_mm, Vec3(), cfg.light_model);
        if (!(Length(s) > 0.0) || !IsFinite(s))
            throw Error(cfg.source + ": patches[" + std::to_string(i) +
                        "]: the patch sends no light to the object (white level at or below black level?)");
        shot.direction = Normalize(s);
        if (shot.direction.z <= 1e-6)
            throw Error(cfg.source + ": patches[" + std::to_string(i) +
                        "]: light at or below the object's horizon");
        vectors.push_back(s);
        plan.shots.push_back(shot);
    }
    if (plan.shots.empty())
        throw Error(cfg.source + ": patches: no patches planned");
    double unit = cfg.irradiance_unit;
    if (unit <= 0.0)
        for (const Vec3& v : vectors)
            unit = std::max(unit, Length(v));
    plan.irradiance_unit = unit;
    for (size_t i = 0; i < plan.shots.size(); ++i)
        plan.shots[i].intensity = Length(vectors[i]) / unit;
    if (cfg.black_frame) {
        plan.black_file = "images/black." + ext;
        plan.black_patterns = PatternNames("black", cfg.monitors.size());
    }
    return plan;
}

std::string CaptureJson(const CapturePlan& plan, const std::string& dir) {
    using nlohmann::json;
    json j;
    j["format"] = "screenlit-capture";
    j["version"] = 1;
    j["config_file"] = plan.config.source;
    j["config"] = json::parse(plan.config.json);
    j["light_model"] = plan.config.light_model == LightModel::Clark ? "clark" : "exact";
    j["object_point_mm"] = ToJson(Vec3());
    j["irradiance_unit"] = plan.irradiance_unit;
    if (!plan.black_file.empty())
        j["black_frame"] = {{"file", plan.black_file}, {"patterns", plan.black_patterns}};
    else
        j["black_frame"] = nullptr;
    const CaptureConfig& cfg = plan.config;
    if (cfg.gray_card.present)
        j["gray_card"] = {{"roi_px", {cfg.gray_card.roi[0], cfg.gray_card.roi[1], cfg.gray_card.roi[2], cfg.gray_card.roi[3]}},
                          {"reflectance", cfg.gray_card.reflectance}};
    if (!cfg.color.input_colorspace.empty()) {
        // The config path relative to where capture.json goes, so the shoot folder and
        // its calibration can move together.
        std::string path = cfg.color.ocio_config;
        if (!path.empty() && !dir.empty()) {
            namespace fs = std::filesystem;
            std::error_code ec;
            fs::path rel = fs::relative(fs::path(path), fs::absolute(dir), ec);
            if (!ec && !rel.empty())
                path = rel.string();
        }
        j["color"] = {{"ocio_config", path}, {"input_colorspace", cfg.color.input_colorspace}};
    }
    json shots = json::array();
    for (const Shot& s : plan.shots) {
        json corners = json::array();
        for (const Vec3& c : s.corners_mm)
            corners.push_back(ToJson(c));
        shots.push_back({{"index", s.index},
                         {"file", s.file},
                         {"patterns", s.patterns},
                         {"patch",
                          {{"monitor", s.patch.monitor},
                           {"rect_px", {s.patch.rect.x, s.patch.rect.y, s.patch.rect.w, s.patch.rect.h}},
                           {"corners_mm", corners}}},
                         {"light",
                          {{"direction", ToJson(s.direction)},
                           {"intensity", s.intensity},
                           {"zenith_deg", ZenithDeg(s.direction)}}}});
        if (s.exposure != 1.0)
            shots.back()["exposure"] = s.exposure;
    }
    j["shots"] = shots;
    return j.dump(2) + "\n";
}

namespace {

void WritePattern(const std::string& path, const Monitor& mon, const PixelRect* rect) {
    std::vector<uint8_t> px(size_t(mon.width_px) * mon.height_px * 3, 0);
    if (rect) {
        const uint8_t v = uint8_t(std::lround(mon.white_level));
        for (int y = rect->y; y < rect->y + rect->h; ++y)
            std::fill(px.begin() + (size_t(y) * mon.width_px + rect->x) * 3,
                      px.begin() + (size_t(y) * mon.width_px + rect->x + rect->w) * 3, v);
    }
    WriteImageU8(path, mon.width_px, mon.height_px, 3, px);
}

}  // namespace

void WritePlanFiles(const CapturePlan& plan, const std::string& dir, bool patterns,
                    const ProgressFn& progress) {
    const size_t nmon = plan.config.monitors.size();
    if (patterns) {
        const std::string pdir = dir + "/patterns";
        std::error_code ec;
        std::filesystem::create_directories(pdir, ec);
        if (ec)
            throw Error(pdir + ": cannot create folder: " + ec.message());
        const size_t total = plan.shots.size() + (plan.black_file.empty() ? 0 : 1);
        size_t done = 0;
        for (const Shot& s : plan.shots) {
            for (size_t m = 0; m < nmon; ++m)
                WritePattern(dir + "/" + s.patterns[m], plan.config.monitors[m],
                             int(m) == s.patch.monitor ? &s.patch.rect : nullptr);
            if (progress)
                progress(++done, total);
        }
        for (size_t m = 0; m < plan.black_patterns.size(); ++m)
            WritePattern(dir + "/" + plan.black_patterns[m], plan.config.monitors[m], nullptr);
        if (progress && !plan.black_file.empty())
            progress(++done, total);
    }
    WriteTextFile(dir + "/capture.json", CaptureJson(plan, dir));
    LightSet set;
    for (const Shot& s : plan.shots)
        set.lights.push_back({s.file, s.direction, s.intensity * s.exposure});
    WriteTextFile(dir + "/lights.lp", LpText(set));
}

}  // namespace screenlit
