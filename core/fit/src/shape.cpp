// SPDX-License-Identifier: MIT
// Shape from the normals (shape.h), what surrounds the integration (normal_integration.cpp): the
// object's mask (from the normals' confidence, or from the albedo and height), levelling, meshes,
// and the height stored as a layer of the relightable.
#include "screenlit/shape.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "raster.h"
#include "screenlit/error.h"
#include "screenlit/image_io.h"
#include "screenlit/rexr.h"
#include "screenlit/staged_output.h"

namespace screenlit {

// ---------------------------------------------------------------------------------------------

std::vector<uint8_t> AutoMask(const NormalField& f, const std::vector<float>& albedo, const std::vector<float>& z,
                              std::string* note) {
    const int W = f.width, H = f.height;
    const size_t n = size_t(W) * H;
    if (albedo.size() != 3 * n || z.size() != n)
        throw Error("internal error: AutoMask sizes");
    // The border's statistics: what the background looks like.
    std::vector<size_t> border;
    for (int x = 0; x < W; ++x) {
        border.push_back(size_t(x));
        border.push_back(size_t(H - 1) * W + x);
    }
    for (int y = 1; y + 1 < H; ++y) {
        border.push_back(size_t(y) * W);
        border.push_back(size_t(y) * W + W - 1);
    }
    float med_a[3], mad_z;
    for (int c = 0; c < 3; ++c) {
        std::vector<float> v;
        for (size_t i : border)
            v.push_back(albedo[c * n + i]);
        med_a[c] = Median(v);
    }
    std::vector<float> bz;
    for (size_t i : border)
        bz.push_back(z[i]);
    const float med_z = Median(bz);
    for (float& v : bz)
        v = std::fabs(v - med_z);
    mad_z = 1.4826f * Median(bz);
    // Object-like: an albedo unlike the border's (by a quarter of its level, at least 0.04), or
    // standing above it by more than 5 robust deviations of the border's height (and a pixel).
    const float la = (med_a[0] + med_a[1] + med_a[2]) / 3.0f;
    const float ta = std::max(0.04f, 0.25f * la), tz = std::max(1.0f, 5.0f * mad_z);
    std::vector<uint8_t> like(n, 0);
    for (size_t i = 0; i < n; ++i) {
        float d = 0.0f;
        for (int c = 0; c < 3; ++c)
            d = std::max(d, std::fabs(albedo[c * n + i] - med_a[c]));
        like[i] = (d > ta || z[i] - med_z > tz) ? 1 : 0;
    }
    // The background: flood fill from the border through pixels that are not object-like; the
    // object is everything else (so holes in it are filled).
    std::vector<uint8_t> mask(n, 1);
    std::vector<size_t> stack;
    for (size_t i : border)
        if (!like[i] && mask[i]) {
            mask[i] = 0;
            stack.push_back(i);
        }
    Flood(stack, W, H, false, [&](size_t j) {
        if (!mask[j] || like[j])
            return false;
        mask[j] = 0;
        return true;
    });
    // Keep the object's components of at least 0.5 % of the image: specks of texture are not objects.
    std::vector<int> comp(n, -1);
    std::vector<size_t> sizes;
    for (size_t s0 = 0; s0 < n; ++s0) {
        if (!mask[s0] || comp[s0] >= 0)
            continue;
        const int id = int(sizes.size());
        stack.assign(1, s0);
        comp[s0] = id;
        sizes.push_back(Flood(stack, W, H, false, [&](size_t j) {
            if (!mask[j] || comp[j] >= 0)
                return false;
            comp[j] = id;
            return true;
        }));
    }
    size_t kept = 0;
    const size_t min_size = std::max<size_t>(16, n / 200);
    for (size_t i = 0; i < n; ++i) {
        mask[i] = mask[i] && sizes[size_t(comp[i])] >= min_size ? 1 : 0;
        kept += mask[i];
    }
    char buf[200];
    if (kept == 0 || kept > n - n / 200) {
        std::snprintf(buf, sizeof buf, "auto mask: no object distinct from the image border (%s); keeping every pixel",
                      kept == 0 ? "nothing differs from it" : "everything differs from it");
        if (note)
            *note = buf;
        return {};
    }
    std::snprintf(buf, sizeof buf, "auto mask: object %.1f %% of the image (albedo unlike the border's or above its height)",
                  100.0 * double(kept) / double(n));
    if (note)
        *note = buf;
    return mask;
}

std::vector<uint8_t> ConfidenceMask(const std::vector<float>& confidence, int W, int H, std::string* note) {
    const size_t n = size_t(W) * H;
    if (confidence.size() != n)
        throw Error("internal error: ConfidenceMask sizes");
    std::vector<uint8_t> mask(n);
    for (size_t i = 0; i < n; ++i)
        mask[i] = confidence[i] >= kMaskConfidence ? 1 : 0;
    // Specks of trusted normals in the background (a bright fibre, a dust grain) are not objects:
    // components under 0.5 % of the image are dropped.
    std::vector<int> comp(n, -1);
    std::vector<size_t> sizes, stack;
    for (size_t s0 = 0; s0 < n; ++s0) {
        if (!mask[s0] || comp[s0] >= 0)
            continue;
        const int id = int(sizes.size());
        stack.assign(1, s0);
        comp[s0] = id;
        sizes.push_back(Flood(stack, W, H, false, [&](size_t j) {
            if (!mask[j] || comp[j] >= 0)
                return false;
            comp[j] = id;
            return true;
        }));
    }
    const size_t min_size = std::max<size_t>(16, n / 200);
    for (size_t i = 0; i < n; ++i)
        mask[i] = mask[i] && sizes[size_t(comp[i])] >= min_size ? 1 : 0;
    // Holes (untrusted normals inside the object: shadowed grooves, dark paint) belong to it: the
    // background is what the border reaches.
    std::vector<uint8_t> outside(n, 0);
    for (int x = 0; x < W; ++x)
        for (size_t i : {size_t(x), size_t(H - 1) * W + x})
            if (!mask[i] && !outside[i]) {
                outside[i] = 1;
                stack.push_back(i);
            }
    for (int y = 0; y < H; ++y)
        for (size_t i : {size_t(y) * W, size_t(y) * W + W - 1})
            if (!mask[i] && !outside[i]) {
                outside[i] = 1;
                stack.push_back(i);
            }
    Flood(stack, W, H, false, [&](size_t j) {
        if (mask[j] || outside[j])
            return false;
        outside[j] = 1;
        return true;
    });
    // Grown by two pixels: the grazing rim of a ball, where few lights reach, is the object's.
    for (int pass = 0; pass < 2; ++pass) {
        std::vector<uint8_t> grown(outside);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                const size_t i = size_t(y) * W + x;
                if (!outside[i])
                    continue;
                const bool next = (x > 0 && !outside[i - 1]) || (x + 1 < W && !outside[i + 1]) ||
                                  (y > 0 && !outside[i - W]) || (y + 1 < H && !outside[i + W]);
                if (next)
                    grown[i] = 0;
            }
        outside.swap(grown);
    }
    size_t kept = 0;
    for (size_t i = 0; i < n; ++i)
        kept += mask[i] = outside[i] ? 0 : 1;
    char buf[200];
    if (kept == 0 || kept > n - n / 200) {
        std::snprintf(buf, sizeof buf, "auto mask: %s; keeping every pixel",
                      kept == 0 ? "no normal is trusted (confidence below 0.1 everywhere)"
                                : "the normals are trusted everywhere: no object distinct from a background");
        if (note)
            *note = buf;
        return {};
    }
    std::snprintf(buf, sizeof buf, "auto mask: object %.1f %% of the image (the normals trusted there: confidence >= %.1f)",
                  100.0 * double(kept) / double(n), double(kMaskConfidence));
    if (note)
        *note = buf;
    return mask;
}

void SubtractPlane(std::vector<float>& z, int W, int H, const std::vector<uint8_t>& where) {
    // Least squares z ≈ a + b·u + c·v over the selected pixels, u and v centred and scaled.
    double M[3][3] = {}, r[3] = {};
    const double cx = 0.5 * (W - 1), cy = 0.5 * (H - 1), s = 1.0 / std::max(W, H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = size_t(y) * W + x;
            if (!where.empty() && !where[i])
                continue;
            const double v[3] = {1.0, (x - cx) * s, (y - cy) * s};
            for (int a = 0; a < 3; ++a) {
                r[a] += v[a] * z[i];
                for (int b = 0; b < 3; ++b)
                    M[a][b] += v[a] * v[b];
            }
        }
    // Cramer's rule on the 3×3 system.
    auto det3 = [](double m[3][3]) {
        return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
               m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    };
    const double d = det3(M);
    if (!(std::fabs(d) > 1e-12))
        throw Error("cannot level the height map: too few pixels to fit a plane to");
    double coef[3];
    for (int k = 0; k < 3; ++k) {
        double T[3][3];
        for (int a = 0; a < 3; ++a)
            for (int b = 0; b < 3; ++b)
                T[a][b] = b == k ? r[a] : M[a][b];
        coef[k] = det3(T) / d;
    }
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            z[size_t(y) * W + x] -= float(coef[0] + coef[1] * (x - cx) * s + coef[2] * (y - cy) * s);
}

// ---------------------------------------------------------------------------------------------

size_t WriteHeightMesh(const std::string& path, const std::vector<float>& z, int W, int H, double unit_per_px,
                       const std::vector<float>& albedo, const std::vector<uint8_t>& mask, size_t max_triangles,
                       bool force) {
    const size_t n = size_t(W) * H;
    if (z.size() != n || albedo.size() != 3 * n || (!mask.empty() && mask.size() != n))
        throw Error("internal error: WriteHeightMesh sizes");
    const std::string ext = path.size() > 4 ? path.substr(path.size() - 4) : "";
    const bool ply = ext == ".ply" || ext == ".PLY", obj = ext == ".obj" || ext == ".OBJ";
    if (!ply && !obj)
        throw Error(path + ": a mesh is written as .ply or .obj");
    if (max_triangles < 2)
        throw Error("--max-triangles must be at least 2");
    int step = 1;
    auto tris = [&](int s) { return 2.0 * double((W - 1 + s - 1) / s) * double((H - 1 + s - 1) / s); };
    while (tris(step) > double(max_triangles))
        ++step;
    // The sub-grid: columns 0, s, 2s, … and the last column; rows the same.
    std::vector<int> xs, ys;
    for (int x = 0; x < W - 1; x += step) xs.push_back(x);
    xs.push_back(W - 1);
    for (int y = 0; y < H - 1; y += step) ys.push_back(y);
    ys.push_back(H - 1);
    const int gw = int(xs.size()), gh = int(ys.size());
    auto inside = [&](int gx, int gy) { return mask.empty() || mask[size_t(ys[size_t(gy)]) * W + xs[size_t(gx)]]; };
    std::vector<int> index(size_t(gw) * gh, -1);
    std::vector<int> faces;
    for (int gy = 0; gy + 1 < gh; ++gy)
        for (int gx = 0; gx + 1 < gw; ++gx) {
            const int a = gy * gw + gx, b = a + 1, c = a + gw, d = c + 1;
            const bool ia = inside(gx, gy), ib = inside(gx + 1, gy), ic = inside(gx, gy + 1), id = inside(gx + 1, gy + 1);
            // Counter-clockwise seen from +z (rows run down the image, y up in space).
            if (ia && ic && ib) faces.insert(faces.end(), {a, c, b});
            if (ib && ic && id) faces.insert(faces.end(), {b, c, d});
        }
    if (faces.empty())
        throw Error(path + ": no triangle left inside the mask");
    int nv = 0;
    for (int& v : faces) {
        if (index[size_t(v)] < 0)
            index[size_t(v)] = nv++;
        v = index[size_t(v)];
    }
    struct Vertex {
        float x, y, z, u, v;
        uint8_t rgb[3];
    };
    std::vector<Vertex> verts(static_cast<size_t>(nv));
    for (int gy = 0; gy < gh; ++gy)
        for (int gx = 0; gx < gw; ++gx) {
            const int k = index[size_t(gy) * gw + gx];
            if (k < 0)
                continue;
            const int x = xs[size_t(gx)], y = ys[size_t(gy)];
            const size_t i = size_t(y) * W + x;
            Vertex& v = verts[size_t(k)];
            v.x = float((x - 0.5 * (W - 1)) * unit_per_px);
            v.y = float((0.5 * (H - 1) - y) * unit_per_px);
            v.z = float(z[i] * unit_per_px);
            v.u = float((x + 0.5) / W);
            v.v = float(1.0 - (y + 0.5) / H);
            for (int c = 0; c < 3; ++c)
                v.rgb[c] = uint8_t(std::lround(255.0f * LinearToSrgb(std::max(0.0f, albedo[c * n + i]))));
        }
    const size_t nf = faces.size() / 3;
    if (ply) {
        StagedFile out(path, force);
        std::ofstream o(out.Path(), std::ios::binary);
        o << "ply\nformat binary_little_endian 1.0\ncomment screenlit shape: height from the normals\n"
          << "element vertex " << nv << "\nproperty float x\nproperty float y\nproperty float z\n"
          << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
          << "element face " << nf << "\nproperty list uchar int vertex_indices\nend_header\n";
        for (const Vertex& v : verts) {
            const float p[3] = {v.x, v.y, v.z};
            o.write(reinterpret_cast<const char*>(p), sizeof p);
            o.write(reinterpret_cast<const char*>(v.rgb), 3);
        }
        for (size_t t = 0; t < nf; ++t) {
            const uint8_t three = 3;
            o.write(reinterpret_cast<const char*>(&three), 1);
            o.write(reinterpret_cast<const char*>(&faces[t * 3]), 3 * sizeof(int));
        }
        o.close();
        if (!o)
            throw Error(path + ": cannot write the mesh" + WriteFailureReason(out.Path()));
        out.Commit();
        return nf;
    }
    // OBJ + MTL + the albedo as a PNG texture (at most 4096 px wide: block averages).
    const std::string stem = path.substr(0, path.size() - 4);
    const std::string base = stem.substr(stem.find_last_of('/') == std::string::npos ? 0 : stem.find_last_of('/') + 1);
    const int f = std::max(1, (std::max(W, H) + 4095) / 4096);
    const int tw = W / f, th = H / f;
    std::vector<uint8_t> tex(size_t(tw) * th * 3);
    for (int y = 0; y < th; ++y)
        for (int x = 0; x < tw; ++x)
            for (int c = 0; c < 3; ++c) {
                float s = 0.0f;
                for (int dy = 0; dy < f; ++dy)
                    for (int dx = 0; dx < f; ++dx)
                        s += albedo[c * n + size_t(y * f + dy) * W + x * f + dx];
                tex[(size_t(y) * tw + x) * 3 + c] = uint8_t(std::lround(255.0f * LinearToSrgb(std::max(0.0f, s / float(f * f)))));
            }
    if (!force)
        for (const std::string& p : {path, stem + ".mtl", stem + "_albedo.png"})
            if (FILE* fp = std::fopen(p.c_str(), "rb")) {
                std::fclose(fp);
                throw Error(p + ": exists (use --force to replace it)");
            }
    WriteImageU8(stem + "_albedo.png", tw, th, 3, tex);
    WriteTextFile(stem + ".mtl", "# screenlit shape\nnewmtl albedo\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nillum 1\nmap_Kd " +
                                     base + "_albedo.png\n");
    StagedFile out(path, true);
    {
        std::FILE* o = std::fopen(out.Path().c_str(), "w");
        if (!o)
            throw Error(path + ": cannot write the mesh");
        std::fprintf(o, "# screenlit shape: height from the normals\nmtllib %s.mtl\nusemtl albedo\n", base.c_str());
        for (const Vertex& v : verts)
            std::fprintf(o, "v %.6g %.6g %.6g\n", v.x, v.y, v.z);
        for (const Vertex& v : verts)
            std::fprintf(o, "vt %.6f %.6f\n", v.u, v.v);
        for (size_t t = 0; t < nf; ++t)
            std::fprintf(o, "f %d/%d %d/%d %d/%d\n", faces[t * 3] + 1, faces[t * 3] + 1, faces[t * 3 + 1] + 1,
                         faces[t * 3 + 1] + 1, faces[t * 3 + 2] + 1, faces[t * 3 + 2] + 1);
        const bool bad = std::ferror(o) != 0;
        if (std::fclose(o) != 0 || bad)
            throw Error(path + ": cannot write the mesh" + WriteFailureReason(out.Path()));
    }
    out.Commit();
    return nf;
}

// ---------------------------------------------------------------------------------------------

void StoreHeight(const std::string& in, const std::string& out, const std::vector<float>& height,
                 const std::string& units, bool force) {
    if (!IsExrFile(in))
        throw Error(in + ": --store adds a layer to a .rexr (convert an .rti or .ptm to .rexr first)");
    if (units != "mm" && units != "px")
        throw Error("internal error: height units '" + units + "'");
    CopyRexr(
        in, out,
        [&](RexrHeader& h) {
            if (height.size() != size_t(h.width) * h.height)
                throw Error(in + ": internal error: the height map is not the file's size");
            h.has_height = true;
            h.height_units = units;
        },
        [&](RexrBand& band) {
            const size_t off = size_t(band.y0) * band.width;
            band.height.assign(height.begin() + std::ptrdiff_t(off), height.begin() + std::ptrdiff_t(off + band.Pixels()));
        },
        force);
}

}  // namespace screenlit
