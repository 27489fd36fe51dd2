// SPDX-License-Identifier: MIT
// screenlit export IN --pbr DIR [--directx] [--exr] [--force]: a PBR texture set and a glTF material.
#include <cstdio>
#include <memory>

#include "command.h"
#include "screenlit/pbr_export.h"

namespace screenlit::cli {

RunFn SetupExport(CLI::App& cmd) {
    struct Args {
        std::string input, pbr;
        bool directx = false, exr = false, force = false;
    };
    auto a = std::make_shared<Args>();
    cmd.add_option("input", a->input, "a relightable: .rexr (its reflectance layer), .rti, .ptm or a relight web folder")
        ->required();
    cmd.add_option("--pbr", a->pbr,
                   "write a PBR texture set into this folder: basecolor, metallic, roughness, metallicRoughness (glTF's "
                   "packing), specular and normal (tangent space, OpenGL) PNGs, material.gltf (a plane of the object's "
                   "size) and material.json")
        ->required();
    cmd.add_flag("--directx", a->directx, "also normal_directx.png (green down, DirectX's convention)");
    cmd.add_flag("--exr", a->exr, "also basecolor, roughness and metallic as linear half EXR");
    cmd.add_flag("--force", a->force, "replace an existing folder");
    return [a] {
        PbrExportOptions o;
        o.directx = a->directx;
        o.exr = a->exr;
        o.force = a->force;
        const PbrExportReport r = ExportPbr(a->input, a->pbr, o);
        std::printf("wrote %s/ (%dx%d): %zu files; a specular lobe on %.1f %% of the pixels (median roughness %.3f), "
                    "metallic on %.1f %%\n",
                    a->pbr.c_str(), r.width, r.height, r.files.size(), 100.0 * r.lobe_share, r.median_roughness,
                    100.0 * r.metal_share);
        for (const std::string& f : r.files)
            std::printf("  %s\n", f.c_str());
        return 0;
    };
}

}  // namespace screenlit::cli
