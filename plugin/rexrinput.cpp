// SPDX-License-Identifier: MIT
////////////////////////////////////////////////////////////////////////////////////
// screenlit's OpenImageIO ImageInput for relightable EXRs (.rexr): opens a file relit
// under a light chosen by an open-config hint, a REST-style file name or the
// SCREENLIT_LIGHT environment variable (docs/plugin.md). Thin by design: the file
// format and the relighting come from screenlit's core; this file parses hints and
// fills OIIO's buffers.
//
// Rules from the OIIO 2.4 notes this follows: no exception crosses the ImageInput
// boundary (errorfmt + return false); the constructor is cheap and never throws; no
// call to ImageInput::create()/open() from open() (it deadlocks OIIO's registry) —
// the EXR is read with the OpenEXR API through core; a cheap magic-number check comes
// first; reads may arrive from several threads (lock, then seek).
//
// One subimage by default (the requested light): pipelines and oiiotool scripts expect one
// image. `views=all` (or a list of sweep, normal, albedo) adds the sweep and maps.
////////////////////////////////////////////////////////////////////////////////////
#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <OpenImageIO/strutil.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <vector>

#include "screenlit/error.h"
#include "screenlit/parse.h"
#include "screenlit/render.h"
#include "screenlit/rexr.h"
#include "screenlit/rti_formats.h"

OIIO_PLUGIN_NAMESPACE_BEGIN

namespace {

constexpr int kBandRows = 64;

// The light and mode of subimage 0, and where they came from.
struct Request {
    screenlit::Vec3 light;
    screenlit::RelightMode mode = screenlit::RelightMode::Relit;
    screenlit::ModeParams params;  // the enhancement modes' (?ks=0.7&exp=75, screenlit:ks …)
    double intensity = 1.0;
    unsigned views = screenlit::kViewLight;  // which subimages beyond the first
    std::string source;  // config | filename | environment | file default
};

// oiiotool (2.4) asks whether a name that failed to open exists on disk before it asks the
// reader why, and a `?…` name never exists: it prints "File does not exist" for a bad hint in
// the name; for a plain name its ImageCache loses the reader's message ("unknown error"). Under
// oiiotool such an open therefore succeeds on a 1x1 placeholder (carrying the message as
// screenlit:error) whose first pixel read fails with the message, which oiiotool prints: for a
// `?…` name always, for a plain name when the file is fine and the request (SCREENLIT_LIGHT, a
// config hint) is not — a file this reader cannot read must still fail its open, so that OIIO
// can try its other readers (a plain EXR named .rexr). Every other host (iinfo, Python, iv,
// ImageCache users) gets the failed open.
bool ReportOnFirstRead(const std::string& name, const std::string& filename, bool request_error) {
#ifdef __GLIBC__
    return (name != filename || request_error) && std::strcmp(program_invocation_short_name, "oiiotool") == 0;
#else
    return false;
#endif
}

}  // namespace

class RexrInput final : public ImageInput {
public:
    RexrInput() = default;
    ~RexrInput() override { close(); }
    const char* format_name() const override { return "rexr"; }  // also .rti and .ptm
    int supports(string_view feature) const override { return feature == "arbitrary_metadata"; }
    bool valid_file(const std::string& filename) const override;
    bool open(const std::string& name, ImageSpec& newspec) override { return open(name, newspec, ImageSpec()); }
    bool open(const std::string& name, ImageSpec& newspec, const ImageSpec& config) override;
    bool close() override;
    int current_subimage() const override {
        lock_guard lock(*this);
        return m_subimage;
    }
    bool seek_subimage(int subimage, int miplevel) override;
    bool read_native_scanline(int subimage, int miplevel, int y, int z, void* data) override;
    // Whole-pixel float reads (ImageBuf, ImageCache, read_image) go straight into the caller's
    // buffer; OIIO's own would read into a buffer of its own and copy.
    bool read_scanlines(int subimage, int miplevel, int ybegin, int yend, int z, int chbegin, int chend,
                        TypeDesc format, void* data, stride_t xstride = AutoStride,
                        stride_t ystride = AutoStride) override;
    bool read_native_scanlines(int subimage, int miplevel, int ybegin, int yend, int z, void* data) override;

private:
    bool ResolveRequest(const std::string& filename, const std::map<std::string, std::string>& rest,
                        const ImageSpec& config);
    void MakeSpec(int subimage);
    // Relights rows [band_y0, band_y0 + kBandRows) of m_subimage into `dest`, or into the band
    // cache (m_pixels) when `dest` is null.
    bool FillBand(int band_y0, float* dest);

    std::string m_filename;
    std::unique_ptr<screenlit::RelightableReader> m_reader;
    ImageSpec m_header_attrs;  // screenlit:* metadata passed through to every subimage
    std::vector<screenlit::RelightView> m_views;
    Request m_request;
    int m_subimage = -1;
    screenlit::RexrBand m_band;
    int m_band_y0 = -1, m_band_subimage = -1;
    std::vector<float> m_pixels;  // relit rows of the cached band
    std::vector<float> m_whole;   // an enhancement mode's whole image (subimage 0 only)
    int m_whole_subimage = -1;
    std::string m_deferred_error;  // an open that failed, reported at the first read (ReportOnFirstRead)
};

bool RexrInput::valid_file(const std::string& filename) const {
    // Cheap: the magic number only ("not mine" is not "corrupt").
    std::string base = filename;
    std::map<std::string, std::string> rest;
    Strutil::get_rest_arguments(filename, base, rest);
    const auto f = screenlit::DetectRelightableFormat(base);
    return f == screenlit::RelightableFormat::Rexr || f == screenlit::RelightableFormat::Rti ||
           f == screenlit::RelightableFormat::Ptm ||
           (f == screenlit::RelightableFormat::RelightWeb && !std::filesystem::is_directory(base));
}

bool RexrInput::ResolveRequest(const std::string& filename, const std::map<std::string, std::string>& rest,
                               const ImageSpec& config) {
    using screenlit::ParseVec3;
    const screenlit::RexrHeader& h = m_reader->Header();
    Request& r = m_request;
    r = Request();
    r.light = h.default_light;
    r.source = "file default";
    // Lowest priority first, each later door overriding: environment, file name, config.
    if (const char* env = std::getenv("SCREENLIT_LIGHT"); env && *env) {
        r.light = ParseVec3(env, "SCREENLIT_LIGHT");
        r.source = "environment";
    }
    if (const char* env = std::getenv("SCREENLIT_VIEWS"); env && *env)
        r.views = screenlit::ParseViewSet(env, "SCREENLIT_VIEWS");
    if (auto it = rest.find("light"); it != rest.end()) {
        r.light = ParseVec3(it->second, filename + ": light");
        r.source = "filename";
    }
    if (auto it = rest.find("views"); it != rest.end())
        r.views = screenlit::ParseViewSet(it->second, filename + ": views");
    if (const ParamValue* p = config.find_attribute("screenlit:views"))
        r.views = screenlit::ParseViewSet(p->get_string(), "screenlit:views");
    if (auto it = rest.find("mode"); it != rest.end())
        r.mode = screenlit::ParseRelightMode(it->second);
    if (auto it = rest.find("intensity"); it != rest.end())
        r.intensity = screenlit::ParseNumber(it->second, filename + ": intensity");
    // Mode parameters, after the mode (each checked against it): the file name's, then the config's.
    if (const ParamValue* p = config.find_attribute("screenlit:mode"))
        r.mode = screenlit::ParseRelightMode(p->get_string());
    screenlit::SetModeParams(r.params, r.mode, rest, filename);
    for (const std::string& n : screenlit::ModeParamNames(r.mode))
        if (const ParamValue* p = config.find_attribute("screenlit:" + n))
            screenlit::SetModeParam(r.params, r.mode, n,
                                    p->type() == TypeString ? p->get_string() : Strutil::fmt::format("{}", p->get_float()),
                                    "screenlit:" + n);
    if (const ParamValue* p = config.find_attribute("screenlit:light")) {
        const TypeDesc t = p->type();
        if (t.basetype == TypeDesc::FLOAT && t.basevalues() == 3) {  // float[3], vector, point, normal, color
            const float* f = static_cast<const float*>(p->data());
            r.light = screenlit::Vec3(f[0], f[1], f[2]);
        } else if (t == TypeString) {
            r.light = ParseVec3(p->get_string(), "screenlit:light");
        } else {
            throw screenlit::Error("screenlit:light: expected float[3] or a string \"x,y,z\", got " +
                                   std::string(t.c_str()));
        }
        r.source = "config";
    }
    if (const ParamValue* p = config.find_attribute("screenlit:intensity"))
        r.intensity = p->get_float(1.0f);
    const std::string door = r.source == "config"        ? std::string("screenlit:light")
                             : r.source == "filename"    ? filename + ": light"
                             : r.source == "environment" ? std::string("SCREENLIT_LIGHT")
                                                         : filename + ": screenlit:defaultLight";
    r.light = screenlit::CheckLightDirection(r.light, door);
    if (!(r.intensity >= 0.0) || !std::isfinite(r.intensity))
        throw screenlit::Error("intensity must be a finite number >= 0");
    return true;
}

bool RexrInput::open(const std::string& name, ImageSpec& newspec, const ImageSpec& config) {
    close();
    std::map<std::string, std::string> rest;
    std::string filename = name;
    if (!Strutil::get_rest_arguments(name, filename, rest)) {
        errorfmt("{}: malformed ?key=value arguments in the file name", name);
        return false;
    }
    const auto format = screenlit::DetectRelightableFormat(filename);
    std::string error;
    bool request_error = false;  // the file is fine, what was asked of it is not
    if (!Filesystem::exists(filename)) {
        error = filename + ": no such file";
    } else if (format == screenlit::RelightableFormat::Unknown || Filesystem::is_directory(filename)) {
        error = filename + ": not a relightable image (no EXR magic number, nor #HSH1.2 or PTM_1.x, nor a relight "
                           "folder's info.json)";
    } else {
        try {
            m_reader = screenlit::OpenRelightable(filename);
        } catch (const std::exception& e) {
            error = e.what();
        }
        if (error.empty()) {
            try {
                ResolveRequest(filename, rest, config);
                screenlit::CheckRelightMode(m_reader->Header(), m_request.mode, filename);
            } catch (const std::exception& e) {
                error = e.what();
                request_error = true;
            }
        }
    }
    if (!error.empty()) {
        close();
        if (!ReportOnFirstRead(name, filename, request_error)) {
            errorfmt("{}", error);
            return false;
        }
        m_deferred_error = error;
        m_spec = ImageSpec(1, 1, 3, TypeFloat);
        m_spec.attribute("screenlit:error", error);
        m_subimage = 0;
        newspec = m_spec;
        return true;
    }
    m_filename = filename;
    const screenlit::RexrHeader& h = m_reader->Header();
    // The file's own metadata, passed through.
    ImageSpec& a = m_header_attrs;
    a.attribute("screenlit:version", h.format == "rexr" ? h.version : screenlit::kRexrVersion);
    a.attribute("screenlit:format", h.format);
    a.attribute("screenlit:layout", h.layout);
    if (h.Compact()) {
        a.attribute("screenlit:compactComponents", h.compact.components);
        a.attribute("screenlit:compactRMSE", h.compact.rmse_added);
    }
    a.attribute("screenlit:basis", h.basis);
    a.attribute("screenlit:order", h.order);
    a.attribute("screenlit:sampledRegion", h.sampled_hull.empty() ? "cone" : "hull");
    a.attribute("screenlit:sampledConeDeg", float(h.sampled_cone_deg));
    a.attribute("screenlit:sampledHullVertices", int(h.sampled_hull.size()));
    a.attribute("screenlit:blendWidthDeg", float(h.blend_width_deg));
    const float dl[3] = {float(h.default_light.x), float(h.default_light.y), float(h.default_light.z)};
    a.attribute("screenlit:defaultLight", TypeVector, dl);
    a.attribute("screenlit:fitRMSE", float(h.fit_rmse));
    a.attribute("screenlit:colorSpace", h.color_space);
    a.attribute("screenlit:lightCount", int(h.light_directions.size()));
    m_views = screenlit::StandardViews(m_request.light, m_request.mode, m_request.views);
    MakeSpec(0);
    newspec = m_spec;
    return true;
}

void RexrInput::MakeSpec(int subimage) {
    const screenlit::RexrHeader& h = m_reader->Header();
    const screenlit::RelightView& v = m_views[size_t(subimage)];
    m_spec = ImageSpec(h.width, h.height, 3, TypeFloat);
    if (v.mode == screenlit::RelightMode::Normal)
        m_spec.channelnames = {"N.X", "N.Y", "N.Z"};
    for (const ParamValue& p : m_header_attrs.extra_attribs)
        m_spec.attribute(p.name().string(), p.type(), p.data());
    const float l[3] = {float(v.light.x), float(v.light.y), float(v.light.z)};
    m_spec.attribute("screenlit:light", TypeVector, l);
    m_spec.attribute("screenlit:mode", screenlit::RelightModeName(v.mode));
    if (subimage == 0 && screenlit::IsEnhancement(v.mode))
        m_spec.attribute("screenlit:modeParams", screenlit::ModeParamString(m_request.params, v.mode));
    m_spec.attribute("screenlit:lightSource", subimage == 0 ? m_request.source : std::string("sweep"));
    m_spec.attribute("screenlit:intensity", float(subimage == 0 ? m_request.intensity : 1.0));
    m_spec.attribute("oiio:subimagename", v.name);
    m_spec.attribute("oiio:subimages", int(m_views.size()));
    const bool data = v.mode == screenlit::RelightMode::Normal || v.mode == screenlit::RelightMode::Height;
    if (v.mode == screenlit::RelightMode::Height)
        m_spec.attribute("screenlit:heightUnits", h.height_units);
    m_spec.attribute("oiio:ColorSpace", data                     ? std::string("raw")
                                        : h.DisplayEncoded() ? std::string("sRGB")
                                                             : std::string("Linear"));
    m_subimage = subimage;
}

bool RexrInput::seek_subimage(int subimage, int miplevel) {
    lock_guard lock(*this);
    if (!m_deferred_error.empty())
        return subimage == 0 && miplevel == 0;
    if (!m_reader)
        return false;
    if (subimage < 0 || subimage >= int(m_views.size()) || miplevel != 0)
        return false;
    if (subimage != m_subimage)
        MakeSpec(subimage);
    return true;
}

bool RexrInput::FillBand(int y0, float* dest) {
    const screenlit::RexrHeader& h = m_reader->Header();
    const int rows = std::min(kBandRows, h.height - y0);
    const screenlit::RelightView& v = m_views[size_t(m_subimage)];
    try {
        if (!dest) {
            m_pixels.resize(size_t(rows) * h.width * 3);
            dest = m_pixels.data();
        }
        if (screenlit::IsEnhancement(v.mode)) {
            // Enhancement modes filter neighbourhoods (and multi-light relights many times): the
            // whole image, once, then bands copied out of it.
            if (m_whole_subimage != m_subimage) {
                m_whole = screenlit::RelightFile(*m_reader, v.light, v.mode, m_request.intensity, m_request.params)
                              .pixels;
                m_whole_subimage = m_subimage;
            }
            std::copy_n(&m_whole[size_t(y0) * h.width * 3], size_t(rows) * h.width * 3, dest);
        } else {
            // Only the parts this view needs: a compact file's planes (and albedo) inside the sampled
            // region, the normal and albedo where the Lambertian model contributes, one map for a map.
            m_reader->ReadBand(y0, rows, m_band, screenlit::RelightParts(h, v.light, v.mode));
            screenlit::RelightBand(h, m_band, v.light, v.mode, m_subimage == 0 ? m_request.intensity : 1.0, dest);
        }
    } catch (const std::exception& e) {
        errorfmt("{}", e.what());
        m_band_y0 = -1;
        return false;
    }
    // A band relit straight into the caller's buffer is not kept.
    m_band_y0 = dest == m_pixels.data() ? y0 : -1;
    m_band_subimage = m_subimage;
    return true;
}

bool RexrInput::read_native_scanlines(int subimage, int miplevel, int ybegin, int yend, int, void* data) {
    lock_guard lock(*this);
    if (!m_deferred_error.empty()) {
        errorfmt("{}", m_deferred_error);
        return false;
    }
    if (!m_reader || subimage < 0 || subimage >= int(m_views.size()) || miplevel != 0) {
        errorfmt("subimage {} / MIP level {} does not exist", subimage, miplevel);
        return false;
    }
    if (subimage != m_subimage)
        MakeSpec(subimage);
    const int W = m_spec.width;
    if (ybegin < 0 || yend > m_spec.height || ybegin >= yend) {
        errorfmt("scanlines {}-{} out of range", ybegin, yend);
        return false;
    }
    float* out = static_cast<float*>(data);
    for (int y = ybegin; y < yend;) {
        const int band = y / kBandRows * kBandRows;
        const int band_end = std::min(band + kBandRows, m_spec.height);
        if (band == y && band_end <= yend && !(m_band_y0 == band && m_band_subimage == subimage)) {
            // A whole band asked for (ImageBuf and ImageCache read whole images): relit in place,
            // without the copy through the band cache.
            if (!FillBand(band, out + size_t(y - ybegin) * W * 3))
                return false;
            y = band_end;
            continue;
        }
        if (m_band_y0 != band || m_band_subimage != subimage)
            if (!FillBand(band, nullptr))
                return false;
        const int last = std::min(yend, band + kBandRows);
        std::memcpy(out + size_t(y - ybegin) * W * 3, &m_pixels[size_t(y - band) * W * 3],
                    size_t(last - y) * W * 3 * sizeof(float));
        y = last;
    }
    return true;
}

bool RexrInput::read_scanlines(int subimage, int miplevel, int ybegin, int yend, int z, int chbegin, int chend,
                               TypeDesc format, void* data, stride_t xstride, stride_t ystride) {
    const stride_t pixel = 3 * sizeof(float);
    int width = 0;
    {
        lock_guard lock(*this);
        if (m_reader)
            width = m_reader->Header().width;
    }
    const bool direct = (format == TypeFloat || format == TypeUnknown) && chbegin == 0 && chend == 3 &&
                        (xstride == AutoStride || xstride == pixel) &&
                        (ystride == AutoStride || ystride == pixel * stride_t(width));
    if (direct && width > 0)
        return read_native_scanlines(subimage, miplevel, ybegin, yend, z, data);
    return ImageInput::read_scanlines(subimage, miplevel, ybegin, yend, z, chbegin, chend, format, data, xstride,
                                      ystride);
}

bool RexrInput::read_native_scanline(int subimage, int miplevel, int y, int z, void* data) {
    return read_native_scanlines(subimage, miplevel, y, y + 1, z, data);
}

bool RexrInput::close() {
    m_reader.reset();
    m_views.clear();
    m_header_attrs = ImageSpec();
    m_subimage = -1;
    m_band_y0 = m_band_subimage = -1;
    m_pixels.clear();
    m_pixels.shrink_to_fit();
    m_whole.clear();
    m_whole.shrink_to_fit();
    m_whole_subimage = -1;
    m_band = screenlit::RexrBand();
    m_deferred_error.clear();
    return true;
}

OIIO_PLUGIN_EXPORTS_BEGIN
OIIO_EXPORT int rexr_imageio_version = OIIO_PLUGIN_VERSION;
OIIO_EXPORT const char* rexr_imageio_library_version() { return "screenlit rexr 0.1"; }
OIIO_EXPORT ImageInput* rexr_input_imageio_create() { return new RexrInput; }
// "json": a relight web folder's info.json (valid_file checks the name; no other OIIO reader takes .json).
OIIO_EXPORT const char* rexr_input_extensions[] = {"rexr", "rti", "ptm", "json", nullptr};
OIIO_PLUGIN_EXPORTS_END

OIIO_PLUGIN_NAMESPACE_END
