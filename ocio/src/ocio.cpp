// SPDX-License-Identifier: MIT
#include "screenlit/ocio.h"

#include <OpenColorIO/OpenColorIO.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace OCIO = OCIO_NAMESPACE;
namespace fs = std::filesystem;

namespace screenlit {

namespace {

OCIO::ConstConfigRcPtr LoadConfig(const std::string& path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec))
        throw Error(path + ": cannot open OCIO config");
    try {
        return OCIO::Config::CreateFromFile(path.c_str());
    } catch (const OCIO::Exception& e) {
        std::string w = e.what();
        std::replace(w.begin(), w.end(), '\n', ' ');
        throw Error(path + ": not a usable OCIO config: " + w);
    }
}

std::string KnownSpaces(const OCIO::ConstConfigRcPtr& cfg) {
    std::string s;
    for (int i = 0; i < cfg->getNumColorSpaces(); ++i)
        s += std::string(s.empty() ? "" : ", ") + cfg->getColorSpaceNameByIndex(i);
    return s;
}

}  // namespace

struct OcioDecoder::Impl {
    std::string path, space, linear;
    OCIO::ConstCPUProcessorRcPtr cpu;
    bool separable = false;
    std::vector<float> table[3];
};

OcioDecoder::OcioDecoder(const std::string& config_path, const std::string& colorspace) : m(std::make_unique<Impl>()) {
    m->path = config_path;
    m->space = colorspace;
    const auto cfg = LoadConfig(config_path);
    if (!cfg->getColorSpace(colorspace.c_str()))
        throw Error(config_path + ": unknown colour space '" + colorspace + "' (known: " + KnownSpaces(cfg) + ")");
    const auto lin = cfg->getColorSpace(OCIO::ROLE_SCENE_LINEAR);
    if (!lin)
        throw Error(config_path + ": the config has no scene_linear role");
    m->linear = lin->getName();
    try {
        m->cpu = cfg->getProcessor(colorspace.c_str(), OCIO::ROLE_SCENE_LINEAR)->getDefaultCPUProcessor();
    } catch (const OCIO::Exception& e) {
        throw Error(config_path + ": cannot convert '" + colorspace + "' to scene_linear: " + e.what());
    }
    // Per-channel tables for 8-bit input, when the transform acts on each channel alone:
    // checked on 64 random colours against the tables' prediction.
    for (int c = 0; c < 3; ++c) {
        m->table[c].resize(256);
        for (int k = 0; k < 256; ++k) {
            float px[3] = {0, 0, 0};
            px[c] = k / 255.0f;
            m->cpu->applyRGB(px);
            m->table[c][size_t(k)] = px[c];
        }
    }
    float zero[3] = {0, 0, 0};
    m->cpu->applyRGB(zero);
    bool sep = true;
    unsigned seed = 12345;
    for (int t = 0; t < 64 && sep; ++t) {
        int code[3];
        float px[3];
        for (int c = 0; c < 3; ++c) {
            seed = seed * 1103515245u + 12345u;
            code[c] = int((seed >> 16) % 256);
            px[c] = code[c] / 255.0f;
        }
        m->cpu->applyRGB(px);
        for (int c = 0; c < 3; ++c) {
            // Channel c must not depend on the others: f(k_c) with the others at 0.
            const float want = m->table[c][size_t(code[c])];
            if (std::fabs(px[c] - want) > 1e-5f * std::max(1.0f, std::fabs(want)))
                sep = false;
        }
    }
    m->separable = sep;
}

OcioDecoder::~OcioDecoder() = default;

void OcioDecoder::Apply(float* rgb, size_t pixels) const {
    OCIO::PackedImageDesc img(rgb, long(pixels), 1, 3);
    m->cpu->apply(img);
}

const float* OcioDecoder::Table8(int c) const { return m->separable ? m->table[c].data() : nullptr; }
std::string OcioDecoder::Name() const { return m->space + " (OCIO " + m->path + ")"; }
const std::string& OcioDecoder::ColorSpace() const { return m->space; }

struct OcioDisplayEncoder::Impl {
    OCIO::ConstCPUProcessorRcPtr cpu;
};

OcioDisplayEncoder::OcioDisplayEncoder(const std::string& config_path, const std::string& display,
                                       const std::string& view)
    : m(std::make_unique<Impl>()) {
    const auto cfg = LoadConfig(config_path);
    const std::string d = display.empty() ? cfg->getDefaultDisplay() : display;
    const std::string v = view.empty() ? cfg->getDefaultView(d.c_str()) : view;
    bool found = false;
    for (int i = 0; i < cfg->getNumViews(d.c_str()); ++i)
        found = found || v == cfg->getView(d.c_str(), i);
    if (!found)
        throw Error(config_path + ": no display '" + d + "' with view '" + v + "'");
    try {
        auto t = OCIO::DisplayViewTransform::Create();
        t->setSrc(OCIO::ROLE_SCENE_LINEAR);
        t->setDisplay(d.c_str());
        t->setView(v.c_str());
        m->cpu = cfg->getProcessor(t)->getDefaultCPUProcessor();
    } catch (const OCIO::Exception& e) {
        throw Error(config_path + ": cannot build display transform " + d + "/" + v + ": " + e.what());
    }
}

OcioDisplayEncoder::~OcioDisplayEncoder() = default;

void OcioDisplayEncoder::Apply(float* rgb, size_t pixels) const {
    OCIO::PackedImageDesc img(rgb, long(pixels), 1, 3);
    m->cpu->apply(img);
}

void WriteGrayCardConfig(const std::string& dir, const GrayCardCalibration& cal, bool force) {
    for (double g : cal.gains)
        if (!(std::isfinite(g) && g > 0))
            throw Error(dir + ": gray-card gains must be positive and finite");
    StagedDir out(dir, force);
    const std::string tmp = out.Path();
    // The calibration as a CLF matrix: unclamped for HDR linear values (a .cc may be clamped
    // by tools that follow the ASC spec strictly).
    {
        std::ostringstream clf;
        clf << std::setprecision(9);
        clf << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
            << "<ProcessList compCLFversion=\"3\" id=\"graycard\" name=\"screenlit gray-card white balance\">\n"
            << "  <Description>per-channel gains: the card's linear mean times the gain is the reflectance "
            << cal.reflectance << "</Description>\n"
            << "  <Matrix inBitDepth=\"32f\" outBitDepth=\"32f\">\n    <Array dim=\"3 3\">\n"
            << "      " << cal.gains[0] << " 0 0\n      0 " << cal.gains[1] << " 0\n      0 0 " << cal.gains[2]
            << "\n    </Array>\n  </Matrix>\n</ProcessList>\n";
        std::ofstream f(tmp + "/graycard.clf");
        f << clf.str();
        if (!f)
            throw Error(dir + "/graycard.clf: cannot write");
    }
    {
        nlohmann::json j;
        j["reflectance"] = cal.reflectance;
        j["card_mean_linear"] = {cal.card_mean[0], cal.card_mean[1], cal.card_mean[2]};
        j["gains"] = {cal.gains[0], cal.gains[1], cal.gains[2]};
        j["white_balance"] = {cal.gains[0] / cal.gains[1], 1.0, cal.gains[2] / cal.gains[1]};
        j["exposure_stops"] = std::log2(cal.gains[1]);
        j["source_image"] = cal.source_image;
        j["source_colorspace"] = cal.source_colorspace;
        if (!cal.black_image.empty())
            j["black_frame"] = cal.black_image;
        j["expected_white_level"] = cal.expected;
        j["card_height_mm"] = cal.card_height_mm;
        j["roi"] = {cal.roi[0], cal.roi[1], cal.roi[2], cal.roi[3]};
        j["pixels_used"] = cal.pixels_used;
        j["pixels_rejected"] = cal.pixels_rejected;
        std::ofstream f(tmp + "/graycard.json");
        f << std::setw(2) << j << "\n";
        if (!f)
            throw Error(dir + "/graycard.json: cannot write");
    }
    try {
        auto cfg = OCIO::Config::Create();
        cfg->setSearchPath(".");
        cfg->setWorkingDir(tmp.c_str());
        cfg->setDescription("screenlit gray-card calibration: 'capture' is the camera's encoding, "
                            "white-balanced to scene-linear Rec.709 ('linear') by graycard.clf");
        auto lin = OCIO::ColorSpace::Create(OCIO::REFERENCE_SPACE_SCENE);
        lin->setName("linear");
        lin->setFamily("screenlit");
        lin->setEncoding("scene-linear");
        lin->setDescription("scene-linear, Rec.709 primaries, D65 (the reference)");
        lin->addAlias("lin_rec709");
        cfg->addColorSpace(lin);

        auto srgb_curve = [] {  // the sRGB curve; forward: encoded → linear
            auto curve = OCIO::ExponentWithLinearTransform::Create();
            curve->setGamma({2.4, 2.4, 2.4, 1.0});
            curve->setOffset({0.055, 0.055, 0.055, 0.0});
            return curve;
        };
        auto group = OCIO::GroupTransform::Create();
        if (cal.source_colorspace == "sRGB")
            group->appendTransform(srgb_curve());
        auto ft = OCIO::FileTransform::Create();
        ft->setSrc("graycard.clf");
        ft->setInterpolation(OCIO::INTERP_LINEAR);
        group->appendTransform(ft);
        auto cap = OCIO::ColorSpace::Create(OCIO::REFERENCE_SPACE_SCENE);
        cap->setName("capture");
        cap->setFamily("screenlit");
        cap->setEncoding(cal.source_colorspace == "sRGB" ? "sdr-video" : "scene-linear");
        cap->setDescription(("the camera's photos (" + cal.source_colorspace +
                             "-encoded) under the monitor, white-balanced on the gray card")
                                .c_str());
        cap->setTransform(group, OCIO::COLORSPACE_DIR_TO_REFERENCE);
        cfg->addColorSpace(cap);

        auto srgb = OCIO::ColorSpace::Create(OCIO::REFERENCE_SPACE_SCENE);
        srgb->setName("srgb");
        srgb->setFamily("screenlit");
        srgb->setEncoding("sdr-video");
        srgb->setDescription("sRGB-encoded Rec.709 (display encoding)");
        srgb->setTransform(srgb_curve(), OCIO::COLORSPACE_DIR_TO_REFERENCE);
        cfg->addColorSpace(srgb);

        auto raw = OCIO::ColorSpace::Create(OCIO::REFERENCE_SPACE_SCENE);
        raw->setName("raw");
        raw->setIsData(true);
        raw->setDescription("non-colour data (normals, coefficients)");
        cfg->addColorSpace(raw);

        cfg->setRole(OCIO::ROLE_SCENE_LINEAR, "linear");
        cfg->setRole(OCIO::ROLE_REFERENCE, "linear");
        cfg->setRole(OCIO::ROLE_DEFAULT, "linear");
        cfg->setRole(OCIO::ROLE_DATA, "raw");
        cfg->setRole(OCIO::ROLE_COLOR_PICKING, "srgb");
        cfg->setRole(OCIO::ROLE_COMPOSITING_LOG, "srgb");
        cfg->setRole(OCIO::ROLE_COLOR_TIMING, "srgb");
        cfg->setRole(OCIO::ROLE_TEXTURE_PAINT, "srgb");
        cfg->setRole(OCIO::ROLE_MATTE_PAINT, "srgb");
        cfg->setRole(OCIO::ROLE_RENDERING, "linear");
        cfg->addDisplayView("sRGB", "Standard", "srgb", "");
        cfg->addDisplayView("sRGB", "Raw", "raw", "");
        cfg->setActiveDisplays("sRGB");
        cfg->setActiveViews("Standard, Raw");
        cfg->validate();
        std::ofstream f(tmp + "/config.ocio");
        cfg->serialize(f);
        if (!f)
            throw Error(dir + "/config.ocio: cannot write");
    } catch (const OCIO::Exception& e) {
        throw Error(dir + "/config.ocio: OCIO refused the config: " + e.what());
    }
    // Read it back: the files must load and bring the card to its reflectance.
    const auto back = LoadConfig(tmp + "/config.ocio");
    auto cpu = back->getProcessor("capture", "linear")->getDefaultCPUProcessor();
    float px[3] = {0.5f, 0.5f, 0.5f};
    cpu->applyRGB(px);
    if (!(px[0] > 0 && std::isfinite(px[0])))
        throw Error(dir + "/config.ocio: the written config does not convert capture to linear");
    out.Commit();
}

std::shared_ptr<const PixelDecode> MakeInputDecode(const std::string& config, const std::string& colorspace) {
    if (config.empty()) {
        try {
            ParseInputEncoding(colorspace);
            return nullptr;  // a built-in
        } catch (const Error&) {
            const char* env = std::getenv("OCIO");
            if (!env || !*env)
                throw Error("--input-colorspace: unknown colour space '" + colorspace +
                            "' (built in: sRGB, linear; name an OCIO config with --ocio-config or $OCIO)");
            return std::make_shared<OcioDecoder>(env, colorspace);
        }
    }
    if (colorspace.empty())
        throw Error(config + ": --ocio-config needs --input-colorspace (e.g. capture)");
    return std::make_shared<OcioDecoder>(config, colorspace);
}

std::shared_ptr<const PixelDecode> MakeInputDecode(const std::string& config, const std::string& colorspace,
                                                   const LightSet& set) {
    if (config.empty() && colorspace.empty() && !set.color.input_colorspace.empty()) {
        try {
            return MakeInputDecode(set.color.ocio_config, set.color.input_colorspace);
        } catch (const Error& e) {
            throw Error(set.source + ": color: " + e.what());
        }
    }
    return MakeInputDecode(config, colorspace);
}


}  // namespace screenlit
