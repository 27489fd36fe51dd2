// SPDX-License-Identifier: MIT
// screenlit (private) — typed, range-checked access to JSON values, with errors of
// the form "FILE: key.path: problem". Wraps nlohmann::json.
#pragma once

#include <nlohmann/json.hpp>

#include <initializer_list>
#include <string>

#include "screenlit/error.h"
#include "screenlit/vec3.h"

namespace screenlit {

class JsonReader {
public:
    JsonReader(const nlohmann::json& j, std::string source, std::string path = "")
        : m_j(j), m_source(std::move(source)), m_path(std::move(path)) {}

    static nlohmann::json ParseText(const std::string& text, const std::string& source);
    static nlohmann::json ParseFile(const std::string& path);

    bool Has(const char* key) const { return m_j.is_object() && m_j.contains(key); }
    JsonReader At(const char* key) const;           ///< required member
    JsonReader At(size_t index) const;              ///< required element
    size_t Size() const;                            ///< array size (error if not an array)
    const nlohmann::json& Raw() const { return m_j; }

    double Number(double lo, double hi) const;
    int Int(int lo, int hi) const;
    bool Bool() const;
    std::string String() const;
    Vec3 Vector3() const;
    template <int N> std::array<double, N> Numbers(double lo, double hi) const {
        if (!m_j.is_array() || m_j.size() != N)
            Fail("expected an array of " + std::to_string(N) + " numbers");
        std::array<double, N> a{};
        for (int i = 0; i < N; ++i)
            a[i] = At(size_t(i)).Number(lo, hi);
        return a;
    }

    // Optional members with defaults.
    double Number(const char* key, double def, double lo, double hi) const {
        return Has(key) ? At(key).Number(lo, hi) : def;
    }
    int Int(const char* key, int def, int lo, int hi) const {
        return Has(key) ? At(key).Int(lo, hi) : def;
    }
    bool Bool(const char* key, bool def) const { return Has(key) ? At(key).Bool() : def; }
    std::string String(const char* key, const std::string& def) const {
        return Has(key) ? At(key).String() : def;
    }

    /// Error on a member not in `known` (a typo must not silently fall back to a default),
    /// or when this is not an object.
    void CheckKeys(std::initializer_list<const char*> known) const;

    [[noreturn]] void Fail(const std::string& problem) const;
    const std::string& Path() const { return m_path; }

private:
    const nlohmann::json& m_j;
    std::string m_source, m_path;
};

}  // namespace screenlit
