// SPDX-License-Identifier: MIT
// screenlit — a PBR texture set from a relightable (`screenlit export F.rexr --pbr DIR`): base
// colour, metallic, roughness, specular and tangent-space normal maps, and a glTF 2.0 material on a
// plane that names them (docs/format.md, "PBR export").
#pragma once

#include <string>
#include <vector>

namespace screenlit {

struct PbrExportOptions {
    bool directx = false;  ///< also normal_directx.png (green down); the glTF names the OpenGL map
    bool exr = false;      ///< also the maps as linear half EXR (basecolor.exr, roughness.exr, …)
    bool force = false;    ///< replace an existing folder
};

struct PbrExportReport {
    int width = 0, height = 0;
    double lobe_share = 0.0;    ///< pixels with a lobe (the reflectance layer)
    double metal_share = 0.0;   ///< pixels whose metallic value is above 0.5
    double median_roughness = 1.0;  ///< over the pixels with a lobe (1 without any)
    std::vector<std::string> files;  ///< written, relative to the folder
};

/// From the file's normal, albedo and reflectance layer (a file without one: matte, roughness 1):
///  * roughness = (2/(e + 2))^¼, the perceptual roughness whose square is the GGX α that matches a
///    Blinn–Phong exponent e (α² = 2/(e + 2), Walter et al. 2007); 1 without a lobe;
///  * metallic and base colour from the diffuse albedo ρ and the specular albedo k_s by the
///    specular–glossiness to metallic–roughness conversion of glTF's tools (dielectric F0 = 0.04);
///  * the normal map in tangent space of the image plane (x right, y up: the file's own normal),
///    OpenGL convention (green up) as glTF expects, DirectX (green down) on request.
/// PNG: base colour and specular sRGB 8-bit, metallic and roughness linear 8-bit, the normal 16-bit;
/// metallicRoughness.png packs them as glTF does (G roughness, B metallic). The folder is staged and
/// renamed at the end. Throws Error naming the file.
PbrExportReport ExportPbr(const std::string& in, const std::string& dir, const PbrExportOptions& opt);

/// The conversions, exposed for tests: perceptual roughness of a Blinn–Phong exponent (1 for e ≤ 0),
/// and metallic / base colour of a diffuse and specular albedo.
double RoughnessFromExponent(double e);
void MetallicFromSpecular(const float diffuse[3], const float specular[3], float& metallic, float base[3]);

}  // namespace screenlit
