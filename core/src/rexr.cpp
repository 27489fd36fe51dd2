// SPDX-License-Identifier: MIT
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

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <thread>

#include "parallel.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/horizon.h"
#include "screenlit/light_set.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

const char* const kRGB[3] = {"R", "G", "B"};
const char* const kXYZ[3] = {"X", "Y", "Z"};

// The parts of a version-2 file, in file order (docs/format.md). Part 0 is what a plain EXR
// viewer shows first, and carries the screenlit:* header.
// The height part (written by `screenlit shape --store`) is optional and comes next.
// The horizon (cast shadows, computed by fits and handed to the writer) is optional and comes
// after it. The overview (written for large images) is optional too and comes after them; its
// channels are the model's (not the preview's, the horizon's or the confidence's), with the same
// names and types. The confidence (written by fits) is optional and comes last.
enum PartIndex {
    kPreview = 0, kNormal = 1, kAlbedo = 2, kCoefficients = 3, kHeight = 4, kHorizon = 5, kOverview = 6,
    kConfidence = 7, kParts = 8
};
constexpr int kRequiredParts = 4;
const char* const kPartNames[kParts] = {"preview", "normal", "albedo",   "coefficients",
                                        "height",  "horizon", "overview", "confidence"};
bool HasPart(const RexrHeader& h, int p) {
    return p < kRequiredParts || (p == kHeight && h.has_height) || (p == kHorizon && h.horizon_azimuths > 0) ||
           (p == kOverview && h.overview_level > 0) || (p == kConfidence && h.has_confidence);
}

// A side of n pixels at level L of a 2×2 pyramid: ceil(n / 2^L) (the overview's and the horizon's grids).
int64_t LevelSide(int64_t n, int L) { return (n + (int64_t(1) << L) - 1) >> L; }

std::string HorizonChannel(int a) {
    char buf[16];
    std::snprintf(buf, sizeof buf, "H%02d", a);
    return buf;
}

std::string CoeffChannel(int k, int c) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "hsh.c%02d.%s", k, kRGB[c]);
    return buf;
}

std::string PlaneChannel(int k) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "pca.c%02d", k);
    return buf;
}

// One channel of the layout: its name, the part it lives in and where its values are in a band.
struct ChannelRef {
    std::string name;
    PartIndex part;
    int kind;   // 0 coeff (index = k*3+c), 1 normal, 2 albedo, 3 preview, 4 plane (index = k), 5 height,
                // 6 horizon (index = azimuth), 7 confidence
    int index;
};

std::vector<ChannelRef> LayoutChannels(const RexrHeader& h) {
    std::vector<ChannelRef> v;
    for (int c = 0; c < 3; ++c)
        v.push_back({kRGB[c], kPreview, 3, c});
    for (int a = 0; a < 3; ++a)
        v.push_back({std::string("N.") + kXYZ[a], kNormal, 1, a});
    for (int c = 0; c < 3; ++c)
        v.push_back({std::string("albedo.") + kRGB[c], kAlbedo, 2, c});
    if (h.Compact()) {
        for (int k = 0; k < h.compact.components; ++k)
            v.push_back({PlaneChannel(k), kCoefficients, 4, k});
    } else {
        for (int k = 0; k < h.Terms(); ++k)
            for (int c = 0; c < 3; ++c)
                v.push_back({CoeffChannel(k, c), kCoefficients, 0, k * 3 + c});
    }
    if (h.has_height)
        v.push_back({"Z", kHeight, 5, 0});
    for (int a = 0; a < h.horizon_azimuths; ++a)
        v.push_back({HorizonChannel(a), kHorizon, 6, a});
    if (h.has_confidence)
        v.push_back({"C", kConfidence, 7, 0});
    return v;
}

// The overview part's channels: the model's, under the same names.
std::vector<ChannelRef> OverviewChannels(const std::vector<ChannelRef>& layout) {
    std::vector<ChannelRef> v;
    for (ChannelRef ch : layout)
        if (ch.kind != 3 && ch.kind != 6 && ch.kind != 7) {
            ch.part = kOverview;
            v.push_back(ch);
        }
    return v;
}

// The file's type of a channel: coefficients half unless asked for float, the height float.
Imf::PixelType ChannelType(const RexrHeader& h, const ChannelRef& ch) {
    if (ch.kind == 5 || (ch.kind == 0 && h.float_coefficients && !h.Compact()))
        return Imf::FLOAT;
    return Imf::HALF;
}

float* PlaneOf(RexrBand& b, const ChannelRef& ch) {
    const size_t n = b.Pixels();
    switch (ch.kind) {
    case 0: return &b.coeff[size_t(ch.index) * n];
    case 1: return &b.normal[size_t(ch.index) * n];
    case 2: return &b.albedo[size_t(ch.index) * n];
    case 3: return &b.preview[size_t(ch.index) * n];
    case 5: return b.height.data();
    case 6: return &b.horizon[size_t(ch.index) * n];
    case 7: return b.confidence.data();
    default: return &b.planes[size_t(ch.index) * n];
    }
}

// Slice for rows [y0, ...) of a planar array of `T` covering those rows.
template <class T>
Imf::Slice PlaneSlice(Imf::PixelType type, T* plane, int y0, int width) {
    char* base = reinterpret_cast<char*>(plane) - (ptrdiff_t(y0) * width) * ptrdiff_t(sizeof(T));
    return Imf::Slice(type, base, sizeof(T), sizeof(T) * size_t(width));
}

Imf::FloatVectorAttribute Flat(const std::vector<Vec3>& v) {  // x0 y0 z0 x1 …
    std::vector<float> f;
    for (const Vec3& d : v)
        f.insert(f.end(), {float(d.x), float(d.y), float(d.z)});
    return Imf::FloatVectorAttribute(f);
}

void SetThreadsIfUnset() {
    // Compress and decompress on all cores (OpenEXR's own pool), unless the host program
    // (e.g. OIIO) has set a count.
    if (Imf::globalThreadCount() == 0)
        Imf::setGlobalThreadCount(int(std::max(1u, std::thread::hardware_concurrency())));
}

}  // namespace

void RexrBand::Resize(int y0_, int rows_, int width_, int terms_, int components_, unsigned parts, int azimuths_) {
    y0 = y0_;
    rows = rows_;
    width = width_;
    terms = terms_;
    components = components_;
    const size_t n = Pixels();
    auto size = [](std::vector<float>& v, bool on, size_t count) {
        if (on)
            v.resize(count);
        else
            v.clear();  // keeps its capacity for the next band
    };
    const bool planes_on = (parts & kPartPlanes) && components > 0;
    size(coeff, parts & kPartCoefficients, n * 3 * size_t(terms));
    size(planes, planes_on, n * size_t(components));
    size(normal, parts & kPartNormal, n * 3);
    size(albedo, (parts & kPartAlbedo) || planes_on, n * 3);
    size(preview, parts & kPartPreview, n * 3);
    size(height, parts & kPartHeight, n);
    size(confidence, parts & kPartConfidence, n);
    azimuths = (parts & kPartHorizon) ? azimuths_ : 0;
    size(horizon, azimuths > 0, n * size_t(azimuths));
}

int RexrHorizonLevel(int width, int height) {
    int L = 0;
    while (L < 16 && LevelSide(width, L) * LevelSide(height, L) > kRexrHorizonPixels)
        ++L;
    return L;
}

int RexrOverviewLevel(int width, int height) {
    const int side = std::max(width, height);
    if (side <= kRexrOverviewSide)
        return 0;
    int L = 2;
    while (LevelSide(side, L) > kRexrOverviewSide)
        ++L;
    return L;
}

void RelightableReader::ReadOverview(RexrBand&, unsigned) {
    throw Error("internal error: this relightable has no overview");
}

bool IsExrFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char m[4] = {0, 0, 0, 0};
    in.read(reinterpret_cast<char*>(m), 4);
    return in.gcount() == 4 && m[0] == 0x76 && m[1] == 0x2f && m[2] == 0x31 && m[3] == 0x01;
}

// ---------------------------------------------------------------------------------

struct RexrWriter::Impl {
    std::string path;
    RexrHeader header;  // as written: the overview's and the horizon's levels set
    StagedFile staged;
    // A fit's file before its cast shadows are known: Finish() writes `staged` again from it,
    // with the horizon part. Never committed: removed with the writer.
    std::unique_ptr<StagedFile> model_pass;
    std::vector<ChannelRef> channels;
    std::vector<Imf::Header> hdrs;  // by PartIndex, until the file is opened
    std::unique_ptr<Imf::MultiPartOutputFile> file;
    std::unique_ptr<Imf::OutputPart> parts[kParts];  // the file's parts, by PartIndex (null: absent)
    bool shadows_set = false;        // SetCastShadows was called
    std::vector<uint8_t> codes;      // the horizon grid's codes (empty: no horizon stored)
    std::string shadow_note;
    int next_row = 0;
    double fit_rmse = 0.0, compact_rmse = 0.0;
    std::vector<std::vector<Imath::half>> halves;  // reused across bands
    // The overview's row being accumulated: sums of the stored values, [channel][x].
    std::vector<ChannelRef> ov_channels;
    int ov_w = 0, ov_row = 0;
    std::vector<double> ov_sum;
    std::vector<float> ov_out;
    std::vector<Imath::half> ov_half;
    int hz_w = 0, hz_h = 0;  // the horizon grid
    Impl(const std::string& p, const RexrHeader& h, bool force) : path(p), header(h), staged(p, force) {}
    // A channel's stored values for the overview: the band's floats, or the halves written.
    struct Stored {
        const float* f = nullptr;
        const Imath::half* h = nullptr;
    };
    void AddToOverview(const std::vector<Stored>& values, int rows, int y0);
    void WriteOverviewRow();
    void AddShadowAttributes(Imf::Header& preview) const;
    void Open();
    void WriteHorizon(Imf::OutputPart& part) const;
    void Rewrite();
};

// What the preview's header says of cast shadows: the note, and the horizon part's description
// when the file has one.
void RexrWriter::Impl::AddShadowAttributes(Imf::Header& hdr) const {
    if (header.horizon_azimuths <= 0 || !shadows_set)
        return;
    hdr.insert("screenlit:castShadows", Imf::StringAttribute(shadow_note));
    if (codes.empty())
        return;
    hdr.insert("screenlit:horizonAzimuths", Imf::IntAttribute(header.horizon_azimuths));
    hdr.insert("screenlit:shadowSoftnessDeg", Imf::FloatAttribute(float(header.shadow_softness_deg)));
    if (header.horizon_level > 0)
        hdr.insert("screenlit:horizonLevel", Imf::IntAttribute(header.horizon_level));
}

// Opens the file at the first band: with the horizon part when the shadows are already known,
// else (a fit) into the first pass, without it.
void RexrWriter::Impl::Open() {
    if (file)
        return;
    const bool deferred = header.horizon_azimuths > 0 && !shadows_set;
    const bool horizon = header.horizon_azimuths > 0 && shadows_set && !codes.empty();
    if (deferred)
        model_pass = std::make_unique<StagedFile>(path, true);
    AddShadowAttributes(hdrs[kPreview]);
    try {
        SetThreadsIfUnset();
        std::vector<Imf::Header> present;
        for (int p = 0; p < kParts; ++p)
            if (HasPart(header, p) && (p != kHorizon || horizon))
                present.push_back(hdrs[size_t(p)]);
        const std::string& target = deferred ? model_pass->Path() : staged.Path();
        file = std::make_unique<Imf::MultiPartOutputFile>(target.c_str(), present.data(), int(present.size()));
        for (int p = 0, q = 0; p < kParts; ++p)
            if (HasPart(header, p) && (p != kHorizon || horizon))
                parts[p] = std::make_unique<Imf::OutputPart>(*file, q++);
    } catch (const std::exception& e) {
        throw Error(path + ": cannot write: " + e.what());
    }
}

// The horizon part from the codes, in bands of rows.
void RexrWriter::Impl::WriteHorizon(Imf::OutputPart& part) const {
    const int W = hz_w, H = hz_h, A = header.horizon_azimuths;
    const size_t N = size_t(W) * H;
    const int band = 64;
    std::vector<Imath::half> hv(size_t(A) * size_t(band) * W);
    for (int y0 = 0; y0 < H; y0 += band) {
        const int rows = std::min(band, H - y0);
        const size_t n = size_t(rows) * W;
        Imf::FrameBuffer fb;
        for (int a = 0; a < A; ++a) {
            const uint8_t* c = &codes[size_t(a) * N + size_t(y0) * W];
            Imath::half* d = &hv[size_t(a) * n];
            for (size_t i = 0; i < n; ++i)
                d[i] = Imath::half(float(c[i] * kHorizonStepDeg));
            fb.insert(HorizonChannel(a), PlaneSlice(Imf::HALF, d, y0, W));
        }
        part.setFrameBuffer(fb);
        part.writePixels(rows);
    }
}

// The file again from the first pass, with what is known now: every part's compressed chunks
// copied as they are (OpenEXR's copyPixels), the horizon part added when there is one.
void RexrWriter::Impl::Rewrite() {
    Imf::MultiPartInputFile in(model_pass->Path().c_str());
    // The parts in the order a direct write has them (PartIndex): the horizon in its place, so
    // that the file is the same bytes as one whose shadows were known from the start.
    std::vector<Imf::Header> out;
    std::vector<int> source;  // per output part: the first pass's part, or -1 for the horizon
    int q = 0;
    for (int p = 0; p < kParts; ++p) {
        if (!HasPart(header, p))
            continue;
        if (p == kHorizon) {
            if (!codes.empty()) {
                out.push_back(hdrs[kHorizon]);
                source.push_back(-1);
            }
            continue;
        }
        out.push_back(in.header(q));
        source.push_back(q++);
    }
    AddShadowAttributes(out[0]);
    Imf::MultiPartOutputFile o(staged.Path().c_str(), out.data(), int(out.size()));
    for (size_t k = 0; k < out.size(); ++k) {
        Imf::OutputPart op(o, int(k));
        if (source[k] < 0) {
            WriteHorizon(op);
        } else {
            Imf::InputPart ip(in, source[k]);
            op.copyPixels(ip);
        }
    }
}

// Adds rows [y0, y0 + rows) (values[c]: channel c's stored values of those rows) into the
// overview, writing each overview row once its last image row is in.
void RexrWriter::Impl::AddToOverview(const std::vector<Stored>& values, int rows, int y0) {
    const int L = header.overview_level, W = header.width, H = header.height;
    const int64_t nch = int64_t(ov_channels.size());
    for (int r0 = 0; r0 < rows;) {
        // The band's rows of the current overview row: [r0, r1).
        const int y = y0 + r0, r1 = std::min(rows, r0 + ((((y >> L) + 1) << L) - y));
        ParallelFor(0, nch, [&](int64_t c) {
            double* sum = &ov_sum[size_t(c) * size_t(ov_w)];
            const Stored& v = values[size_t(c)];
            for (int r = r0; r < r1; ++r) {
                const size_t at = size_t(r) * W;
                if (v.h)
                    for (int x = 0; x < W; ++x)
                        sum[x >> L] += float(v.h[at + x]);
                else
                    for (int x = 0; x < W; ++x)
                        sum[x >> L] += v.f[at + x];
            }
        });
        if ((((y0 + r1) & ((1 << L) - 1)) == 0) || y0 + r1 == H)
            WriteOverviewRow();
        r0 = r1;
    }
}

void RexrWriter::Impl::WriteOverviewRow() {
    const int L = header.overview_level, B = 1 << L, W = header.width, H = header.height;
    const int bh = std::min(B, H - ov_row * B);
    const size_t nch = ov_channels.size(), ow = size_t(ov_w);
    ov_out.resize(nch * ow);
    for (size_t c = 0; c < nch; ++c)
        for (size_t x = 0; x < ow; ++x) {
            const int bw = std::min(B, W - int(x) * B);
            ov_out[c * ow + x] = float(ov_sum[c * ow + x] / (double(bw) * bh));
        }
    // Means of unit normals are shorter: unit again, as a viewer's averaged levels are.
    float* n[3] = {nullptr, nullptr, nullptr};
    for (size_t c = 0; c < nch; ++c)
        if (ov_channels[c].kind == 1)
            n[ov_channels[c].index] = &ov_out[c * ow];
    for (size_t x = 0; x < ow && n[0] && n[1] && n[2]; ++x) {
        const double len = std::sqrt(double(n[0][x]) * n[0][x] + double(n[1][x]) * n[1][x] + double(n[2][x]) * n[2][x]);
        if (len > 1e-12)
            for (float* a : n)
                a[x] = float(a[x] / len);
    }
    ov_half.resize(nch * ow);
    Imf::FrameBuffer fb;
    for (size_t c = 0; c < nch; ++c) {
        if (ChannelType(header, ov_channels[c]) == Imf::FLOAT) {
            fb.insert(ov_channels[c].name, PlaneSlice(Imf::FLOAT, &ov_out[c * ow], ov_row, ov_w));
        } else {
            std::copy_n(&ov_out[c * ow], ow, &ov_half[c * ow]);
            fb.insert(ov_channels[c].name, PlaneSlice(Imf::HALF, &ov_half[c * ow], ov_row, ov_w));
        }
    }
    parts[kOverview]->setFrameBuffer(fb);
    parts[kOverview]->writePixels(1);
    std::fill(ov_sum.begin(), ov_sum.end(), 0.0);
    ++ov_row;
}

RexrWriter::RexrWriter(const std::string& path, const RexrHeader& h, bool force)
    : m(std::make_unique<Impl>(path, h, force)) {
    if (h.Compact())
        ValidateCompactModel(h, path + ": internal error");
    m->header.overview_level = RexrOverviewLevel(h.width, h.height);
    const int OL = m->header.overview_level;
    m->channels = LayoutChannels(h);
    std::vector<Imf::Header>& hdrs = m->hdrs;
    hdrs.assign(kParts, Imf::Header(h.width, h.height));
    m->header.horizon_level = 0;
    if (h.horizon_azimuths > 0) {
        const int HL = m->header.horizon_level = RexrHorizonLevel(h.width, h.height);
        m->hz_w = int(LevelSide(h.width, HL));
        m->hz_h = int(LevelSide(h.height, HL));
        hdrs[kHorizon] = Imf::Header(Imath::Box2i(Imath::V2i(0, 0), Imath::V2i(h.width - 1, h.height - 1)),
                                     Imath::Box2i(Imath::V2i(0, 0), Imath::V2i(m->hz_w - 1, m->hz_h - 1)));
    }
    if (OL > 0) {
        m->ov_channels = OverviewChannels(m->channels);
        m->ov_w = int(LevelSide(h.width, OL));
        const int ov_h = int(LevelSide(h.height, OL));
        m->ov_sum.assign(m->ov_channels.size() * size_t(m->ov_w), 0.0);
        // Multi-part files share one display window: the overview's data window sits in its corner.
        hdrs[kOverview] = Imf::Header(Imath::Box2i(Imath::V2i(0, 0), Imath::V2i(h.width - 1, h.height - 1)),
                                      Imath::Box2i(Imath::V2i(0, 0), Imath::V2i(m->ov_w - 1, ov_h - 1)));
    }
    for (int p = 0; p < kParts; ++p) {
        if (!HasPart(m->header, p))
            continue;
        Imf::Header& hd = hdrs[size_t(p)];
        hd.setName(kPartNames[p]);
        hd.setType(Imf::SCANLINEIMAGE);
        // PIZ (wavelet + Huffman, lossless) everywhere: on a 12 MP order-2 fit it wrote 1.4x faster
        // than ZIP at deflate level 1 and read as fast (docs/format.md); on the compact layout's
        // quantised planes it is 40 % smaller than ZIP, its value table collapsing to the lattice.
        // The compact preview is only a picture for plain viewers: DWAB (lossy, 256-row blocks).
        hd.compression() = (p == kPreview && h.Compact()) ? Imf::DWAB_COMPRESSION : Imf::PIZ_COMPRESSION;
        Imf::addChromaticities(hd, Imf::Chromaticities());  // Rec.709 primaries, D65 (shared by all parts)
    }
    for (const ChannelRef& ch : m->channels)
        hdrs[ch.part].channels().insert(ch.name, Imf::Channel(ChannelType(h, ch)));
    for (const ChannelRef& ch : m->ov_channels)
        hdrs[kOverview].channels().insert(ch.name, Imf::Channel(ChannelType(h, ch)));
    Imf::Header& hdr = hdrs[kPreview];
    if (OL > 0)
        hdr.insert("screenlit:overviewLevel", Imf::IntAttribute(OL));
    hdr.insert("screenlit:version", Imf::IntAttribute(kRexrVersion));
    hdr.insert("screenlit:layout", Imf::StringAttribute(h.Compact() ? "compact" : "full"));
    hdr.insert("screenlit:basis", Imf::StringAttribute(h.basis));
    hdr.insert("screenlit:order", Imf::IntAttribute(h.order));
    hdr.insert("screenlit:lightDirections", Flat(h.light_directions));
    hdr.insert("screenlit:sampledRegion", Imf::StringAttribute(h.sampled_hull.empty() ? "cone" : "hull"));
    if (!h.sampled_hull.empty())
        hdr.insert("screenlit:sampledHull", Flat(h.sampled_hull));
    hdr.insert("screenlit:sampledConeDeg", Imf::FloatAttribute(float(h.sampled_cone_deg)));
    hdr.insert("screenlit:blendWidthDeg", Imf::FloatAttribute(float(h.blend_width_deg)));
    hdr.insert("screenlit:defaultLight",
               Imf::V3fAttribute(Imath::V3f(float(h.default_light.x), float(h.default_light.y), float(h.default_light.z))));
    hdr.insert("screenlit:fitRMSE", Imf::FloatAttribute(float(h.fit_rmse)));
    hdr.insert("screenlit:regularization", Imf::FloatAttribute(float(h.regularization)));
    hdr.insert("screenlit:lambertPrior", Imf::FloatAttribute(float(h.lambert_prior)));
    if (h.pixel_mm > 0.0)
        hdr.insert("screenlit:pixelSizeMm", Imf::FloatAttribute(float(h.pixel_mm)));
    if (!h.height_grid_mm.empty()) {
        hdr.insert("screenlit:heightGridSize", Imf::V2iAttribute(Imath::V2i(h.height_grid_w, h.height_grid_h)));
        hdr.insert("screenlit:heightGridMm", Imf::FloatVectorAttribute(h.height_grid_mm));
    }
    if (h.Compact()) {
        const CompactModel& cm = h.compact;
        hdr.insert("screenlit:compactComponents", Imf::IntAttribute(cm.components));
        hdr.insert("screenlit:compactMean", Imf::FloatVectorAttribute(cm.mean));
        hdr.insert("screenlit:compactBasis", Imf::FloatVectorAttribute(cm.basis));
        hdr.insert("screenlit:compactStep", Imf::FloatAttribute(cm.step));
        hdr.insert("screenlit:albedoStep", Imf::FloatAttribute(cm.albedo_step));
        hdr.insert("screenlit:normalStep", Imf::FloatAttribute(cm.normal_step));
        hdr.insert("screenlit:chromaEpsilon", Imf::FloatAttribute(cm.chroma_epsilon));
        hdr.insert("screenlit:compactRMSE", Imf::FloatAttribute(cm.rmse_added));
    }
    if (h.has_height)
        hdr.insert("screenlit:heightUnits", Imf::StringAttribute(h.height_units));
    hdr.insert("screenlit:colorSpace", Imf::StringAttribute(h.color_space));
    if (!h.input_colorspace.empty())
        hdr.insert("screenlit:inputColorSpace", Imf::StringAttribute(h.input_colorspace));
    for (int p : {int(kPreview), int(kAlbedo)})
        hdrs[size_t(p)].insert("oiio:ColorSpace", Imf::StringAttribute(h.color_space));
}

RexrWriter::~RexrWriter() = default;

void RexrWriter::SetCastShadows(std::vector<uint8_t> codes, const std::string& note) {
    const RexrHeader& H = m->header;
    if (H.horizon_azimuths <= 0)
        throw Error(m->path + ": internal error: cast shadows for a header without a horizon");
    if (!codes.empty() && codes.size() != size_t(H.horizon_azimuths) * size_t(m->hz_w) * size_t(m->hz_h))
        throw Error(m->path + ": internal error: the horizon is not the grid's size");
    for (uint8_t c : codes)
        if (c >= uint8_t(90.0 / kHorizonStepDeg))
            throw Error(m->path + ": internal error: a horizon code out of range");
    m->codes = std::move(codes);
    m->shadow_note = note;
    m->shadows_set = true;
}

void RexrWriter::WriteBand(const RexrBand& b) {
    const RexrHeader& H = m->header;
    if (b.y0 != m->next_row || b.width != H.width || (H.Compact() ? b.components != H.compact.components : b.terms != H.Terms()))
        throw Error(m->path + ": internal error: bands out of order");
    const size_t n = b.Pixels();
    if (b.normal.size() != 3 * n || b.albedo.size() != 3 * n || b.preview.size() != 3 * n ||
        (H.Compact() ? b.planes.size() != size_t(b.components) * n : b.coeff.size() != size_t(b.terms) * 3 * n) ||
        (H.has_height && b.height.size() != n) || (H.has_confidence && b.confidence.size() != n))
        throw Error(m->path + ": internal error: an incomplete band");
    m->Open();
    // OpenEXR converts float to half one value at a time inside its line buffers; the half
    // planes are converted here instead, in one pass each.
    std::vector<std::vector<Imath::half>>& halves = m->halves;
    halves.resize(m->channels.size());
    Imf::FrameBuffer fb[kParts];
    size_t nh = 0;
    // The overview sums what the file holds (the half channels as written): each overview
    // channel's values, in ov_channels' order (the layout's less the preview and the confidence).
    std::vector<Impl::Stored> ov_values;
    for (const ChannelRef& ch : m->channels) {
        if (ch.kind == 6)
            continue;  // the horizon part is written by Finish()
        const float* plane = PlaneOf(const_cast<RexrBand&>(b), ch);
        const bool in_overview = H.overview_level > 0 && ch.kind != 3 && ch.kind != 7;
        if (ChannelType(H, ch) == Imf::FLOAT) {
            fb[ch.part].insert(ch.name, PlaneSlice(Imf::FLOAT, const_cast<float*>(plane), b.y0, b.width));
            if (in_overview)
                ov_values.push_back({plane, nullptr});
            continue;
        }
        std::vector<Imath::half>& hv = halves[nh++];
        hv.assign(plane, plane + n);
        fb[ch.part].insert(ch.name, PlaneSlice(Imf::HALF, hv.data(), b.y0, b.width));
        if (in_overview)
            ov_values.push_back({nullptr, hv.data()});
    }
    try {
        for (int p = 0; p < kParts; ++p)
            if (m->parts[p] && p != kOverview && p != kHorizon) {  // the overview's rows are written as they complete
                m->parts[p]->setFrameBuffer(fb[p]);
                m->parts[p]->writePixels(b.rows);
            }
        if (H.overview_level > 0)
            m->AddToOverview(ov_values, b.rows, b.y0);
    } catch (const std::exception& e) {
        throw Error(m->path + ": cannot write: " + e.what());
    }
    m->next_row += b.rows;
}

void RexrWriter::SetFitRmse(double rmse) { m->fit_rmse = rmse; }
void RexrWriter::SetCompactRmse(double rmse) { m->compact_rmse = rmse; }

void RexrWriter::Finish() {
    if (m->next_row != m->header.height)
        throw Error(m->path + ": internal error: not all rows written");
    if (m->header.horizon_azimuths > 0 && !m->shadows_set)
        throw Error(m->path + ": internal error: the cast shadows were never given");
    try {
        if (m->parts[kHorizon])
            m->WriteHorizon(*m->parts[kHorizon]);
        for (auto& p : m->parts)
            p.reset();
        m->file.reset();  // flushes and closes
        if (m->model_pass) {
            m->Rewrite();
            m->model_pass.reset();  // removes the first pass
        }
    } catch (const std::exception& e) {
        throw Error(m->path + ": cannot write: " + e.what());
    }
    // Patch the 4-byte values of "NAME\0float\0<int32 4><float>" in place: the header (sorted
    // by name, so these come before the large light list) is at the start of the file.
    std::fstream f(m->staged.Path(), std::ios::in | std::ios::out | std::ios::binary);
    std::string head(size_t(4) << 20, '\0');
    f.read(&head[0], std::streamsize(head.size()));
    head.resize(size_t(f.gcount()));
    auto patch = [&](const char* name, double value) {
        const std::string key = std::string(name) + '\0' + "float" + '\0' + std::string("\x04\0\0\0", 4);
        const size_t at = head.find(key);
        if (at == std::string::npos)
            throw Error(m->path + ": internal error: " + name + " attribute not found");
        const float v = float(value);
        f.clear();
        f.seekp(std::streamoff(at + key.size()));
        f.write(reinterpret_cast<const char*>(&v), 4);  // EXR is little-endian, as is x86
    };
    patch("screenlit:fitRMSE", m->fit_rmse);
    if (m->header.Compact())
        patch("screenlit:compactRMSE", m->compact_rmse);
    f.close();
    if (!f)
        throw Error(m->path + ": cannot write");
    m->staged.Commit();
}

// ---------------------------------------------------------------------------------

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

// Reads every part's header with nothing but bounded reads and seeks, and checks them
// before OpenEXR sees the file: OpenEXR sizes its chunk-offset tables and line buffers from
// the headers while opening (8 MB for a 307-byte file claiming 10^6 x 10^6 pixels; hundreds
// of MB for a tiny file claiming 65536 pixels wide), and that must not happen for a file
// that cannot hold what it claims. The bound: no EXR compression stores more than 4096
// bytes of pixels per byte of file (zlib's deflate, under ZIP, PIZ's Huffman stage and DWA,
// stops near 1032:1; RLE at 64:1), plus 1 MiB of slack.
constexpr int64_t kMaxExrExpansion = 4096;
constexpr int kMaxParts = 16;

// Scanlines per chunk of each compression (OpenEXR's numLinesInBuffer); 0 = unknown.
int LinesPerChunk(int compression) {
    static const int kLines[] = {1, 1, 1, 16, 32, 16, 32, 32, 32, 256};  // NONE … DWAB
    return compression >= 0 && compression < int(sizeof kLines / sizeof kLines[0]) ? kLines[compression] : 0;
}

// The chunks (tiles) of a tiled part: every level of its level mode (the tiledesc's low nibble:
// one level, mip-map, rip-map; the high nibble rounds level sizes down or up); -1 if unknown.
int64_t TileCount(int64_t w, int64_t h, uint32_t tx, uint32_t ty, int mode) {
    const int levels_mode = mode & 0x0f, round_up = (mode >> 4) & 1;
    auto levels = [&](int64_t size) {
        int n = 0;
        for (int64_t s = size; s > 1; s = round_up ? (s + 1) / 2 : s / 2)
            ++n;
        return n + 1;
    };
    auto level_size = [&](int64_t size, int l) {
        int64_t s = size;
        for (int k = 0; k < l; ++k)
            s = round_up ? (s + 1) / 2 : s / 2;
        return std::max<int64_t>(1, s);
    };
    auto tiles = [&](int64_t lw, int64_t lh) { return ((lw + tx - 1) / tx) * ((lh + ty - 1) / ty); };
    switch (levels_mode) {
    case 0: return tiles(w, h);
    case 1: {
        int64_t n = 0;
        for (int l = 0, L = levels(std::max(w, h)); l < L; ++l)
            n += tiles(level_size(w, l), level_size(h, l));
        return n;
    }
    case 2: {
        int64_t n = 0;
        for (int lx = 0, Lx = levels(w); lx < Lx; ++lx)
            for (int ly = 0, Ly = levels(h); ly < Ly; ++ly)
                n += tiles(level_size(w, lx), level_size(h, ly));
        return n;
    }
    default: return -1;
    }
}

void CheckExrHeaderBeforeOpening(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    in.seekg(0, std::ios::end);
    const int64_t file_size = int64_t(in.tellg());
    in.seekg(0);
    unsigned char v[8];
    if (!in.read(reinterpret_cast<char*>(v), 8))
        throw Error(path + ": corrupt EXR: the header is cut short");
    // The version field: the format version in the low byte, flags above (bit 9 tiled,
    // 10 long names, 11 deep data, 12 multi-part).
    const uint32_t flags = uint32_t(v[5]) << 8 | uint32_t(v[6]) << 16 | uint32_t(v[7]) << 24;
    if (v[4] != 2)
        throw Error(path + ": corrupt EXR: file format version " + std::to_string(v[4]) + " (OpenEXR writes 2)");
    if (flags & 0x800)  // bit 11: deep data
        throw Error(path + ": a deep EXR, not a .rexr");
    const bool multi = flags & 0x1000;
    const size_t max_name = (flags & 0x400) ? 255 : 31;
    auto read_string = [&](const char* what) {
        std::string str;
        for (char c; in.get(c) && c != 0;) {
            if (str.size() >= max_name)
                throw Error(path + ": corrupt EXR: an attribute " + what + " longer than " +
                            std::to_string(max_name) + " characters");
            str.push_back(c);
        }
        if (!in)
            throw Error(path + ": corrupt EXR: the header is cut short");
        return str;
    };
    auto u32 = [](const unsigned char* r) {
        return uint32_t(r[0]) | uint32_t(r[1]) << 8 | uint32_t(r[2]) << 16 | uint32_t(r[3]) << 24;
    };
    int64_t claimed = 0, chunks = 0;
    std::string first_claim;  // the first part's claim, as the error names it for one-part files
    int parts = 0;
    for (int part = 0;; ++part) {
        int64_t width = 0, height = 0, bytes_per_pixel = 0, chunk_count = -1;
        int compression = -1;
        std::string type;
        uint32_t tile_x = 0, tile_y = 0;
        int tile_mode = 0;
        for (int count = 0;; ++count) {
            if (count > 100000)
                throw Error(path + ": corrupt EXR: more than 100000 header attributes");
            const std::string name = read_string("name");
            if (name.empty()) {
                if (count == 0 && multi && part > 0)
                    goto headers_done;  // the empty header that ends a multi-part file's list
                break;
            }
            const std::string atype = read_string("type");
            unsigned char sz[4];
            if (!in.read(reinterpret_cast<char*>(sz), 4))
                throw Error(path + ": corrupt EXR: the header is cut short");
            const int64_t size = int32_t(u32(sz));
            if (size < 0 || size > file_size - int64_t(in.tellg()))
                throw Error(path + ": corrupt EXR: attribute " + name + " claims " + std::to_string(size) +
                            " bytes, more than the file holds");
            // OpenEXR reads a value of a fixed-size type by its type, whatever the size field
            // says, and a channel list or preview by its contents: a size that disagrees puts
            // OpenEXR's parse out of step with the file (the fuzzer found a 5 KB file whose
            // misread header made it allocate 2 GB). Sizes must agree, as OpenEXR writes them.
            static const std::pair<const char*, int> kFixedSizes[] = {
                {"box2i", 16}, {"box2f", 16}, {"int", 4},   {"float", 4},      {"double", 8},    {"v2i", 8},
                {"v2f", 8},    {"v2d", 16},   {"v3i", 12},  {"v3f", 12},       {"v3d", 24},      {"compression", 1},
                {"lineOrder", 1}, {"envmap", 1}, {"deepImageState", 1}, {"chromaticities", 32}, {"tiledesc", 9},
                {"rational", 8},  {"timecode", 8}, {"keycode", 28}, {"m33f", 36}, {"m33d", 72}, {"m44f", 64}, {"m44d", 128}};
            for (const auto& [t, n] : kFixedSizes)
                if (atype == t && size != n)
                    throw Error(path + ": corrupt EXR: attribute " + name + " (" + atype + ") has " + std::to_string(size) +
                                " bytes, not " + std::to_string(n));
            if (atype == "idmanifest")  // zlib-compressed, sized by its own field: never in a .rexr
                throw Error(path + ": corrupt EXR: unexpected attribute " + name + " of type idmanifest");
            if (atype == "preview") {
                unsigned char raw[8];
                if (size < 8 || !in.read(reinterpret_cast<char*>(raw), 8) ||
                    uint64_t(size) != 8 + 4 * uint64_t(u32(raw)) * u32(raw + 4))
                    throw Error(path + ": corrupt EXR: preview image size disagrees with its attribute's " +
                                std::to_string(size) + " bytes");
                in.seekg(size - 8, std::ios::cur);
                continue;
            }
            if (atype == "chlist") {
                // name\0 (1..max_name), int32 pixel type (0 uint, 1 half, 2 float), uint8 pLinear,
                // 3 reserved, int32 x and y sampling; then an empty name, the attribute's last byte.
                if (size > 64 * 1024)
                    throw Error(path + ": corrupt EXR: a channel list of " + std::to_string(size) + " bytes");
                std::vector<unsigned char> list(size_t(size), 0);
                in.read(reinterpret_cast<char*>(list.data()), size);
                size_t at = 0;
                int64_t bpp = 0;
                bool ok = size > 0;
                while (ok && at < list.size() && list[at] != 0) {
                    const size_t start = at;
                    while (at < list.size() && list[at] != 0)
                        ++at;
                    if (at - start > max_name || at + 17 > list.size() || u32(&list[at + 1]) > 2) {
                        ok = false;
                        break;
                    }
                    bpp += u32(&list[at + 1]) == 1 ? 2 : 4;
                    at += 17;
                }
                if (!ok || at != list.size() - 1)
                    throw Error(path + ": corrupt EXR: malformed channel list " + name);
                if (name == "channels")
                    bytes_per_pixel = bpp;
                continue;
            }
            if (name == "dataWindow" && atype == "box2i") {
                int32_t b[4];
                unsigned char raw[16];
                in.read(reinterpret_cast<char*>(raw), 16);
                for (int k = 0; k < 4; ++k)
                    b[k] = int32_t(u32(raw + 4 * k));
                const int64_t w = int64_t(b[2]) - b[0] + 1, h = int64_t(b[3]) - b[1] + 1;
                if (w < 1 || h < 1 || w > kRexrMaxDimension || h > kRexrMaxDimension)
                    throw Error(path + ": image size " + std::to_string(w) + "x" + std::to_string(h) +
                                " out of range (1.." + std::to_string(kRexrMaxDimension) + " per side)");
                width = w;
                height = h;
                continue;
            }
            if (name == "tiles" && atype == "tiledesc") {
                unsigned char raw[9];
                in.read(reinterpret_cast<char*>(raw), 9);
                const uint32_t tx = u32(raw), ty = u32(raw + 4);
                if (tx < 1 || ty < 1 || tx > uint32_t(kRexrMaxDimension) || ty > uint32_t(kRexrMaxDimension) ||
                    uint64_t(tx) * ty > (uint64_t(1) << 24))
                    throw Error(path + ": tile size " + std::to_string(tx) + "x" + std::to_string(ty) +
                                " out of range (at most " + std::to_string(kRexrMaxDimension) + " per side, 2^24 pixels)");
                tile_x = tx;
                tile_y = ty;
                tile_mode = raw[8];
                continue;
            }
            if (name == "compression" && atype == "compression") {
                compression = in.get();
                continue;
            }
            if (name == "chunkCount" && atype == "int") {
                unsigned char raw[4];
                in.read(reinterpret_cast<char*>(raw), 4);
                chunk_count = int32_t(u32(raw));
                continue;
            }
            if (name == "type" && atype == "string" && size <= 64) {
                type.resize(size_t(size));
                in.read(&type[0], size);
                continue;
            }
            in.seekg(size, std::ios::cur);
        }
        // The end of one part's header (a missing data window is OpenEXR's error to report).
        claimed += width * height * bytes_per_pixel;  // ≤ 16 parts · 2^16 · 2^16 · 4 · 4097
        if (part == 0)
            first_claim = std::to_string(width) + "x" + std::to_string(height) + " pixels of " +
                          std::to_string(bytes_per_pixel) + " bytes";
        parts = part + 1;
        if (multi) {
            // Every part of a multi-part file names its type and chunk count, and OpenEXR sizes
            // the part's offset table from that count: it must be the one the data window and
            // compression (or tiling) give. Scanline parts, as screenlit writes them, or tiled
            // ones, as a file retiled by iconvert has; never deep.
            if (part + 1 > kMaxParts)
                throw Error(path + ": corrupt EXR: more than " + std::to_string(kMaxParts) + " parts");
            int64_t expect = 0;
            if (type == "scanlineimage") {
                const int lines = LinesPerChunk(compression);
                if (lines == 0)
                    throw Error(path + ": part " + std::to_string(part) + ": unknown compression " +
                                std::to_string(compression));
                expect = (height + lines - 1) / lines;
            } else if (type == "tiledimage" && tile_x > 0) {
                expect = TileCount(width, height, tile_x, tile_y, tile_mode);
                if (expect < 0)
                    throw Error(path + ": part " + std::to_string(part) + ": unknown tile level mode " +
                                std::to_string(tile_mode));
            } else if (type == "tiledimage") {
                throw Error(path + ": corrupt EXR: tiled part " + std::to_string(part) + " without its tile description");
            } else {
                throw Error(path + ": part " + std::to_string(part) + " is of type '" + type.substr(0, 64) +
                            "', not a scanline or tiled image (a .rexr has no deep parts)");
            }
            if (chunk_count != expect)
                throw Error(path + ": corrupt EXR: part " + std::to_string(part) + " claims " +
                            std::to_string(chunk_count) + " chunks, its " + std::to_string(width) + "x" +
                            std::to_string(height) + " pixels make " + std::to_string(expect));
            chunks += chunk_count;
        } else {
            break;
        }
    }
headers_done:
    if (claimed > kMaxExrExpansion * file_size + (int64_t(1) << 20) || 8 * chunks > file_size)
        throw Error(path + ": corrupt EXR: claims " +
                    (parts == 1 ? first_claim
                                : std::to_string(claimed) + " bytes of pixels in " + std::to_string(chunks) +
                                      " chunks of " + std::to_string(parts) + " parts") +
                    ", more than a file of " + std::to_string(file_size) + " bytes can hold");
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
    if ((unit && f.empty()) || f.size() % 3 != 0 || f.size() / 3 > kMaxLights)
        throw Error(path + ": " + name + ": length " + std::to_string(f.size()) + " is not 3 x (" +
                    (unit ? "1" : "0") + ".." + std::to_string(kMaxLights) + ")");
    std::vector<Vec3> out;
    for (size_t i = 0; i + 2 < f.size(); i += 3) {
        const Vec3 v(f[i], f[i + 1], f[i + 2]);
        if (unit && (!IsFinite(v) || std::fabs(Length(v) - 1.0) > 1e-3))
            throw Error(path + ": " + name + ": vertex " + std::to_string(i / 3) + " is not a unit vector");
        out.push_back(unit ? Normalize(v) : v);
    }
    return out;
}

// The screenlit:* header (part 0's) into H; the layout's channels are checked by the caller.
void ReadScreenlitHeader(const Imf::Header& h, const std::string& path, RexrHeader& H) {
    H.version = Find<Imf::IntAttribute>(h, "screenlit:version", path)->value();
    if (H.version < 1 || H.version > kRexrVersion)
        throw Error(path + ": screenlit:version " + std::to_string(H.version) +
                    " is not supported (this reader knows 1 and 2)");
    H.basis = Find<Imf::StringAttribute>(h, "screenlit:basis", path)->value();
    if (H.basis != "hsh-rti")
        throw Error(path + ": screenlit:basis '" + H.basis + "' is not supported (hsh-rti)");
    H.order = int(CheckRange(Find<Imf::IntAttribute>(h, "screenlit:order", path)->value(), 1, 5, path, "screenlit:order"));
    H.layout = "full";
    if (H.version >= 2) {
        H.layout = Find<Imf::StringAttribute>(h, "screenlit:layout", path)->value();
        if (H.layout != "full" && H.layout != "compact")
            throw Error(path + ": screenlit:layout '" + H.layout.substr(0, 64) + "' is not supported (full, compact)");
    }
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
    int index[kParts] = {0, 0, 0, 0, -1, -1, -1, -1};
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
            if (index[p] < 0 && (p == kHeight || p == kHorizon || p == kOverview || p == kConfidence))
                continue;
            if (p == kConfidence)
                H.has_confidence = true;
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
    unsigned read = parts;
    if (compact && (parts & kPartCoefficients))
        read = (read & ~kPartCoefficients) | kPartPlanes;
    if (!compact && (parts & kPartPlanes))
        read = (read & ~kPartPlanes) | kPartCoefficients;
    b.Resize(y0, rows, width, H.Terms(), compact ? H.compact.components : 0, read, H.horizon_azimuths);
    Imf::FrameBuffer fb[kParts];
    bool want[kParts] = {false, false, false, false, false, false, false, false};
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
