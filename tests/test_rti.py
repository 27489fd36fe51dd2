#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""The RTI ecosystem's files (.rti, .ptm, relight web) end to end. This script writes them
itself from the layouts RTIViewer's and relight's readers use (docs/format.md; independently of screenlit's writers:
CRLF headers, comment lines, legacy term counts, bottom-up PTM rows, JPEG planes with a
reference plane, overflow records and a permuted order), renders them with RTIViewer's
formulas in numpy, and compares with what the OIIO plugin (and `screenlit relight`)
returns. Run by ctest with Debian's Python:
    test_rti.py SCREENLIT_EXE PLUGIN_DIR CONFIG CASE      (CASE: viewer, relight, roundtrip, errors)
"""
import json
import os
import re
import shutil
import struct
import sys
import tempfile
import time

import numpy as np
import OpenImageIO as oiio

import checks
from checks import check, run, srgb_encode

SL, PLUGIN_DIR, CONFIG, CASE = sys.argv[1:5]
ENV = dict(os.environ, OIIO_LIBRARY_PATH=PLUGIN_DIR, SCREENLIT_NO_PROGRESS="1")
ENV.pop("SCREENLIT_LIGHT", None)
oiio.attribute("plugin_searchpath", PLUGIN_DIR)
checks.ENV = ENV
rng = np.random.default_rng(7)
W, H = 40, 24  # W % 8 == 0, as RTIViewer wants for JPEG PTMs


def plugin_read(path, light, mode="relit"):
    cfg = oiio.ImageSpec()
    cfg.attribute("screenlit:light", oiio.TypeDesc("float[3]"), tuple(float(v) for v in light))
    cfg.attribute("screenlit:mode", mode)
    inp = oiio.ImageInput.open(path, cfg)
    if inp is None:
        raise SystemExit("cannot open %s: %s" % (path, oiio.geterror()))
    spec = inp.spec()
    px = inp.read_image(0, 0, 0, 3, "float")
    inp.close()
    return spec, px


def read_float(path):
    inp = oiio.ImageInput.open(path)
    px = inp.read_image(oiio.FLOAT)
    inp.close()
    return px.astype(np.float64)


# ---- RTIViewer's formulas (getHSH's Cartesian form, universalrti.cpp, ptm.cpp) --------------------

def hsh(l, terms):
    lx, ly, lz = np.asarray(l, float) / np.linalg.norm(l)
    q = lz / (1 + lz)
    sz = np.sqrt(q)
    pi = np.pi
    h = [1 / np.sqrt(2 * pi), np.sqrt(6 / pi) * lx * sz, np.sqrt(3 / (2 * pi)) * (2 * lz - 1),
         np.sqrt(6 / pi) * ly * sz]
    if terms > 4:
        h += [-np.sqrt(30 / pi) * (lx * lx - ly * ly) * q, np.sqrt(30 / pi) * lx * (2 * lz - 1) * sz,
              np.sqrt(5 / (2 * pi)) * (6 * lz * lz - 6 * lz + 1), np.sqrt(30 / pi) * ly * (2 * lz - 1) * sz,
              -2 * np.sqrt(30 / pi) * lx * ly * q]
    if terms > 9:
        h += [2 * np.sqrt(35 / pi) * (lx ** 3 - 3 * lx * ly * ly) * q ** 1.5,
              -np.sqrt(210 / pi) * (lx * lx - ly * ly) * (2 * lz - 1) * q,
              2 * np.sqrt(21 / pi) * lx * sz * (5 * lz * lz - 5 * lz + 1),
              np.sqrt(7 / (2 * pi)) * (20 * lz ** 3 - 30 * lz * lz + 12 * lz - 1),
              2 * np.sqrt(21 / pi) * ly * sz * (5 * lz * lz - 5 * lz + 1),
              -2 * np.sqrt(210 / pi) * lx * ly * (2 * lz - 1) * q,
              2 * np.sqrt(35 / pi) * (3 * lx * lx * ly - ly ** 3) * q ** 1.5]
    return np.array(h)


def ptm_weights(l):
    lx, ly, _ = np.asarray(l, float) / np.linalg.norm(l)
    return np.array([lx * lx, ly * ly, lx * ly, lx, ly, 1.0])


def smooth_bytes(shape):
    """Coefficient bytes with structure (gradients + noise), like real planes."""
    y, x = np.mgrid[0:shape[0], 0:shape[1]]
    base = 128 + 60 * np.sin(x / 7.0 + rng.uniform(0, 6)) * np.cos(y / 5.0 + rng.uniform(0, 6))
    extra = [1] * (len(shape) - 2)
    base = base.reshape(shape[:2] + tuple(extra))
    return np.clip(base + rng.normal(0, 25, shape), 0, 255).astype(np.uint8)


def write_jpeg(path, img, quality=95):
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], 1 if img.ndim == 2 else img.shape[2], "uint8")
    spec.attribute("Compression", "jpeg:%d" % quality)
    out = oiio.ImageOutput.create(path)
    assert out.open(path, spec)
    assert out.write_image(img)
    out.close()
    with open(path, "rb") as f:
        data = f.read()
    back = oiio.ImageBuf(path).get_pixels(oiio.UINT8)
    return data, back.reshape(img.shape)


# ---- writers from the notes ----------------------------------------------------------------

def write_rti(path, terms, crlf=False, legacy=False, comments=()):
    """Returns the decoded coefficients [H, W, 3, T] (RTIViewer: byte/255·scale + bias)."""
    data = smooth_bytes((H, W, 3, terms))
    # The DC term carries the brightness (0.08-0.88 after H0 = 0.399), the others ±0.3.
    scale = rng.uniform(0.4, 0.6, terms).astype(np.float32)
    bias = (-scale / 2).astype(np.float32)
    scale[0], bias[0] = 2.0, 0.2
    nl = "\r\n" if crlf else "\n"
    t_field = {4: 1, 9: 2}.get(terms, terms) if legacy else terms
    head = "#HSH1.2" + nl + "".join("#" + c + nl for c in comments) + "3" + nl + "%d %d 3%s%d 2 1%s" % (
        W, H, nl, t_field, nl)
    with open(path, "wb") as f:
        f.write(head.encode())
        f.write(scale.astype("<f4").tobytes())
        f.write(bias.astype("<f4").tobytes())
        f.write(data.tobytes())  # rows top-down; per pixel T bytes of R, then G, then B
    return data.astype(np.float64) / 255 * scale + bias


def unclipped(img):
    """Share of values strictly inside (0, 1): a comparison of clipped images proves little."""
    return float(((img > 0.01) & (img < 0.99)).mean())


def render_rti(coeff, l):
    v = 255 * np.einsum("hwct,t->hwc", coeff, hsh(l, coeff.shape[3]))
    return np.clip(v, 0, 255) / 255


def ptm_header(fmt, scale, bias, version="PTM_1.2"):
    return ("%s\n%s\n%d\n%d\n%s \n%s\n" % (version, fmt, W, H, " ".join("%.6g" % s for s in scale),
                                          " ".join(str(b) for b in bias))).encode()


def write_ptm(path, fmt, version="PTM_1.2"):
    """Returns (lum or per-channel coefficients in 0..255 units, top-down; rgb or None)."""
    # a0..a4 (the light-dependent terms) around zero, a5 (the constant) 0..255.
    scale = np.array([rng.uniform(0.2, 0.6) for _ in range(5)] + [1.0])
    bias = np.array([int(rng.integers(100, 156)) for _ in range(5)] + [0])
    lrgb = "LRGB" in fmt
    jpeg = "JPEG" in fmt
    a_bytes = smooth_bytes((H, W, 6)) if lrgb else smooth_bytes((3, H, W, 6))
    rgb = smooth_bytes((H, W, 3)) if lrgb else None
    with open(path, "wb") as f:
        f.write(ptm_header(fmt, scale, bias, version))
        if not jpeg:
            if lrgb and version == "PTM_1.1":
                f.write(np.concatenate([a_bytes, rgb], axis=2)[::-1].tobytes())
            elif lrgb:
                f.write(a_bytes[::-1].tobytes() + rgb[::-1].tobytes())
            else:
                f.write(a_bytes[:, ::-1].tobytes())
        else:
            # Planes (LRGB: a0..a5, R, G, B; RGB: R a0..a5, G a0..a5, B a0..a5), each a
            # grayscale JPEG of the bottom-up rows, stored in plane order; order[p] is the step
            # at which plane p is decoded (../shared/reference/ptm-jpeg.md). A chain with plane
            # inversion: plane 1 from plane 0 (transform 0), plane 5 from plane 1 (transform 1),
            # plane 6 from plane 7, decoded after it; a few pixels of plane 2 are overflow
            # records. Predictions are in bytes, mod 256.
            planes = [a_bytes[:, :, i] for i in range(6)] + [rgb[:, :, c] for c in range(3)] if lrgb else \
                [a_bytes[c, :, :, i] for c in range(3) for i in range(6)]
            n = len(planes)
            steps = [0, 1, 7, 5, 6] + [p for p in range(n) if p not in (0, 1, 7, 5, 6)]  # steps[s] = plane
            order = [steps.index(p) for p in range(n)]
            ref, transform = [-1] * n, [0] * n
            ref[1] = 0
            ref[5], transform[5] = 1, 1
            ref[6] = 7
            streams, final = [None] * n, [None] * n
            for p in steps:  # decoding order: every reference is final before it is used
                tmpj = path + ".plane%d.jpg" % p  # a new name each: OIIO caches images by name
                target = planes[p][::-1].astype(int)
                pred = 0
                if ref[p] >= 0:
                    r = final[ref[p]].astype(int)
                    pred = (r if transform[p] == 0 else 255 - r) - 128
                data, dec = write_jpeg(tmpj, ((target - pred) % 256).astype(np.uint8))
                dec = ((dec.astype(int) + pred) % 256).astype(np.uint8)
                over = b""
                if p == 2:
                    dec = dec.copy()
                    for idx, val in ((0, 255), (W * H - 1, 0), (W * 5 + 7, 17)):
                        over += struct.pack(">IB", idx, val)
                        dec.reshape(-1)[idx] = val
                streams[p] = (data, over)
                final[p] = dec
            ints = lambda v: " ".join(str(x) for x in v) + "\n"
            f.write(b"90\n" + ints(transform).encode() + (ints([0] * n) * 2).encode() + ints(order).encode() +
                    ints(ref).encode() + ints([len(s[0]) for s in streams]).encode() +
                    ints([len(s[1]) // 5 for s in streams]).encode())
            for p in range(n):
                f.write(streams[p][0] + streams[p][1])
            dec_top = [d[::-1] for d in final]
            if lrgb:
                a_bytes = np.stack(dec_top[:6], axis=2)
                rgb = np.stack(dec_top[6:], axis=2)
            else:
                a_bytes = np.stack([np.stack(dec_top[c * 6:c * 6 + 6], axis=2) for c in range(3)])
    a = (a_bytes.astype(np.float64) - bias) * scale
    return a, (rgb.astype(np.float64) if lrgb else None)


def render_ptm(a, rgb, l):
    w = ptm_weights(l)
    if rgb is None:
        return np.clip(np.stack([a[c] @ w for c in range(3)], axis=2), 0, 255) / 255
    L = a @ w
    return np.clip(rgb * L[:, :, None] / 255, 0, 255) / 255


def write_web(folder, kind):
    os.makedirs(folder)
    if kind == "hsh":
        nplanes, files = 27, 9
    elif kind == "ptm":
        nplanes, files = 18, 6
    else:
        nplanes, files = 9, 3
    # relight: value = 255·(texel/255 − bias)·scale. The constant term's planes carry the
    # brightness, the others vary around zero; lptm's chroma is plain 0..255.
    scale = rng.uniform(0.2, 0.4, nplanes)
    bias = np.full(nplanes, 0.5)
    const = [0, 1, 2] if kind != "lptm" else [0, 1, 2, 3]
    scale[const], bias[const] = (2.5 if kind == "hsh" else 1.0), 0.0
    tex = []
    for j in range(files):
        _, dec = write_jpeg(os.path.join(folder, "plane_%d.jpg" % j), smooth_bytes((H, W, 3)))
        tex.append(dec.astype(np.float64))
    info = {"width": W, "height": H, "format": "jpg", "type": "hsh" if kind == "hsh" else "ptm",
            "colorspace": "lrgb" if kind == "lptm" else "rgb", "nplanes": nplanes, "quality": 95,
            "lights": [0, 0, 1], "materials": [{"scale": list(scale), "bias": list(bias)}]}
    with open(os.path.join(folder, "info.json"), "w") as f:
        json.dump(info, f)
    deq = [255 * (tex[p // 3][:, :, p % 3] / 255 - bias[p]) * scale[p] for p in range(nplanes)]  # 0..255 units
    return deq


def render_web(kind, deq, l):
    lx, ly, _ = np.asarray(l, float) / np.linalg.norm(l)
    if kind == "hsh":
        w = hsh(l, 9)
        out = np.stack([sum(w[j] * deq[3 * j + c] for j in range(9)) for c in range(3)], axis=2)
    elif kind == "ptm":
        w = [1, lx, ly, lx * lx, lx * ly, ly * ly]  # relight's order
        out = np.stack([sum(w[j] * deq[3 * j + c] for j in range(6)) for c in range(3)], axis=2)
    else:
        w = [1, lx, ly, lx * lx, lx * ly, ly * ly]
        L = sum(w[j] * deq[3 + j] for j in range(6))
        out = np.stack([deq[c] * L / 255 for c in range(3)], axis=2)
    return np.clip(out, 0, 255) / 255


LIGHTS = [(0, 0, 1), (0.5, 0, 0.866), (0.3, -0.4, 0.866), (-0.6, 0.5, 0.62), (0.1, 0.8, 0.59)]


# ---- relight's PCA bases and YCC (rti.cpp Rti::load/render/lightWeights*, rtibuilder.cpp save) ----

def fib_lights(n, max_deg):
    out = []
    zmin = np.cos(np.radians(max_deg))
    for i in range(n):
        z = 1 - (1 - zmin) * (i + 0.5) / n
        r, phi = np.sqrt(1 - z * z), i * np.pi * (3 - np.sqrt(5))
        out.append([round(r * np.cos(phi), 3), round(r * np.sin(phi), 3), round(z, 3)])  # 3 decimals, as relight
    return np.array(out)


def from_octa(x, y, res):  # rtibuilder.cpp fromOcta
    ox, oy = 2.0 * x / (res - 1) - 1, 2.0 * y / (res - 1) - 1
    X, Y = (ox - oy) / 2, (ox + oy) / 2
    n = np.array([X, Y, max(0.0, 1 - abs(X) - abs(Y))])
    return n / np.linalg.norm(n)


def ycc_to_rgb(c):  # relight Color3::toRgb (YCoCg by lifting)
    tmp = c[0] - c[2] / 2
    g = c[2] + tmp
    b = tmp - c[1] / 2
    return [b + c[1], g, b]


def write_planes(folder, files, deepzoom, tile=16, overlap=1):
    """plane_j.jpg, or a Deep Zoom pyramid's full level (what the reader assembles); the bytes decoded."""
    tex = []
    for j in range(files):
        img = smooth_bytes((H, W, 3))
        if not deepzoom:
            tex.append(write_jpeg(os.path.join(folder, "plane_%d.jpg" % j), img)[1].astype(np.float64))
            continue
        level = int(np.ceil(np.log2(max(W, H))))
        d = os.path.join(folder, "plane_%d_files" % j, str(level))
        os.makedirs(d)
        got = np.zeros((H, W, 3))
        for ty in range(0, (H + tile - 1) // tile):
            for tx in range(0, (W + tile - 1) // tile):
                x0, y0 = tx * tile - (overlap if tx else 0), ty * tile - (overlap if ty else 0)
                x1, y1 = min(W, (tx + 1) * tile + overlap), min(H, (ty + 1) * tile + overlap)
                _, dec = write_jpeg(os.path.join(d, "%d_%d.jpg" % (tx, ty)), np.ascontiguousarray(img[y0:y1, x0:x1]))
                cx, cy = tx * tile - x0, ty * tile - y0
                got[ty * tile:(ty + 1) * tile, tx * tile:(tx + 1) * tile] = dec[cy:cy + tile, cx:cx + tile]
        with open(os.path.join(folder, "plane_%d.dzi" % j), "w") as f:
            f.write('<?xml version="1.0" encoding="UTF-8"?>\n<Image xmlns="http://schemas.microsoft.com/deepzoom/2008" '
                    'Format="jpg" Overlap="%d" TileSize="%d"><Size Height="%d" Width="%d"/></Image>\n' % (overlap, tile, H, W))
        tex.append(got)
    return tex


def write_relight_folder(folder, kind, cs, deepzoom=False, bin_basis=False, profile=None):
    """A relight folder of `kind` (rbf, bilinear, hsh, ptm) in colorspace `cs` as relight-cli saves it."""
    os.makedirs(folder)
    info = {"width": W, "height": H, "format": "jpg", "type": kind, "colorspace": cs, "quality": 95}
    if profile:
        info["colorprofile"] = profile
    pca = kind in ("rbf", "bilinear")
    if cs == "mycc":
        ycc = [4, 1, 1]
        nplanes = sum(ycc)
        info["yccplanes"] = ycc
    else:
        nplanes = {"rbf": 6, "bilinear": 6, "hsh": 27, "ptm": 18}[kind]
        info["nplanes"] = nplanes
    files = (nplanes - 1) // 3 + 1
    tex = write_planes(folder, files, deepzoom)
    # relight's finalizeMaterial: scale = (max − min)/255, bias = −min/(max − min); dequantize
    # = 255·(q/255 − bias)·scale, in 0..255 units.
    lo, hi = (np.full(nplanes, -45.0), np.full(nplanes, 45.0)) if pca else (np.full(nplanes, -60.0), np.full(nplanes, 60.0))
    if not pca:
        lo[[0, 1, 2]], hi[[0, 1, 2]] = 0.0, (640.0 if kind == "hsh" else 255.0)
        if cs == "ycc":
            lo[[1, 2]], hi[[1, 2]] = 40.0, 215.0  # Cb, Cr around 127.5
    scale, bias = (hi - lo) / 255, -lo / (hi - lo)
    deq = [255 * (tex[p // 3][:, :, p % 3] / 255 - bias[p]) * scale[p] for p in range(nplanes)]
    mat = {"scale": list(scale), "bias": list(bias)}
    table = None
    if pca:
        if kind == "rbf":
            lights = fib_lights(27, 72)
            info["sigma"] = 0.2
            samples = [l / np.linalg.norm(l) for l in lights]
        else:
            info["resolution"] = res = 8
            samples = [from_octa(x, y, res) for y in range(res) for x in range(res)]
            lights = fib_lights(20, 60)
        info["lights"] = [float(v) for v in lights.ravel()]
        # Smooth light responses (as real ones are): the mean and components over the samples.
        mean = np.array([[255 * (0.22 + 0.3 * d[2] + 0.08 * k * d[0]) for k in range(3)] for d in samples])
        eig = np.array([[[np.cos(1.3 * p + k) * d[0] + np.sin(0.7 * p - k) * d[1] + 0.5 * (d[2] - 0.7) * (p % 2)
                          for k in range(3)] for d in samples] for p in range(nplanes)])
        rng_ = 127 / np.abs(eig).reshape(nplanes, -1).max(axis=1)  # relight: range = 127/max|e|
        mat["range"] = list(rng_)
        raw = [np.trunc(mean).astype(int).ravel()] + [np.trunc(127 + rng_[p] * eig[p]).astype(int).ravel()
                                                      for p in range(nplanes)]
        raw = np.concatenate(raw)
        if bin_basis:
            raw.astype(np.uint8).tofile(os.path.join(folder, "materials.bin"))
        else:
            info["basis"] = [int(v) for v in raw]
        n = len(samples)
        table = raw.reshape(nplanes + 1, n, 3).astype(np.float64)
        table[1:] = (table[1:] - 127) / rng_[:, None, None]
        table = dict(values=table, lights=lights, sigma=info.get("sigma"), res=info.get("resolution"), ycc=info.get("yccplanes"))
    info["materials"] = [mat]
    with open(os.path.join(folder, "info.json"), "w") as f:
        json.dump(info, f)
    return dict(kind=kind, cs=cs, deq=deq, table=table, nplanes=nplanes)


def relight_weights(t, kind, l):
    """rti.cpp lightWeightsRbf / lightWeightsBilinear: lw[P][k]."""
    lx, ly, _ = np.asarray(l, float) / np.linalg.norm(l)
    lz = np.sqrt(1 - lx * lx - ly * ly)
    n = np.array([lx, ly, lz])
    v = t["values"]
    if kind == "rbf":
        radius = 1 / (t["sigma"] ** 2)
        w = np.array([np.exp(-radius * np.sum((n - li) ** 2)) for li in t["lights"]])
        w /= w.sum()
        keep = w > 0.001
        w = np.where(keep, w, 0.0)
        w /= w.sum()
        return np.einsum("s,psk->pk", w, v)
    res = t["res"]
    s = abs(lx) + abs(ly) + abs(lz)
    x, y = ((lx + ly) / s + 1) / 2 * (res - 1), ((ly - lx) / s + 1) / 2 * (res - 1)
    sx, sy = min(res - 2, max(0, int(np.floor(x)))), min(res - 2, max(0, int(np.floor(y))))
    dx, dy = x - sx, y - sy
    at = lambda X, Y: v[:, X + Y * res, :]
    return (1 - dx) * (1 - dy) * at(sx, sy) + dx * (1 - dy) * at(sx + 1, sy) + (1 - dx) * dy * at(sx, sy + 1) + \
        dx * dy * at(sx + 1, sy + 1)


def relight_render(f, l, clip=True):
    """Rti::render in floats (relight truncates to bytes; the comparison allows for that)."""
    deq, kind, cs = f["deq"], f["kind"], f["cs"]
    if cs in ("mrgb", "mycc"):
        lw = relight_weights(f["table"], kind, l)
        c = [np.full((H, W), lw[0, k]) for k in range(3)]
        if cs == "mrgb":
            for p in range(f["nplanes"]):
                for k in range(3):
                    c[k] = c[k] + deq[p] * lw[p + 1, k]
        else:
            ycc = f["table"]["ycc"]
            for p in range(ycc[1]):
                for k in range(3):
                    c[k] = c[k] + deq[p * 3 + k] * lw[p * 3 + k + 1, k]
            for p in range(ycc[1] * 3, f["nplanes"]):
                c[0] = c[0] + deq[p] * lw[p + 1, 0]
            c = ycc_to_rgb(c)
        out = np.stack(c, axis=2)
    else:  # ycc: Y per term, Cb and Cr from planes 1 and 2 (YCbCrToRgb)
        lx, ly, _ = np.asarray(l, float) / np.linalg.norm(l)
        w = hsh(l, 9) if kind == "hsh" else [1, lx, ly, lx * lx, lx * ly, ly * ly]
        Y = sum(w[p // 3] * deq[p] for p in range(0, f["nplanes"], 3)) / 255
        cb, cr = deq[1] / 255 - 0.5, deq[2] / 255 - 0.5
        out = 255 * np.stack([Y + 1.402 * cr, Y - 0.344136 * cb - 0.714136 * cr, Y + 1.772 * cb], axis=2)
    return (np.clip(out, 0, 255) if clip else out) / 255


tmp = tempfile.mkdtemp(prefix="screenlit-rti-")
try:
    if CASE == "viewer":
        # .rti: 4/9/16 terms; CRLF header and comments; legacy term counts 1 and 2.
        variants = [("rti4", 4, {}), ("rti9_crlf_comments", 9, {"crlf": True, "comments": ("made by a test", "x y")}),
                    ("rti16", 16, {}), ("rti4_legacyT1", 4, {"legacy": True}), ("rti9_legacyT2", 9, {"legacy": True})]
        for name, terms, kw in variants:
            path = os.path.join(tmp, name + ".rti")
            coeff = write_rti(path, terms, **kw)
            worst = max(np.abs(plugin_read(path, l)[1] - render_rti(coeff, l)).max() * 255 for l in LIGHTS)
            check(min(unclipped(render_rti(coeff, l)) for l in LIGHTS) > 0.3, "%s: test values mostly unclipped" % name)
            check(worst <= 1.5, "%s through the plugin matches RTIViewer's formula: max %.4f/255 (<= 1.5)" % (name, worst))
        spec, _ = plugin_read(path, LIGHTS[0])
        check(spec.getattribute("oiio:ColorSpace") == "sRGB" and spec.getattribute("screenlit:format") == "rti",
              ".rti is tagged sRGB and screenlit:format rti")
        # .ptm in every supported layout.
        for fmt, version in [("PTM_FORMAT_RGB", "PTM_1.2"), ("PTM_FORMAT_LRGB", "PTM_1.2"),
                             ("PTM_FORMAT_LRGB", "PTM_1.1"), ("PTM_FORMAT_JPEG_RGB", "PTM_1.2"),
                             ("PTM_FORMAT_JPEG_LRGB", "PTM_1.2")]:
            path = os.path.join(tmp, "%s_%s.ptm" % (fmt, version))
            a, rgb = write_ptm(path, fmt, version)
            worst = max(np.abs(plugin_read(path, l)[1] - render_ptm(a, rgb, l)).max() * 255 for l in LIGHTS)
            check(min(unclipped(render_ptm(a, rgb, l)) for l in LIGHTS) > 0.3, "%s: test values mostly unclipped" % fmt)
            check(worst <= 1.5, "%s %s through the plugin matches RTIViewer's formula: max %.4f/255 (<= 1.5)" %
                  (version, fmt, worst))
        # oiiotool opens a .ptm relit by a REST-style name.
        out = os.path.join(tmp, "ptm.png")
        run(["oiiotool", path + "?light=0.3,-0.4,0.866", "-o", out])
        png = oiio.ImageBuf(out).get_pixels(oiio.FLOAT)
        d = np.abs(png - render_ptm(a, rgb, (0.3, -0.4, 0.866))).max() * 255
        check(d <= 1.5, "oiiotool relit .ptm written to PNG: max %.3f/255 from RTIViewer's formula" % d)
        # relight's web format (a folder), through `screenlit relight`.
        for kind in ("hsh", "ptm", "lptm"):
            folder = os.path.join(tmp, "web_" + kind)
            deq = write_web(folder, kind)
            worst = 0.0
            for i, l in enumerate(LIGHTS):
                out = os.path.join(tmp, "web_%s_%d.exr" % (kind, i))
                run([SL, "relight", folder, "--light", ",".join(map(str, l)), "-o", out])
                got = oiio.ImageBuf(out).get_pixels(oiio.FLOAT)
                worst = max(worst, np.abs(got - render_web(kind, deq, l)).max() * 255)
                check(unclipped(render_web(kind, deq, l)) > 0.3, "web %s: test values mostly unclipped" % kind)
            check(worst <= 1.5, "relight web %s matches relight's formula: max %.4f/255" % (kind, worst))

    elif CASE == "relight":
        # relight-cli's default bases (rbf, bilinear; mrgb and the YCoCg mycc), relight's ycc
        # PTM/HSH, a basis in materials.bin (older folders) and Deep Zoom planes, against Rti::render.
        variants = [("rbf", "mrgb", {}), ("rbf", "mycc", {}), ("bilinear", "mrgb", {}), ("bilinear", "mycc", {}),
                    ("rbf", "mrgb", {"bin_basis": True}), ("rbf", "mycc", {"deepzoom": True}),
                    ("hsh", "ycc", {}), ("ptm", "ycc", {}), ("hsh", "ycc", {"deepzoom": True})]
        folders = {}
        for kind, cs, kw in variants:
            name = "%s_%s%s" % (kind, cs, "".join("_" + k for k in kw))
            folder = os.path.join(tmp, name)
            f = write_relight_folder(folder, kind, cs, **kw)
            folders[name] = (folder, f)
            worst = mean = 0.0
            for i, l in enumerate(LIGHTS):
                out = os.path.join(tmp, "%s_%d.exr" % (name, i))
                run([SL, "relight", folder, "--light", ",".join(map(str, l)), "-o", out])
                got = oiio.ImageBuf(out).get_pixels(oiio.FLOAT)
                ref = relight_render(f, l)
                check(unclipped(ref) > 0.5, "%s: test values mostly unclipped at light %d (%.2f)" % (name, i, unclipped(ref)))
                worst, mean = max(worst, np.abs(got - ref).max() * 255), max(mean, np.abs(got - ref).mean() * 255)
            # The same decoded bytes and relight's formulas: only float rounding differs.
            check(worst <= 0.05, "relight %s matches Rti::render at 5 lights: max %.4f/255 (<= 0.05)" % (name, worst))
        r = run([SL, "info", folders["rbf_mycc"][0]])
        check("relight RBF: 6 principal components" in r.stdout and "27 lights" in r.stdout,
              "info names the RBF basis: %s" % r.stdout.splitlines()[2].strip())
        # The plugin relights a folder too, by its info.json.
        folder, f = folders["bilinear_mycc"]
        _, px = plugin_read(os.path.join(folder, "info.json"), LIGHTS[2])
        d = np.abs(px - relight_render(f, LIGHTS[2])).max() * 255
        check(d <= 0.05, "plugin reads bilinear/mycc as Rti::render: max %.4f/255" % d)

        # "colorprofile": relight fitted linear RGB: the values are linear and stay so.
        lin = write_relight_folder(os.path.join(tmp, "lin"), "hsh", "ycc", profile="RGB")
        enc = write_relight_folder(os.path.join(tmp, "enc"), "hsh", "ycc")
        spec_l, px_l = plugin_read(os.path.join(tmp, "lin", "info.json"), LIGHTS[1])
        spec_e, px_e = plugin_read(os.path.join(tmp, "enc", "info.json"), LIGHTS[1])
        ref_l = relight_render(lin, LIGHTS[1], clip=False)
        dl = np.abs(px_l - ref_l).max() * 255
        check(spec_l.getattribute("oiio:ColorSpace") == "Linear" and spec_e.getattribute("oiio:ColorSpace") == "sRGB",
              "colorprofile RGB reads as linear, none as sRGB (%s, %s)" % (spec_l.getattribute("oiio:ColorSpace"),
                                                                          spec_e.getattribute("oiio:ColorSpace")))
        check(dl <= 0.05, "a linear folder relights to relight's linear values: max %.4f/255" % dl)
        out = os.path.join(tmp, "lin.exr")
        run([SL, "relight", os.path.join(tmp, "lin"), "--light", ",".join(map(str, LIGHTS[1])), "-o", out])
        got = oiio.ImageBuf(out).get_pixels(oiio.FLOAT)
        ratio = got.mean() / ref_l.mean()
        check(abs(ratio - 1) < 0.002, "screenlit relight of a linear folder: mean %.4f, relight's %.4f" % (got.mean(), ref_l.mean()))

        # convert: to .rexr (a refit into HSH, its loss said), relit through the plugin as the folder.
        for name in ("rbf_mrgb", "bilinear_mycc"):
            folder, f = folders[name]
            rexr = os.path.join(tmp, name + ".rexr")
            r = run([SL, "convert", folder, "-o", rexr])
            m = re.search(r"rmse ([0-9.]+) inside", r.stdout)
            check("tabulated light basis kept, coefficients copied exactly from relight-web (21 terms" in r.stdout,
                  "convert %s keeps relight's basis: %s" % (name, r.stdout.splitlines()[1].strip()[:90]))
            worst = max(np.abs(plugin_read(rexr, l)[1] - relight_render(f, l)).max() * 255 for l in LIGHTS)
            # Half coefficients (a relative step of 1/2048 on values of ±0.2) times the basis.
            check(worst <= 0.1, "converted %s relights through the plugin as the folder: max %.4f/255 (<= 0.1)" % (name, worst))
            # --order N: a refit into HSH, its loss said (RBF plateaus are not HSH's).
            r = run([SL, "convert", folder, "-o", rexr.replace(".rexr", "_hsh.rexr"), "--order", "5"])
            m = re.search(r"rmse ([0-9.]+) inside", r.stdout)
            check(m is not None and "refitted from relight-web (21 terms" in r.stdout,
                  "convert %s --order 5 says it refits and its loss (rmse %s)" % (name, m.group(1) if m else "?"))

        # convert --tiles deepzoom: a web folder with Deep Zoom pyramids, read from its tiles alone.
        # 600 x 300: 3 x 2 tiles of 254 (+1 overlap) at the full level.
        W, H = 600, 300
        write_relight_folder(os.path.join(tmp, "big"), "hsh", "ycc")
        web = os.path.join(tmp, "dzout")
        run([SL, "convert", os.path.join(tmp, "big"), "-o", web, "--tiles", "deepzoom"])
        level = int(np.ceil(np.log2(max(W, H))))
        top = oiio.ImageBuf(os.path.join(web, "plane_0_files", "0", "0_0.jpg")).spec()
        corner = oiio.ImageBuf(os.path.join(web, "plane_8_files", str(level), "2_1.jpg")).spec()
        check((top.width, top.height) == (1, 1) and (corner.width, corner.height) == (600 - 508 + 1, 300 - 254 + 1),
              "convert --tiles deepzoom writes levels %d..0 (level 0: %dx%d; tile 2_1: %dx%d)" %
              (level, top.width, top.height, corner.width, corner.height))
        tiles_only = os.path.join(tmp, "dzonly")
        shutil.copytree(web, tiles_only)
        for j in range(9):
            os.remove(os.path.join(tiles_only, "plane_%d.jpg" % j))
        # The tiles' cells, assembled here, are the flat planes again up to JPEG (a tile's 8x8 blocks
        # start 253 pixels in: other blocks, other rounding; a cell off by one pixel would differ
        # by the planes' noise, ~28 levels).
        tex, off = [], 0.0
        for j in range(9):
            got = np.zeros((H, W, 3))
            for ty in range(2):
                for tx in range(3):
                    t = oiio.ImageBuf(os.path.join(web, "plane_%d_files" % j, str(level), "%d_%d.jpg" % (tx, ty))).get_pixels(oiio.UINT8)
                    cx, cy = (1 if tx else 0), (1 if ty else 0)
                    cell = got[ty * 254:(ty + 1) * 254, tx * 254:(tx + 1) * 254]
                    cell[:] = t[cy:cy + cell.shape[0], cx:cx + cell.shape[1]]
            tex.append(got)
            flat = oiio.ImageBuf(os.path.join(web, "plane_%d.jpg" % j)).get_pixels(oiio.UINT8).astype(float)
            off = max(off, np.abs(got - flat).mean())
        check(off <= 3.0, "Deep Zoom cells hold the flat planes: mean %.2f levels apart (<= 3: JPEG)" % off)
        with open(os.path.join(web, "info.json")) as fh:
            mat = json.load(fh)["materials"][0]
        deq = [255 * (tex[p // 3][:, :, p % 3] / 255 - mat["bias"][p]) * mat["scale"][p] for p in range(27)]
        d = np.abs(plugin_read(os.path.join(tiles_only, "info.json"), LIGHTS[2])[1] - render_web("hsh", deq, LIGHTS[2])).max() * 255
        check(d <= 0.05, "a folder of tiles alone relights as relight renders its assembled planes: max %.4f/255" % d)
        W, H = 40, 24

        # Bad folders: one line naming info.json (or the file) and the problem.
        bad = [("yccplanes", lambda j: j.update(yccplanes=3), "yccplanes"),
               ("basis", lambda j: j.update(basis=j["basis"][:-3]), "basis"),
               ("profile", lambda j: j.update(colorprofile="Wide Gamut"), "colorprofile"),
               ("sigma", lambda j: j.pop("sigma"), "sigma"),
               ("range", lambda j: j["materials"][0].update(range=[0] * 6), "range")]
        src = folders["rbf_mrgb"][0]
        for tag, edit, word in bad:
            d = os.path.join(tmp, "bad_" + tag)
            shutil.copytree(src, d)
            with open(os.path.join(d, "info.json")) as fh:
                j = json.load(fh)
            if tag == "yccplanes":
                j.update(colorspace="mycc")
                j.pop("nplanes")
            edit(j)
            with open(os.path.join(d, "info.json"), "w") as fh:
                json.dump(j, fh)
            r = run([SL, "info", d], ok=False)
            lines = r.stderr.strip().splitlines()
            check(r.returncode == 1 and len(lines) == 1 and "info.json" in lines[0] and word in lines[0],
                  "bad %s: one line naming info.json and %s (%s)" % (tag, word, lines[0][:110] if lines else ""))
        d = os.path.join(tmp, "bad_tile")
        shutil.copytree(folders["rbf_mycc_deepzoom"][0], d)
        os.remove(os.path.join(d, "plane_1_files", "6", "1_0.jpg"))  # level 6: ceil(log2(40))
        r2 = run([SL, "relight", d, "--light", "0,0,1", "-o", os.path.join(tmp, "x.exr")], ok=False)
        lines = r2.stderr.strip().splitlines()
        check(r2.returncode == 1 and len(lines) == 1 and "1_0.jpg" in lines[0] and not os.path.exists(os.path.join(tmp, "x.exr")),
              "a missing tile: one line naming it, no output (%s)" % (lines[0][:110] if lines else ""))

    elif CASE == "roundtrip":
        run([SL, "simulate", "--config", CONFIG, "--scene", "sphere", "--material", "matte", "--out", tmp + "/cap"])
        src = tmp + "/s.rexr"
        run([SL, "fit", tmp + "/cap/capture.json", "-o", src, "--order", "3"])
        # Exact path: linear coefficients copied, quantised with each term's own range.
        r = run([SL, "convert", src, "-o", tmp + "/s.rti", "--encoding", "linear"])
        check("copied exactly" in r.stdout and " 0 of " in r.stdout, "rexr -> rti (linear): exact copy, 0 clipped")
        r = run([SL, "convert", tmp + "/s.rti", "-o", tmp + "/back.rexr", "--layout", "full"])
        check("copied exactly" in r.stdout, "rti -> rexr: exact copy")
        # And into the default compact layout, whose encoding adds its own (printed) error.
        r = run([SL, "convert", tmp + "/s.rti", "-o", tmp + "/backc.rexr"])
        m = re.search(r"added a relit RMSE of ([0-9.]+)", run([SL, "info", tmp + "/backc.rexr"]).stdout)
        check(m is not None, "the compact round trip says what its encoding added")
        enc = float(m.group(1)) if m else 0.0
        ls = [(0, 0, 1), (0.25, 0.15, 0.956), (-0.2, 0.3, 0.93), (0.3, -0.2, 0.93)]
        # What the round trip may change: each term's byte is rounded (± half its step, scale/255)
        # and the decoded value is stored again as a half (± 2^-11 of it), so a relit pixel moves
        # by at most Σ_k |B_k(l)|·(scale_k/510 + (|scale_k| + |bias_k|)·2^-11), times 255.
        with open(tmp + "/s.rti", "rb") as f:
            raw = f.read()
        pos, fields = 0, []
        while len(fields) < 3:
            end = raw.index(b"\n", pos)
            line = raw[pos:end].decode().strip()
            pos = end + 1
            if line and not line.startswith("#"):
                fields.append(line.split())
        T = int(fields[2][0])
        scale = np.frombuffer(raw[pos:pos + 4 * T], "<f4").astype(float)
        bias = np.frombuffer(raw[pos + 4 * T:pos + 8 * T], "<f4").astype(float)
        bound = max(255 * (np.abs(hsh(l, T)) * (scale / 510 + (np.abs(scale) + np.abs(bias)) * 2.0 ** -11)).sum() for l in ls)
        worst, rms, rms_c = 0.0, 0.0, 0.0
        for i, l in enumerate(ls):
            ref = tmp + "/ref%d.exr" % i
            got = tmp + "/got%d.exr" % i
            gotc = tmp + "/gotc%d.exr" % i
            run([SL, "relight", src, "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", ref])
            run([SL, "relight", tmp + "/back.rexr", "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", got])
            run([SL, "relight", tmp + "/backc.rexr", "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", gotc])
            a = read_float(ref)
            d = np.abs(a - read_float(got)) * 255
            worst = max(worst, d.max())
            rms = max(rms, np.sqrt((d ** 2).mean()))
            rms_c = max(rms_c, np.sqrt(((a - read_float(gotc)) ** 2).mean()) * 255)
        print("round trip .rexr -> .rti -> .rexr: relit max %.3f, rms %.3f (0-255); into the compact layout rms %.3f "
              "(its encoding: %.3f)" % (worst, rms, rms_c, enc))
        check(worst <= bound, "round trip changes relit pixels by at most the bytes' and halves' rounding (max %.3f <= %.3f)" % (worst, bound))
        # The compact layout's error adds to the round trip's (independent: in quadrature), a tenth spare.
        check(rms_c <= 1.1 * np.hypot(rms, enc), "compact round trip: relit rms %.3f <= 1.1 x (%.3f (+) %.3f)" % (rms_c, rms, enc))
        # The sampled region travels in a '#screenlit' comment line.
        info = run([SL, "info", tmp + "/s.rti"]).stdout
        check("spherical hull" in info or "a cone" in info, ".rti keeps the sampled region")
        # Display export (the default): what RTIViewer shows is the sRGB-encoded relit image.
        r = run([SL, "convert", src, "-o", tmp + "/d.rti"])
        check("refitted" in r.stdout and "srgb" in r.stdout, "rexr -> rti defaults to a display-encoded refit")
        worst = 0.0
        for i, l in enumerate(ls):
            ref = oiio.ImageBuf(tmp + "/ref%d.exr" % i).get_pixels(oiio.FLOAT)
            srgb = srgb_encode(ref)
            _, got = plugin_read(tmp + "/d.rti", l, "hsh")
            worst = max(worst, np.sqrt(((got - srgb) ** 2).mean()) * 255)
        print("display .rti vs sRGB of the relit .rexr: worst rms %.3f (0-255)" % worst)
        check(worst <= 3.0, "display .rti matches the sRGB-encoded relit image (rms %.3f <= 3)" % worst)
        # PTM and relight web exports open and look like the source.
        for out in (tmp + "/s.ptm", tmp + "/sweb"):
            run([SL, "convert", src, "-o", out])
            got = tmp + "/%s.exr" % os.path.basename(out)
            run([SL, "relight", out, "--light", "0.25,0.15,0.956", "-o", got])
            ref = oiio.ImageBuf(tmp + "/ref1.exr").get_pixels(oiio.FLOAT)
            srgb = srgb_encode(ref)
            e = np.sqrt(((oiio.ImageBuf(got).get_pixels(oiio.FLOAT) - srgb) ** 2).mean()) * 255
            check(e <= 6.0, "%s relit like the source (rms %.3f <= 6)" % (os.path.basename(out), e))
        # Archives: LRGB and JPEG LRGB PTMs written, their cost and error printed and true.
        r = run([SL, "convert", src, "-o", tmp + "/l.ptm", "--ptm-format", "lrgb"])
        m = re.search(r"LRGB\) adds a relit RMSE of ([0-9.]+)", r.stdout)
        check(m is not None and float(m.group(1)) < 1.0, "lrgb .ptm: the colour factorisation's error printed (%s)" %
              (m.group(1) if m else r.stdout))
        r = run([SL, "convert", src, "-o", tmp + "/j.ptm", "--ptm-format", "jpeg-lrgb", "--quality", "90"])
        m = re.search(r"JPEG planes at quality 90: (\d+) bytes .* relit RMSE ([0-9.]+) against the raw LRGB PTM", r.stdout)
        check(m is not None, "jpeg-lrgb .ptm: size and relit error printed (%s)" % r.stdout.strip())
        size, e_rep = int(m.group(1)), float(m.group(2))
        raw = os.path.getsize(tmp + "/l.ptm")
        check(size == os.path.getsize(tmp + "/j.ptm") and size < 0.6 * raw,
              "jpeg-lrgb .ptm: %d bytes, %.0f%% of the raw LRGB file" % (size, 100.0 * size / raw))
        check("PTM_FORMAT_JPEG_LRGB" in open(tmp + "/j.ptm", "rb").read(64).decode("latin-1"), "it is a JPEG LRGB PTM")
        def relit_rms(a, b):  # over two of the lights (17 and 21 deg from the zenith): each relight costs, most under ASan
            worst = 0.0
            for i, l in enumerate(ls[1:3]):
                pa, pb = tmp + "/ra%d.exr" % i, tmp + "/rb%d.exr" % i
                run([SL, "relight", a, "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", pa, "--force"])
                run([SL, "relight", b, "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", pb, "--force"])
                d = (oiio.ImageBuf(pa).get_pixels(oiio.FLOAT) - oiio.ImageBuf(pb).get_pixels(oiio.FLOAT)) * 255
                worst = max(worst, np.sqrt((d ** 2).mean()))
            return worst
        e = relit_rms(tmp + "/j.ptm", tmp + "/l.ptm")
        print("jpeg-lrgb .ptm: %d bytes (raw LRGB %d); relit rms against the raw %.3f, printed %.3f" % (size, raw, e, e_rep))
        check(0.0 < e <= 1.5 * e_rep + 0.5 and e_rep < 4.0,
              "the JPEG planes' relit error is what convert printed (%.3f vs %.3f)" % (e, e_rep))
        # The JPEG options belong to a jpeg-lrgb .ptm: given for anything else, a one-line error.
        for args, what in (([tmp + "/q.rti", "--quality", "80"], "applies to a .ptm output"),
                           ([tmp + "/q.ptm", "--max-error", "4"], "applies to --ptm-format jpeg-lrgb")):
            r = run([SL, "convert", src, "-o"] + args, ok=False)
            check(r.returncode == 2 and what in r.stderr and len(r.stderr.strip().splitlines()) == 1 and
                  not os.path.exists(args[0]), "convert %s: %s" % (" ".join(args[1:]), r.stderr.strip()))
        # A JPEG PTM read back and written again (an archive's round trip) stays as close.
        r = run([SL, "convert", tmp + "/j.ptm", "-o", tmp + "/j2.ptm", "--ptm-format", "jpeg-lrgb", "--quality", "90"])
        e2 = relit_rms(tmp + "/j2.ptm", tmp + "/j.ptm")
        check(e2 <= 1.5 * e_rep + 0.5, "jpeg-lrgb -> jpeg-lrgb: relit rms %.3f" % e2)
        # PTM -> HSH: a refit (the bases differ); the .rexr relights like the .ptm it came from.
        r = run([SL, "convert", tmp + "/s.ptm", "-o", tmp + "/from_ptm.rexr"])
        check("refitted from ptm" in r.stdout, "ptm -> rexr is a refit")
        worst = 0.0
        for i, l in enumerate(ls):
            a, b = tmp + "/p%d.exr" % i, tmp + "/h%d.exr" % i
            run([SL, "relight", tmp + "/s.ptm", "--light", ",".join(map(str, l)), "-o", a])
            run([SL, "relight", tmp + "/from_ptm.rexr", "--light", ",".join(map(str, l)), "-o", b])
            d = (oiio.ImageBuf(a).get_pixels(oiio.FLOAT) - oiio.ImageBuf(b).get_pixels(oiio.FLOAT)) * 255
            worst = max(worst, np.sqrt((d ** 2).mean()))
        print("ptm -> rexr: relit rms %.3f (0-255)" % worst)
        check(worst <= 2.0, "the HSH refit of a PTM relights like it (rms %.3f <= 2)" % worst)

    elif CASE == "errors":
        good = os.path.join(tmp, "good.rti")
        write_rti(good, 9)
        blob = open(good, "rb").read()
        bad = {
            "truncated.rti": blob[: len(blob) // 2],
            "header_only.rti": blob[:30],
            "huge.rti": b"#HSH1.2\n3\n1000000 1000000 3\n9 2 1\n",
            "huge_dims.ptm": b"PTM_1.2\nPTM_FORMAT_RGB\n65536\n65536\n1 1 1 1 1 1\n0 0 0 0 0 0\n",
            "terms.rti": b"#HSH1.2\n3\n4 4 3\n7 2 1\n" + b"\0" * 600,
            "type.rti": b"#HSH1.2\n1\n4 4 3\n9 2 1\n" + b"\0" * 600,
            "nan.rti": b"#HSH1.2\n3\n1 1 3\n4 2 1\n" + struct.pack("<8f", *([float("nan")] * 8)) + b"\0" * 12,
            "lum.ptm": b"PTM_1.2\nPTM_FORMAT_LUM\n4\n4\n1 1 1 1 1 1\n0 0 0 0 0 0\n",
            "jpeg_sizes.ptm": ptm_header("PTM_FORMAT_JPEG_LRGB", [1] * 6, [0] * 6) + b"90\n" +
            (" ".join(["0"] * 9) + "\n").encode() * 3 + b"0 1 2 3 4 5 6 7 8\n" + (" ".join(["-1"] * 9) + "\n").encode() +
            (" ".join(["999999"] * 9) + "\n").encode() + (" ".join(["0"] * 9) + "\n").encode(),
            "jpeg_garbage.ptm": ptm_header("PTM_FORMAT_JPEG_LRGB", [1] * 6, [0] * 6) + b"90\n" +
            (" ".join(["0"] * 9) + "\n").encode() * 3 + b"0 1 2 3 4 5 6 7 8\n" + (" ".join(["-1"] * 9) + "\n").encode() +
            (" ".join(["4"] * 9) + "\n").encode() + (" ".join(["0"] * 9) + "\n").encode() + b"\xff\xd8\x00\x00" * 9,
        }
        for name, data in bad.items():
            path = os.path.join(tmp, name)
            with open(path, "wb") as f:
                f.write(data)
            t0 = time.time()
            r = run([SL, "info", path], ok=False)
            dt = time.time() - t0
            lines = r.stderr.strip().splitlines()
            check(r.returncode == 1 and len(lines) == 1 and path in lines[0] and dt < 5,
                  "%s: one-line error naming the file (%s) in %.2f s" % (name, lines[0] if lines else "", dt))
            inp = oiio.ImageInput.open(path)
            check(inp is None and path in oiio.geterror(), "%s: the plugin refuses it cleanly" % name)
        # Inputs a fuzzer once crashed on (tests/fuzz/regressions): a clean answer each.
        reg = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fuzz", "regressions")
        for sub in ("rti", "ptm"):
            folder = os.path.join(reg, sub)
            for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else []:
                r = run([SL, "info", os.path.join(folder, name)], ok=False)
                check(r.returncode in (0, 1) and len(r.stderr.strip().splitlines()) <= 1,
                      "fuzz regression %s/%s: exit %d, %s" % (sub, name, r.returncode, r.stderr.strip()[:80]))
        folder = os.path.join(reg, "web")
        for i, name in enumerate(sorted(os.listdir(folder)) if os.path.isdir(folder) else []):
            web = os.path.join(tmp, "webreg%d" % i)
            os.makedirs(web)
            shutil.copy(os.path.join(folder, name), os.path.join(web, "info.json"))
            r = run([SL, "info", web], ok=False)
            lines = r.stderr.strip().splitlines()
            check(r.returncode == 1 and len(lines) == 1 and "info.json" in lines[0],
                  "fuzz regression web/%s: one-line error naming info.json (%s)" % (name, lines[0][:90] if lines else ""))
        # convert: never onto the input, never over an existing output without --force.
        r = run([SL, "convert", good, "-o", good], ok=False)
        check(r.returncode != 0 and open(good, "rb").read() == blob, "convert onto its input is refused, input intact")
        run([SL, "convert", good, "-o", tmp + "/out.rexr"])
        r = run([SL, "convert", good, "-o", tmp + "/out.rexr"], ok=False)
        check(r.returncode != 0 and "exists" in r.stderr, "existing output refused without --force")
        r = run([SL, "convert", good, "-o", tmp + "/out.xyz"], ok=False)
        check(r.returncode != 0 and "unknown output format" in r.stderr, "unknown output extension")
        r = run([SL, "convert", good, "-o", tmp + "/o.rti", "--order", "4"], ok=False)
        check(r.returncode != 0 and "up to 3" in r.stderr, "--order beyond the format's limit")
        leftovers = [f for f in os.listdir(tmp) if ".tmp" in f or f.startswith(".")]
        check(not leftovers, "no temporary files left behind (%s)" % leftovers)
    else:
        raise SystemExit("unknown case " + CASE)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

checks.finish()
