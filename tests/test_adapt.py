#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Adaptive capture (`screenlit adapt`), end to end. Run by ctest with Debian's Python:
    test_adapt.py SCREENLIT_EXE CONFIG CASE        (CASE: targets | folder | errors)
targets: the issue's targets on the single-monitor sample config at threshold 4 — a matte
         sphere stops with fewer photos and no higher order than a glossy one; the glossy one
         takes at least two rounds; each ends under the threshold or says why not.
folder:  a real shoot round by round through --capture-dir, the photographer played by the
         simulator: waits for photos (exit 3), is idempotent, picks up the photos, continues,
         and rejects photos that do not match the plan without losing any.
errors:  bad thresholds, a monitor too small for the patches, a folder from another config.
"""
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile

import OpenImageIO as oiio

import checks
from checks import check

SL, CONFIG, CASE = sys.argv[1:4]
ENV = dict(os.environ, SCREENLIT_NO_PROGRESS="1")


def run(args):
    r = subprocess.run(args, env=ENV, capture_output=True, text=True)
    print("$ " + " ".join(args) + "\n" + r.stdout + r.stderr)
    return r


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def one_line_error(r, text, what):
    err = r.stdout + r.stderr
    # A usage error (the line ends "(see screenlit CMD --help)") exits 2, any other 1 (docs/cli.md).
    code = 2 if "--help)" in err else 1
    check(r.returncode == code and err.startswith("screenlit: error: ") and err.count("\n") == 1 and text in err,
          "%s: %r" % (what, err.strip()))


def shoot(round_dir, material, tmp):
    """The photographer: render the round's manifest with the simulator (the same patches,
    the intensity unit of the whole capture) and save the photos under the planned names."""
    cj = json.load(open(round_dir + "/capture.json"))
    cfg = cj["config"]
    cfg["patches"] = {"list": [{"monitor": s["patch"]["monitor"], "rect_px": s["patch"]["rect_px"]}
                               for s in cj["shots"]]}
    cfg["irradiance_unit"] = cj["irradiance_unit"]
    cfg["black_frame"] = cj["black_frame"] is not None
    open(tmp + "/round_cfg.json", "w").write(json.dumps(cfg))
    shutil.rmtree(tmp + "/render", ignore_errors=True)
    r = run([SL, "simulate", "--config", tmp + "/round_cfg.json", "--scene", "sphere", "--material", material,
             "--noise", "0.002", "--out", tmp + "/render"])
    assert r.returncode == 0
    for i, s in enumerate(cj["shots"]):
        img = oiio.ImageBuf(tmp + "/render/images/%03d.exr" % i).get_pixels(oiio.FLOAT) * s.get("exposure", 1.0)
        out = oiio.ImageOutput.create(round_dir + "/" + s["file"])
        out.open(round_dir + "/" + s["file"], oiio.ImageSpec(img.shape[1], img.shape[0], 3, "float"))
        out.write_image(img)
        out.close()
    if cj["black_frame"]:
        shutil.copy(tmp + "/render/images/black.exr", round_dir + "/" + cj["black_frame"]["file"])
    return [s["file"] for s in cj["shots"]]


tmp = tempfile.mkdtemp(prefix="screenlit-adapt-")
try:
    if CASE == "targets":
        res = {}
        for m in ("matte", "glossy"):
            r = run([SL, "adapt", "--config", CONFIG, "--scene", "sphere", "--material", m, "--threshold", "4",
                     "--out", tmp + "/" + m])
            table = rows(tmp + "/" + m + "/adapt.csv")
            check(list(table[0].keys()) == ["iteration", "order", "samples", "rmse"], "adapt.csv columns")
            res[m] = (r, table)
            check(os.path.exists(tmp + "/" + m + "/adapt.rexr") and os.path.exists(tmp + "/" + m + "/adapt.png"),
                  m + ": the .rexr and the plot are written")
            last = table[-1]
            if r.returncode == 0:
                check(float(last["rmse"]) <= 4 and "done: rmse" in r.stdout, m + ": ends under the threshold")
            else:
                check(r.returncode == 4 and "stopped above the threshold" in r.stdout and
                      ("maximum of" in r.stdout or "no longer help" in r.stdout or "smaller than" in r.stdout),
                      m + ": says plainly why it stopped above the threshold")
        (rm, tm), (rg, tg) = res["matte"], res["glossy"]
        check(rm.returncode == 0, "the matte sphere reaches the threshold")
        check(int(tm[-1]["samples"]) < int(tg[-1]["samples"]), "matte stops with fewer photos (%s < %s)"
              % (tm[-1]["samples"], tg[-1]["samples"]))
        check(int(tm[-1]["order"]) <= int(tg[-1]["order"]), "matte ends at no higher order")
        check(len(tg) >= 2, "the glossy sphere takes at least two rounds (%d)" % len(tg))
        # Each round brings more photos; the error falls from the first round to the best one.
        for t in (tm, tg):
            s = [int(x["samples"]) for x in t]
            check(s == sorted(s) and len(set(s)) == len(s), "samples grow every round %s" % s)
        check(min(float(x["rmse"]) for x in tg) < 0.5 * float(tg[0]["rmse"]),
              "glossy: the best round halves the first round's error")
        truth = rows(tmp + "/glossy/adapt_truth.csv")
        check(len(truth) == len(tg) and float(truth[-1]["truth_rmse"]) > 0, "adapt_truth.csv per round")
    elif CASE == "folder":
        cfg = json.load(open(CONFIG))
        cfg["photo_extension"] = "exr"
        open(tmp + "/rig.json", "w").write(json.dumps(cfg))
        d = tmp + "/shoot"
        cmd = [SL, "adapt", "--config", tmp + "/rig.json", "--capture-dir", d, "--threshold", "4"]
        r = run(cmd)
        check(r.returncode == 3 and "waiting for photos: round 1" in r.stdout, "round 1 planned, waiting (exit 3)")
        pats = sorted(os.listdir(d + "/round_1/patterns"))
        check(len(pats) == 9 and "black.png" in pats, "round 1: 8 patterns and the black one (%d)" % len(pats))
        spec = oiio.ImageInput.open(d + "/round_1/patterns/000.png").spec()
        check((spec.width, spec.height) == (1680, 1050), "patterns at the monitor's resolution")
        state = open(d + "/adapt.json").read()
        r = run(cmd)
        check(r.returncode == 3 and open(d + "/adapt.json").read() == state, "idempotent while waiting")
        # A stray file in images/: refused, nothing changes.
        open(d + "/round_1/images/IMG_1234.exr", "w").write("x")
        one_line_error(run(cmd), "IMG_1234.exr: not a photo of this round's plan", "a stray photo")
        os.remove(d + "/round_1/images/IMG_1234.exr")
        files = shoot(d + "/round_1", "matte", tmp)
        # Half a shoot: still waiting, says how many are missing.
        moved = d + "/round_1/images/" + os.path.basename(files[-1])
        os.rename(moved, tmp + "/held.exr")
        r = run(cmd)
        check(r.returncode == 3 and "shoot 1 of 9" in r.stdout, "one photo missing: still waiting")
        os.rename(tmp + "/held.exr", moved)
        # A photo of the wrong size: an error naming it, the round not fitted, photos kept.
        keep = open(moved, "rb").read()
        buf = oiio.ImageBuf(oiio.ImageSpec(100, 80, 3, "float"))
        buf.write(moved)
        r = run(cmd)
        one_line_error(r, "size 100x80", "a photo of the wrong size")
        check(json.load(open(d + "/adapt.json"))["rounds"][0]["rmse"] is None, "the round is not fitted")
        open(moved, "wb").write(keep)
        before = {f: os.path.getmtime(d + "/round_1/" + f) for f in files}
        r = run(cmd)
        check(r.returncode == 3 and "round 2" in r.stdout, "round 1 fitted, round 2 planned")
        check(all(os.path.getmtime(d + "/round_1/" + f) == before[f] for f in files), "photos untouched")
        check("exposure" in r.stdout, "round 2 says which exposure to shoot at")
        for k in range(2, 6):
            rd = d + "/round_%d" % k
            if not os.path.isdir(rd):
                break
            shoot(rd, "matte", tmp)
            r = run(cmd)
            if r.returncode != 3:
                break
        check(r.returncode == 0 and "done" in r.stdout, "the matte shoot reaches the threshold")
        t = rows(d + "/adapt.csv")
        cj = json.load(open(d + "/capture.json"))
        check(len(cj["shots"]) == int(t[-1]["samples"]) and cj["black_frame"]["file"] == "round_1/images/black.exr",
              "capture.json holds every round's shots and the one black frame")
        check(os.path.exists(d + "/adapt.rexr"), "the final .rexr")
        # The finished folder re-runs to the same answer.
        r2 = run(cmd)
        check(r2.returncode == 0 and rows(d + "/adapt.csv") == t, "a finished shoot re-runs to the same answer")
    elif CASE == "errors":
        one_line_error(run([SL, "adapt", "--config", CONFIG, "--out", tmp + "/a", "--threshold", "0"]),
                       "--threshold 0", "threshold 0")
        one_line_error(run([SL, "adapt", "--config", CONFIG, "--out", tmp + "/a", "--threshold", "-2"]),
                       "must be a positive RMSE", "negative threshold")
        check(not os.path.exists(tmp + "/a/round_1"), "nothing planned on a bad threshold")
        cfg = json.load(open(CONFIG))
        cfg["monitors"][0]["resolution_px"] = [40, 25]
        cfg["patches"] = {"grid": {"rows": 1, "cols": 1}}
        open(tmp + "/tiny.json", "w").write(json.dumps(cfg))
        one_line_error(run([SL, "adapt", "--config", tmp + "/tiny.json", "--out", tmp + "/b"]),
                       "the monitors are too small", "a monitor too small for the patches")
        r = run([SL, "adapt", "--config", CONFIG, "--capture-dir", tmp + "/c"])
        check(r.returncode == 3, "a shoot started")
        one_line_error(run([SL, "adapt", "--config", tmp + "/tiny.json", "--capture-dir", tmp + "/c"]),
                       "started with another configuration", "a folder from another configuration")
        one_line_error(run([SL, "adapt", "--config", CONFIG, "--capture-dir", tmp + "/c", "--scene", "sphere"]),
                       "--scene and --material belong to the simulated source", "scene with a capture folder")
    else:
        raise SystemExit("unknown case " + CASE)
finally:
    shutil.rmtree(tmp, ignore_errors=True)
checks.finish()
