#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""`screenlit lights` and `fit --spheres`, end to end on the highlight-RTI simulator. Run by ctest:
    test_lights.py SCREENLIT_EXE SAMPLE_CONFIGS_DIR CASE        (CASE: cli | errors)
cli:    a pinhole camera, two black spheres, near lights (35 cm): the .lp's directions within
        1.5° of the truth at the object point, the manifest's positions within 3 % of their distance
        (the issue's target), the debug crops and polar plot; `fit FOLDER --spheres auto` writes the
        lights beside the .rexr and fits the near field, which explains the photos better than the
        same directions as distant lights; an .lp given as input keeps its photo names.
errors: an existing output, a bad --camera, photos without a sphere, a photo without a highlight
        (named, nothing written; --drop-bad leaves it out and says so).
"""
import json
import math
import os
import re
import shutil
import sys
import tempfile

import checks
from checks import check, run

SL, CONFIGS, CASE = sys.argv[1:4]
TMP = tempfile.mkdtemp(prefix="screenlit-lights-")


def read_lp(path):
    lines = open(path).read().split("\n")
    n = int(lines[0])
    out = []
    for l in lines[1:1 + n]:
        t = l.split()
        out.append((" ".join(t[:-3]), tuple(float(v) for v in t[-3:])))
    return out


def angle(a, b):
    d = sum(x * y for x, y in zip(a, b)) / math.sqrt(sum(x * x for x in a) * sum(y * y for y in b))
    return math.degrees(math.acos(max(-1.0, min(1.0, d))))


def simulate(cfg, name, edit=None):
    spec = json.load(open(os.path.join(CONFIGS, cfg)))
    if edit:
        edit(spec)
    path = os.path.join(TMP, name + ".json")
    json.dump(spec, open(path, "w"))
    d = os.path.join(TMP, name)
    run([SL, "simulate", "--dome", path, "--out", d, "--photo-format", "png"])
    return d


def fit_rmse(out):
    m = re.search(r"fit RMSE ([0-9.]+)", out)
    return float(m.group(1)) if m else float("nan")


def case_cli():
    d = simulate("dome_two_spheres.json", "two")
    truth = json.load(open(d + "/lights_truth.json"))
    lp = os.path.join(TMP, "two.lp")
    dbg = os.path.join(TMP, "debug")
    r = run([SL, "lights", d + "/images", "--camera", "focal_mm=50,sensor_mm=36", "--sphere-mm", "40", "-o", lp,
             "--debug", dbg])
    print(r.stdout)
    check("sphere 2:" in r.stdout and "sphere 3:" not in r.stdout, "two spheres found")
    got = read_lp(lp)
    check(len(got) == 24, "an .lp of the 24 photos")
    worst = max(angle(g[1], s["direction"]) for g, s in zip(got, truth["shots"]))
    check(worst <= 1.5, "directions at the object point within 1.5 deg of the truth (worst %.2f)" % worst)
    man = json.load(open(os.path.join(TMP, "two.json")))
    errs = [math.dist(m["light"]["position_mm"], s["position_mm"]) / math.hypot(*s["position_mm"])
            for m, s in zip(man["shots"], truth["shots"])]
    check(max(errs) <= 0.03, "positions within 3 %% of their distance (worst %.2f %%)" % (100 * max(errs)))
    check(abs(man["camera"]["position_mm"][2] - 500) < 10, "the camera 500 mm above the table (%.1f)" %
          man["camera"]["position_mm"][2])
    pngs = [f for f in os.listdir(dbg) if f.endswith(".png")]
    check(len(pngs) == 24 * 2 + 2 and "lights_polar.png" in pngs, "debug: a crop per sphere and photo, the polar plot")

    # One step: photos plus spheres; the lights written beside the output, the near field fitted.
    out = os.path.join(TMP, "auto.rexr")
    r = run([SL, "fit", d + "/images", "--spheres", "auto", "--camera", "focal_mm=50,sensor_mm=36", "--sphere-mm", "40",
             "-o", out])
    check(os.path.exists(out) and os.path.exists(os.path.join(TMP, "auto.lights.lp"))
          and os.path.exists(os.path.join(TMP, "auto.lights.json")), "fit --spheres: the .rexr and its lights beside it")
    near = fit_rmse(r.stdout)
    far = fit_rmse(run([SL, "fit", lp, "-o", os.path.join(TMP, "far.rexr")]).stdout)
    check("near field" in r.stdout and near < 0.9 * far,
          "the positions' near field explains the photos better than distant lights (RMSE %.2f vs %.2f)" % (near, far))

    # An .lp whose directions are to be replaced: the same photos, the same names.
    o = simulate("dome_black_sphere.json", "ortho")
    new = os.path.join(o, "from_spheres.lp")
    run([SL, "lights", o + "/lights.lp", "-o", new])
    a, b = read_lp(o + "/lights.lp"), read_lp(new)
    check([x[0] for x in a] == [x[0] for x in b], "the .lp's photo names kept")
    errs = sorted(angle(x[1], y[1]) for x, y in zip(a, b))
    check(errs[len(errs) // 2] <= 0.5 and errs[-1] <= 1.5,
          "one black sphere, orthographic: median %.2f deg, worst %.2f deg (targets 0.5, 1.5)" % (errs[len(errs) // 2], errs[-1]))

    # A chrome ball (80 px) mirroring a static lamp as well as the light.
    c = simulate("dome_chrome_sphere.json", "chrome")
    r = run([SL, "lights", c + "/images", "-o", c + "/est.lp"])
    check("sphere 1:" in r.stdout and "sphere 2:" not in r.stdout, "one sphere: the white label and the lamp's reflection are not lights")
    a, b = read_lp(c + "/lights.lp"), read_lp(c + "/est.lp")
    errs = sorted(angle(x[1], y[1]) for x, y in zip(a, b))
    check(errs[len(errs) // 2] <= 0.5 and errs[-1] <= 1.5,
          "chrome: median %.2f deg, worst %.2f deg" % (errs[len(errs) // 2], errs[-1]))


def one_line_error(r, *words):
    msg = r.stderr.strip()
    return r.returncode != 0 and msg.count("\n") == 0 and all(w in msg for w in words)


def case_errors():
    o = simulate("dome_black_sphere.json", "ortho", lambda s: s["lights"].update(count=10))
    out = os.path.join(TMP, "l.lp")
    run([SL, "lights", o + "/images", "-o", out])
    r = run([SL, "lights", o + "/images", "-o", out], ok=False)
    check(one_line_error(r, out, "--force"), "an existing output: refused (%s)" % r.stderr.strip())
    r = run([SL, "lights", o + "/images", "--camera", "fisheye", "-o", os.path.join(TMP, "x.lp")], ok=False)
    check(one_line_error(r, "--camera"), "a bad --camera named (%s)" % r.stderr.strip())

    e = simulate("dome_black_sphere.json", "empty", lambda s: (s.update(spheres=[]), s["lights"].update(count=8)))
    r = run([SL, "lights", e + "/images", "-o", os.path.join(TMP, "e.lp")], ok=False)
    check(one_line_error(r, "no sphere found", "--sphere") and not os.path.exists(os.path.join(TMP, "e.lp")),
          "no sphere: where it looked and how to give --sphere (%s)" % r.stderr.strip())

    # The flash did not fire for one photo: a black frame in place of photo 4.
    shutil.copy(e + "/images/003.png", o + "/images/004.png")  # the empty table: no sphere, no highlight
    bad = os.path.join(TMP, "bad.lp")
    r = run([SL, "lights", o + "/images", "-o", bad], ok=False)
    check(r.returncode != 0 and "004.png" in r.stderr and not os.path.exists(bad),
          "a photo without a highlight: named, nothing written (%s)" % r.stderr.strip())
    r = run([SL, "lights", o + "/images", "--drop-bad", "-o", bad])
    check(os.path.exists(bad) and len(read_lp(bad)) == 9 and "left out" in r.stderr and "004.png" in r.stderr,
          "--drop-bad: the .lp without it, and said")


{"cli": case_cli, "errors": case_errors}[CASE]()
shutil.rmtree(TMP, ignore_errors=True)
checks.finish()
