#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Seed corpora for the fuzz targets: small valid files of every layout the readers know
(8x4 pixels), written from the rti-math notes' layouts. usage: make_seeds.py OUT_DIR"""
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
    ref = [-1] * n
    ref[1] = 0
    over = [0] * n
    over[2] = 1
    body = b"90\n" + ints([0] * n) * 3 + ints(range(n)) + ints(ref) + ints([len(s) for s in streams]) + ints(over)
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
