// SPDX-License-Identifier: MIT
// screenlit lights PHOTOS... [--sphere auto | --sphere x,y,r ...] [--camera ortho|exif|focal_mm=F,sensor_mm=W]
//                  [--sphere-mm D] [--intensity-roi x,y,w,h] [--drop-bad] [--exclude N[:S]] [--report F.tsv]
//                  -o lights.lp [--debug DIR]
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "command.h"
#include "lights_args.h"
#include "progress_bar.h"
#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace screenlit::cli {

namespace fs = std::filesystem;

namespace {

struct LightsCmd {
    std::vector<std::string> photos;
    std::string output, debug;
    LightsArgs lights;
    bool force = false;
};

int RunLights(const LightsCmd& a) {
    std::string ext = fs::path(a.output).extension().string();
    if (ext != ".lp" && ext != ".json")
        throw UsageError("-o " + a.output + ": name an .lp (with a .json manifest beside when positions are known) or a .json");
    const std::vector<std::string> photos = CollectPhotos(a.photos);
    const LightsResult r = EstimateAndWriteLights(photos, a.lights, a.output, a.debug, a.photos, a.force);
    PrintLightsSummary(r, photos);
    return 0;
}

}  // namespace

RunFn SetupLights(CLI::App& cmd) {
    auto a = std::make_shared<LightsCmd>();
    cmd.add_option("photos", a->photos, "photos, a folder of photos, or an .lp / capture.json whose directions to replace")
        ->required();
    cmd.add_option("-o,--output", a->output, "the lights to write: FILE.lp (and FILE.json with positions), or FILE.json")
        ->required();
    AddLightsOptions(cmd, a->lights, "--sphere");
    cmd.add_option("--debug", a->debug, "write crops with the circle and highlight drawn, and a polar plot, here");
    cmd.add_flag("--force", a->force, "replace an existing output");
    return [a] { return RunLights(*a); };
}

}  // namespace screenlit::cli
