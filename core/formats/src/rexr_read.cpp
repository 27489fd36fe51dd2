// SPDX-License-Identifier: MIT
// The .rexr reader (rexr.h): the header, validated before anything is sized by it; the parts
// read band by band, only those asked for; the overview and the horizon grid.
#include "screenlit/rexr.h"


#include <ImfChannelList.h>
#include <ImfChromaticities.h>
#include <ImfFloatAttribute.h>
#include <ImfFloatVectorAttribute.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputPart.h>
#include <ImfIntAttribute.h>
#include <ImfMatrixAttribute.h>
#include <ImfMultiPartInputFile.h>
#include <ImfMultiPartOutputFile.h>
#include <ImfOutputPart.h>
#include <ImfPartType.h>
#include <ImfStandardAttributes.h>
#include <ImfStringAttribute.h>
#include <ImfThreading.h>
#include <ImfVecAttribute.h>
#include <Imath/half.h>

#include <cmath>
#include <cstring>
#include <fstream>

#include "parallel.h"
#include "rexr_layout.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/horizon.h"
#include "screenlit/reflectance.h"

namespace screenlit {

using namespace rexr_layout;

bool IsExrFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char m[4] = {0, 0, 0, 0};
    in.read(reinterpret_cast<char*>(m), 4);
    return in.gcount() == 4 && m[0] == 0x76 && m[1] == 0x2f && m[2] == 0x31 && m[3] == 0x01;
}

struct RexrReader::Impl {
    std::string path;
    RexrHeader header;
    std::unique_ptr<Imf::MultiPartInputFile> file;
    std::unique_ptr<Imf::InputPart> parts[kParts];  // version 1: every entry reads part 0
    std::vector<ChannelRef> channels;
    bool one_part = false;
    std::vector<float> horizon_rows;  // the horizon grid's rows of the last band read
};

namespace {

template <class A>
const A* Find(const Imf::Header& h, const char* name, const std::string& path, bool required = true) {
    const A* a = h.findTypedAttribute<A>(name);
    if (!a && required) {
        if (!h.findTypedAttribute<Imf::IntAttribute>("screenlit:version"))
            throw Error(path + ": not a screenlit relightable EXR (no screenlit:version attribute)");
        throw Error(path + ": missing or mistyped header attribute " + name);
    }
    return a;
}

double CheckRange(double v, double lo, double hi, const std::string& path, const char* name) {
    if (!std::isfinite(v) || v < lo || v > hi) {
        char buf[160];
        std::snprintf(buf, sizeof buf, ": %s: %g out of range [%g, %g]", name, v, lo, hi);
        throw Error(path + buf);
    }
    return v;
}

// A float-vector attribute; also as OpenImageIO rewrites one of 9 or 16 values (iconvert,
// oiiotool: as a 3×3 or 4×4 matrix).
std::vector<float> FloatVector(const Imf::Header& h, const char* name, const std::string& path) {
    if (auto m3 = h.findTypedAttribute<Imf::M33fAttribute>(name))
        return std::vector<float>(&m3->value()[0][0], &m3->value()[0][0] + 9);
    if (auto m4 = h.findTypedAttribute<Imf::M44fAttribute>(name))
        return std::vector<float>(&m4->value()[0][0], &m4->value()[0][0] + 16);
    return Find<Imf::FloatVectorAttribute>(h, name, path)->value();
}

// A vector of directions (unit: a hull's vertices, at least one; else the sampled lights,
// which a file converted from an .rti does not know).
std::vector<Vec3> ReadDirections(const Imf::Header& h, const char* name, const std::string& path, bool unit) {
    const std::vector<float> f = FloatVector(h, name, path);
    if ((unit && f.empty()) || f.size() % 3 != 0 || f.size() / 3 > kRexrMaxLights)
        throw Error(path + ": " + name + ": length " + std::to_string(f.size()) + " is not 3 x (" +
                    (unit ? "1" : "0") + ".." + std::to_string(kRexrMaxLights) + ")");
    std::vector<Vec3> out;
    for (size_t i = 0; i + 2 < f.size(); i += 3) {
        const Vec3 v(f[i], f[i + 1], f[i + 2]);
        if (unit && (!IsFinite(v) || std::fabs(Length(v) - 1.0) > 1e-3))
            throw Error(path + ": " + name + ": vertex " + std::to_string(i / 3) + " is not a unit vector");
        out.push_back(unit ? Normalize(v) : v);
    }
    return out;
}

// relight's PCA light basis (screenlit:basis rbf or bilinear; a converted relight folder), checked
// before anything is sized by it.
void ReadTable(const Imf::Header& h, const std::string& path, RexrHeader& H) {
    TabulatedLightBasis& t = H.table;
    t.planes = int(CheckRange(Find<Imf::IntAttribute>(h, "screenlit:tablePlanes", path)->value(), 1, 256, path,
                              "screenlit:tablePlanes"));
    t.samples = int(CheckRange(Find<Imf::IntAttribute>(h, "screenlit:tableSamples", path)->value(), 1, 65536, path,
                               "screenlit:tableSamples"));
    if (H.basis == "rbf") {
        t.lights = ReadDirections(h, "screenlit:tableLights", path, false);
        t.sigma = CheckRange(Find<Imf::FloatAttribute>(h, "screenlit:tableSigma", path)->value(), 1e-4, 100.0, path,
                             "screenlit:tableSigma");
        if (int(t.lights.size()) != t.samples)
            throw Error(path + ": screenlit:tableLights holds " + std::to_string(t.lights.size()) +
                        " lights, not screenlit:tableSamples (" + std::to_string(t.samples) + ")");
    } else {
        t.resolution = int(CheckRange(Find<Imf::IntAttribute>(h, "screenlit:tableResolution", path)->value(), 2, 256,
                                      path, "screenlit:tableResolution"));
        if (t.resolution * t.resolution != t.samples)
            throw Error(path + ": screenlit:tableSamples is not screenlit:tableResolution squared");
    }
    t.values = FloatVector(h, "screenlit:tableValues", path);
    const size_t n = size_t(t.planes + 1) * 3 * size_t(t.samples);
    if (t.values.size() != n)
        throw Error(path + ": screenlit:tableValues holds " + std::to_string(t.values.size()) + " values, not " +
                    std::to_string(n) + " ((planes + 1) x 3 x samples)");
    if (!std::all_of(t.values.begin(), t.values.end(), [](float v) { return std::isfinite(v) && std::fabs(v) < 1e6f; }))
        throw Error(path + ": screenlit:tableValues holds a value that is not finite");
}

// The screenlit:* header (part 0's) into H; the layout's channels are checked by the caller.
void ReadScreenlitHeader(const Imf::Header& h, const std::string& path, RexrHeader& H) {
    H.version = Find<Imf::IntAttribute>(h, "screenlit:version", path)->value();
    if (H.version < 1 || H.version > kRexrVersion)
        throw Error(path + ": screenlit:version " + std::to_string(H.version) +
                    " is not supported (this reader knows 1 and 2)");
    H.basis = Find<Imf::StringAttribute>(h, "screenlit:basis", path)->value();
    if (H.basis != "hsh-rti" && !(H.version >= 2 && H.Tabulated()))
        throw Error(path + ": screenlit:basis '" + H.basis.substr(0, 64) + "' is not supported (hsh-rti, rbf, bilinear)");
    H.order = int(CheckRange(Find<Imf::IntAttribute>(h, "screenlit:order", path)->value(), 1, 5, path, "screenlit:order"));
    H.layout = "full";
    if (H.version >= 2) {
        H.layout = Find<Imf::StringAttribute>(h, "screenlit:layout", path)->value();
        if (H.layout != "full" && H.layout != "compact")
            throw Error(path + ": screenlit:layout '" + H.layout.substr(0, 64) + "' is not supported (full, compact)");
    }
    if (H.Tabulated())
        ReadTable(h, path, H);
    H.light_directions = ReadDirections(h, "screenlit:lightDirections", path, false);
    const std::string region = Find<Imf::StringAttribute>(h, "screenlit:sampledRegion", path)->value();
    if (region == "hull")
        H.sampled_hull = ReadDirections(h, "screenlit:sampledHull", path, true);
    else if (region != "cone")
        throw Error(path + ": screenlit:sampledRegion '" + region.substr(0, 64) + "' is not supported (cone, hull)");
    H.sampled_cone_deg = CheckRange(Find<Imf::FloatAttribute>(h, "screenlit:sampledConeDeg", path)->value(), 0, 90, path,
                                    "screenlit:sampledConeDeg");
    H.blend_width_deg = CheckRange(Find<Imf::FloatAttribute>(h, "screenlit:blendWidthDeg", path)->value(), 0, 90, path,
                                   "screenlit:blendWidthDeg");
    const Imath::V3f dl = Find<Imf::V3fAttribute>(h, "screenlit:defaultLight", path)->value();
    H.default_light = Vec3(dl.x, dl.y, dl.z);
    if (!IsFinite(H.default_light) || Length(H.default_light) < 1e-6)
        throw Error(path + ": screenlit:defaultLight is not a valid direction");
    H.default_light = Normalize(H.default_light);
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:fitRMSE", path, false))
        H.fit_rmse = a->value();
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:regularization", path, false))
        H.regularization = a->value();
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:lambertPrior", path, false))
        H.lambert_prior = a->value();
    if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:pixelSizeMm", path, false))
        H.pixel_mm = CheckRange(a->value(), 1e-6, 1e3, path, "screenlit:pixelSizeMm");
    if (auto a = Find<Imf::V2iAttribute>(h, "screenlit:heightGridSize", path, false)) {
        const Imath::V2i g = a->value();
        if (g.x < 1 || g.y < 1 || g.x > kRexrMaxHeightGrid || g.y > kRexrMaxHeightGrid)
            throw Error(path + ": screenlit:heightGridSize " + std::to_string(g.x) + "x" + std::to_string(g.y) +
                        " is outside 1.." + std::to_string(kRexrMaxHeightGrid));
        const std::vector<float> v = FloatVector(h, "screenlit:heightGridMm", path);
        if (v.size() != size_t(g.x) * size_t(g.y))
            throw Error(path + ": screenlit:heightGridMm: " + std::to_string(v.size()) + " values for a " +
                        std::to_string(g.x) + "x" + std::to_string(g.y) + " grid");
        for (float z : v)
            if (!std::isfinite(z) || std::fabs(z) > 1e4f)
                throw Error(path + ": screenlit:heightGridMm: a height is not a finite value within 10 m");
        H.height_grid_w = g.x;
        H.height_grid_h = g.y;
        H.height_grid_mm = v;
    }
    if (H.Compact()) {
        CompactModel& cm = H.compact;
        cm.components = Find<Imf::IntAttribute>(h, "screenlit:compactComponents", path)->value();
        cm.mean = FloatVector(h, "screenlit:compactMean", path);
        cm.basis = FloatVector(h, "screenlit:compactBasis", path);
        cm.step = Find<Imf::FloatAttribute>(h, "screenlit:compactStep", path)->value();
        cm.albedo_step = Find<Imf::FloatAttribute>(h, "screenlit:albedoStep", path)->value();
        cm.normal_step = Find<Imf::FloatAttribute>(h, "screenlit:normalStep", path)->value();
        cm.chroma_epsilon = Find<Imf::FloatAttribute>(h, "screenlit:chromaEpsilon", path)->value();
        if (auto a = Find<Imf::FloatAttribute>(h, "screenlit:compactRMSE", path, false))
            cm.rmse_added = a->value();
        ValidateCompactModel(H, path);
    }
    if (auto a = Find<Imf::StringAttribute>(h, "screenlit:colorSpace", path, false))
        H.color_space = a->value().substr(0, 256);
    if (auto a = Find<Imf::StringAttribute>(h, "screenlit:inputColorSpace", path, false))
        H.input_colorspace = a->value().substr(0, 4096);
    if (auto a = Find<Imf::StringAttribute>(h, "screenlit:castShadows", path, false))
        H.cast_shadows = a->value().substr(0, 1024);
}

}  // namespace

RexrReader::RexrReader(const std::string& path) : m(std::make_unique<Impl>()) {
    m->path = path;
    if (!IsExrFile(path)) {
        std::ifstream in(path, std::ios::binary);
        throw Error(path + (in ? ": not an OpenEXR file (no EXR magic number)" : ": cannot open file"));
    }
    CheckExrHeaderBeforeOpening(path);
    try {
        SetThreadsIfUnset();
        m->file = std::make_unique<Imf::MultiPartInputFile>(path.c_str());
    } catch (const std::exception& e) {
        throw Error(path + ": corrupt EXR: " + e.what());
    }
    Imf::MultiPartInputFile& file = *m->file;
    const Imf::Header& h0 = file.header(0);
    RexrHeader& H = m->header;
    ReadScreenlitHeader(h0, path, H);
    m->one_part = H.version == 1;
    int index[kParts] = {0, 0, 0, 0, -1, -1, -1, -1, -1};
    if (m->one_part) {
        if (file.parts() != 1)
            throw Error(path + ": a version-1 .rexr has one part, this file has " + std::to_string(file.parts()));
    } else {
        // Version 2: the parts by name; every one must be there (the height and the overview are
        // optional), the model's with the header's data window.
        for (int p = 0; p < kParts; ++p) {
            index[p] = -1;
            for (int q = 0; q < file.parts(); ++q)
                if (file.header(q).hasName() && file.header(q).name() == kPartNames[p])
                    index[p] = q;
            if (index[p] < 0 && (p == kHeight || p == kHorizon || p == kOverview || p == kConfidence ||
                                 p == kReflectance))
                continue;
            if (p == kConfidence)
                H.has_confidence = true;
            if (p == kReflectance) {
                if (H.version < 3)
                    throw Error(path + ": a reflectance part in a version-" + std::to_string(H.version) +
                                " .rexr (it needs version 3: its coefficients model what the lobe leaves)");
                H.has_reflectance = true;
            }
            if (p == kOverview) {
                // Its size follows from the image's and its level (checked below).
                const auto* a = Find<Imf::IntAttribute>(h0, "screenlit:overviewLevel", path);
                H.overview_level = int(CheckRange(a->value(), 1, 16, path, "screenlit:overviewLevel"));
                continue;
            }
            if (p == kHeight) {
                H.has_height = true;
                const auto* u = Find<Imf::StringAttribute>(h0, "screenlit:heightUnits", path);
                if (u->value() != "mm" && u->value() != "px")
                    throw Error(path + ": screenlit:heightUnits '" + u->value().substr(0, 64) + "' is not mm or px");
                H.height_units = u->value();
            }
            if (p == kHorizon) {
                const auto* a = Find<Imf::IntAttribute>(h0, "screenlit:horizonAzimuths", path);
                H.horizon_azimuths = int(CheckRange(a->value(), 4, 64, path, "screenlit:horizonAzimuths"));
                const auto* sd = Find<Imf::FloatAttribute>(h0, "screenlit:shadowSoftnessDeg", path);
                H.shadow_softness_deg = CheckRange(sd->value(), 0.1, 45.0, path, "screenlit:shadowSoftnessDeg");
                if (const auto* hl = Find<Imf::IntAttribute>(h0, "screenlit:horizonLevel", path, false))
                    H.horizon_level = int(CheckRange(hl->value(), 1, 16, path, "screenlit:horizonLevel"));
                continue;  // its data window is the horizon grid's (checked below)
            }
            if (index[p] < 0)
                throw Error(path + ": missing part '" + kPartNames[p] + "' (a version-2 .rexr has preview, normal, "
                            "albedo and coefficients)");
            if (file.header(index[p]).dataWindow() != h0.dataWindow())
                throw Error(path + ": part '" + kPartNames[p] + "' has another data window than the preview's");
        }
    }
    const Imath::Box2i dw = h0.dataWindow();
    const int64_t w = int64_t(dw.max.x) - dw.min.x + 1, hh = int64_t(dw.max.y) - dw.min.y + 1;
    if (w < 1 || hh < 1 || w > kRexrMaxDimension || hh > kRexrMaxDimension)
        throw Error(path + ": image size " + std::to_string(w) + "x" + std::to_string(hh) + " out of range");
    if (dw.min.x != 0 || dw.min.y != 0)
        throw Error(path + ": data window must start at 0,0");
    H.width = int(w);
    H.height = int(hh);
    // The overview and the horizon are grids of a level L: ceil(w/2^L) × ceil(h/2^L) from 0,0.
    auto check_grid = [&](int part, int L, const char* attribute) {
        const Imath::Box2i g = file.header(index[part]).dataWindow();
        const int64_t want_w = LevelSide(w, L), want_h = LevelSide(hh, L);
        if (g.min.x != 0 || g.min.y != 0 || int64_t(g.max.x) + 1 != want_w || int64_t(g.max.y) + 1 != want_h)
            throw Error(path + ": part '" + kPartNames[part] + "' is " + std::to_string(int64_t(g.max.x) - g.min.x + 1) +
                        "x" + std::to_string(int64_t(g.max.y) - g.min.y + 1) + " from " + std::to_string(g.min.x) + "," +
                        std::to_string(g.min.y) + ", not the " + std::to_string(want_w) + "x" + std::to_string(want_h) +
                        " from 0,0 that " + attribute + " " + std::to_string(L) + " makes of " + std::to_string(w) +
                        "x" + std::to_string(hh));
    };
    if (H.overview_level > 0)
        check_grid(kOverview, H.overview_level, "screenlit:overviewLevel");
    if (H.horizon_azimuths > 0)
        check_grid(kHorizon, H.horizon_level, "screenlit:horizonLevel");
    // Every channel the layout needs must be present, in its part (and in the overview).
    m->channels = LayoutChannels(H);
    if (H.overview_level > 0)
        for (const ChannelRef& ch : OverviewChannels(m->channels))
            m->channels.push_back(ch);
    bool all_float = true;
    for (const ChannelRef& ch : m->channels) {
        const Imf::Channel* c = file.header(index[ch.part]).channels().findChannel(ch.name);
        if (!c)
            throw Error(path + ": missing channel " + ch.name + (m->one_part ? "" : std::string(" in part ") + kPartNames[ch.part]));
        if (c->type == Imf::UINT)
            throw Error(path + ": channel " + ch.name + " holds integers, not half or float values");
        if (c->xSampling != 1 || c->ySampling != 1)
            throw Error(path + ": channel " + ch.name + " is subsampled");
        if (ch.kind == 0 && c->type != Imf::FLOAT)
            all_float = false;
        if (ch.kind == 5 && c->type != Imf::FLOAT)
            throw Error(path + ": the height channel Z must hold float values");
    }
    H.float_coefficients = all_float && !H.Compact();
    try {
        for (int p = 0; p < kParts; ++p)
            if (HasPart(H, p))
                m->parts[p] = std::make_unique<Imf::InputPart>(file, index[p]);
    } catch (const std::exception& e) {
        throw Error(path + ": corrupt EXR: " + e.what());
    }
}

RexrReader::~RexrReader() = default;

const RexrHeader& RexrReader::Header() const { return m->header; }

void RexrReader::ReadBand(int y0, int rows, RexrBand& b, unsigned parts) {
    if (y0 < 0 || rows < 1 || int64_t(y0) + rows > m->header.height)
        throw Error(m->path + ": rows out of range");
    Read(false, y0, rows, b, parts);
}

void RexrReader::ReadOverview(RexrBand& b, unsigned parts) {
    const RexrHeader& H = m->header;
    if (H.overview_level <= 0)
        throw Error(m->path + ": no overview part");
    Read(true, 0, int(LevelSide(H.height, H.overview_level)), b,
         parts & ~unsigned(kPartPreview));
}

// Rows [y0, y0 + rows) of the model's parts, or of the overview (whose channels have the same
// names in one part).
void RexrReader::Read(bool overview, int y0, int rows, RexrBand& b, unsigned parts) {
    const RexrHeader& H = m->header;
    const int width = overview ? int(LevelSide(H.width, H.overview_level)) : H.width;
    const bool compact = H.Compact();
    // What the file must give for what was asked: a compact file's coefficients come from its
    // planes and albedo; a full file has no planes, its coefficients stand in for them.
    if ((parts & kPartHeight) && !H.has_height)
        throw Error(m->path + ": no height layer (screenlit shape --store adds one)");
    if ((parts & kPartHorizon) && (H.horizon_azimuths <= 0 || overview))
        parts &= ~unsigned(kPartHorizon);  // nothing casts a shadow
    if ((parts & kPartConfidence) && (!H.has_confidence || overview))
        parts &= ~unsigned(kPartConfidence);  // no confidence stored: the band's stays empty
    if ((parts & kPartReflectance) && (!H.has_reflectance || overview))
        parts &= ~unsigned(kPartReflectance);  // no lobes (the overview has none)
    unsigned read = parts;
    if (compact && (parts & kPartCoefficients))
        read = (read & ~kPartCoefficients) | kPartPlanes;
    if (!compact && (parts & kPartPlanes))
        read = (read & ~kPartPlanes) | kPartCoefficients;
    b.Resize(y0, rows, width, H.Terms(), compact ? H.compact.components : 0, read, H.horizon_azimuths);
    Imf::FrameBuffer fb[kParts];
    bool want[kParts] = {false, false, false, false, false, false, false, false, false};
    for (const ChannelRef& ch : m->channels) {
        if ((ch.part == kOverview) != overview)
            continue;
        const bool on = ch.kind == 0 ? (read & kPartCoefficients) != 0
                        : ch.kind == 1 ? (read & kPartNormal) != 0
                        : ch.kind == 2 ? !b.albedo.empty()
                        : ch.kind == 3 ? (read & kPartPreview) != 0
                        : ch.kind == 5 ? (read & kPartHeight) != 0
                        : ch.kind == 6 ? false  // below: ReadHorizon
                        : ch.kind == 7 ? (read & kPartConfidence) != 0
                        : ch.kind == 8 ? (read & kPartReflectance) != 0
                                       : (read & kPartPlanes) != 0;
        if (!on)
            continue;
        const int part = m->one_part ? 0 : ch.part;
        fb[part].insert(ch.name, PlaneSlice(Imf::FLOAT, PlaneOf(b, ch), y0, width));
        want[part] = true;
    }
    try {
        for (int p = 0; p < kParts; ++p)
            if (want[p]) {
                m->parts[p]->setFrameBuffer(fb[p]);
                m->parts[p]->readPixels(y0, y0 + rows - 1);
            }
    } catch (const std::exception& e) {
        throw Error(m->path + ": corrupt or truncated pixel data" + (overview ? std::string(" in the overview") : "") +
                    ": " + e.what());
    }
    if (read & kPartHorizon)
        ReadHorizon(y0, rows, b);
    // A confidence is a weight in [0, 1]: anything else a file holds (NaN, a negative, a huge
    // value) is taken as none or full, never passed on.
    for (float& c : b.confidence)
        c = c >= 0.0f ? std::min(c, 1.0f) : 0.0f;
    if (!b.reflectance.empty())
        SanitiseLobes(b.reflectance.data(), b.Pixels());
    if (compact && (parts & kPartCoefficients))
        ExpandCompactBand(H, b);
}

bool CopyCastShadows(RelightableReader& src, RexrHeader& dst, std::vector<uint8_t>& codes) {
    const RexrHeader& s = src.Header();
    codes.clear();
    dst.cast_shadows = s.cast_shadows;
    if (s.horizon_azimuths <= 0 && s.cast_shadows.empty()) {
        dst.horizon_azimuths = 0;
        return false;
    }
    dst.horizon_azimuths = s.horizon_azimuths > 0 ? s.horizon_azimuths : kHorizonAzimuths;
    dst.shadow_softness_deg = s.shadow_softness_deg;
    codes = src.ReadHorizonCodes();
    return true;
}

void CopyRexr(const std::string& in, const std::string& out, const std::function<void(RexrHeader&)>& edit,
              const std::function<void(RexrBand&)>& band_edit, bool force) {
    RexrReader reader(in);
    RexrHeader h = reader.Header();
    const bool had_height = h.has_height;
    edit(h);
    const unsigned parts = (h.Compact() ? kPartPlanes : kPartCoefficients) | kPartNormal | kPartAlbedo | kPartPreview |
                           (h.has_confidence ? kPartConfidence : 0u) | (had_height ? kPartHeight : 0u) |
                           (h.has_reflectance ? kPartReflectance : 0u);
    std::vector<uint8_t> codes;
    const bool shadows = CopyCastShadows(reader, h, codes);
    RexrWriter writer(out, h, force);
    if (shadows)
        writer.SetCastShadows(std::move(codes), h.cast_shadows);
    RexrBand band;
    for (int y0 = 0; y0 < h.height; y0 += 64) {
        reader.ReadBand(y0, std::min(64, h.height - y0), band, parts);
        if (band_edit)
            band_edit(band);
        writer.WriteBand(band);
    }
    writer.SetFitRmse(h.fit_rmse);
    writer.SetCompactRmse(h.compact.rmse_added);
    writer.Finish();
}

std::vector<uint8_t> RexrReader::ReadHorizonCodes() {
    const RexrHeader& H = m->header;
    if (H.horizon_azimuths <= 0)
        return {};
    const int L = H.horizon_level, A = H.horizon_azimuths;
    const int gw = int(LevelSide(H.width, L)), gh = int(LevelSide(H.height, L));
    const size_t N = size_t(gw) * gh;
    std::vector<uint8_t> codes(N * size_t(A));
    std::vector<float> g(size_t(A) * size_t(std::min(gh, 64)) * gw);
    for (int y0 = 0; y0 < gh; y0 += 64) {
        const int rows = std::min(64, gh - y0);
        Imf::FrameBuffer fb;
        for (int a = 0; a < A; ++a)
            fb.insert(HorizonChannel(a), PlaneSlice(Imf::FLOAT, &g[size_t(a) * rows * gw], y0, gw));
        try {
            m->parts[kHorizon]->setFrameBuffer(fb);
            m->parts[kHorizon]->readPixels(y0, y0 + rows - 1);
        } catch (const std::exception& e) {
            throw Error(m->path + ": corrupt or truncated pixel data in the horizon: " + e.what());
        }
        const long top = long(90.0 / kHorizonStepDeg) - 1;
        for (int a = 0; a < A; ++a)
            for (size_t i = 0; i < size_t(rows) * gw; ++i) {
                const float v = g[size_t(a) * rows * gw + i];
                codes[size_t(a) * N + size_t(y0) * gw + i] =
                    uint8_t(v > 0.0f ? std::min(std::lround(v / kHorizonStepDeg), top) : 0);
            }
    }
    return codes;
}

// The horizon of image rows [y0, y0 + rows): the grid's rows around them, upsampled bilinearly
// (grid pixel centres at (2^L·(i + ½)), the edge repeated); at level 0 the stored values.
void RexrReader::ReadHorizon(int y0, int rows, RexrBand& b) {
    const RexrHeader& H = m->header;
    const int L = H.horizon_level, A = H.horizon_azimuths, W = H.width;
    const int gw = int(LevelSide(W, L)), gh = int(LevelSide(H.height, L));
    const double B = double(1 << L);
    auto grid_y = [&](int y) { return (y + 0.5) / B - 0.5; };
    const int g0 = L == 0 ? y0 : std::clamp(int(std::floor(grid_y(y0))), 0, gh - 1);
    const int g1 = L == 0 ? y0 + rows - 1 : std::clamp(int(std::floor(grid_y(y0 + rows - 1))) + 1, 0, gh - 1);
    const int grows = g1 - g0 + 1;
    std::vector<float>& g = L == 0 ? b.horizon : m->horizon_rows;
    if (L > 0)
        g.resize(size_t(A) * grows * gw);
    Imf::FrameBuffer fb;
    for (int a = 0; a < A; ++a)
        fb.insert(HorizonChannel(a), PlaneSlice(Imf::FLOAT, &g[size_t(a) * grows * gw], g0, gw));
    try {
        m->parts[kHorizon]->setFrameBuffer(fb);
        m->parts[kHorizon]->readPixels(g0, g1);
    } catch (const std::exception& e) {
        throw Error(m->path + ": corrupt or truncated pixel data in the horizon: " + e.what());
    }
    if (L == 0)
        return;
    std::vector<int> x0(static_cast<size_t>(W)), x1(static_cast<size_t>(W));
    std::vector<float> tx(static_cast<size_t>(W));
    for (int x = 0; x < W; ++x) {
        const double gx = (x + 0.5) / B - 0.5, f = std::floor(gx);
        x0[size_t(x)] = std::clamp(int(f), 0, gw - 1);
        x1[size_t(x)] = std::clamp(int(f) + 1, 0, gw - 1);
        tx[size_t(x)] = gx < 0 ? 0.0f : float(gx - f);
    }
    const size_t px = b.Pixels();
    for (int r = 0; r < rows; ++r) {
        const double gy = grid_y(y0 + r), f = std::floor(gy);
        const int ya = std::clamp(int(f), 0, gh - 1) - g0, yb = std::clamp(int(f) + 1, 0, gh - 1) - g0;
        const float ty = gy < 0 ? 0.0f : float(gy - f);
        for (int a = 0; a < A; ++a) {
            const float* ra = &g[(size_t(a) * grows + size_t(ya)) * gw];
            const float* rb = &g[(size_t(a) * grows + size_t(yb)) * gw];
            float* out = &b.horizon[size_t(a) * px + size_t(r) * W];
            for (int x = 0; x < W; ++x) {
                const float t = tx[size_t(x)];
                const float top = ra[x0[size_t(x)]] + t * (ra[x1[size_t(x)]] - ra[x0[size_t(x)]]);
                const float bot = rb[x0[size_t(x)]] + t * (rb[x1[size_t(x)]] - rb[x0[size_t(x)]]);
                out[x] = top + ty * (bot - top);
            }
        }
    }
}

}  // namespace screenlit
