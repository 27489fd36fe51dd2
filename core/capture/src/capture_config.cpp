// SPDX-License-Identifier: MIT
#include "screenlit/capture_config.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <sstream>

#include "json_reader.h"

namespace screenlit {

namespace {

Monitor ParseMonitor(const JsonReader& m) {
    m.CheckKeys({"size_mm", "resolution_px", "center_mm", "normal", "up", "white_level",
                  "display_gamma", "black_level", "profile_exponent", "white_rgb", "name"});
    Monitor mon;
    auto size = m.At("size_mm").Numbers<2>(1.0, 10000.0);
    mon.width_mm = size[0];
    mon.height_mm = size[1];
    auto res = m.At("resolution_px").Numbers<2>(1, 32768);
    mon.width_px = int(res[0]);
    mon.height_px = int(res[1]);
    if (res[0] != mon.width_px || res[1] != mon.height_px)
        m.At("resolution_px").Fail("expected whole pixel counts");
    mon.center_mm = m.At("center_mm").Vector3();
    if (mon.center_mm.z <= 0.0)
        m.At("center_mm").Fail("monitor is behind the object (z <= 0); it must be on the camera side");
    if (m.Has("normal")) {
        Vec3 n = m.At("normal").Vector3();
        if (Length(n) < 1e-9)
            m.At("normal").Fail("zero vector");
        mon.normal = Normalize(n);
    } else {
        mon.normal = Normalize(-mon.center_mm);  // face the object point
    }
    if (Dot(mon.normal, -mon.center_mm) <= 0.0)
        m.At("normal").Fail("the screen faces away from the object");
    Vec3 up = m.Has("up") ? m.At("up").Vector3() : Vec3(0, 1, 0);
    up = up - mon.normal * Dot(up, mon.normal);
    if (Length(up) < 1e-6)
        (m.Has("up") ? m.At("up") : m).Fail("'up' is parallel to the screen normal; give an explicit 'up'");
    mon.up = Normalize(up);
    mon.white_level = m.Number("white_level", 255.0, 1.0, 255.0);
    mon.display_gamma = m.Number("display_gamma", 2.2, 0.5, 5.0);
    mon.black_level = m.Number("black_level", 0.0, 0.0, 0.5);
    mon.profile_exponent = m.Number("profile_exponent", 0.0, 0.0, 20.0);
    if (m.Has("white_rgb")) {
        auto rgb = m.At("white_rgb").Numbers<3>(0.01, 4.0);
        std::copy(rgb.begin(), rgb.end(), mon.white_rgb);
    }
    for (const Vec3& c : mon.ScreenCorners())
        if (c.z <= 0.0)
            m.At("center_mm").Fail("part of the screen lies behind the object plane (z <= 0)");
    return mon;
}

PixelRect ParseRect(const JsonReader& r, const Monitor& mon) {
    auto a = r.Numbers<4>(-1e6, 1e6);
    PixelRect rect{int(a[0]), int(a[1]), int(a[2]), int(a[3])};
    if (rect.w <= 0 || rect.h <= 0)
        r.Fail("zero-size patch (width and height must be > 0)");
    if (rect.x < 0 || rect.y < 0 || rect.x + rect.w > mon.width_px || rect.y + rect.h > mon.height_px)
        r.Fail("patch lies off-screen (monitor is " + std::to_string(mon.width_px) + "x" +
               std::to_string(mon.height_px) + " px)");
    return rect;
}

void ParsePatches(const JsonReader& p, CaptureConfig& cfg) {
    p.CheckKeys({"grid", "list"});
    if (p.Has("grid") == p.Has("list"))
        p.Fail("give exactly one of 'grid' or 'list'");
    if (p.Has("list")) {
        JsonReader list = p.At("list");
        if (list.Size() == 0)
            list.Fail("empty patch list");
        for (size_t i = 0; i < list.Size(); ++i) {
            JsonReader e = list.At(i);
            e.CheckKeys({"monitor", "rect_px"});
            PatchSpec ps;
            ps.monitor = e.Int("monitor", 0, 0, int(cfg.monitors.size()) - 1);
            ps.rect = ParseRect(e.At("rect_px"), cfg.monitors[ps.monitor]);
            cfg.patches.push_back(ps);
        }
        return;
    }
    JsonReader g = p.At("grid");
    g.CheckKeys({"rows", "cols", "fill", "size_px", "monitors"});
    const int rows = g.At("rows").Int(1, 64), cols = g.At("cols").Int(1, 64);
    const double fill = g.Number("fill", 1.0, 1e-3, 1.0);
    std::vector<int> mons;
    if (g.Has("monitors")) {
        JsonReader ml = g.At("monitors");
        for (size_t i = 0; i < ml.Size(); ++i)
            mons.push_back(ml.At(i).Int(0, int(cfg.monitors.size()) - 1));
    } else {
        for (size_t i = 0; i < cfg.monitors.size(); ++i)
            mons.push_back(int(i));
    }
    for (int mi : mons) {
        const Monitor& mon = cfg.monitors[mi];
        const double cw = double(mon.width_px) / cols, ch = double(mon.height_px) / rows;
        int pw = int(cw * fill), ph = int(ch * fill);
        if (g.Has("size_px")) {
            auto s = g.At("size_px").Numbers<2>(-1e6, 1e6);
            pw = int(s[0]);
            ph = int(s[1]);
            if (pw <= 0 || ph <= 0)
                g.At("size_px").Fail("zero-size patch (width and height must be > 0)");
            if (pw > cw + 1e-9 || ph > ch + 1e-9)
                g.At("size_px").Fail("patch larger than its grid cell; patches would overlap or leave the screen");
        }
        if (pw <= 0 || ph <= 0)
            g.Fail("grid too fine for the monitor: zero-size patches");
        for (int r = 0; r < rows; ++r)
            for (int c = 0; c < cols; ++c) {
                PatchSpec ps;
                ps.monitor = mi;
                // Centre each patch in its cell.
                ps.rect.x = int(std::lround((c + 0.5) * cw - pw / 2.0));
                ps.rect.y = int(std::lround((r + 0.5) * ch - ph / 2.0));
                ps.rect.w = pw;
                ps.rect.h = ph;
                ps.rect.x = std::clamp(ps.rect.x, 0, mon.width_px - pw);
                ps.rect.y = std::clamp(ps.rect.y, 0, mon.height_px - ph);
                cfg.patches.push_back(ps);
            }
    }
}

}  // namespace

CaptureConfig ParseCaptureConfig(const std::string& json_text, const std::string& source) {
    nlohmann::json j = JsonReader::ParseText(json_text, source);
    JsonReader r(j, source);
    r.CheckKeys({"name", "monitors", "camera", "patches", "black_frame", "light_model",
                  "photo_extension", "irradiance_unit", "gray_card", "color", "comment"});
    CaptureConfig cfg;
    cfg.source = source;
    cfg.json = j.dump();
    cfg.name = r.String("name", "");
    JsonReader mons = r.At("monitors");
    if (mons.Size() < 1 || mons.Size() > 8)
        mons.Fail("expected 1 to 8 monitors");
    for (size_t i = 0; i < mons.Size(); ++i)
        cfg.monitors.push_back(ParseMonitor(mons.At(i)));
    if (r.Has("camera")) {
        JsonReader c = r.At("camera");
        c.CheckKeys({"position_mm", "resolution_px", "field_width_mm"});
        if (c.Has("position_mm")) {
            cfg.camera.position_mm = c.At("position_mm").Vector3();
            if (cfg.camera.position_mm.z <= 0.0)
                c.At("position_mm").Fail("camera is behind the object (z <= 0)");
        }
        if (c.Has("resolution_px")) {
            auto res = c.At("resolution_px").Numbers<2>(8, 16384);
            cfg.camera.width_px = int(res[0]);
            cfg.camera.height_px = int(res[1]);
        }
        cfg.camera.field_width_mm = c.Number("field_width_mm", cfg.camera.field_width_mm, 0.1, 10000.0);
    }
    ParsePatches(r.At("patches"), cfg);
    cfg.black_frame = r.Bool("black_frame", true);
    const std::string lm = r.String("light_model", "exact");
    if (lm == "exact")
        cfg.light_model = LightModel::Exact;
    else if (lm == "clark")
        cfg.light_model = LightModel::Clark;
    else
        r.At("light_model").Fail("unknown light model '" + lm + "' (exact or clark)");
    cfg.photo_extension = r.String("photo_extension", "jpg");
    if (cfg.photo_extension.empty() || cfg.photo_extension.size() > 8 ||
        !std::all_of(cfg.photo_extension.begin(), cfg.photo_extension.end(),
                     [](char ch) { return std::isalnum((unsigned char)ch); }))
        r.At("photo_extension").Fail("expected 1-8 letters or digits, e.g. \"jpg\"");
    cfg.irradiance_unit = r.Number("irradiance_unit", 0.0, 1e-12, 1e6);
    if (r.Has("gray_card")) {
        JsonReader g = r.At("gray_card");
        g.CheckKeys({"roi_px", "reflectance"});
        auto a = g.At("roi_px").Numbers<4>(0, 16384);
        for (int k = 0; k < 4; ++k) {
            cfg.gray_card.roi[k] = int(a[k]);
            if (a[k] != cfg.gray_card.roi[k])
                g.At("roi_px").Fail("expected whole pixel numbers x, y, w, h");
        }
        const int* q = cfg.gray_card.roi;
        if (q[2] < 1 || q[3] < 1 || q[0] + q[2] > cfg.camera.width_px || q[1] + q[3] > cfg.camera.height_px)
            g.At("roi_px").Fail("the card's rectangle is empty or not inside the " +
                                std::to_string(cfg.camera.width_px) + "x" + std::to_string(cfg.camera.height_px) +
                                " camera image");
        cfg.gray_card.reflectance = g.Number("reflectance", 0.18, 0.001, 1.0);
        cfg.gray_card.present = true;
    }
    if (r.Has("color")) {
        JsonReader c = r.At("color");
        c.CheckKeys({"ocio_config", "input_colorspace"});
        cfg.color.ocio_config = c.String("ocio_config", "");
        cfg.color.input_colorspace = c.String("input_colorspace", "");
        if (cfg.color.input_colorspace.empty())
            c.Fail("missing 'input_colorspace' (e.g. \"capture\" of a screenlit graycard config)");
    }
    return cfg;
}

CaptureConfig LoadCaptureConfig(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open configuration file");
    std::ostringstream ss;
    ss << in.rdbuf();
    if (ss.str().size() > (16u << 20))
        throw Error(path + ": configuration file too large (> 16 MiB)");
    CaptureConfig cfg = ParseCaptureConfig(ss.str(), path);
    // A calibration named relative to the configuration file: make it absolute, so the
    // capture.json written elsewhere can name it relative to itself.
    if (!cfg.color.ocio_config.empty()) {
        namespace fs = std::filesystem;
        fs::path p(cfg.color.ocio_config);
        if (p.is_relative())
            p = fs::absolute(fs::path(path).parent_path() / p);
        cfg.color.ocio_config = p.lexically_normal().string();
    }
    return cfg;
}

}  // namespace screenlit
