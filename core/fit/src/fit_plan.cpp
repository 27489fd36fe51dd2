// SPDX-License-Identifier: MIT
// The plan and the tile parts of a fit split into row ranges (fit_plan.h, docs/cluster.md).
#include "fit_plan.h"

#include <OpenImageIO/hash.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "json_reader.h"
#include "screenlit/compact.h"
#include "screenlit/error.h"
#include "screenlit/hsh.h"
#include "screenlit/reflectance.h"

namespace screenlit {

namespace {

using nlohmann::json;

constexpr int kPlanVersion = 6;  // 2: the horizon; 3: the confidence part, the check; 4: snake_case keys;
                                 // 5: the planes' zeros and tail (a pixel's own component count);
                                 // 6: the reflectance layer (clip levels, the sample's lobe share)
constexpr char kPartMagic[8] = {'S', 'L', 'T', 'I', 'L', 'E', '0', '3'};  // 02: confidence, check samples; 03: lobes

json Vecs(const std::vector<Vec3>& v) {
    json a = json::array();
    for (const Vec3& d : v)
        a.push_back({d.x, d.y, d.z});
    return a;
}

std::vector<Vec3> ReadVecs(const JsonReader& r, size_t max) {
    if (r.Size() > max)
        r.Fail("more than " + std::to_string(max) + " vectors");
    std::vector<Vec3> v;
    for (size_t i = 0; i < r.Size(); ++i)
        v.push_back(r.At(i).Vector3());
    return v;
}

template <class T>
json Numbers(const T* p, size_t n) {
    json a = json::array();
    for (size_t i = 0; i < n; ++i)
        a.push_back(double(p[i]));
    return a;
}

// A float array of exactly `n` values (n already range-checked by the caller).
std::vector<float> ReadFloats(const JsonReader& r, size_t n) {
    if (r.Size() != n)
        r.Fail("expected " + std::to_string(n) + " numbers, found " + std::to_string(r.Size()));
    std::vector<float> v(n);
    for (size_t i = 0; i < n; ++i)
        v[i] = float(r.At(i).Number(-3.4e38, 3.4e38));
    return v;
}

uint64_t HashBytes(const void* p, size_t n, uint64_t seed) {
    return uint64_t(OIIO::xxhash::XXH64(p, n, seed));
}

}  // namespace

std::string FitPlanKey(const LightSet& set, const FitOptions& opt, int width, int height, const std::string& encoding) {
    std::ostringstream k;
    k.precision(17);
    k << "size " << width << "x" << height << "; decoded " << encoding << "; order " << opt.order << "; lambda "
      << opt.lambda << "; prior " << opt.lambert_prior << "; float " << opt.float_coefficients << "; blend "
      << opt.blend_width_deg << "; depth " << opt.depth << "; layout " << opt.layout << "; components "
      << opt.components << "; reflectance " << opt.reflectance << "; geometry " << (set.geometry != nullptr) << "; black " << set.black_frame << "; lights";
    uint64_t h = 0;
    for (const LightSample& l : set.lights) {
        std::ostringstream one;
        one.precision(17);
        one << l.file << ' ' << l.direction.x << ' ' << l.direction.y << ' ' << l.direction.z << ' ' << l.intensity;
        const std::string s = one.str();
        h = HashBytes(s.data(), s.size(), h);
    }
    if (set.geometry) {
        for (const Quad& q : set.geometry->corners_mm)
            for (const Vec3& c : q)
                h = HashBytes(&c, sizeof c, h);
        for (const Vec3& x : set.geometry->point_mm)
            h = HashBytes(&x, sizeof x, h);
    }
    char hex[17];
    std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
    k << ' ' << set.lights.size() << '/' << hex;
    return k.str();
}

void WriteFitPlan(const FitPlan& p, const std::string& path) {
    const RexrHeader& h = p.hdr;
    json j;
    j["screenlit_fit_plan"] = kPlanVersion;
    j["key"] = p.key;
    j["width"] = h.width;
    j["height"] = h.height;
    j["order"] = h.order;
    j["layout"] = h.layout;
    j["light_directions"] = Vecs(h.light_directions);
    j["sampled_cone_deg"] = h.sampled_cone_deg;
    j["sampled_hull"] = Vecs(h.sampled_hull);
    j["blend_width_deg"] = h.blend_width_deg;
    j["horizon_azimuths"] = h.horizon_azimuths;
    j["noise_floor"] = p.noise_floor;
    j["shadow_softness_deg"] = h.shadow_softness_deg;
    j["default_light"] = {h.default_light.x, h.default_light.y, h.default_light.z};
    j["lambda"] = p.lambda;
    j["mu"] = p.mu;
    j["loocv"] = p.loocv;
    j["pixel_mm"] = h.pixel_mm;
    j["float_coefficients"] = h.float_coefficients;
    j["color_space"] = h.color_space;
    j["input_color_space"] = h.input_colorspace;
    j["height_grid"] = {h.height_grid_w, h.height_grid_h};
    j["height_grid_mm"] = Numbers(h.height_grid_mm.data(), h.height_grid_mm.size());
    j["depth_mm"] = {p.depth_min_mm, p.depth_max_mm};
    j["encoding"] = p.encoding;
    j["photos"] = p.photos;
    j["band_rows"] = p.band_rows;
    j["reflectance"] = h.has_reflectance;
    j["lobe_share_sample"] = p.lobe_share_sample;
    j["lobe_prior"] = {p.lobe_prior.exponent, p.lobe_prior.specular};
    j["clip"] = Numbers(p.clip.data(), p.clip.size());
    if (p.compact) {
        const CompactModel& cm = h.compact;
        const CompactEncoder& e = p.encoder;
        j["compact"] = {{"components", cm.components},
                        {"mean", Numbers(cm.mean.data(), cm.mean.size())},
                        {"basis", Numbers(cm.basis.data(), cm.basis.size())},
                        {"step", cm.step},
                        {"albedo_step", cm.albedo_step},
                        {"normal_step", cm.normal_step},
                        {"chroma_epsilon", cm.chroma_epsilon},
                        {"analysis", Numbers(e.analysis.data(), size_t(e.analysis.size()))},  // column-major
                        {"offset", Numbers(e.offset.data(), size_t(e.offset.size()))},
                        {"zero", Numbers(e.zero.data(), size_t(e.zero.size()))},
                        {"tail_sq", e.tail_sq},
                        {"noise_sigma", p.noise_sigma},
                        {"signal_tail", p.signal_tail},
                        {"quant_error", p.quant_error}};
    }
    WriteTextFile(path, j.dump(1) + "\n");
}

FitPlan ReadFitPlan(const std::string& path) {
    const json j = JsonReader::ParseFile(path);
    const JsonReader r(j, path);
    if (r.Int("screenlit_fit_plan", 0, 0, 1 << 20) != kPlanVersion)
        r.Fail("not a screenlit fit plan of version " + std::to_string(kPlanVersion));
    FitPlan p;
    RexrHeader& h = p.hdr;
    p.key = r.At("key").String();
    h.width = r.At("width").Int(1, kRexrMaxDimension);
    h.height = r.At("height").Int(1, kRexrMaxDimension);
    h.order = r.At("order").Int(1, kMaxHshOrder);
    h.layout = r.At("layout").String();
    if (h.layout != "full" && h.layout != "compact")
        r.At("layout").Fail("expected full or compact");
    h.light_directions = ReadVecs(r.At("light_directions"), 100000);
    h.sampled_cone_deg = r.At("sampled_cone_deg").Number(0.0, 90.0);
    h.sampled_hull = ReadVecs(r.At("sampled_hull"), 100000);
    h.blend_width_deg = r.At("blend_width_deg").Number(0.0, 90.0);
    h.horizon_azimuths = r.At("horizon_azimuths").Int(0, 64);
    p.noise_floor = r.At("noise_floor").Number(0.0, 1e6);
    h.shadow_softness_deg = r.At("shadow_softness_deg").Number(0.1, 45.0);
    h.has_confidence = true;  // every fit writes one
    h.default_light = r.At("default_light").Vector3();
    p.lambda = h.regularization = r.At("lambda").Number(0.0, 1e12);
    p.mu = h.lambert_prior = r.At("mu").Number(0.0, 1e12);
    p.loocv = r.At("loocv").Number(0.0, 1e12);
    h.pixel_mm = r.At("pixel_mm").Number(0.0, 1e6);
    h.float_coefficients = r.At("float_coefficients").Bool();
    h.color_space = r.At("color_space").String();
    h.input_colorspace = r.At("input_color_space").String();
    const auto grid = r.At("height_grid").Numbers<2>(0, kRexrMaxHeightGrid);
    h.height_grid_w = int(grid[0]);
    h.height_grid_h = int(grid[1]);
    h.height_grid_mm = ReadFloats(r.At("height_grid_mm"), size_t(h.height_grid_w) * size_t(h.height_grid_h));
    const auto depth = r.At("depth_mm").Numbers<2>(-1e9, 1e9);
    p.depth_min_mm = depth[0];
    p.depth_max_mm = depth[1];
    p.encoding = r.At("encoding").String();
    p.photos = size_t(r.At("photos").Int(1, 100000));
    p.band_rows = r.At("band_rows").Int(1, h.height);
    if (h.light_directions.size() != p.photos)
        r.At("light_directions").Fail("expected one direction per photo");
    h.has_reflectance = r.At("reflectance").Bool();
    p.lobe_share_sample = r.At("lobe_share_sample").Number(0.0, 1.0);
    const auto lp = r.At("lobe_prior").Numbers<2>(0.0, kLobeMaxExponent);
    p.lobe_prior.exponent = lp[0];
    p.lobe_prior.specular = std::min(lp[1], kLobeMaxSpecular);
    // Clip levels: one per photo with a reflectance layer (positive; +inf is written as null by
    // JSON, so float photos' "never clips" is stored as 3e38), none without.
    p.clip = ReadFloats(r.At("clip"), h.has_reflectance ? p.photos : 0);
    for (float c : p.clip)
        if (!(c > 0.0f))
            r.At("clip").Fail("clip levels must be positive");
    p.compact = h.layout == "compact";
    if (p.compact) {
        const JsonReader c = r.At("compact");
        CompactModel& cm = h.compact;
        const int T = h.Terms();
        cm.components = c.At("components").Int(1, kRexrMaxComponents);
        const size_t D = size_t(3 * T), K = size_t(cm.components);
        cm.mean = ReadFloats(c.At("mean"), D);
        cm.basis = ReadFloats(c.At("basis"), K * D);
        cm.step = float(c.At("step").Number(0.0, 1e6));
        cm.albedo_step = float(c.At("albedo_step").Number(0.0, 1e6));
        cm.normal_step = float(c.At("normal_step").Number(0.0, 1e6));
        cm.chroma_epsilon = float(c.At("chroma_epsilon").Number(0.0, 1e6));
        const std::vector<float> an = ReadFloats(c.At("analysis"), K * D), off = ReadFloats(c.At("offset"), K);
        p.encoder.model = cm;
        p.encoder.analysis = Eigen::Map<const Eigen::MatrixXf>(an.data(), Eigen::Index(K), Eigen::Index(D));
        p.encoder.offset = Eigen::Map<const Eigen::VectorXf>(off.data(), Eigen::Index(K));
        const std::vector<float> zero = ReadFloats(c.At("zero"), K);
        p.encoder.zero = Eigen::Map<const Eigen::VectorXf>(zero.data(), Eigen::Index(K));
        p.encoder.tail_sq = float(c.At("tail_sq").Number(0.0, 1.0));
        p.noise_sigma = c.At("noise_sigma").Number(0.0, 1e12);
        p.signal_tail = c.At("signal_tail").Number(0.0, 1e12);
        p.quant_error = c.At("quant_error").Number(0.0, 1e12);
        ValidateCompactModel(h, path);
    }
    return p;
}

uint64_t FitPlanId(const std::string& path) {
    const std::vector<uint8_t> bytes = ReadFileBytes(path, uint64_t(64) << 20);  // JsonReader's limit too
    return HashBytes(bytes.data(), bytes.size(), 0x5c7ee111u);
}

// ---- tile parts ----------------------------------------------------------------------------------
//
// "SLTILE01", then int32 y0, y1, width, terms, components (0 = full layout), uint64 plan id;
// then bands: int32 y0, rows; rows × 3 doubles (RowSq); the band's planes (compact) or
// coefficients (full), normal, albedo and preview as float32 planes (rexr.h, RexrBand).

namespace {

// A band's floats: the model, normal, albedo, preview and confidence (and the lobes).
size_t BandFloats(const RexrHeader& h, size_t px) {
    return px * ((h.Compact() ? size_t(h.compact.components) : size_t(h.Terms()) * 3) + 10 + (h.has_reflectance ? 4 : 0));
}

// The cast shadows' check samples of rows [y0, y0 + rows).
size_t BandSamples(const ShadowCheckPlan& check, int width, int y0, int rows) {
    size_t checked = 0;
    for (int y = y0; y < y0 + rows; ++y)
        checked += check.Row(y) ? 1 : 0;
    return checked * size_t(check.PerRow(width)) * check.lights.size();
}

template <class T>
void Put(std::ofstream& o, const T& v) {
    o.write(reinterpret_cast<const char*>(&v), sizeof v);
}

void PutFloats(std::ofstream& o, const std::vector<float>& v) {
    o.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(float)));
}

}  // namespace

TilePartWriter::TilePartWriter(const std::string& path, uint64_t plan_id, const RexrHeader& hdr, int y0, int y1)
    : m_path(path), m_staged(path, true), m_out(m_staged.Path(), std::ios::binary), m_next(y0), m_end(y1),
      m_compact(hdr.Compact()), m_lobes(hdr.has_reflectance), m_check(MakeShadowCheckPlan(hdr)) {
    if (!m_out)
        throw Error(path + ": cannot write");
    m_out.write(kPartMagic, 8);
    for (int v : {y0, y1, hdr.width, hdr.Terms(), hdr.Compact() ? hdr.compact.components : 0})
        Put(m_out, int32_t(v));
    Put(m_out, plan_id);
}

void TilePartWriter::Write(const RexrBand& b, const RowSq* rows, const std::vector<ShadowSample>& samples) {
    if (b.y0 != m_next || b.y0 + b.rows > m_end || b.confidence.size() != b.Pixels() ||
        b.reflectance.size() != (m_lobes ? 4 * b.Pixels() : 0) ||
        samples.size() != BandSamples(m_check, b.width, b.y0, b.rows))
        throw Error(m_path + ": internal error: bands out of order");
    Put(m_out, int32_t(b.y0));
    Put(m_out, int32_t(b.rows));
    m_out.write(reinterpret_cast<const char*>(rows), std::streamsize(sizeof(RowSq) * size_t(b.rows)));
    PutFloats(m_out, m_compact ? b.planes : b.coeff);
    PutFloats(m_out, b.normal);
    PutFloats(m_out, b.albedo);
    PutFloats(m_out, b.preview);
    PutFloats(m_out, b.confidence);
    PutFloats(m_out, b.reflectance);
    static_assert(sizeof(ShadowSample) == 5 * sizeof(float), "a check sample is five floats");
    m_out.write(reinterpret_cast<const char*>(samples.data()), std::streamsize(samples.size() * sizeof(ShadowSample)));
    m_next += b.rows;
}

void TilePartWriter::Finish() {
    if (m_next != m_end)
        throw Error(m_path + ": internal error: not all rows written");
    m_out.close();
    if (!m_out)
        throw Error(m_path + ": cannot write");
    m_staged.Commit();
}

TilePartReader::TilePartReader(const std::string& path, uint64_t plan_id, const RexrHeader& hdr)
    : m_path(path), m_in(path, std::ios::binary), m_hdr(hdr), m_check(MakeShadowCheckPlan(hdr)) {
    if (!m_in)
        throw Error(path + ": cannot open file");
    std::error_code ec;
    m_size = uint64_t(std::filesystem::file_size(path, ec));
    char magic[8] = {};
    int32_t v[5] = {};
    uint64_t id = 0;
    m_in.read(magic, 8);
    m_in.read(reinterpret_cast<char*>(v), sizeof v);
    m_in.read(reinterpret_cast<char*>(&id), sizeof id);
    if (!m_in || ec || std::memcmp(magic, kPartMagic, 8) != 0)
        throw Error(path + ": not a screenlit tile part");
    if (id != plan_id)
        throw Error(path + ": made with another plan (a different capture or options)");
    const int K = hdr.Compact() ? hdr.compact.components : 0;
    if (v[0] < 0 || v[1] <= v[0] || v[1] > hdr.height || v[2] != hdr.width || v[3] != hdr.Terms() || v[4] != K)
        throw Error(path + ": rows, width or terms do not match the plan");
    m_y0 = m_next = v[0];
    m_y1 = v[1];
    m_pos = 8 + sizeof v + sizeof id;
}

bool TilePartReader::Next(RexrBand& band, std::vector<RowSq>& rows, std::vector<ShadowSample>& samples) {
    if (m_next == m_y1) {
        if (m_pos != m_size)
            throw Error(m_path + ": unexpected bytes after the last band");
        return false;
    }
    int32_t yr[2] = {};
    m_in.read(reinterpret_cast<char*>(yr), sizeof yr);
    if (!m_in || yr[0] != m_next || yr[1] < 1 || yr[1] > m_y1 - m_next)
        throw Error(m_path + ": truncated or damaged (band at row " + std::to_string(m_next) + ")");
    const size_t px = size_t(yr[1]) * size_t(m_hdr.width);
    const size_t ns = BandSamples(m_check, m_hdr.width, yr[0], yr[1]);
    const uint64_t bytes = sizeof yr + sizeof(RowSq) * uint64_t(yr[1]) + 4 * uint64_t(BandFloats(m_hdr, px)) +
                           uint64_t(ns) * sizeof(ShadowSample);
    if (m_pos + bytes > m_size)
        throw Error(m_path + ": truncated (band at row " + std::to_string(m_next) + ")");
    const bool compact = m_hdr.Compact();
    band.Resize(yr[0], yr[1], m_hdr.width, m_hdr.Terms(), compact ? m_hdr.compact.components : 0,
                (compact ? kPartPlanes | kPartNormal | kPartAlbedo | kPartPreview : kPartAll) | kPartConfidence |
                    (m_hdr.has_reflectance ? kPartReflectance : 0u));
    rows.resize(size_t(yr[1]));
    auto get = [&](void* p, size_t n) { m_in.read(static_cast<char*>(p), std::streamsize(n)); };
    get(rows.data(), sizeof(RowSq) * rows.size());
    std::vector<float>& first = compact ? band.planes : band.coeff;
    for (std::vector<float>* v : {&first, &band.normal, &band.albedo, &band.preview, &band.confidence, &band.reflectance})
        get(v->data(), v->size() * sizeof(float));
    samples.resize(ns);
    get(samples.data(), ns * sizeof(ShadowSample));
    if (!m_in)
        throw Error(m_path + ": cannot read");
    for (float& c : band.confidence)
        if (!(c >= 0.0f && c <= 1.0f))
            throw Error(m_path + ": damaged (a confidence out of range)");
    const size_t n = band.Pixels();
    for (size_t q = 0; q < band.reflectance.size(); ++q) {
        const float v = band.reflectance[q];
        const bool exponent = q >= 3 * n;
        if (!(exponent ? v == 0.0f || (v >= kLobeMinExponent && v <= kLobeMaxExponent) : v >= 0.0f && v <= kLobeMaxSpecular))
            throw Error(m_path + ": damaged (a lobe out of range)");
    }
    for (const ShadowSample& q : samples)
        if (!std::isfinite(q.photo) || !std::isfinite(q.lambert) || !std::isfinite(q.dir[0]) ||
            !std::isfinite(q.dir[1]) || !std::isfinite(q.dir[2]))
            throw Error(m_path + ": damaged (a shadow check sample is not finite)");
    for (const RowSq& r : rows)
        if (!(r.fit >= 0.0 && r.full >= 0.0 && r.added >= 0.0))
            throw Error(m_path + ": damaged (residuals out of range)");
    m_pos += bytes;
    m_next += yr[1];
    return true;
}

}  // namespace screenlit
