// SPDX-License-Identifier: MIT
// screenlit publish --iiif: the relit preview, the albedo and the normal map as IIIF Image API 3
// level-0 static tile sets, and a Presentation 3 manifest that shows them (a Choice of the three)
// with the annotations, and links the relightable model the site's page relights
// (docs/viewer.md, "IIIF").
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <set>
#include <utility>

#include <nlohmann/json.hpp>

#include "screenlit/annotations.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/publish.h"
#include "screenlit/relight.h"
#include "screenlit/render.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace fs = std::filesystem;

namespace {

using nlohmann::json;

constexpr int kMaxSize = 2048;     // the largest whole image listed in "sizes" (and what full/max is)
constexpr int kJpegQuality = 95;   // 4:4:4 (WriteImageU8): the normal map's colour edges kept; 0.8 codes mean error (test_view)

// The 2×2 means of an image (edge pixels: the means of those that exist): ceil(w/2) × ceil(h/2).
Image Halve(const Image& a) {
    Image b((a.width + 1) / 2, (a.height + 1) / 2, a.channels);
    for (int y = 0; y < b.height; ++y)
        for (int x = 0; x < b.width; ++x)
            for (int c = 0; c < a.channels; ++c) {
                double s = 0;
                int n = 0;
                for (int dy = 0; dy < 2; ++dy)
                    for (int dx = 0; dx < 2; ++dx)
                        if (2 * x + dx < a.width && 2 * y + dy < a.height) {
                            s += a.at(2 * x + dx, 2 * y + dy, c);
                            ++n;
                        }
                b.at(x, y, c) = float(s / n);
            }
    return b;
}

// Pixels [x0, x0+w) × [y0, y0+h) of a display-encoded image as 8-bit RGB.
std::vector<uint8_t> Crop8(const Image& img, int x0, int y0, int w, int h) {
    std::vector<uint8_t> out(size_t(w) * h * 3);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            for (int c = 0; c < 3; ++c)
                out[(size_t(y) * w + x) * 3 + c] =
                    uint8_t(std::lround(255.0f * std::clamp(img.at(x0 + x, y0 + y, c), 0.0f, 1.0f)));
    return out;
}

// What a service wrote: each path once (a picture with two names, "max" and W,H, or a tile that is
// the whole image under "full" too, is encoded once and copied).
struct Written {
    size_t files = 0;
    uint64_t bytes = 0;
    std::set<std::string> paths;
    void Jpeg(const fs::path& dir, const std::vector<std::pair<std::string, std::string>>& names, int w, int h,
              const std::vector<uint8_t>& px) {
        std::string first;
        for (const auto& [region, size] : names) {
            const fs::path d = dir / region / size / "0";
            const std::string p = (d / "default.jpg").string();
            if (!paths.insert(p).second)
                continue;
            fs::create_directories(d);
            if (first.empty()) {
                WriteImageU8(p, w, h, 3, px, kJpegQuality);
                first = p;
            } else {
                fs::copy_file(first, p, fs::copy_options::overwrite_existing);
            }
            Add(p);
        }
    }
    void Add(const std::string& path) {
        ++files;
        std::error_code ec;
        bytes += fs::file_size(path, ec);
    }
};

// One image service: DIR/iiif/ID/info.json and its tiles and sizes. Returns info.json's object
// and the size full/max answers.
json WriteService(Image level, const std::string& id_url, const fs::path& dir, int tile, Written& w,
                  int& max_w, int& max_h) {
    const int W = level.width, H = level.height;  // level: the display-encoded image, then its halvings
    json scale_factors = json::array(), sizes = json::array();
    max_w = max_h = 0;
    for (int s = 1;; s *= 2) {
        scale_factors.push_back(s);
        const int lw = level.width, lh = level.height;
        for (int ty = 0; ty * tile < lh; ++ty)
            for (int tx = 0; tx * tile < lw; ++tx) {
                const int x = tx * tile * s, y = ty * tile * s;
                const int rw = std::min(tile * s, W - x), rh = std::min(tile * s, H - y);
                const int sw = std::min(tile, lw - tx * tile), sh = std::min(tile, lh - ty * tile);
                const std::string size = std::to_string(sw) + "," + std::to_string(sh);
                std::vector<std::pair<std::string, std::string>> names = {
                    {std::to_string(x) + "," + std::to_string(y) + "," + std::to_string(rw) + "," + std::to_string(rh), size}};
                if (rw == W && rh == H)
                    names.push_back({"full", size});  // the canonical name of the whole image's region
                w.Jpeg(dir, names, sw, sh, Crop8(level, tx * tile, ty * tile, sw, sh));
            }
        if (lw <= kMaxSize && lh <= kMaxSize) {
            sizes.insert(sizes.begin(), json{{"width", lw}, {"height", lh}});
            std::vector<std::pair<std::string, std::string>> names = {{"full", std::to_string(lw) + "," + std::to_string(lh)}};
            if (max_w == 0) {  // the largest listed size is what full/max answers
                max_w = lw;
                max_h = lh;
                names.push_back({"full", "max"});
            }
            w.Jpeg(dir, names, lw, lh, Crop8(level, 0, 0, lw, lh));
        }
        if (lw <= tile && lh <= tile)
            break;
        level = Halve(level);
    }
    json info = {{"@context", "http://iiif.io/api/image/3/context.json"},
                 {"id", id_url},
                 {"type", "ImageService3"},
                 {"protocol", "http://iiif.io/api/image"},
                 {"profile", "level0"},
                 {"width", W},
                 {"height", H},
                 {"sizes", sizes},
                 {"tiles", json::array({json{{"width", tile}, {"height", tile}, {"scaleFactors", scale_factors}}})}};
    if (max_w != W) {
        info["maxWidth"] = max_w;
        info["maxHeight"] = max_h;
    }
    WriteTextFile((dir / "info.json").string(), info.dump(1));
    w.Add((dir / "info.json").string());
    return info;
}

}  // namespace

void CheckIiifBaseUrl(const std::string& url) {
    const bool scheme = url.rfind("http://", 0) == 0 || url.rfind("https://", 0) == 0;
    const size_t host = url.find("://") + 3;
    if (!scheme || url.size() <= host || url[host] == '/' || url.find_first_of(" ?#\"<>\\") != std::string::npos ||
        url.size() > 2000)
        throw Error("--iiif " + url + ": needs the site's absolute URL (https://HOST/PATH/, no query): IIIF ids are URLs");
}

IiifSummary PublishIiif(RelightableReader& reader, const std::string& name, const std::string& dir,
                        const IiifOptions& opt, const std::string& annotations, const ProgressFn& progress) {
    const RexrHeader& h = reader.Header();
    CheckIiifBaseUrl(opt.base_url);
    if (opt.tile < 64 || opt.tile > 1024)
        throw Error("IIIF tile side " + std::to_string(opt.tile) + ": outside 64-1024");
    std::string base = opt.base_url;
    if (base.back() != '/')
        base += '/';
    struct Layer {
        const char* id;
        RelightMode mode;
        const char* label;
    };
    const Layer layers[] = {{"preview", RelightMode::Relit, "relit at the default light"},
                            {"albedo", RelightMode::Albedo, "albedo (photometric stereo)"},
                            {"normal", RelightMode::Normal, "normal map ((n + 1) / 2, x right, y up, z towards the camera)"}};
    Written w;
    json choice = json::array();
    json thumb;
    size_t done = 0;
    for (const Layer& layer : layers) {
        Image img = RelightFile(reader, h.default_light, layer.mode);
        EncodeForDisplay(h, layer.mode, img.pixels.data(), img.pixels.size());
        const std::string id = base + "iiif/" + layer.id;
        int mw = 0, mh = 0;
        const json info = WriteService(std::move(img), id, fs::path(dir) / "iiif" / layer.id, opt.tile, w, mw, mh);
        json service = json::array({json{{"id", id}, {"type", "ImageService3"}, {"profile", "level0"}}});
        choice.push_back({{"id", id + "/full/max/0/default.jpg"},
                          {"type", "Image"},
                          {"format", "image/jpeg"},
                          {"width", mw},
                          {"height", mh},
                          {"label", {{"en", {layer.label}}}},
                          {"service", service}});
        if (thumb.is_null()) {
            const json& smallest = info["sizes"][0];
            const std::string s = std::to_string(int(smallest["width"])) + "," + std::to_string(int(smallest["height"]));
            thumb = {{"id", id + "/full/" + s + "/0/default.jpg"}, {"type", "Image"}, {"format", "image/jpeg"},
                     {"width", smallest["width"]}, {"height", smallest["height"]}, {"service", service}};
        }
        if (progress)
            progress(++done, 3);
    }
    const std::string canvas = base + "canvas/1";
    json metadata = json::array();
    auto meta = [&](const char* label, const std::string& value) {
        metadata.push_back({{"label", {{"en", {label}}}}, {"value", {{"none", {value}}}}});
    };
    meta("Source", name);
    meta("Pixel size", h.pixel_mm > 0 ? std::to_string(h.pixel_mm) + " mm" : "unknown");
    meta("Model", h.format + (h.format == "rexr" ? " (" + h.layout + ", order " + std::to_string(h.order) + ")" : ""));
    json canvas_obj = {
        {"id", canvas},
        {"type", "Canvas"},
        {"label", {{"none", {name}}}},
        {"width", h.width},
        {"height", h.height},
        {"items", json::array({json{
                      {"id", canvas + "/page/1"},
                      {"type", "AnnotationPage"},
                      {"items", json::array({json{{"id", canvas + "/page/1/image"},
                                                  {"type", "Annotation"},
                                                  {"motivation", "painting"},
                                                  {"body", {{"type", "Choice"}, {"items", choice}}},
                                                  {"target", canvas}}})}}})}};
    if (!annotations.empty()) {
        const AnnotationSummary s = CheckAnnotations(annotations, name + ".annotations.json");
        if (s.annotations > 0)
            canvas_obj["annotations"] =
                json::array({json::parse(AnnotationsForCanvas(annotations, canvas + "/annotations/1", canvas))});
    }
    json manifest = {
        {"@context", "http://iiif.io/api/presentation/3/context.json"},
        {"id", base + "manifest.json"},
        {"type", "Manifest"},
        {"label", {{"none", {name}}}},
        {"summary", {{"en", {"A relightable image: the relit preview, albedo and normal map here; the model the "
                             "linked page relights under any light is in seeAlso (screenlit)."}}}},
        {"metadata", metadata},
        {"thumbnail", json::array({thumb})},
        {"rendering", json::array({json{{"id", base + "index.html"},
                                        {"type", "Text"},
                                        {"label", {{"en", {"Relight it (screenlit's page)"}}}},
                                        {"format", "text/html"}}})},
        {"seeAlso", json::array({json{{"id", base + "model.json"},
                                      {"type", "Dataset"},
                                      {"label", {{"en", {"The relightable model (screenlit publish)"}}}},
                                      {"format", "application/json"},
                                      {"profile", std::string(kIiifModelProfile)}}})},
        {"items", json::array({canvas_obj})}};
    const std::string mpath = (fs::path(dir) / "manifest.json").string();
    WriteTextFile(mpath, manifest.dump(1));
    w.Add(mpath);
    IiifSummary s;
    s.images = 3;
    s.files = w.files;
    s.bytes = w.bytes;
    return s;
}

}  // namespace screenlit
