// SPDX-License-Identifier: MIT
// Batch fitting's file logic (batch.h): the captures named, the inputs' fingerprint, the records.
#include "screenlit/batch.h"

#include <OpenImageIO/hash.h>

#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>

#include "json_reader.h"
#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace fs = std::filesystem;

namespace {

std::string Hex(uint64_t h) {
    char s[17];
    std::snprintf(s, sizeof s, "%016llx", static_cast<unsigned long long>(h));
    return s;
}

// XXH64 (OpenImageIO's) over the file in 4 MiB chunks, each chunk seeded by the hash so far.
uint64_t HashFile(const std::string& path, uint64_t h) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open file");
    std::vector<char> buf(size_t(4) << 20);
    while (in) {
        in.read(buf.data(), std::streamsize(buf.size()));
        const size_t n = size_t(in.gcount());
        if (n == 0)
            break;
        h = OIIO::xxhash::XXH64(buf.data(), n, h);
    }
    if (in.bad())
        throw Error(path + ": cannot read");
    return h;
}

std::string Absolute(const fs::path& p) { return fs::absolute(p).lexically_normal().string(); }

// The manifest in a folder: capture.json, else its only .lp.
std::string ManifestIn(const fs::path& dir) {
    if (fs::is_regular_file(dir / "capture.json"))
        return Absolute(dir / "capture.json");
    std::vector<fs::path> lps;
    for (const auto& e : fs::directory_iterator(dir))
        if (e.is_regular_file() && e.path().extension() == ".lp")
            lps.push_back(e.path());
    if (lps.size() == 1)
        return Absolute(lps[0]);
    if (lps.empty())
        throw Error(dir.string() + ": a folder without a capture.json or an .lp file");
    throw Error(dir.string() + ": " + std::to_string(lps.size()) + " .lp files and no capture.json (name the one to fit)");
}

void AddCapture(const std::string& arg, const fs::path& base, std::vector<BatchCapture>& out, int depth) {
    if (!arg.empty() && arg[0] == '@') {
        if (depth > 4)
            throw Error(arg + ": lists nested more than 4 deep");
        const fs::path list = base / arg.substr(1);
        std::ifstream in(list);
        if (!in)
            throw Error(list.string() + ": cannot open the list of captures");
        std::string line;
        int n = 0;
        while (std::getline(in, line)) {
            ++n;
            while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
                line.pop_back();
            const size_t s = line.find_first_not_of(" \t");
            if (s == std::string::npos || line[s] == '#')
                continue;
            if (n > 1000000)
                throw Error(list.string() + ": more than a million lines");
            AddCapture(line.substr(s), list.parent_path(), out, depth + 1);
        }
        return;
    }
    const fs::path p = fs::path(arg).is_absolute() ? fs::path(arg) : base / arg;
    std::error_code ec;
    BatchCapture c;
    if (fs::is_directory(p, ec))
        c.manifest = ManifestIn(p);
    else if (fs::is_regular_file(p, ec))
        c.manifest = Absolute(p);
    else
        throw Error(arg + ": no such capture (expected a capture.json, an .lp or a folder holding one)");
    const fs::path m(c.manifest);
    c.name = m.filename() == "capture.json" ? m.parent_path().filename().string() : m.stem().string();
    if (c.name.empty() || c.name == "." || c.name == "..")
        c.name = "capture";
    out.push_back(c);
}

}  // namespace

std::vector<BatchCapture> ResolveCaptures(const std::vector<std::string>& args) {
    std::vector<BatchCapture> out;
    for (const std::string& a : args)
        AddCapture(a, fs::current_path(), out, 0);
    std::map<std::string, std::string> seen;
    std::vector<BatchCapture> unique;
    for (const BatchCapture& c : out) {
        auto [it, fresh] = seen.emplace(c.name, c.manifest);
        if (fresh) {
            unique.push_back(c);
            continue;
        }
        if (it->second != c.manifest)
            throw Error(c.manifest + ": has the name '" + c.name + "' of " + it->second +
                        " (each capture's output is DIR/NAME.rexr: rename a folder or a manifest)");
        throw Error(c.manifest + ": listed twice (each capture once, please: it would be fitted once)");
    }
    if (unique.empty())
        throw Error("batch: no captures given");
    return unique;
}

std::string InputsHash(const LightSet& set) {
    uint64_t h = HashFile(set.source, 0x5c7ee111u);
    for (const LightSample& l : set.lights)
        h = HashFile(set.Resolve(l.file), h);
    if (!set.black_frame.empty())
        h = HashFile(set.Resolve(set.black_frame), h);
    if (!set.color.ocio_config.empty())
        h = HashFile(set.color.ocio_config, h);
    return Hex(h);
}

std::string TextHash(const std::string& text) { return Hex(OIIO::xxhash::XXH64(text.data(), text.size(), 17)); }

std::string UtcNow() {
    const std::time_t t = std::time(nullptr);
    std::tm tm{};
    gmtime_r(&t, &tm);
    char s[32];
    std::strftime(s, sizeof s, "%Y-%m-%dT%H:%M:%SZ", &tm);
    return s;
}

void WriteBatchRecord(const std::string& path, const BatchRecord& r) {
    nlohmann::json j = {{"screenlitBatchRecord", 1},
                        {"name", r.name},
                        {"input", r.input},
                        {"output", r.output},
                        {"status", r.status},
                        {"reason", r.reason},
                        {"inputsHash", r.inputs_hash},
                        {"optionsHash", r.options_hash},
                        {"job", r.job},
                        {"host", r.host},
                        {"started", r.started},
                        {"finished", r.finished},
                        {"wallSeconds", r.wall_s},
                        {"peakRssMiB", r.peak_rss_mib},
                        {"fitRMSE", r.fit_rmse},
                        {"bytes", r.bytes},
                        {"width", r.width},
                        {"height", r.height},
                        {"photos", r.photos},
                        {"order", r.order}};
    WriteTextFile(path, j.dump(1) + "\n");
}

bool ReadBatchRecord(const std::string& path, BatchRecord& r) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec))
        return false;
    const nlohmann::json j = JsonReader::ParseFile(path);
    const JsonReader x(j, path);
    if (x.Int("screenlitBatchRecord", 0, 0, 1000) != 1)
        x.Fail("not a screenlit batch record");
    r.name = x.At("name").String();
    r.input = x.At("input").String();
    r.output = x.At("output").String();
    r.status = x.At("status").String();
    if (r.status != "running" && r.status != "done" && r.status != "failed")
        x.At("status").Fail("expected running, done or failed");
    r.reason = x.String("reason", "");
    r.inputs_hash = x.String("inputsHash", "");
    r.options_hash = x.String("optionsHash", "");
    r.job = x.String("job", "");
    r.host = x.String("host", "");
    r.started = x.String("started", "");
    r.finished = x.String("finished", "");
    r.wall_s = x.Number("wallSeconds", 0.0, 0.0, 1e9);
    r.peak_rss_mib = x.Number("peakRssMiB", 0.0, 0.0, 1e9);
    r.fit_rmse = x.Number("fitRMSE", 0.0, 0.0, 1e9);
    r.bytes = uint64_t(x.Number("bytes", 0.0, 0.0, 1e18));
    r.width = x.Int("width", 0, 0, 1 << 20);
    r.height = x.Int("height", 0, 0, 1 << 20);
    r.photos = x.Int("photos", 0, 0, 1 << 20);
    r.order = x.Int("order", 0, 0, 64);
    return true;
}

}  // namespace screenlit
