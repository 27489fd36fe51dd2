// SPDX-License-Identifier: MIT
// screenlit — outputs that appear whole or not at all. Work is written under a
// temporary name next to the destination and renamed into place by Commit(); if
// Commit() is never reached (an error, an exception) the temporary is removed.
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
    const std::string& FinalPath() const { return m_final; }
    void Commit();

private:
    std::string m_final, m_tmp;
    bool m_force = false, m_done = false;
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
};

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
