// SPDX-License-Identifier: MIT
#include "json_reader.h"

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace screenlit {

nlohmann::json JsonReader::ParseText(const std::string& text, const std::string& source) {
    try {
        return nlohmann::json::parse(text);
    } catch (const nlohmann::json::exception& e) {
        // e.what() is "[json.exception.parse_error.101] parse error at line 3, column 5: ...";
        // a number too large for a double ("1e7777") is out_of_range.406, found by fuzzing.
        std::string w = e.what();
        auto p = w.find("] ");
        throw Error(source + ": not valid JSON: " + (p == std::string::npos ? w : w.substr(p + 2)));
    }
}

nlohmann::json JsonReader::ParseFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in)
        throw Error(path + ": cannot open file");
    std::ostringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    if (text.size() > (64u << 20))
        throw Error(path + ": file too large for a JSON manifest (> 64 MiB)");
    return ParseText(text, path);
}

void JsonReader::Fail(const std::string& problem) const {
    throw Error(m_source + ": " + (m_path.empty() ? std::string("(top level)") : m_path) + ": " +
                problem);
}

JsonReader JsonReader::At(const char* key) const {
    if (!m_j.is_object())
        Fail("expected an object");
    auto it = m_j.find(key);
    const std::string sub = m_path.empty() ? key : m_path + "." + key;
    if (it == m_j.end())
        throw Error(m_source + ": " + sub + ": missing key");
    return JsonReader(*it, m_source, sub);
}

JsonReader JsonReader::At(size_t index) const {
    if (!m_j.is_array())
        Fail("expected an array");
    if (index >= m_j.size())
        Fail("index " + std::to_string(index) + " out of range");
    return JsonReader(m_j[index], m_source, m_path + "[" + std::to_string(index) + "]");
}

size_t JsonReader::Size() const {
    if (!m_j.is_array())
        Fail("expected an array");
    return m_j.size();
}

double JsonReader::Number(double lo, double hi) const {
    if (!m_j.is_number())
        Fail("expected a number");
    double v = m_j.get<double>();
    if (!std::isfinite(v) || v < lo || v > hi) {
        std::ostringstream ss;
        ss << "value " << v << " out of range [" << lo << ", " << hi << "]";
        Fail(ss.str());
    }
    return v;
}

int JsonReader::Int(int lo, int hi) const {
    if (!m_j.is_number_integer() && !(m_j.is_number() && std::floor(m_j.get<double>()) == m_j.get<double>()))
        Fail("expected an integer");
    double v = m_j.get<double>();
    if (v < lo || v > hi) {
        // Printed as a double, not int64_t(v): a value beyond int64 (1e300) converts with undefined
        // behaviour (found by fuzzing).
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.17g", v);
        Fail(std::string("value ") + buf + " out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    }
    return int(v);
}

bool JsonReader::Bool() const {
    if (!m_j.is_boolean())
        Fail("expected true or false");
    return m_j.get<bool>();
}

std::string JsonReader::String() const {
    if (!m_j.is_string())
        Fail("expected a string");
    return m_j.get<std::string>();
}

Vec3 JsonReader::Vector3() const {
    auto a = Numbers<3>(-1e9, 1e9);
    return {a[0], a[1], a[2]};
}

void JsonReader::CheckKeys(std::initializer_list<const char*> known) const {
    if (!m_j.is_object())
        Fail("expected an object");
    for (auto it = m_j.begin(); it != m_j.end(); ++it) {
        if (std::none_of(known.begin(), known.end(), [&](const char* k) { return it.key() == k; })) {
            std::string list;
            for (const char* k : known)
                list += std::string(list.empty() ? "" : ", ") + k;
            Fail("unknown key '" + it.key() + "' (known: " + list + ")");
        }
    }
}

}  // namespace screenlit
