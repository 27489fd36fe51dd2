// SPDX-License-Identifier: MIT
// screenlit publish FILE -o SITE/ [--tile 256] [--force]
//
// A self-contained static folder a museum can put on its web site: the viewer's page
// (web/view.*) with web/static.js, which relights in the browser from the model's tiles
// (core's PublishModel: model.json, lights.bin, tiles/). Written into a temporary folder
// beside SITE and renamed into place at the end; an existing SITE needs --force.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "command.h"
#include "progress_bar.h"
#include "screenlit/annotations.h"
#include "screenlit/error.h"
#include "screenlit/publish.h"
#include "screenlit/rti_formats.h"
#include "screenlit/staged_output.h"
#include "web_assets.h"

namespace screenlit::cli {

namespace {

namespace fs = std::filesystem;

struct PublishArgs {
    std::string input, out;
    int tile = 256, bits = 8;
    bool force = false;
    std::string iiif;  // the site's URL: IIIF tiles and manifest
};

const WebAsset& Asset(const std::string& name) {
    for (size_t i = 0; i < kWebAssetCount; ++i)
        if (name == kWebAssets[i].name)
            return kWebAssets[i];
    throw Error("internal error: web asset " + name + " not embedded");
}

void WriteAsset(const fs::path& dir, const std::string& to, const std::string& content) {
    std::ofstream f(dir / to, std::ios::binary);
    f << content;
    if (!f)
        throw Error((dir / to).string() + ": cannot write");
}

int RunPublish(const PublishArgs& a) {
    auto reader = OpenRelightable(a.input);  // a bad file: one line before anything is written
    const std::string notes = ReadAnnotations(a.input);  // checked: a bad page is one line too
    if (!a.iiif.empty())
        CheckIiifBaseUrl(a.iiif);  // before anything is written
    StagedDir site(a.out, a.force);
    PublishOptions opt;
    opt.tile = a.tile;
    opt.bits = a.bits;
    PublishSummary s;
    {
        ProgressBar bar("publish");
        s = PublishModel(*reader, fs::path(a.input).filename().string(), site.Path(), opt, bar.Fn());
    }
    IiifSummary iiif;
    if (!a.iiif.empty()) {
        IiifOptions io;
        io.base_url = a.iiif;
        io.tile = a.tile < 64 ? 64 : a.tile;
        ProgressBar bar("publish: IIIF");
        iiif = PublishIiif(*reader, fs::path(a.input).filename().string(), site.Path(), io, notes, bar.Fn());
    }
    // The page shows them (an empty page when the file has none: the page asks for it); the IIIF
    // manifest has them on its canvas.
    WriteAsset(site.Path(), "annotations.json", notes.empty() ? "{\"type\": \"AnnotationPage\", \"items\": []}\n" : notes);
    // The page: the viewer's, with the static renderer loaded before it.
    const WebAsset& html = Asset("view.html");
    std::string page(reinterpret_cast<const char*>(html.data), html.size);
    const std::string tag = "<script src=\"view.js\"></script>";
    const size_t at = page.find(tag);
    if (at == std::string::npos)
        throw Error("internal error: view.html does not load view.js");
    page.insert(at, "<script src=\"static.js\"></script>\n");
    WriteAsset(site.Path(), "index.html", page);
    for (const char* n : {"view.js", "view.css", "static.js"}) {
        const WebAsset& w = Asset(n);
        WriteAsset(site.Path(), n, std::string(reinterpret_cast<const char*>(w.data), w.size));
    }
    site.Commit();
    std::string modes;
    for (const std::string& m : s.modes)
        modes += (modes.empty() ? "" : ", ") + m;
    std::printf("screenlit: %s: %d levels, %zu tiles, %.1f MB; the %d-bit tiles add a relit RMSE of %.3f (0-255) at the "
                "sampled lights; modes %s\n",
                a.out.c_str(), s.levels, s.tiles, double(s.bytes) / 1e6, s.bits, s.rmse_added, modes.c_str());
    if (s.bits != a.bits)
        std::printf("screenlit: %d-bit tiles for a file with a reflectance layer (8-bit normals move its highlights)\n",
                    s.bits);
    if (!a.iiif.empty())
        std::printf("screenlit: IIIF: %s (Presentation 3) and %d level-0 image services, %zu files, %.1f MB\n",
                    (a.iiif + (a.iiif.back() == '/' ? "" : "/") + "manifest.json").c_str(), iiif.images, iiif.files,
                    double(iiif.bytes) / 1e6);
    std::printf("screenlit: serve the folder as it is (any static web server), e.g. "
                "/usr/bin/python3 -m http.server -d %s\n",
                a.out.c_str());
    return 0;
}

}  // namespace

RunFn SetupPublish(CLI::App& cmd) {
    auto a = std::make_shared<PublishArgs>();
    cmd.add_option("input", a->input, "a relightable: .rexr (any layout), .rti, .ptm or a relight web folder")
        ->required();
    cmd.add_option("-o,--output,--out", a->out, "the site's folder (written whole, or not at all)")->required();
    cmd.add_option("--tile", a->tile, "tile side in pixels (a power of two, 64-1024)")->capture_default_str();
    cmd.add_option("--bits", a->bits, "per channel in the tiles: 8, or 16 for a closer match to relight (more bytes)")
        ->check(CLI::IsMember({8, 16}))
        ->capture_default_str();
    cmd.add_option("--iiif", a->iiif,
                   "also IIIF: level-0 tiles of the preview, albedo and normal map and a Presentation 3 manifest; "
                   "URL is where the site will be served (IIIF ids are absolute)");
    cmd.add_flag("--force", a->force, "replace an existing folder");
    return [a] { return RunPublish(*a); };
}

}  // namespace screenlit::cli
