// SPDX-License-Identifier: MIT
// screenlit — outputs that appear whole or not at all. Work is written under a
// temporary name next to the destination (".NAME.tmp-PID-TAG.EXT") and renamed into place
// by Commit(); if Commit() is never reached (an error, an exception) the temporary is
// removed; on SIGINT/SIGTERM/SIGHUP too, once InstallTemporaryCleanup() has run. A process
// killed outright (SIGKILL, power) leaves its temporary: the next output staged in that
// folder under that name removes temporaries whose process is gone.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace screenlit {

class StagedDir {
public:
    /// Prepares a temporary folder beside `final_dir`. An existing `final_dir` is an
    /// Error unless `force`, in which case Commit() replaces it.
    StagedDir(std::string final_dir, bool force);
    ~StagedDir();
    StagedDir(const StagedDir&) = delete;
    StagedDir& operator=(const StagedDir&) = delete;

    const std::string& Path() const { return m_tmp; }
    void Commit();

private:
    std::string m_final, m_tmp;
    bool m_force = false, m_done = false;
    int m_slot = -1;  // in the signal handler's list
};

/// A single output file: Path() is a temporary name (same folder, same extension) to
/// write to; Commit() renames it onto the final name.
class StagedFile {
public:
    StagedFile(std::string final_path, bool force);
    ~StagedFile();
    StagedFile(const StagedFile&) = delete;
    StagedFile& operator=(const StagedFile&) = delete;

    const std::string& Path() const { return m_tmp; }
    void Commit();

private:
    std::string m_final, m_tmp;
    bool m_done = false;
    int m_slot = -1;  // in the signal handler's list
};

/// Signal handlers for SIGINT, SIGTERM and SIGHUP that remove the temporaries of live
/// StagedFile/StagedDir objects (files unlinked; a folder's files, then the folder) and then
/// end the process as the signal would have. Also ignores SIGXFSZ, so that a file-size limit
/// is a write error (reported, the temporary removed) instead of a silent kill.
void InstallTemporaryCleanup();

/// Removes ".NAME.tmp-PID-*" and ".NAME.old-PID-*" entries beside `final_path` whose
/// process PID no longer runs (left by a killed run). Returns how many were removed.
int RemoveStaleTemporaries(const std::string& final_path);

/// `message` with every temporary name of this process's staged outputs replaced by the
/// name the user asked for (an error deep inside a write names ".x.tmp-123-ab.exr"; the user
/// knows "x.exr"). main() passes every error through it.
std::string WithFinalNames(std::string message);

/// After a failed write: ": " + strerror(errno) when errno says why the disk refused it
/// (ENOSPC, EFBIG, EDQUOT, EIO, EROFS); otherwise, given the file written, whether it reached
/// the file-size limit or its disk is full; else "". Clear errno before the write.
std::string WriteFailureReason(const std::string& written_path = "");

/// Writes a text file atomically (temporary name, renamed at the end); replaces an
/// existing file. Throws Error naming the file.
void WriteTextFile(const std::string& path, const std::string& text);

/// Reads a whole file, refusing files larger than `limit` bytes before allocating; Error
/// "PATH: cannot open file" / "… is larger than …".
std::vector<uint8_t> ReadFileBytes(const std::string& path, uint64_t limit);

/// The file name's extension, lower case, with its dot (".rexr"; "" when there is none).
std::string LowercaseExtension(const std::string& path);

/// Throws Error if `output` is, or lies inside, any of `inputs` — or is one of them.
void RefuseToOverwriteInput(const std::string& output, const std::vector<std::string>& inputs);

}  // namespace screenlit
