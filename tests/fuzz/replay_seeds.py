#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""The fuzz targets on their seeds (ctest fuzz.seeds): make_seeds.py writes a valid file of every
layout each parser knows (and the tools' own files, from the built screenlit), and every one must
read cleanly through its target — a target that refuses its own seeds fuzzes nothing.
usage: replay_seeds.py FUZZ_REPLAY SCREENLIT WORKDIR SOURCE_DIR"""
import os
import shutil
import subprocess
import sys

replay, sl, work, src = sys.argv[1:5]
shutil.rmtree(work, ignore_errors=True)
subprocess.run(["/usr/bin/python3", os.path.join(src, "tests/fuzz/make_seeds.py"), work, sl], check=True,
               stdout=subprocess.DEVNULL)
env = dict(os.environ, SCREENLIT_FUZZ_PLAN=os.path.join(work, "partplan"),
           SCREENLIT_FUZZ_WEB_PLANES=os.path.join(work, "planes"),
           SCREENLIT_FUZZ_OCIO=os.path.join(src, "sample_configs/ocio-graycard"))
targets = "rti ptm web rexr plugin lp capture config ocio plan part dome lights notes".split()
bad = 0
for t in targets:
    seeds = sorted(os.path.join(work, t, f) for f in os.listdir(os.path.join(work, t)))
    if not seeds:
        print("FAIL %s: no seeds" % t)
        bad += 1
        continue
    r = subprocess.run([replay, t] + seeds, env=env, capture_output=True, text=True)
    lines = r.stdout.strip().split("\n")
    refused = [l for l in lines if not l.endswith(": read")]
    ok = r.returncode == 0 and len(lines) == len(seeds) and not refused
    print("%s %s: %d seeds%s" % ("ok  " if ok else "FAIL", t, len(seeds), "".join("\n    " + l for l in refused)))
    bad += 0 if ok else 1
sys.exit(1 if bad else 0)
