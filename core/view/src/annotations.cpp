// SPDX-License-Identifier: MIT
// The annotation page beside a relightable (annotations.h; docs/viewer.md "Annotations").
#include "screenlit/annotations.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "json_reader.h"
#include "screenlit/error.h"
#include "screenlit/staged_output.h"

namespace screenlit {

namespace {

constexpr size_t kMaxBytes = size_t(8) << 20;
constexpr size_t kMaxItems = 10000;
constexpr size_t kMaxPoints = 10000;
constexpr double kMaxCoord = 1e7;

const char* const kMotivations[] = {"commenting", "describing", "highlighting", "identifying", "tagging",
                                    "questioning", "bookmarking", "classifying", "assessing"};
const char* const kMeasures[] = {"distance", "length", "area", "profile", "scale"};

// The numbers of an SVG selector's `points` or circle's cx/cy: what the page draws.
size_t CheckSvg(const std::string& svg, const JsonReader& where) {
    if (svg.size() > 65536)
        where.Fail("the SVG selector is longer than 64 KiB");
    if (svg.find("<svg") == std::string::npos)
        where.Fail("the SVG selector is not an <svg> element");
    size_t points = 0;
    for (const char* attr : {"points=\"", "points='", "cx=\"", "cy=\"", "cx='", "cy='"}) {
        for (size_t at = svg.find(attr); at != std::string::npos; at = svg.find(attr, at + 1)) {
            const char* p = svg.c_str() + at + std::strlen(attr);
            for (;;) {
                while (*p == ' ' || *p == ',')
                    ++p;
                if (*p == '"' || *p == '\'' || *p == 0)
                    break;
                char* end = nullptr;
                const double v = std::strtod(p, &end);
                if (end == p || !std::isfinite(v) || std::fabs(v) > kMaxCoord)
                    where.Fail("the SVG selector has a coordinate that is not a finite number within 1e7 px");
                p = end;
                ++points;
            }
        }
    }
    if (points == 0)
        where.Fail("the SVG selector has no points");
    if (points > 2 * kMaxPoints)
        where.Fail("the SVG selector has more than 10000 points");
    return points;
}

}  // namespace

std::string AnnotationsPathFor(const std::string& relightable) {
    std::string p = std::filesystem::path(relightable).lexically_normal().string();
    while (p.size() > 1 && p.back() == '/')
        p.pop_back();
    return p + ".annotations.json";
}

AnnotationSummary CheckAnnotations(const std::string& text, const std::string& what) {
    if (text.size() > kMaxBytes)
        throw Error(what + ": the annotations are larger than 8 MiB");
    const nlohmann::json j = JsonReader::ParseText(text, what);
    const JsonReader page(j, what);
    if (!j.is_object())
        page.Fail("not a JSON object (an AnnotationPage)");
    if (page.String("type", "") != "AnnotationPage")
        page.Fail("\"type\" is not \"AnnotationPage\"");
    AnnotationSummary s;
    s.pixel_mm = page.Number("screenlit:pixelSizeMm", 0.0, 1e-6, 1e3);
    if (!page.Has("items"))
        return s;
    const JsonReader items = page.At("items");
    if (items.Size() > kMaxItems)
        items.Fail("more than 10000 annotations");
    for (size_t i = 0; i < items.Size(); ++i) {
        const JsonReader a = items.At(i);
        if (a.String("type", "") != "Annotation")
            a.Fail("\"type\" is not \"Annotation\"");
        if (a.At("id").String().size() > 512)
            a.Fail("the id is longer than 512 characters");
        const std::string motivation = a.At("motivation").String();
        bool known = false;
        for (const char* m : kMotivations)
            known = known || motivation == m;
        if (!known)
            a.Fail("motivation \"" + motivation + "\" is not one of the W3C motivations screenlit writes");
        if (a.Has("body")) {
            const JsonReader b = a.At("body");
            if (b.String("type", "") != "TextualBody")
                b.Fail("\"type\" is not \"TextualBody\"");
            if (b.At("value").String().size() > 65536)
                b.Fail("the text is longer than 64 KiB");
        }
        const JsonReader sel = a.At("target").At("selector");
        if (sel.At("type").String() != "SvgSelector")
            sel.Fail("\"type\" is not \"SvgSelector\"");
        CheckSvg(sel.At("value").String(), sel);
        if (a.Has("screenlit:measure")) {
            const std::string m = a.At("screenlit:measure").String();
            bool ok = false;
            for (const char* k : kMeasures)
                ok = ok || m == k;
            if (!ok)
                a.At("screenlit:measure").Fail("\"" + m + "\" is not distance, length, area, profile or scale");
            ++s.measures;
        }
        if (a.Has("screenlit:view")) {
            const JsonReader v = a.At("screenlit:view");
            if (v.Has("light"))
                v.At("light").Numbers<3>(-1.0001, 1.0001);
        }
    }
    s.annotations = items.Size();
    return s;
}

std::string ReadAnnotations(const std::string& relightable) {
    const std::string path = AnnotationsPathFor(relightable);
    std::error_code ec;
    if (!std::filesystem::exists(path, ec))
        return "";
    const std::vector<uint8_t> bytes = ReadFileBytes(path, kMaxBytes);
    std::string text(bytes.begin(), bytes.end());
    CheckAnnotations(text, path);
    return text;
}

AnnotationSummary WriteAnnotations(const std::string& relightable, const std::string& text) {
    const AnnotationSummary s = CheckAnnotations(text, "the annotations for " + relightable);
    // A file there that is not a page (hand-edited, another tool's) is someone's work: kept.
    try {
        ReadAnnotations(relightable);
    } catch (const Error& e) {
        throw Error(std::string(e.what()) + "; it is left as it is (move it away to save new annotations)");
    }
    WriteTextFile(AnnotationsPathFor(relightable), text);
    return s;
}

std::string AnnotationsForCanvas(const std::string& text, const std::string& page_id, const std::string& canvas_id) {
    CheckAnnotations(text, page_id);
    const nlohmann::json in = nlohmann::json::parse(text);
    nlohmann::json out = {{"id", page_id}, {"type", "AnnotationPage"}, {"items", nlohmann::json::array()}};
    if (in.contains("items")) {
        size_t n = 0;
        for (const nlohmann::json& a : in["items"]) {
            // The Web Annotation terms only: a IIIF client's JSON-LD context has no screenlit:*
            // (the light and view they were drawn under stay in the site's annotations.json).
            nlohmann::json b = nlohmann::json::object();
            for (auto it = a.begin(); it != a.end(); ++it)
                if (it.key().rfind("screenlit:", 0) != 0 && it.key() != "@context")
                    b[it.key()] = it.value();
            b["id"] = page_id + "/a" + std::to_string(++n);
            // IIIF viewers list "commenting" annotations (Mirador's default filter): each becomes
            // one, with its text (a shape without one says what it is).
            b["motivation"] = "commenting";
            if (!b.contains("body"))
                b["body"] = {{"type", "TextualBody"},
                             {"value", a.value("screenlit:kind", std::string("shape"))},
                             {"format", "text/plain"}};
            nlohmann::json target = {{"type", "SpecificResource"}, {"source", canvas_id},
                                     {"selector", a["target"]["selector"]}};
            b["target"] = target;
            out["items"].push_back(b);
        }
    }
    return out.dump(1);
}

}  // namespace screenlit
