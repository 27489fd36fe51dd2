// SPDX-License-Identifier: MIT
// The .rexr writer (rexr.h): the parts, the bands as they arrive, the overview as its rows
// complete, the horizon it is given, and the statistics patched in at the end.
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
#include "screenlit/staged_output.h"

namespace screenlit {

using namespace rexr_layout;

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
    // Compact: each mean on its channel's lattice, as the model's own values are (docs/format.md):
    // what the rounding adds is the model's own quantisation noise, and a mean of 2^2L lattice
    // values, finer-grained, costs three times the bytes.
    if (header.Compact()) {
        const CompactModel& cm = header.compact;
        for (size_t c = 0; c < nch; ++c) {
            const int kind = ov_channels[c].kind;
            const float step = kind == 1 ? cm.normal_step : kind == 2 ? cm.albedo_step : kind == 4 ? cm.step : 0.0f;
            if (step > 0.0f)
                for (size_t x = 0; x < ow; ++x)
                    ov_out[c * ow + x] = QuantizeToStep(ov_out[c * ow + x], step);
        }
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
    if (h.Compact() && h.basis != "hsh-rti")
        throw Error(path + ": internal error: the compact layout holds HSH only, not '" + h.basis + "'");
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
    // Version 3 only for files with lobes, whose coefficients older readers would misread;
    // every other file stays version 2.
    hdr.insert("screenlit:version", Imf::IntAttribute(h.has_reflectance ? kRexrVersion : 2));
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
    if (h.Tabulated()) {  // relight's PCA light bases, kept by convert (docs/format.md)
        const TabulatedLightBasis& t = h.table;
        hdr.insert("screenlit:tablePlanes", Imf::IntAttribute(t.planes));
        hdr.insert("screenlit:tableSamples", Imf::IntAttribute(t.samples));
        hdr.insert("screenlit:tableValues", Imf::FloatVectorAttribute(t.values));
        if (h.basis == "rbf") {
            hdr.insert("screenlit:tableLights", Flat(t.lights));
            hdr.insert("screenlit:tableSigma", Imf::FloatAttribute(float(t.sigma)));
        } else {
            hdr.insert("screenlit:tableResolution", Imf::IntAttribute(t.resolution));
        }
    }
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
        (H.has_height && b.height.size() != n) || (H.has_confidence && b.confidence.size() != n) ||
        (H.has_reflectance && b.reflectance.size() != 4 * n))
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


}  // namespace screenlit
