#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""The RTI ecosystem's files (.rti, .ptm, relight web) end to end. This script writes them
itself from the layouts RTIViewer's and relight's readers use (docs/format.md; independently of screenlit's writers:
CRLF headers, comment lines, legacy term counts, bottom-up PTM rows, JPEG planes with a
reference plane, overflow records and a permuted order), renders them with RTIViewer's
formulas in numpy, and compares with what the OIIO plugin (and `screenlit relight`)
returns. Run by ctest with Debian's Python:
    test_rti.py SCREENLIT_EXE PLUGIN_DIR CONFIG CASE      (CASE: viewer, roundtrip, errors)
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

    elif CASE == "roundtrip":
        run([SL, "simulate", "--config", CONFIG, "--scene", "sphere", "--material", "matte", "--out", tmp + "/cap"])
        src = tmp + "/s.rexr"
        run([SL, "fit", tmp + "/cap/capture.json", "-o", src, "--order", "3"])
        # Exact path: linear coefficients copied, quantised with each term's own range.
        r = run([SL, "convert", src, "-o", tmp + "/s.rti", "--encoding", "linear"])
        check("copied exactly" in r.stdout and " 0 of " in r.stdout, "rexr -> rti (linear): exact copy, 0 clipped")
        r = run([SL, "convert", tmp + "/s.rti", "-o", tmp + "/back.rexr"])
        check("copied exactly" in r.stdout, "rti -> rexr: exact copy")
        ls = [(0, 0, 1), (0.25, 0.15, 0.956), (-0.2, 0.3, 0.93), (0.3, -0.2, 0.93)]
        worst, rms = 0.0, 0.0
        for i, l in enumerate(ls):
            ref = tmp + "/ref%d.exr" % i
            got = tmp + "/got%d.exr" % i
            run([SL, "relight", src, "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", ref])
            run([SL, "relight", tmp + "/back.rexr", "--light", ",".join(map(str, l)), "--mode", "hsh", "-o", got])
            d = np.abs(oiio.ImageBuf(ref).get_pixels(oiio.FLOAT) - oiio.ImageBuf(got).get_pixels(oiio.FLOAT)) * 255
            worst = max(worst, d.max())
            rms = max(rms, np.sqrt((d ** 2).mean()))
        print("round trip .rexr -> .rti -> .rexr: relit max %.3f, rms %.3f (0-255)" % (worst, rms))
        check(worst <= 2.0, "round trip changes relit pixels by <= 2/255 (max %.3f)" % worst)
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
