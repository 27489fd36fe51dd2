#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Seed corpora for the fuzz targets: small valid files of every layout the RTI readers know
(8x4 pixels), written from the formats' published layouts (docs/format.md); with the screenlit executable, also
the tools' own files (configs, capture.json, .lp, .rexr, the gray-card calibration).
usage: make_seeds.py OUT_DIR [SCREENLIT]"""
import json
import os
import struct
import sys

import numpy as np
import OpenImageIO as oiio

out = sys.argv[1]
W, H = 8, 4
rng = np.random.default_rng(1)
for d in ("rti", "ptm", "web", "planes"):
    os.makedirs(os.path.join(out, d), exist_ok=True)


def put(kind, name, data):
    with open(os.path.join(out, kind, name), "wb") as f:
        f.write(data)


def jpeg(img, name):
    path = os.path.join(out, "planes", name)
    spec = oiio.ImageSpec(img.shape[1], img.shape[0], 1 if img.ndim == 2 else img.shape[2], "uint8")
    o = oiio.ImageOutput.create(path)
    o.open(path, spec)
    o.write_image(img)
    o.close()
    return open(path, "rb").read()


for terms, nl, t_field in ((4, "\n", 4), (9, "\r\n", 9), (16, "\n", 16), (4, "\n", 1), (9, "\n", 2)):
    head = "#HSH1.2%s#comment%s#screenlit colorSpace=sRGB defaultLight=0,0,1 sampledConeDeg=40 " \
           "sampledHull=0,0,1;0.5,0,0.866;0,0.5,0.866%s3%s%d %d 3%s%d 2 1%s" % (nl, nl, nl, nl, W, H, nl, t_field, nl)
    body = struct.pack("<%df" % (2 * terms), *([1.0] * terms + [-0.5] * terms))
    put("rti", "hsh%d_t%d.rti" % (terms, t_field), head.encode() + body + rng.integers(0, 256, W * H * 3 * terms, np.uint8).tobytes())

hdr = lambda v, f: ("%s\n%s\n%d\n%d\n1 1 1 1 1 1 \n128 128 128 128 128 0\n" % (v, f, W, H)).encode()
put("ptm", "rgb.ptm", hdr("PTM_1.2", "PTM_FORMAT_RGB") + rng.integers(0, 256, W * H * 18, np.uint8).tobytes())
put("ptm", "lrgb12.ptm", hdr("PTM_1.2", "PTM_FORMAT_LRGB") + rng.integers(0, 256, W * H * 9, np.uint8).tobytes())
put("ptm", "lrgb11.ptm", hdr("PTM_1.1", "PTM_FORMAT_LRGB") + rng.integers(0, 256, W * H * 9, np.uint8).tobytes())
for fmt, n in (("PTM_FORMAT_JPEG_LRGB", 9), ("PTM_FORMAT_JPEG_RGB", 18)):
    streams = [jpeg(rng.integers(0, 256, (H, W), np.uint8), "g%d.jpg" % p) for p in range(n)]
    ints = lambda v: (" ".join(str(x) for x in v) + "\n").encode()
    # Stored in plane order; order[p] = plane p's decoding step: a chain 0 -> 5 -> 1 (plane 5
    # inverted, transform 1), plane 6 from plane 7 decoded before it; an overflow record.
    steps = [0, 5, 1, 7, 6] + [p for p in range(n) if p not in (0, 5, 1, 7, 6)]
    order = [steps.index(p) for p in range(n)]
    ref, transform = [-1] * n, [0] * n
    ref[5], transform[5] = 0, 1
    ref[1], ref[6] = 5, 7
    over = [0] * n
    over[2] = 1
    body = b"90\n" + ints(transform) + ints([0] * n) * 2 + ints(order) + ints(ref) + ints([len(s) for s in streams]) + ints(over)
    for p, s in enumerate(streams):
        body += s + (struct.pack(">IB", 3, 200) if p == 2 else b"")
    put("ptm", fmt.lower() + ".ptm", hdr("PTM_1.2", fmt) + body)

for j in range(9):
    jpeg(rng.integers(0, 256, (H, W, 3), np.uint8), "plane_%d.jpg" % j)
for kind, cs, n in (("hsh", "rgb", 27), ("ptm", "rgb", 18), ("ptm", "lrgb", 9), ("hsh", "rgb", 12)):
    info = {"width": W, "height": H, "format": "jpg", "type": kind, "colorspace": cs, "nplanes": n,
            "quality": 95, "lights": [0, 0, 1, 0.5, 0, 0.866],
            "materials": [{"scale": [1.0] * n, "bias": [0.2] * n}]}
    put("web", "%s_%s_%d.json" % (kind, cs, n), json.dumps(info).encode())
# relight's PCA bases (rbf, bilinear; mrgb, mycc), ycc and a colour profile (docs/interop.md).
for kind, cs, extra in (("rbf", "mrgb", {"sigma": 0.125, "nplanes": 6}), ("bilinear", "mycc", {"resolution": 2, "yccplanes": [2, 1, 1]}),
                        ("hsh", "ycc", {"nplanes": 27, "colorprofile": "RGB"})):
    n = extra.get("nplanes") or sum(extra["yccplanes"])
    info = dict({"width": W, "height": H, "format": "jpg", "type": kind, "colorspace": cs, "quality": 95,
                 "lights": [0, 0, 1, 0.5, 0, 0.866, -0.5, 0, 0.866, 0, 0.5, 0.866],
                 "materials": [{"scale": [1.0] * n, "bias": [0.2] * n, "range": [300.0] * n}]}, **extra)
    if kind != "hsh":
        info["basis"] = [int(v) for v in rng.integers(0, 256, (n + 1) * 3 * 4)]
    put("web", "%s_%s.json" % (kind, cs), json.dumps(info).encode())

# The parsers of the tools' own files: seeds are files the tools write (a tiny simulated
# capture, fitted), when the screenlit executable is given.
if len(sys.argv) > 2:
    import shutil
    import subprocess
    sl = sys.argv[2]
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(os.path.dirname(here))
    for d in ("rexr", "plugin", "lp", "capture", "config", "ocio", "plan", "part", "dome", "lights", "notes"):
        os.makedirs(os.path.join(out, d), exist_ok=True)
    work = os.path.join(out, "work")
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)

    def sh(*args):
        subprocess.run([sl] + list(args), check=True, stdout=subprocess.DEVNULL)

    for name in ("single_monitor.json", "dual_monitor.json", "single_monitor_graycard.json"):
        src = os.path.join(root, "sample_configs", name)
        put("config", name, open(src, "rb").read())
        cfg = json.load(open(src))
        cfg["camera"]["resolution_px"] = [12, 8]
        cfg.pop("gray_card", None)
        cfg.pop("color", None)
        small = os.path.join(work, "small_" + name)
        json.dump(cfg, open(small, "w"))
        cap = os.path.join(work, "cap_" + name[:-5])
        sh("simulate", "--config", small, "--out", cap, "--photo-format", "png")
        put("capture", name, open(os.path.join(cap, "capture.json"), "rb").read())
        put("lp", name[:-5] + ".lp", open(os.path.join(cap, "lights.lp"), "rb").read())
        # compact (the default) at orders 1-3; the full layout in half and in float
        for order, extra in (("1", []), ("2", []), ("3", []), ("1", ["--layout", "full"]), ("2", ["--float"])):
            rexr = os.path.join(work, "%s_o%s%s.rexr" % (name[:-5], order, "_full" if extra else ""))
            sh("fit", os.path.join(cap, "capture.json"), "-o", rexr, "--order", order, *extra)
            data = open(rexr, "rb").read()
            put("rexr", os.path.basename(rexr), data)
            put("plugin", os.path.basename(rexr), data)
            put("plugin", "rest_" + os.path.basename(rexr), b"?light=0.3,0.2,0.93&intensity=1.5\n" + data)
            if order == "2" and not extra:  # with a height part (screenlit shape --store)
                zrexr = rexr[:-5] + "_z.rexr"
                sh("shape", rexr, "-o", rexr[:-5] + "_h.exr", "--store", zrexr)
                data = open(zrexr, "rb").read()
                put("rexr", os.path.basename(zrexr), data)
                put("plugin", "height_" + os.path.basename(zrexr), b"?mode=height\n" + data)
    # wider than 1280 px: a file with an overview part (level 2, 323 x 2)
    cfg = json.load(open(os.path.join(root, "sample_configs", "single_monitor.json")))
    cfg["camera"]["resolution_px"] = [1290, 8]
    cfg.pop("gray_card", None)
    cfg.pop("color", None)
    wide = os.path.join(work, "wide.json")
    json.dump(cfg, open(wide, "w"))
    sh("simulate", "--config", wide, "--out", os.path.join(work, "cap_wide"), "--photo-format", "png")
    sh("fit", os.path.join(work, "cap_wide", "capture.json"), "-o", os.path.join(work, "wide.rexr"))
    data = open(os.path.join(work, "wide.rexr"), "rb").read()
    put("rexr", "overview.rexr", data)
    put("plugin", "overview.rexr", data)
    # A tiled fit's plan and parts (kept), the plan beside the parts for the part target.
    tiled = os.path.join(work, "tiled.rexr")
    sh("fit", os.path.join(work, "cap_single_monitor", "capture.json"), "-o", tiled, "--tiles", "2", "--local", "1",
       "--keep-tiles")
    tiles = tiled + ".tiles"
    put("plan", "plan.json", open(os.path.join(tiles, "plan.json"), "rb").read())
    for f in sorted(os.listdir(tiles)):
        if f.endswith(".part"):
            put("part", f, open(os.path.join(tiles, f), "rb").read())
    os.makedirs(os.path.join(out, "partplan"), exist_ok=True)  # $SCREENLIT_FUZZ_PLAN: the parts' plan
    put("partplan", "plan.json", open(os.path.join(tiles, "plan.json"), "rb").read())
    # The highlight-RTI rigs, and the lights manifest `screenlit lights` writes from one.
    for f in sorted(os.listdir(os.path.join(root, "sample_configs"))):
        if f.startswith("dome_"):
            put("dome", f, open(os.path.join(root, "sample_configs", f), "rb").read())
    rig = json.load(open(os.path.join(root, "sample_configs", "dome_two_spheres.json")))
    rig["camera"]["resolution"] = [160, 120]
    small_rig = os.path.join(work, "rig.json")
    json.dump(rig, open(small_rig, "w"))
    sh("simulate", "--dome", small_rig, "--out", os.path.join(work, "dome"))
    sh("lights", os.path.join(work, "dome", "images"), "-o", os.path.join(work, "dome", "l.json"), "--sphere-mm", "25")
    put("lights", "lights.json", open(os.path.join(work, "dome", "l.json"), "rb").read())
    lion = os.path.join(root, "..", "shared", "data", "lion-real-rti", "lights.lp")
    if os.path.exists(lion):
        put("lp", "lion.lp", open(lion, "rb").read())
    for f in os.listdir(os.path.join(out, "rti"))[:2] + os.listdir(os.path.join(out, "ptm"))[:2]:
        kind = "rti" if f.endswith(".rti") else "ptm"
        put("plugin", "mode_" + f, b"?mode=normal\n" + open(os.path.join(out, kind, f), "rb").read())
    # An annotation page with every kind the viewer writes (docs/viewer.md, "Annotate").
    def note(kind, svg, motivation, text=None, measure=None):
        a = {"id": "urn:uuid:" + kind, "type": "Annotation", "motivation": motivation, "screenlit:kind": kind,
             "target": {"type": "SpecificResource", "source": "f.rexr",
                        "selector": {"type": "SvgSelector", "value": '<svg xmlns="http://www.w3.org/2000/svg">' + svg + "</svg>"}},
             "screenlit:view": {"light": [0.3, 0.2, 0.93], "mode": "specular", "params": {"ks": 0.7}, "cx": 10, "cy": 20, "zoom": 2}}
        if text:
            a["body"] = {"type": "TextualBody", "value": text, "format": "text/plain"}
        if measure:
            a["screenlit:measure"], a["screenlit:value"], a["screenlit:unit"] = measure, 1.5, "mm"
        return a
    page = {"@context": "http://www.w3.org/ns/anno.jsonld", "id": "urn:uuid:page", "type": "AnnotationPage",
            "screenlit:pixelSizeMm": 0.05, "items": [
                note("point", '<circle cx="5" cy="6" r="4"/>', "highlighting"),
                note("polygon", '<polygon points="1,2 30,4 12.5,40"/>', "commenting", "a crack \u2014 fissure"),
                note("ruler", '<polyline points="1,2 30,4 12.5,40"/>', "describing", "length 1.5 mm", "length"),
                note("area", '<polygon points="1,2 30,4 12.5,40"/>', "describing", "area 1.5 mm\u00b2", "area"),
                note("scale", '<polyline points="0,0 200,0"/>', "describing", "10 mm on the ruler: scale 10 mm", "scale")]}
    put("notes", "page.json", json.dumps(page, indent=1).encode())
    put("notes", "empty.json", b'{"type": "AnnotationPage", "items": []}')
    calib = os.path.join(root, "sample_configs", "ocio-graycard")
    put("ocio", "config.ocio", b"\0" + open(os.path.join(calib, "config.ocio"), "rb").read())
    put("ocio", "graycard.clf", b"\1" + open(os.path.join(calib, "graycard.clf"), "rb").read())
    shutil.rmtree(work)
