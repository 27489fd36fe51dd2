// SPDX-License-Identifier: MIT
// The photo stack's JPEG path (libjpeg-turbo directly, rows with a fast skip) against
// OpenImageIO's reader of the same files, and its errors.
#include <catch2/catch.hpp>

#include <OpenImageIO/imageio.h>

#include <filesystem>
#include <fstream>
#include <vector>

#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/photo_stack.h"
#include "test_util.h"

using namespace screenlit;

namespace {

// The reference: OIIO's decode of the whole file, through the same sRGB table.
std::vector<float> OiioLinear(const std::string& path, int& w, int& h) {
    auto in = OIIO::ImageInput::open(path);
    REQUIRE(in);
    w = in->spec().width;
    h = in->spec().height;
    std::vector<unsigned char> px(size_t(w) * h * 3);
    REQUIRE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, px.data()));
    std::vector<float> out(px.size());
    for (size_t k = 0; k < px.size(); ++k)
        out[k] = SrgbToLinear(px[k] / 255.0f);
    return out;
}

}  // namespace

TEST_CASE("JPEG photos decode exactly as OpenImageIO decodes them, in any row order", "[photos]") {
    const std::string lion = std::string(SCREENLIT_SHARED_DIR) + "/data/lion-real-rti/jpg/Loewenkopf_klein_0001.jpg";
    int w = 0, h = 0;
    const std::vector<float> ref = OiioLinear(lion, w, h);
    PhotoStack stack({lion, lion}, InputEncoding::Auto);
    REQUIRE(stack.Width() == w);
    REQUIRE(stack.Height() == h);
    CHECK(stack.EncodingName(0) == "sRGB");
    std::vector<float> rows(size_t(w) * h * 3);
    // Whole, then bands out of order (a restart from the top), then single rows skipped to.
    stack.ReadRows(0, 0, h, rows.data());
    CHECK(rows == ref);
    const int y0s[] = {20, 3, 3, 30, 0, h - 1};
    for (int y0 : y0s) {
        const int n = std::min(7, h - y0);
        std::vector<float> band(size_t(w) * n * 3);
        stack.ReadRows(1, y0, n, band.data());
        CHECK(std::equal(band.begin(), band.end(), ref.begin() + ptrdiff_t(y0) * w * 3));
    }
}

TEST_CASE("A truncated or corrupt JPEG photo is an error naming it, never gray rows", "[photos][errors]") {
    test::ScratchDir d;
    const std::string lion = std::string(SCREENLIT_SHARED_DIR) + "/data/lion-real-rti/jpg/Loewenkopf_klein_0001.jpg";
    std::ifstream in(lion, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    // Cut in the header (OIIO's open fails, with a two-line message) and in the pixels (the
    // header reads, the rows do not: libjpeg's "premature end" warning is the error).
    for (double keep : {0.1, 0.8}) {
        {
            std::ofstream f(d / "cut.jpg", std::ios::binary);
            f << bytes.substr(0, size_t(double(bytes.size()) * keep));
        }
        std::string what;
        try {
            PhotoStack stack({d / "cut.jpg"}, InputEncoding::Auto);
            std::vector<float> rows(size_t(stack.Width()) * stack.Height() * 3);
            stack.ReadRows(0, 0, stack.Height(), rows.data());
        } catch (const Error& e) {
            what = e.what();
        }
        INFO(keep << ": " << what);
        CHECK_THAT(what, Catch::StartsWith(d / "cut.jpg"));
        CHECK(what.find('\n') == std::string::npos);
        if (keep > 0.5)
            CHECK_THAT(what, Catch::Contains("Premature end"));
    }
}
