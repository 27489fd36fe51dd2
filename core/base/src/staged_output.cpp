// SPDX-License-Identifier: MIT
#include "screenlit/staged_output.h"

#include <dirent.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>

#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <mutex>
#include <random>
#include <utility>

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

// Live temporaries, for the signal handler: fixed slots (no allocation, no locks in the
// handler). state: 0 free, 1 being written, 2 a file, 3 a folder (one level: its files).
constexpr int kSlots = 64;
constexpr size_t kSlotPath = 4096;
struct Slot {
    std::atomic<int> state{0};
    char path[kSlotPath];
};
Slot g_slots[kSlots];

int Register(const std::string& path, bool folder) {
    if (path.size() >= kSlotPath)
        return -1;
    for (int i = 0; i < kSlots; ++i) {
        int expected = 0;
        if (g_slots[i].state.compare_exchange_strong(expected, 1)) {
            std::memcpy(g_slots[i].path, path.c_str(), path.size() + 1);
            g_slots[i].state.store(folder ? 3 : 2);
            return i;
        }
    }
    return -1;  // more than 64 at once: still removed by the destructor or the next run
}

void Unregister(int slot) {
    if (slot >= 0)
        g_slots[slot].state.store(0);
}

void RemoveFolderFiles(const char* dir) {  // async-signal-safe enough: opendir/unlink/rmdir
    if (DIR* d = ::opendir(dir)) {
        char buf[kSlotPath + 256];
        while (struct dirent* e = ::readdir(d)) {
            if (e->d_name[0] == '.' && (e->d_name[1] == 0 || (e->d_name[1] == '.' && e->d_name[2] == 0)))
                continue;
            const size_t a = std::strlen(dir), b = std::strlen(e->d_name);
            if (a + b + 2 > sizeof buf)
                continue;
            std::memcpy(buf, dir, a);
            buf[a] = '/';
            std::memcpy(buf + a + 1, e->d_name, b + 1);
            if (::unlink(buf) != 0)
                RemoveFolderFiles(buf), ::rmdir(buf);
        }
        ::closedir(d);
    }
    ::rmdir(dir);
}

extern "C" void OnFatalSignal(int sig) {
    for (Slot& s : g_slots) {
        const int st = s.state.load();
        if (st == 2)
            ::unlink(s.path);
        else if (st == 3)
            RemoveFolderFiles(s.path);
    }
    ::signal(sig, SIG_DFL);
    ::raise(sig);
}

// ".NAME.tmp-PID-..." / ".NAME.old-PID-...": the PID, or -1 when `entry` is not one of ours.
long TempOwner(const std::string& entry, const std::string& prefix, bool* old) {
    for (const char* kind : {".tmp-", ".old-"}) {
        const std::string head = prefix + kind;
        if (entry.size() > head.size() && entry.compare(0, head.size(), head) == 0) {
            char* end = nullptr;
            const long pid = std::strtol(entry.c_str() + head.size(), &end, 10);
            if (pid > 0 && end && *end == '-') {
                *old = kind[1] == 'o';
                return pid;
            }
        }
    }
    return -1;
}

// Temporary → final names, newest last, for WithFinalNames (kept after the objects die:
// the error reaches main() after the unwinding destroyed them). Bounded.
std::mutex g_names_mutex;
std::vector<std::pair<std::string, std::string>> g_names;

void RememberName(const std::string& tmp, const std::string& final_name) {
    std::lock_guard<std::mutex> lock(g_names_mutex);
    if (g_names.size() >= 512)
        g_names.erase(g_names.begin(), g_names.begin() + 256);
    g_names.emplace_back(tmp, final_name);
}

}  // namespace

std::string WithFinalNames(std::string message) {
    std::lock_guard<std::mutex> lock(g_names_mutex);
    // Newest first: a file staged inside a staged folder maps to the folder's temporary
    // name, which the folder's own (older) entry then maps.
    for (auto it = g_names.rbegin(); it != g_names.rend(); ++it)
        for (size_t at = message.find(it->first); at != std::string::npos;
             at = message.find(it->first, at + it->second.size()))
            message.replace(at, it->first.size(), it->second);
    return message;
}

std::string WriteFailureReason(const std::string& path) {
    const int e = errno;
    if (e == ENOSPC || e == EFBIG || e == EDQUOT || e == EIO || e == EROFS)
        return std::string(": ") + std::strerror(e);
    if (path.empty())
        return "";
    // errno was overwritten since (buffered streams fail long before anyone looks): ask
    // the file and its disk.
    struct stat st {};
    struct rlimit lim {};
    if (::stat(path.c_str(), &st) == 0 && ::getrlimit(RLIMIT_FSIZE, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY &&
        uint64_t(st.st_size) >= uint64_t(lim.rlim_cur))
        return std::string(": ") + std::strerror(EFBIG) + " (the file-size limit, ulimit -f)";
    struct statvfs vfs {};
    if (::statvfs(ParentOf(path).c_str(), &vfs) == 0 && vfs.f_bavail == 0)
        return std::string(": ") + std::strerror(ENOSPC);
    return "";
}

void InstallTemporaryCleanup() {
    struct sigaction sa {};
    sa.sa_handler = OnFatalSignal;
    sigemptyset(&sa.sa_mask);
    for (int sig : {SIGINT, SIGTERM, SIGHUP})
        ::sigaction(sig, &sa, nullptr);
    ::signal(SIGXFSZ, SIG_IGN);
}

int RemoveStaleTemporaries(const std::string& final_path) {
    fs::path fin(final_path);
    while (!fin.empty() && fin.filename().empty())
        fin = fin.parent_path();
    const std::string prefix = "." + fin.stem().string(), prefix_dir = "." + fin.filename().string();
    std::error_code ec;
    int removed = 0;
    for (fs::directory_iterator it(ParentOf(fin), ec), end; !ec && it != end; it.increment(ec)) {
        const std::string name = it->path().filename().string();
        bool old = false;
        long pid = TempOwner(name, prefix, &old);
        if (pid < 0)
            pid = TempOwner(name, prefix_dir, &old);
        if (pid < 0 || pid == long(::getpid()))
            continue;
        if (::kill(pid_t(pid), 0) == 0 || errno != ESRCH)
            continue;  // that run is still going (or not ours to judge)
        std::error_code rm;
        if (old && !fs::exists(fin, rm)) {
            // Killed between moving the previous output aside and moving the new one in:
            // the previous output is all there is; put it back.
            fs::rename(it->path(), fin, rm);
            if (!rm)
                std::fprintf(stderr, "screenlit: restored %s, moved aside by an interrupted run\n", fin.c_str());
            continue;
        }
        if (fs::remove_all(it->path(), rm) > 0 && !rm) {
            ++removed;
            std::fprintf(stderr, "screenlit: removed %s, left by an interrupted run\n", it->path().c_str());
        }
    }
    return removed;
}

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
    RemoveStaleTemporaries(m_final);
    fs::path tmp = parent / ("." + fin.filename().string() + ".tmp-" + RandomTag());
    if (!fs::create_directory(tmp, ec))
        throw Error(m_final + ": cannot create output folder: " +
                    (ec ? ec.message() : std::string("name taken")));
    m_tmp = tmp.string();
    m_slot = Register(m_tmp, true);
    RememberName(m_tmp, m_final);
}

StagedDir::~StagedDir() {
    Unregister(m_slot);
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
    Unregister(m_slot);
    m_slot = -1;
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
    RemoveStaleTemporaries(m_final);
    // Keep the extension last so that format detection by name still works.
    m_tmp = (parent / ("." + fin.stem().string() + ".tmp-" + RandomTag() + fin.extension().string())).string();
    m_slot = Register(m_tmp, false);
    RememberName(m_tmp, m_final);
}

StagedFile::~StagedFile() {
    Unregister(m_slot);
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
    Unregister(m_slot);
    m_slot = -1;
}

void WriteTextFile(const std::string& path, const std::string& text) {
    StagedFile f(path, true);
    errno = 0;
    std::ofstream out(f.Path(), std::ios::binary);
    out << text;
    out.close();
    if (!out)
        throw Error(path + ": cannot write file" + WriteFailureReason(f.Path()));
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
