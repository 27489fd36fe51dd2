// SPDX-License-Identifier: MIT
#include "jpeg_codec.h"

#include <csetjmp>
#include <cstdio>
#include <cstdlib>

#include <jpeglib.h>

#include "screenlit/error.h"

namespace screenlit {

namespace {

// libjpeg's default error handler calls exit(): ours jumps back with the message.
struct ErrorMgr {
    jpeg_error_mgr pub;
    std::jmp_buf jump;
    char message[JMSG_LENGTH_MAX];
};

void OnError(j_common_ptr cinfo) {
    auto* e = reinterpret_cast<ErrorMgr*>(cinfo->err);
    (*cinfo->err->format_message)(cinfo, e->message);
    std::longjmp(e->jump, 1);
}

void OnMessage(j_common_ptr, int) {}  // warnings (e.g. "premature end") stay quiet

// The setjmp frame holds only trivially destructible locals; C++ objects live outside.
bool DecodeInto(const uint8_t* data, size_t size, int width, int height, int channels, std::vector<uint8_t>& out,
                char* message) {
    jpeg_decompress_struct cinfo;
    ErrorMgr err;
    cinfo.err = jpeg_std_error(&err.pub);
    err.pub.error_exit = OnError;
    err.pub.emit_message = OnMessage;
    err.message[0] = 0;
    if (setjmp(err.jump)) {
        jpeg_destroy_decompress(&cinfo);
        std::snprintf(message, JMSG_LENGTH_MAX, "%s", err.message);
        return false;
    }
    jpeg_create_decompress(&cinfo);
    jpeg_mem_src(&cinfo, data, static_cast<unsigned long>(size));
    jpeg_read_header(&cinfo, TRUE);
    if (int(cinfo.image_width) != width || int(cinfo.image_height) != height || cinfo.num_components != channels) {
        std::snprintf(message, JMSG_LENGTH_MAX, "JPEG is %ux%u with %d components, expected %dx%d with %d",
                      cinfo.image_width, cinfo.image_height, cinfo.num_components, width, height, channels);
        jpeg_destroy_decompress(&cinfo);
        return false;
    }
    cinfo.out_color_space = channels == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_start_decompress(&cinfo);
    if (int(cinfo.output_components) != channels) {
        std::snprintf(message, JMSG_LENGTH_MAX, "JPEG decodes to %d components, expected %d", cinfo.output_components,
                      channels);
        jpeg_destroy_decompress(&cinfo);
        return false;
    }
    while (cinfo.output_scanline < cinfo.output_height) {
        JSAMPROW row = out.data() + size_t(cinfo.output_scanline) * size_t(width) * size_t(channels);
        jpeg_read_scanlines(&cinfo, &row, 1);
    }
    jpeg_finish_decompress(&cinfo);
    jpeg_destroy_decompress(&cinfo);
    return true;
}

}  // namespace

std::vector<uint8_t> DecodeJpeg(const uint8_t* data, size_t size, int width, int height, int channels,
                                const std::string& what) {
    if (size < 4 || data[0] != 0xFF || data[1] != 0xD8)
        throw Error(what + ": not a JPEG stream");
    // The caller has checked width × height against its file; allocate only after the
    // stream's own header agrees (DecodeInto checks before writing a row).
    std::vector<uint8_t> out(size_t(width) * size_t(height) * size_t(channels));
    char message[JMSG_LENGTH_MAX];
    if (!DecodeInto(data, size, width, height, channels, out, message))
        throw Error(what + ": corrupt JPEG: " + message);
    return out;
}

namespace {

bool EncodeInto(const uint8_t* pixels, int width, int height, int channels, int quality, unsigned char** buf,
                unsigned long* len, char* message) {
    jpeg_compress_struct cinfo;
    ErrorMgr err;
    cinfo.err = jpeg_std_error(&err.pub);
    err.pub.error_exit = OnError;
    err.pub.emit_message = OnMessage;
    if (setjmp(err.jump)) {
        jpeg_destroy_compress(&cinfo);
        std::snprintf(message, JMSG_LENGTH_MAX, "%s", err.message);
        return false;
    }
    jpeg_create_compress(&cinfo);
    jpeg_mem_dest(&cinfo, buf, len);
    cinfo.image_width = JDIMENSION(width);
    cinfo.image_height = JDIMENSION(height);
    cinfo.input_components = channels;
    cinfo.in_color_space = channels == 1 ? JCS_GRAYSCALE : JCS_RGB;
    jpeg_set_defaults(&cinfo);
    jpeg_set_quality(&cinfo, quality, TRUE);
    if (channels == 3 && quality >= 90)  // coefficient planes: no chroma subsampling
        for (int c = 0; c < 3; ++c)
            cinfo.comp_info[c].h_samp_factor = cinfo.comp_info[c].v_samp_factor = 1;
    jpeg_start_compress(&cinfo, TRUE);
    while (cinfo.next_scanline < cinfo.image_height) {
        JSAMPROW row = const_cast<JSAMPROW>(pixels + size_t(cinfo.next_scanline) * size_t(width) * size_t(channels));
        jpeg_write_scanlines(&cinfo, &row, 1);
    }
    jpeg_finish_compress(&cinfo);
    jpeg_destroy_compress(&cinfo);
    return true;
}

}  // namespace

std::vector<uint8_t> EncodeJpeg(const uint8_t* pixels, int width, int height, int channels, int quality) {
    unsigned char* buf = nullptr;
    unsigned long len = 0;
    char message[JMSG_LENGTH_MAX];
    const bool ok = EncodeInto(pixels, width, height, channels, quality, &buf, &len, message);
    std::vector<uint8_t> out;
    if (ok)
        out.assign(buf, buf + len);
    std::free(buf);
    if (!ok)
        throw Error(std::string("JPEG encoding failed: ") + message);
    return out;
}

}  // namespace screenlit
