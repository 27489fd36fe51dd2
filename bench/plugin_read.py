#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Relit-on-load cost of the OIIO plugin against reading the same file's channels as a
plain EXR through the same API, in one process.
    bench/plugin_read.py FILE.rexr [PLUGIN_DIR]     (default: dist/lib/screenlit/oiio-plugins)
Make a 12 MP file with: bench/fit_speed.sh && dist/bin/screenlit fit build/bench-fit/photos/lights.lp -o big.rexr
"""
import os
import shutil
import sys
import tempfile
import time

import OpenImageIO as oiio

src = sys.argv[1]
here = os.path.dirname(os.path.abspath(__file__))
plugin_dir = sys.argv[2] if len(sys.argv) > 2 else os.path.join(here, "..", "dist", "lib", "screenlit", "oiio-plugins")
oiio.attribute("plugin_searchpath", plugin_dir)
tmp = tempfile.mkdtemp()
plain = os.path.join(tmp, "same.exr")
shutil.copy(src, plain)


def best(f, n=3):
    t = 1e30
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        t = min(t, time.perf_counter() - t0)
    return t


def read_relit():
    i = oiio.ImageInput.open(src + "?light=0.3,0.2,0.93")
    assert i is not None and i.format_name() == "rexr", oiio.geterror()
    i.read_image(0, 0, 0, 3, "float")
    i.close()


def read_plain():
    i = oiio.ImageInput.open(plain)
    assert i.format_name() == "openexr"
    s = i.spec()
    i.read_image(0, 0, 0, s.nchannels, "float")
    i.close()


i = oiio.ImageInput.open(plain)
s = i.spec()
i.close()
tp, tr = best(read_plain), best(read_relit)
print("file          %s: %d x %d, %d channels (%.1f MP)" % (src, s.width, s.height, s.nchannels, s.width * s.height / 1e6))
print("plain EXR     %.3f s  (all channels as float, openexr reader)" % tp)
print("relit (rexr)  %.3f s  (RGB relit on load, plugin)" % tr)
print("ratio         %.3f  (target <= 1.5, goal 1.1)" % (tr / tp))
shutil.rmtree(tmp)
