// SPDX-License-Identifier: MIT
#include "screenlit/staged_output.h"

#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <random>

#include "screenlit/error.h"

namespace fs = std::filesystem;

namespace screenlit {

namespace {

std::string RandomTag() {
    static thread_local std::mt19937_64 rng(std::random_device{}() ^ uint64_t(::getpid()));
    char buf[32];
    std::snprintf(buf, sizeof buf, "%d-%08llx", int(::getpid()), (unsigned long long)(rng() & 0xffffffffu));
    return buf;
}

fs::path ParentOf(const fs::path& p) {
    fs::path parent = p.parent_path();
    return parent.empty() ? fs::path(".") : parent;
}

}  // namespace

StagedDir::StagedDir(std::string final_dir, bool force) : m_final(std::move(final_dir)), m_force(force) {
    while (m_final.size() > 1 && m_final.back() == '/')
        m_final.pop_back();
    fs::path fin(m_final);
    std::error_code ec;
    if (fs::exists(fin, ec) && !force)
        throw Error(m_final + ": already exists (use --force to replace it)");
    if (fs::exists(fin, ec) && !fs::is_directory(fin, ec))
        throw Error(m_final + ": exists and is not a folder");
    fs::path parent = ParentOf(fin);
    if (!fs::is_directory(parent, ec))
        throw Error(m_final + ": parent folder " + parent.string() + " does not exist");
    fs::path tmp = parent / ("." + fin.filename().string() + ".tmp-" + RandomTag());
    if (!fs::create_directory(tmp, ec))
        throw Error(m_final + ": cannot create output folder: " +
                    (ec ? ec.message() : std::string("name taken")));
    m_tmp = tmp.string();
}

StagedDir::~StagedDir() {
    if (!m_done) {
        std::error_code ec;
        fs::remove_all(m_tmp, ec);
    }
}

void StagedDir::Commit() {
    std::error_code ec;
    fs::path fin(m_final);
    fs::path old;
    if (fs::exists(fin, ec)) {
        old = ParentOf(fin) / ("." + fin.filename().string() + ".old-" + RandomTag());
        fs::rename(fin, old, ec);
        if (ec)
            throw Error(m_final + ": cannot replace existing folder: " + ec.message());
    }
    fs::rename(m_tmp, fin, ec);
    if (ec) {
        if (!old.empty())
            fs::rename(old, fin);
        throw Error(m_final + ": cannot move output into place: " + ec.message());
    }
    m_done = true;
    if (!old.empty())
        fs::remove_all(old, ec);
}

StagedFile::StagedFile(std::string final_path, bool force) : m_final(std::move(final_path)) {
    fs::path fin(m_final);
    std::error_code ec;
    if (fs::exists(fin, ec) && !force)
        throw Error(m_final + ": already exists (use --force to replace it)");
    if (fs::is_directory(fin, ec))
        throw Error(m_final + ": is a folder");
    fs::path parent = ParentOf(fin);
    if (!fs::is_directory(parent, ec))
        throw Error(m_final + ": folder " + parent.string() + " does not exist");
    if (::access(parent.c_str(), W_OK) != 0)
        throw Error(m_final + ": folder " + parent.string() + " is not writable");
    // Keep the extension last so that format detection by name still works.
    m_tmp = (parent / ("." + fin.stem().string() + ".tmp-" + RandomTag() + fin.extension().string())).string();
}

StagedFile::~StagedFile() {
    if (!m_done) {
        std::error_code ec;
        fs::remove(m_tmp, ec);
    }
}

void StagedFile::Commit() {
    std::error_code ec;
    fs::rename(m_tmp, m_final, ec);
    if (ec)
        throw Error(m_final + ": cannot move output into place: " + ec.message());
    m_done = true;
}

void WriteTextFile(const std::string& path, const std::string& text) {
    StagedFile f(path, true);
    std::ofstream out(f.Path(), std::ios::binary);
    out << text;
    out.close();
    if (!out)
        throw Error(path + ": cannot write file");
    f.Commit();
}

void RefuseToOverwriteInput(const std::string& output, const std::vector<std::string>& inputs) {
    std::error_code ec;
    fs::path out = fs::weakly_canonical(fs::absolute(output), ec);
    for (const std::string& in : inputs) {
        fs::path ip = fs::weakly_canonical(fs::absolute(in), ec);
        // Output equal to an input, or an output folder that contains an input.
        auto mis = std::mismatch(out.begin(), out.end(), ip.begin(), ip.end());
        if (mis.first == out.end())
            throw Error(output + ": refusing to overwrite the input " + in);
    }
}

}  // namespace screenlit

namespace screenlit {

std::vector<uint8_t> ReadFileBytes(const std::string& path, uint64_t limit) {
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    if (ec)
        throw Error(path + ": cannot open file");
    if (size > limit)
        throw Error(path + ": file is larger than " +
                    (limit >= (uint64_t(1) << 30) ? std::to_string(limit >> 30) + " GiB"
                                                  : std::to_string(limit >> 20) + " MiB"));
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open file");
    std::vector<uint8_t> bytes(static_cast<size_t>(size));
    if (size && !in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(size)))
        throw Error(path + ": cannot read file");
    return bytes;
}

std::string LowercaseExtension(const std::string& path) {
    std::string ext = std::filesystem::path(path).extension().string();
    for (char& c : ext)
        c = char(std::tolower(static_cast<unsigned char>(c)));
    return ext;
}

}  // namespace screenlit
