// SPDX-License-Identifier: MIT
#include "jpeg_codec.h"

#include <csetjmp>
#include <cstdio>
#include <algorithm>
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

// Photos are strict: a warning (a premature end, corrupt data libjpeg worked around) is kept
// and reported as the photo's error, never fitted as gray rows.
void OnPhotoMessage(j_common_ptr cinfo, int level) {
    if (level >= 0)
        return;  // trace messages
    auto* e = reinterpret_cast<ErrorMgr*>(cinfo->err);
    if (cinfo->err->num_warnings++ == 0)
        (*cinfo->err->format_message)(cinfo, e->message);
}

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

// ---- photo files, row by row ---------------------------------------------------------------

struct JpegRowReader::State {
    jpeg_decompress_struct cinfo;
    ErrorMgr err;
    std::FILE* file = nullptr;
    bool started = false;
    char message[JMSG_LENGTH_MAX] = {0};
};

namespace {

// The setjmp frames below hold only trivially destructible locals.
bool BeginDecode(JpegRowReader* self, std::FILE* f, jpeg_decompress_struct& cinfo, ErrorMgr& err, int* dims,
                 char* message) {
    (void)self;
    cinfo.err = jpeg_std_error(&err.pub);
    err.pub.error_exit = OnError;
    err.pub.emit_message = OnPhotoMessage;
    err.message[0] = 0;
    if (setjmp(err.jump)) {
        std::snprintf(message, JMSG_LENGTH_MAX, "%s", err.message);
        return false;
    }
    jpeg_create_decompress(&cinfo);
    jpeg_stdio_src(&cinfo, f);
    jpeg_read_header(&cinfo, TRUE);
    dims[0] = int(cinfo.image_width);
    dims[1] = int(cinfo.image_height);
    dims[2] = cinfo.num_components;
    dims[3] = int(cinfo.jpeg_color_space);
    if ((cinfo.num_components == 3 && (cinfo.jpeg_color_space == JCS_YCbCr || cinfo.jpeg_color_space == JCS_RGB)) ||
        (cinfo.num_components == 1 && cinfo.jpeg_color_space == JCS_GRAYSCALE)) {
        cinfo.out_color_space = cinfo.num_components == 1 ? JCS_GRAYSCALE : JCS_RGB;
        jpeg_start_decompress(&cinfo);
        dims[4] = 1;
    } else {
        dims[4] = 0;
    }
    return true;
}

bool DecodeRows(jpeg_decompress_struct& cinfo, ErrorMgr& err, int y0, int rows, uint8_t* dest, size_t stride,
                char* message) {
    if (setjmp(err.jump)) {
        std::snprintf(message, JMSG_LENGTH_MAX, "%s", err.message);
        return false;
    }
    if (JDIMENSION(y0) > cinfo.output_scanline)
        jpeg_skip_scanlines(&cinfo, JDIMENSION(y0) - cinfo.output_scanline);
    while (cinfo.output_scanline < JDIMENSION(y0 + rows)) {
        JSAMPROW row[16];
        const int at = int(cinfo.output_scanline) - y0;
        const int n = std::min(16, y0 + rows - int(cinfo.output_scanline));
        for (int k = 0; k < n; ++k)
            row[k] = dest + size_t(at + k) * stride;
        if (jpeg_read_scanlines(&cinfo, row, JDIMENSION(n)) == 0) {
            std::snprintf(message, JMSG_LENGTH_MAX, "no rows decoded at row %u", cinfo.output_scanline);
            return false;
        }
    }
    if (cinfo.err->num_warnings > 0) {
        std::snprintf(message, JMSG_LENGTH_MAX, "%s", err.message);
        return false;
    }
    return true;
}

}  // namespace

std::unique_ptr<JpegRowReader> JpegRowReader::Open(const std::string& path, int width, int height) {
    std::unique_ptr<JpegRowReader> r(new JpegRowReader);
    r->m_path = path;
    r->m_width = width;
    r->m_height = height;
    r->m = std::make_unique<State>();
    try {
        r->Start();
    } catch (const Error&) {
        return nullptr;  // OIIO reads it (and reports what is wrong with it)
    }
    if (!r->m->started)
        return nullptr;
    return r;
}

void JpegRowReader::Start() {
    if (m->file) {
        jpeg_destroy_decompress(&m->cinfo);
        std::fclose(m->file);
        m->file = nullptr;
        m->started = false;
    }
    m->file = std::fopen(m_path.c_str(), "rb");
    if (!m->file)
        throw Error(m_path + ": cannot open file");
    int dims[5] = {0, 0, 0, 0, 0};
    if (!BeginDecode(this, m->file, m->cinfo, m->err, dims, m->message)) {
        jpeg_destroy_decompress(&m->cinfo);
        std::fclose(m->file);
        m->file = nullptr;
        throw Error(m_path + ": corrupt JPEG: " + m->message);
    }
    if (!dims[4] || dims[0] != m_width || dims[1] != m_height) {
        jpeg_destroy_decompress(&m->cinfo);
        std::fclose(m->file);
        m->file = nullptr;
        if (m_channels)  // it was a JPEG this reader took: it changed on disk
            throw Error(m_path + ": the JPEG changed while it was read");
        return;
    }
    m_channels = dims[2];
    m->started = true;
}

JpegRowReader::~JpegRowReader() {
    if (m && m->file) {
        jpeg_destroy_decompress(&m->cinfo);
        std::fclose(m->file);
    }
}

void JpegRowReader::ReadRows(int y0, int rows, uint8_t* dest) {
    if (y0 < 0 || rows < 1 || y0 + rows > m_height)
        throw Error(m_path + ": rows out of range");
    if (!m->started || JDIMENSION(y0) < m->cinfo.output_scanline)
        Start();  // rows above the last read: decode again from the top
    if (!m->started)
        throw Error(m_path + ": the JPEG changed while it was read");
    if (!DecodeRows(m->cinfo, m->err, y0, rows, dest, size_t(m_width) * size_t(m_channels), m->message)) {
        const std::string what = m->message;
        jpeg_destroy_decompress(&m->cinfo);
        std::fclose(m->file);
        m->file = nullptr;
        m->started = false;
        throw Error(m_path + ": corrupt JPEG: " + what);
    }
}

}  // namespace screenlit
