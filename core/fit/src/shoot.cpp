// SPDX-License-Identifier: MIT
#include "screenlit/shoot.h"

#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "json_reader.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/capture_plan.h"
#include "screenlit/render.h"
#include "screenlit/rexr.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace fs = std::filesystem;

const char* ShootStateName(ShootState s) {
    switch (s) {
    case ShootState::Waiting: return "waiting";
    case ShootState::Capturing: return "capturing";
    case ShootState::Fitting: return "fitting";
    case ShootState::Done: return "done";
    case ShootState::Error: break;
    }
    return "error";
}

namespace {

// A text or binary file as a string (capture.json, a relit PNG): small by construction.
std::string ReadText(const std::string& path) {
    const std::vector<uint8_t> b = ReadFileBytes(path, uint64_t(1) << 30);
    return std::string(b.begin(), b.end());
}

// What kind of image file the bytes are, from their magic number ("" = none we take).
std::string ImageExtensionOf(const std::string& b) {
    if (b.size() >= 8 && std::memcmp(b.data(), "\x89PNG\r\n\x1a\n", 8) == 0) return ".png";
    if (b.size() >= 3 && std::memcmp(b.data(), "\xff\xd8\xff", 3) == 0) return ".jpg";
    if (b.size() >= 4 && (std::memcmp(b.data(), "II*\0", 4) == 0 || std::memcmp(b.data(), "MM\0*", 4) == 0)) return ".tif";
    return "";
}

AdaptOptions AdaptOptionsFor(const ShootOptions& o) {
    AdaptOptions a = o.adapt;
    if (!a.decode)
        a.decode = o.fit.decode;
    a.encoding = o.fit.encoding;
    return a;
}

}  // namespace

Shoot::Shoot(const CaptureConfig& cfg, std::string dir, ShootOptions opt)
    : m_cfg(cfg), m_dir(fs::absolute(dir).lexically_normal().string()), m_opt(std::move(opt)) {
    if (m_cfg.monitors.size() != 1)
        throw Error(cfg.source + ": the capture page drives one screen; this configuration has " +
                    std::to_string(m_cfg.monitors.size()) + " monitors (use plan, and show the patterns yourself)");
    if (fs::exists(ResultPath()))
        throw Error(m_dir + ": this shoot is finished (" + ResultPath() + " exists); choose another --out");
    m_cfg.photo_extension = m_opt.photo_extension;
    std::error_code ec;
    fs::create_directories(m_dir, ec);
    if (ec)
        throw Error(m_dir + ": cannot create folder: " + ec.message());
    if (!m_opt.adaptive) {
        const CapturePlan plan = MakePlan(m_cfg, m_opt.photo_extension);
        const std::string manifest = m_dir + "/capture.json";
        if (fs::exists(manifest)) {
            if (ReadText(manifest) != CaptureJson(plan, m_dir))
                throw Error(m_dir + ": started with another configuration (its capture.json differs); choose another --out");
        } else {
            fs::create_directories(m_dir + "/images", ec);
            WritePlanFiles(plan, m_dir, true);
        }
        m_round_dir = m_dir;
    } else {
        if (fs::exists(m_dir + "/capture.json") && !fs::exists(m_dir + "/adapt.json"))
            throw Error(m_dir + ": holds a plain (not adaptive) shoot; choose another --out");
        m_source = MakeFolderSource();
        const AdaptResult res = RunAdapt(m_cfg, *m_source, AdaptOptionsFor(m_opt), m_dir, ResultPath());
        if (res.status != AdaptResult::Status::WaitingForPhotos)
            throw Error(m_dir + ": the adaptive shoot has nothing left to capture (" + res.message + ")");
        m_status.round = res.rounds.back().iteration;
        m_round_dir = m_dir + "/round_" + std::to_string(m_status.round);
    }
    std::lock_guard<std::mutex> lock(m_mu);
    LoadItems();
}

Shoot::~Shoot() = default;

void Shoot::LoadItems() {
    const std::string manifest = m_round_dir + "/capture.json";
    const nlohmann::json j = JsonReader::ParseFile(manifest);
    const JsonReader J(j, manifest);
    m_items.clear();
    auto add = [&](const JsonReader& e, const std::string& label, double exposure, double intensity) {
        ShootItem it;
        it.index = int(m_items.size());
        it.label = label;
        it.file = e.At("file").String();
        const JsonReader pats = e.At("patterns");
        if (pats.Size() != 1)
            pats.Fail("expected one pattern (one monitor)");
        it.pattern = pats.At(size_t(0)).String();
        // Names come from our own manifest, but they size nothing and must stay inside the round.
        for (const std::string* n : {&it.file, &it.pattern})
            if (n->find("..") != std::string::npos || n->empty() || (*n)[0] == '/')
                e.Fail("a file name leaves the capture folder");
        it.exposure = exposure;
        it.intensity = intensity;
        it.done = fs::exists(m_round_dir + "/" + it.file);
        m_items.push_back(it);
    };
    if (J.Has("black_frame") && !J.At("black_frame").Raw().is_null())  // later adaptive rounds: null
        add(J.At("black_frame"), "black frame", 1.0, 0.0);
    const JsonReader shots = J.At("shots");
    const size_t n = shots.Size();
    for (size_t i = 0; i < n; ++i)
        add(shots.At(i), "shot " + std::to_string(i + 1) + " of " + std::to_string(n),
            shots.At(i).Number("exposure", 1.0, 1e-6, 1e6), shots.At(i).At("light").Number("intensity", 0.0, 0.0, 1e9));
    m_status.total = int(m_items.size());
    m_status.captured = 0;
    for (const ShootItem& it : m_items)
        m_status.captured += it.done ? 1 : 0;
    m_status.state = m_status.captured ? ShootState::Capturing : ShootState::Waiting;
}

ShootStatus Shoot::Status() const {
    std::lock_guard<std::mutex> lock(m_mu);
    return m_status;
}

std::vector<ShootItem> Shoot::Items() const {
    std::lock_guard<std::mutex> lock(m_mu);
    return m_items;
}

std::string Shoot::RoundDir() const {
    std::lock_guard<std::mutex> lock(m_mu);
    return m_round_dir;
}

std::string Shoot::PatternPath(int index) const {
    std::lock_guard<std::mutex> lock(m_mu);
    if (index < 0 || index >= int(m_items.size()))
        throw Error("pattern " + std::to_string(index) + ": no such shot (0.." + std::to_string(m_items.size()) + ")");
    return m_round_dir + "/" + m_items[size_t(index)].pattern;
}

std::string Shoot::CameraTarget(int index) const {
    std::lock_guard<std::mutex> lock(m_mu);
    if (index < 0 || index >= int(m_items.size()))
        throw Error("shot " + std::to_string(index) + ": no such shot");
    return m_round_dir + "/images/.camera-" + std::to_string(index) + "." + m_opt.photo_extension;
}

// Opens the photo (OIIO reads it whole: what the fit will read) and checks its size
// against the photos already stored (the first one stored sets it). Lock held.
Image Shoot::CheckPhoto(int index, const std::string& path) {
    Image img = ReadImage(path);
    if (m_photo_w == 0)
        for (const ShootItem& it : m_items)
            if (it.done && it.index != index) {
                const Image other = ReadImage(m_round_dir + "/" + it.file);  // once, on resume
                m_photo_w = other.width;
                m_photo_h = other.height;
                break;
            }
    if (m_photo_w && (img.width != m_photo_w || img.height != m_photo_h))
        throw Error("photo " + std::to_string(index) + " is " + std::to_string(img.width) + "x" +
                    std::to_string(img.height) + ", the photos already taken are " + std::to_string(m_photo_w) + "x" +
                    std::to_string(m_photo_h) + " (did the camera change?)");
    m_photo_w = img.width;
    m_photo_h = img.height;
    return img;
}

void Shoot::StoreBytes(int index, const std::string& bytes) {
    std::lock_guard<std::mutex> lock(m_mu);
    if (m_status.state == ShootState::Fitting)
        throw Error("the fit is running: photos cannot change now");
    if (m_status.state == ShootState::Done)
        throw Error("this shoot is finished: its photos are not replaced");
    if (index < 0 || index >= int(m_items.size()))
        throw Error("shot " + std::to_string(index) + ": no such shot (this round has " + std::to_string(m_items.size()) +
                    ")");
    if (bytes.size() > m_opt.max_upload_bytes)
        throw Error("photo " + std::to_string(index) + ": " + std::to_string(bytes.size() >> 20) +
                    " MiB is over the upload limit of " + std::to_string(m_opt.max_upload_bytes >> 20) + " MiB");
    const std::string ext = ImageExtensionOf(bytes);
    if (ext.empty())
        throw Error("photo " + std::to_string(index) + ": not a PNG, JPEG or TIFF image");
    const ShootItem& it = m_items[size_t(index)];
    const std::string upload = m_round_dir + "/images/.upload-" + std::to_string(index) + ext;
    struct Remove {
        std::string p;
        ~Remove() {
            std::error_code ec;
            fs::remove(p, ec);
        }
    } cleanup{upload};
    {
        std::ofstream out(upload, std::ios::binary | std::ios::trunc);
        out.write(bytes.data(), std::streamsize(bytes.size()));
        out.close();
        if (!out)
            throw Error(upload + ": cannot write the photo (disk full?)");
    }
    const Image in = CheckPhoto(index, upload);
    // Stored as 8-bit RGB under the plan's name (the browser's PNGs are RGBA).
    Image rgb(in.width, in.height, 3);
    for (size_t p = 0; p < size_t(in.width) * in.height; ++p)
        for (int c = 0; c < 3; ++c)
            rgb.pixels[p * 3 + c] = in.pixels[p * in.channels + std::min(c, in.channels - 1)];
    WriteImage(m_round_dir + "/" + it.file, rgb, PixelType::UInt8);  // atomic (temporary + rename)
    m_items[size_t(index)].done = true;
    Recount();
}

void Shoot::StoreFile(int index, const std::string& path) {
    std::lock_guard<std::mutex> lock(m_mu);
    if (m_status.state == ShootState::Fitting || m_status.state == ShootState::Done)
        throw Error("this shoot is not taking photos now (" + std::string(ShootStateName(m_status.state)) + ")");
    if (index < 0 || index >= int(m_items.size()))
        throw Error("shot " + std::to_string(index) + ": no such shot");
    std::error_code ec;
    const auto size = fs::file_size(path, ec);
    if (ec)
        throw Error(path + ": the camera did not write the photo");
    if (size > m_opt.max_upload_bytes)
        throw Error(path + ": " + std::to_string(size >> 20) + " MiB is over the limit of " +
                    std::to_string(m_opt.max_upload_bytes >> 20) + " MiB");
    CheckPhoto(index, path);
    fs::rename(path, m_round_dir + "/" + m_items[size_t(index)].file, ec);
    if (ec)
        throw Error(path + ": cannot move the photo into place: " + ec.message());
    m_items[size_t(index)].done = true;
    Recount();
}

void Shoot::Recount() {
    m_status.captured = 0;
    for (const ShootItem& it : m_items)
        m_status.captured += it.done ? 1 : 0;
    m_status.state = ShootState::Capturing;
    m_status.message.clear();
}

void Shoot::Note(const std::string& message) {
    std::lock_guard<std::mutex> lock(m_mu);
    m_status.message = message.substr(0, 500);
}

void Shoot::Finish() {
    {
        std::lock_guard<std::mutex> lock(m_mu);
        if (m_status.state == ShootState::Fitting || m_status.state == ShootState::Done)
            return;
        if (m_status.captured < m_status.total) {
            m_status.message = "not every photo is in yet (" + std::to_string(m_status.captured) + " of " +
                               std::to_string(m_status.total) + ")";
            return;
        }
        m_status.state = ShootState::Fitting;
        m_status.message = m_opt.adaptive ? "fitting round " + std::to_string(m_status.round) : "fitting";
    }
    try {
        if (!m_opt.adaptive) {
            const LightSet set = ReadLightSet(m_dir + "/capture.json");
            FitOptions fo = m_opt.fit;
            if (m_opt.make_decode && !fo.decode)
                fo.decode = m_opt.make_decode(set);
            const FitReport rep = FitCapture(set, fo, ResultPath(), nullptr);
            std::lock_guard<std::mutex> lock(m_mu);
            char buf[200];
            std::snprintf(buf, sizeof buf, "fitted %zu photos: HSH order %d, fit RMSE %.2f, leave-one-out %.2f", rep.photos,
                          rep.order, rep.rmse, rep.loocv_rmse);
            m_status.message = buf;
            m_status.state = ShootState::Done;
            return;
        }
        const AdaptResult res = RunAdapt(m_cfg, *m_source, AdaptOptionsFor(m_opt), m_dir, ResultPath());
        std::lock_guard<std::mutex> lock(m_mu);
        m_status.message = res.message;
        if (res.status == AdaptResult::Status::WaitingForPhotos) {
            m_status.round = res.rounds.back().iteration;
            m_round_dir = m_dir + "/round_" + std::to_string(m_status.round);
            const std::string msg = "round " + std::to_string(m_status.round) + ": error " +
                                    std::to_string(res.rounds[res.rounds.size() - 2].rmse).substr(0, 5) +
                                    " is above the threshold; more, smaller patches";
            LoadItems();
            m_status.message = msg;
        } else {
            m_status.state = ShootState::Done;
        }
    } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(m_mu);
        m_status.state = ShootState::Error;
        m_status.message = e.what();
    }
}

std::string Shoot::RelitPng(Vec3 l) const {
    {
        std::lock_guard<std::mutex> lock(m_mu);
        if (m_status.state != ShootState::Done)
            throw Error("no result yet (" + std::string(ShootStateName(m_status.state)) + ")");
    }
    if (!IsFinite(l) || Length(l) < 1e-9)
        throw Error("light: a zero or invalid vector");
    RexrReader reader(ResultPath());
    Image img = RelightFile(reader, Normalize(l), RelightMode::Relit);
    for (float& v : img.pixels)
        v = LinearToSrgb(v);
    static std::atomic<int> counter{0};
    const std::string tmp = m_dir + "/.relit-" + std::to_string(counter++) + ".png";
    WriteImage(tmp, img, PixelType::UInt8);
    std::string bytes = ReadText(tmp);
    std::error_code ec;
    fs::remove(tmp, ec);
    return bytes;
}

}  // namespace screenlit
