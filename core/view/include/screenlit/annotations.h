// SPDX-License-Identifier: MIT
// screenlit — a relightable's annotations and measures: a W3C Web Annotation page kept beside
// the file (`screenlit view` reads and writes it, `screenlit publish` copies it into the site and
// its IIIF manifest). Shapes are SVG selectors in image pixels; each annotation keeps the light,
// mode and view it was drawn under. docs/viewer.md has the format.
#pragma once

#include <cstddef>
#include <string>

namespace screenlit {

/// The annotations file of a relightable: "PATH.annotations.json" (a relight folder's too).
std::string AnnotationsPathFor(const std::string& relightable);

/// What a page holds, once checked.
struct AnnotationSummary {
    size_t annotations = 0;  ///< items (measures included)
    size_t measures = 0;     ///< items with a "screenlit:measure"
    double pixel_mm = 0.0;   ///< the page's "screenlit:pixelSizeMm" (a scale drawn on a ruler), 0 = none
};

/// Checks `text` as a screenlit annotation page (docs/viewer.md): an AnnotationPage of at most
/// 10 000 Annotations, each with an id, a motivation, a target with an SvgSelector of at most
/// 10 000 finite points inside ±1e7 px, an optional TextualBody; 8 MiB at most. Throws Error
/// "WHAT: problem" (what = the file or "the request").
AnnotationSummary CheckAnnotations(const std::string& text, const std::string& what);

/// The page beside `relightable`, checked; "" when there is none. Error when it is unreadable
/// or not a page.
std::string ReadAnnotations(const std::string& relightable);

/// Checks `text` and writes it beside `relightable` atomically (a temporary renamed into place).
/// An existing file there that is not a valid page is an Error and is left as it is.
AnnotationSummary WriteAnnotations(const std::string& relightable, const std::string& text);

/// The page as IIIF Presentation 3 wants it on a canvas: the same annotations, each target a
/// SpecificResource of `canvas_id` with the same SvgSelector, ids under `page_id`, motivation
/// "commenting" with a text body (what IIIF viewers list), the screenlit:* members left out.
std::string AnnotationsForCanvas(const std::string& text, const std::string& page_id, const std::string& canvas_id);

}  // namespace screenlit
