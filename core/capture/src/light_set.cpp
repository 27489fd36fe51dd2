// SPDX-License-Identifier: MIT
#include "screenlit/light_set.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "json_reader.h"
#include "screenlit/error.h"

namespace fs = std::filesystem;

namespace screenlit {

std::string LightSet::Resolve(const std::string& file) const {
    // The non-throwing exists(): a photo name from a manifest may be longer than the system
    // allows (ENAMETOOLONG threw filesystem_error out of every reader; found by fuzz_lp).
    std::error_code ec;
    fs::path p(file);
    if (p.is_absolute() && fs::exists(p, ec))
        return file;
    fs::path rel = fs::path(base_dir) / p;
    if (fs::exists(rel, ec) || file.find('\\') == std::string::npos)
        return p.is_absolute() ? file : rel.string();
    // RTIBuilder writes Windows paths (C:\...\jpeg-exports\img_0001.jpg): fall back to
    // the file name beside the manifest, as relight does.
    std::string name = file.substr(file.find_last_of('\\') + 1);
    return (fs::path(base_dir) / name).string();
}

namespace {

std::string BaseDir(const std::string& path) {
    fs::path parent = fs::path(path).parent_path();
    return parent.empty() ? std::string(".") : parent.string();
}

Vec3 CheckDirection(Vec3 v, const std::string& where) {
    const double len = Length(v);
    if (!IsFinite(v) || !(len > 1e-6))
        throw Error(where + ": zero or invalid light vector");
    v = v / len;
    if (v.z <= 0.0) {
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.4f", v.z);
        throw Error(where + ": light at or below the horizon (z = " + buf + ")");
    }
    return v;
}

}  // namespace

LightSet ReadLp(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open light file");
    LightSet set;
    set.source = path;
    set.base_dir = BaseDir(path);
    std::string line;
    size_t lineno = 0;
    long long count = -1;
    while (std::getline(in, line)) {
        ++lineno;
        if (!line.empty() && line.back() == '\r')
            line.pop_back();
        if (line.find_first_not_of(" \t") == std::string::npos)
            continue;
        const std::string where = path + ": line " + std::to_string(lineno);
        if (count < 0) {
            std::istringstream ss(line);
            std::string rest;
            if (!(ss >> count) || (ss >> rest))
                throw Error(where + ": expected the number of lights on the first line");
            if (count < 1 || size_t(count) > kMaxLights)
                throw Error(where + ": light count " + std::to_string(count) + " out of range [1, " +
                            std::to_string(kMaxLights) + "]");
            set.lights.reserve(size_t(count));
            continue;
        }
        if (set.lights.size() >= size_t(count))
            throw Error(path + ": the first line says " + std::to_string(count) +
                        " lights but the file has more lines");
        // The last three tokens are the vector; everything before is the path.
        std::vector<std::string> tok;
        std::istringstream ss(line);
        for (std::string t; ss >> t;)
            tok.push_back(t);
        if (tok.size() < 4)
            throw Error(where + ": expected 'path x y z'");
        double v[3];
        for (int k = 0; k < 3; ++k) {
            const std::string& t = tok[tok.size() - 3 + k];
            char* end = nullptr;
            v[k] = std::strtod(t.c_str(), &end);
            if (end != t.c_str() + t.size())
                throw Error(where + ": '" + t + "' is not a number");
        }
        std::string file = tok[0];
        for (size_t k = 1; k + 3 < tok.size(); ++k)
            file += " " + tok[k];
        set.lights.push_back({file, CheckDirection({v[0], v[1], v[2]}, where), 1.0});
    }
    if (count < 0)
        throw Error(path + ": empty light file");
    if (set.lights.size() != size_t(count))
        throw Error(path + ": the first line says " + std::to_string(count) + " lights but the file has " +
                    std::to_string(set.lights.size()));
    return set;
}

LightSet ReadCaptureJson(const std::string& path) {
    nlohmann::json j = JsonReader::ParseFile(path);
    JsonReader r(j, path);
    LightSet set;
    set.source = path;
    set.base_dir = BaseDir(path);
    JsonReader shots = r.At("shots");
    if (shots.Size() < 1 || shots.Size() > kMaxLights)
        shots.Fail("expected 1 to " + std::to_string(kMaxLights) + " shots");
    for (size_t i = 0; i < shots.Size(); ++i) {
        JsonReader s = shots.At(i);
        JsonReader light = s.At("light");
        LightSample ls;
        ls.file = s.At("file").String();
        if (ls.file.empty())
            s.At("file").Fail("empty file name");
        ls.direction = CheckDirection(light.At("direction").Vector3(), path + ": " + light.Path() + ".direction");
        ls.intensity = light.Number("intensity", 1.0, 1e-9, 1e9);
        // A photo shot with a longer exposure records proportionally more of its light.
        ls.intensity *= s.Number("exposure", 1.0, 1e-6, 1e6);
        set.lights.push_back(ls);
    }
    if (r.Has("black_frame") && !r.Raw()["black_frame"].is_null())
        set.black_frame = r.At("black_frame").At("file").String();
    if (r.Has("gray_card")) {
        JsonReader g = r.At("gray_card");
        auto a = g.At("roi_px").Numbers<4>(0, 16384);
        for (int k = 0; k < 4; ++k)
            set.gray_card.roi[k] = int(a[k]);
        if (set.gray_card.roi[2] < 1 || set.gray_card.roi[3] < 1)
            g.At("roi_px").Fail("empty rectangle");
        set.gray_card.reflectance = g.Number("reflectance", 0.18, 0.001, 1.0);
        set.gray_card.present = true;
    }
    if (r.Has("color")) {
        JsonReader c = r.At("color");
        set.color.input_colorspace = c.At("input_colorspace").String();
        set.color.ocio_config = c.String("ocio_config", "");
        if (!set.color.ocio_config.empty())
            set.color.ocio_config = fs::path(set.Resolve(set.color.ocio_config)).lexically_normal().string();
    }
    // The geometry, when every shot has its patch and the configuration is embedded.
    bool complete = r.Has("config") && r.Has("irradiance_unit");
    for (size_t i = 0; complete && i < shots.Size(); ++i)
        complete = shots.At(i).Has("patch") && shots.At(i).At("patch").Has("corners_mm");
    if (complete) {
        auto g = std::make_shared<LightGeometry>();
        g->config = ParseCaptureConfig(j["config"].dump(), path + " (embedded config)");
        g->irradiance_unit = r.At("irradiance_unit").Number(1e-12, 1e6);
        for (size_t i = 0; i < shots.Size(); ++i) {
            JsonReader p = shots.At(i).At("patch");
            g->monitor.push_back(p.Int("monitor", 0, 0, int(g->config.monitors.size()) - 1));
            JsonReader c = p.At("corners_mm");
            if (c.Size() != 4)
                c.Fail("expected 4 corners");
            Quad q;
            for (size_t k = 0; k < 4; ++k)
                q[k] = c.At(k).Vector3();
            g->corners_mm.push_back(q);
        }
        set.geometry = g;
    }
    // Point lights (screenlit lights with positions): every shot's position and the camera.
    bool points = !set.geometry && r.Has("camera");
    for (size_t i = 0; points && i < shots.Size(); ++i)
        points = shots.At(i).At("light").Has("position_mm");
    if (points) {
        auto g = std::make_shared<LightGeometry>();
        JsonReader c = r.At("camera");
        auto res = c.At("resolution").Numbers<2>(1, 1 << 20);
        g->config.camera.width_px = int(res[0]);
        g->config.camera.height_px = int(res[1]);
        g->config.camera.field_width_mm = c.At("field_width_mm").Number(0.01, 1e6);
        g->config.camera.position_mm = c.At("position_mm").Vector3();
        g->config.source = path;
        for (size_t i = 0; i < shots.Size(); ++i) {
            JsonReader p = shots.At(i).At("light").At("position_mm");
            const Vec3 x = p.Vector3();
            if (!IsFinite(x) || x.z <= 0.0 || Length(x) > 1e6)
                p.Fail("a light above the table (z > 0) and within 1 km expected");
            g->point_mm.push_back(x);
        }
        set.geometry = g;
    }
    return set;
}

LightSet SubsetLights(const LightSet& set, const std::vector<size_t>& idx) {
    LightSet out = set;
    out.lights.clear();
    std::shared_ptr<LightGeometry> g;
    if (set.geometry) {
        g = std::make_shared<LightGeometry>(*set.geometry);
        g->monitor.clear();
        g->corners_mm.clear();
        g->point_mm.clear();
    }
    for (size_t i : idx) {
        out.lights.push_back(set.lights.at(i));
        if (g && !set.geometry->point_mm.empty()) {
            g->point_mm.push_back(set.geometry->point_mm.at(i));
        } else if (g) {
            g->monitor.push_back(set.geometry->monitor.at(i));
            g->corners_mm.push_back(set.geometry->corners_mm.at(i));
        }
    }
    out.geometry = g;
    return out;
}

LightSet ReadLightSet(const std::string& path) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) {
        // A folder of photos given where a manifest was expected (`screenlit fit photos/`): name
        // the manifest inside it if there is exactly one, else the way to find the lights.
        std::vector<std::string> manifests;
        for (const auto& e : fs::directory_iterator(path, ec)) {
            const std::string x = e.path().extension().string();
            if (e.is_regular_file(ec) && (x == ".lp" || x == ".LP" || e.path().filename() == "capture.json"))
                manifests.push_back(e.path().string());
        }
        if (manifests.size() == 1)
            throw Error(path + ": is a folder, not a capture.json or .lp; its light file is " + manifests[0]);
        throw Error(path + ": is a folder, not a capture.json or .lp" +
                    (manifests.empty() ? std::string(" (none inside it)") : " (" + std::to_string(manifests.size()) + " inside it: name one)") +
                    "; for photos with a reflective sphere in them: screenlit fit FOLDER --spheres auto -o F.rexr");
    }
    const std::string ext = fs::path(path).extension().string();
    if (ext == ".json" || ext == ".JSON")
        return ReadCaptureJson(path);
    return ReadLp(path);
}

std::string LpText(const LightSet& set) {
    std::ostringstream os;
    os << set.lights.size() << "\n";
    char buf[128];
    for (const LightSample& l : set.lights) {
        std::snprintf(buf, sizeof buf, " %.9f %.9f %.9f\n", l.direction.x, l.direction.y, l.direction.z);
        os << l.file << buf;
    }
    return os.str();
}

}  // namespace screenlit
