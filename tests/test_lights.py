#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""`screenlit lights` and `fit --spheres`, end to end on the highlight-RTI simulator. Run by ctest:
    test_lights.py SCREENLIT_EXE SAMPLE_CONFIGS_DIR CASE        (CASE: cli | errors | calibrate)
cli:    a pinhole camera, two black spheres, near lights (35 cm): the .lp's directions within
        1.5° of the truth at the object point, the manifest's positions within 3 % of their distance
        (the issue's target), the debug crops and polar plot; `fit FOLDER --spheres auto` writes the
        lights beside the .rexr and fits the near field, which explains the photos better than the
        same directions as distant lights; an .lp given as input keeps its photo names.
calibrate: a monitor rig perturbed by 30 mm and 5°, calibrated from a simulated glossy black sphere
        at the object point: the monitor's pose within 2 mm and 0.5° of the truth, the planned
        lights within 0.3°, and a relief fitted with the calibrated rig's lights relights as the
        one fitted with the true rig's (within the photo noise), where the perturbed rig's does not;
        a shoot that fits no pose: the residual said, nothing written.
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
    m = re.search(r"fits its photos with RMSE ([0-9.]+)", out)
    return float(m.group(1)) if m else float("nan")


def case_cli():
    d = simulate("dome_two_spheres.json", "two")
    truth = json.load(open(d + "/lights_truth.json"))
    lp = os.path.join(TMP, "two_lights.lp")  # (two.json is the rig: the manifest beside must not be it)
    dbg = os.path.join(TMP, "debug")
    r = run([SL, "lights", d + "/images", "--camera", "focal_mm=50,sensor_mm=36", "--sphere-mm", "40", "-o", lp,
             "--debug", dbg])
    print(r.stdout)
    check("sphere 2:" in r.stdout and "sphere 3:" not in r.stdout, "two spheres found")
    got = read_lp(lp)
    check(len(got) == 24, "an .lp of the 24 photos")
    worst = max(angle(g[1], s["direction"]) for g, s in zip(got, truth["shots"]))
    check(worst <= 1.5, "directions at the object point within 1.5 deg of the truth (worst %.2f)" % worst)
    man = json.load(open(os.path.join(TMP, "two_lights.json")))
    errs = [math.dist(m["light"]["position_mm"], s["position_mm"]) / math.hypot(*s["position_mm"])
            for m, s in zip(man["shots"], truth["shots"])]
    check(max(errs) <= 0.03, "positions within 3 %% of their distance (worst %.2f %%)" % (100 * max(errs)))
    check(abs(man["camera"]["position_mm"][2] - 500) < 10, "the camera 500 mm above the table (%.1f)" %
          man["camera"]["position_mm"][2])
    pngs = [f for f in os.listdir(dbg) if f.endswith(".png")]
    check(len(pngs) == 24 * 2 + 2 and "lights_polar.png" in pngs, "debug: a crop per sphere and photo, the polar plot")

    # A report to act on, and --exclude: photo 3 left out, photo 5's light from sphere 2 alone.
    rep, ex = os.path.join(TMP, "two.tsv"), os.path.join(TMP, "two_ex.lp")
    r = run([SL, "lights", d + "/images", "--camera", "focal_mm=50,sensor_mm=36", "-o", ex, "--report", rep,
             "--exclude", "3", "--exclude", "5:1"])
    rows = [l.split("\t") for l in open(rep).read().splitlines()]
    check(rows[0][:4] == ["photo", "file", "sphere1", "sphere2"] and len(rows) == 25,
          "--report: a header and a row per photo (%s)" % rows[0])
    check(rows[3][2] == rows[3][3] == "excluded (--exclude)" and rows[5][2] == "excluded (--exclude)" and
          re.match(r"^[0-9.]+,[0-9.]+", rows[5][3]) and rows[5][4] == "" and rows[5][5] != "none",
          "--report: photo 3 excluded on both spheres, photo 5 on sphere 1 (its light from sphere 2: %s)" % rows[5][5])
    got_ex = read_lp(ex)
    names = [os.path.basename(g[0]) for g in got_ex]
    check(len(got_ex) == 23 and "002.png" not in names and "left out" in r.stderr,
          "--exclude 3: 23 lights written, photo 3 (002.png) left out and said (%d)" % len(got_ex))
    # Sphere 2 alone gives photo 5's light as seen from sphere 2 (the lights are 350 mm away).
    five = [g for g in got_ex if g[0].endswith("004.png")]
    pos, c2 = truth["shots"][4]["position_mm"], truth["spheres"][1]["center_mm"]
    seen = [p - c for p, c in zip(pos, c2)]
    err = angle(five[0][1], seen) if five else -1
    check(len(five) == 1 and 0 <= err <= 1.5, "photo 5 kept, its light from sphere 2: %.2f deg from the truth there" % err)
    r = run([SL, "lights", d + "/images", "-o", os.path.join(TMP, "x.lp"), "--exclude", "99"], ok=False)
    check(r.returncode == 2 and "--exclude 99" in r.stderr, "--exclude out of range: a usage error")

    # The same photos as a camera's JPEGs with EXIF (a 50 mm lens, 35 mm equivalent): the pinhole from it.
    import OpenImageIO as oiio
    jpg = os.path.join(TMP, "jpg")
    os.makedirs(jpg)
    for f in sorted(os.listdir(d + "/images")):
        buf = oiio.ImageBuf(os.path.join(d, "images", f))
        buf.specmod().attribute("Exif:FocalLength", 50.0)
        buf.specmod().attribute("Exif:FocalLengthIn35mmFilm", 50)
        buf.specmod().attribute("compression", "jpeg:97")
        check(buf.write(os.path.join(jpg, f.replace(".png", ".jpg"))), "wrote a JPEG with EXIF")
    r = run([SL, "lights", jpg, "--sphere-mm", "40", "-o", os.path.join(TMP, "exif.lp")])
    man = json.load(open(os.path.join(TMP, "exif.json")))
    errs = [math.dist(m["light"]["position_mm"], s["position_mm"]) / math.hypot(*s["position_mm"])
            for m, s in zip(man["shots"], truth["shots"])]
    check("EXIF" in r.stdout and max(errs) <= 0.03,
          "the camera from EXIF: positions within 3 %% (worst %.2f %%; %s)" % (100 * max(errs), r.stdout.split("\n")[0]))

    # One step: photos plus spheres; the lights written beside the output, the near field fitted.
    # Both fits without the reflectance layer: the glossy spheres' lobes would absorb part of what
    # the two light models differ by, and this check is about the light model.
    out = os.path.join(TMP, "auto.rexr")
    r = run([SL, "fit", d + "/images", "--spheres", "auto", "--camera", "focal_mm=50,sensor_mm=36", "--sphere-mm", "40",
             "-o", out, "--no-reflectance"])
    check(os.path.exists(out) and os.path.exists(os.path.join(TMP, "auto.lights.lp"))
          and os.path.exists(os.path.join(TMP, "auto.lights.json")), "fit --spheres: the .rexr and its lights beside it")
    near = fit_rmse(r.stdout)
    far = fit_rmse(run([SL, "fit", lp, "-o", os.path.join(TMP, "far.rexr"), "--no-reflectance"]).stdout)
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

    r = run([SL, "lights", o + "/lights.lp", "-o", o + "/lights.lp", "--force"], ok=False)
    check(one_line_error(r, "lights.lp"), "the input .lp as the output: refused (%s)" % r.stderr.strip())
    # The manifest beside the .lp exists (someone's): refused before anything is written.
    with open(os.path.join(TMP, "m.json"), "w") as f:
        f.write("{}\n")
    r = run([SL, "lights", o + "/images", "--intensity-roi", "300,40,60,40", "-o", os.path.join(TMP, "m.lp")], ok=False)
    check(one_line_error(r, "m.json", "--force") and not os.path.exists(os.path.join(TMP, "m.lp"))
          and open(os.path.join(TMP, "m.json")).read() == "{}\n",
          "an existing manifest beside the .lp: kept, no .lp written (%s)" % r.stderr.strip())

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


def rotate(v, axis, deg):
    a = math.radians(deg)
    n = math.sqrt(sum(x * x for x in axis))
    k = [x / n for x in axis]
    c = [k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]]
    d = sum(x * y for x, y in zip(k, v))
    return [v[i] * math.cos(a) + c[i] * math.sin(a) + k[i] * d * (1 - math.cos(a)) for i in range(3)]


def relit_rms(a, b, lights):
    import numpy as np
    import OpenImageIO as oiio
    out = []
    for i, l in enumerate(lights):
        pa, pb = os.path.join(TMP, "ra%d.exr" % i), os.path.join(TMP, "rb%d.exr" % i)
        run([SL, "relight", a, "--light", l, "-o", pa, "--force"])
        run([SL, "relight", b, "--light", l, "-o", pb, "--force"])
        x = oiio.ImageBuf(pa).get_pixels(oiio.FLOAT)
        y = oiio.ImageBuf(pb).get_pixels(oiio.FLOAT)
        out.append(float(np.sqrt(np.mean((x - y) ** 2))) * 255)
    return max(out)


def moved_rig(cfg, moves):
    """The rig with monitor i's centre moved by moves[i][0] (mm) and its normal and up turned 5 deg
    about the axis moves[i][1]."""
    out = json.loads(json.dumps(cfg))
    for mon, (dv, ax) in zip(out["monitors"], moves):
        mon["center_mm"] = [a + b for a, b in zip(mon["center_mm"], dv)]
        mon["normal"], mon["up"] = rotate(mon["normal"], ax, 5), rotate(mon["up"], ax, 5)
    return out


def ball_shoot(rig_path, out):
    """A glossy black ball (4 % diffuse, a 5 % specular lobe) at the object point, shot on the rig."""
    run([SL, "simulate", "--config", rig_path, "--scene", "sphere", "--material", "glossy", "--specular", "0.05",
         "--shininess", "300", "--albedo-scale", "0.04", "--noise", "0.003", "--quantize", "--photo-format", "png",
         "--out", out])


def case_calibrate():
    rig = json.load(open(os.path.join(CONFIGS, "single_monitor.json")))
    rig["photo_extension"] = "exr"  # as the simulator writes them
    rig_p = os.path.join(TMP, "rig.json")
    json.dump(rig, open(rig_p, "w"))
    true = os.path.join(TMP, "true.json")
    shoot_rig = dict(rig, patches={"grid": {"rows": 4, "cols": 6, "fill": 0.3}})  # small patches for the shoot
    json.dump(shoot_rig, open(true, "w"))
    perturbed = os.path.join(TMP, "perturbed.json")
    json.dump(moved_rig(rig, [([20, -15, 16.6], [1, 2, 0.5])]), open(perturbed, "w"))  # 30.0 mm, 5 deg
    shoot = os.path.join(TMP, "shoot")
    ball_shoot(true, shoot)
    cal = os.path.join(TMP, "calibrated.json")
    r = run([SL, "calibrate", "--config", perturbed, "--capture", shoot, "--sphere-mm", "48", "-o", cal])
    print(r.stdout)
    got, want = json.load(open(cal))["monitors"][0], rig["monitors"][0]
    moved = math.dist(got["center_mm"], want["center_mm"])
    turned = max(angle(got["normal"], want["normal"]), angle(got["up"], want["up"]))
    check(moved <= 2.0 and turned <= 0.5, "monitor pose within 2 mm and 0.5 deg of the truth (%.2f mm, %.3f deg)" % (moved, turned))
    check(abs(json.load(open(cal))["camera"]["field_width_mm"] - 80) < 0.8, "the field width from the sphere's size")
    # The planned lights of the calibrated rig against the true rig's.
    plans = {}
    for name, cfg in (("true", rig_p), ("cal", cal), ("bad", perturbed)):
        plans[name] = os.path.join(TMP, "plan_" + name)
        run([SL, "plan", "--config", cfg, "--out", plans[name]])
    lights = {k: read_lp(v + "/lights.lp") for k, v in plans.items()}
    worst = max(angle(a[1], b[1]) for a, b in zip(lights["true"], lights["cal"]))
    check(worst <= 0.3, "lights of the calibrated rig within 0.3 deg of the truth (worst %.3f)" % worst)
    # A relief shot on the true rig, fitted with each rig's lights.
    photos = os.path.join(TMP, "relief")
    run([SL, "simulate", "--config", rig_p, "--scene", "relief", "--material",
         "matte", "--noise", "0.003", "--out", photos])
    fits = {}
    for name, d in plans.items():
        shutil.rmtree(os.path.join(d, "images"), ignore_errors=True)
        shutil.copytree(os.path.join(photos, "images"), os.path.join(d, "images"))
        fits[name] = os.path.join(TMP, name + ".rexr")
        run([SL, "fit", d + "/capture.json", "-o", fits[name]])
    probe = ["0.3,0.2,0.93", "-0.5,0.1,0.86", "0.1,-0.6,0.8"]
    d_cal, d_bad = relit_rms(fits["true"], fits["cal"], probe), relit_rms(fits["true"], fits["bad"], probe)
    check(d_cal <= 0.77 and d_cal < 0.25 * d_bad,
          "relit from the calibrated rig as from the true rig: %.3f of 255 (the photo noise 0.77), the perturbed rig %.2f" %
          (d_cal, d_bad))
    # Two monitors flanking the camera, both moved: each its own pose.
    dual = json.load(open(os.path.join(CONFIGS, "dual_monitor.json")))
    dual["patches"] = {"grid": {"rows": 3, "cols": 4, "fill": 0.3}}
    for mon in dual["monitors"]:  # the configured defaults, explicit
        n = [-x / math.hypot(*mon["center_mm"]) for x in mon["center_mm"]]
        u = mon.get("up", [0, 1, 0])
        d = sum(a * b for a, b in zip(u, n))
        u = [a - d * b for a, b in zip(u, n)]
        mon["normal"], mon["up"] = n, [x / math.hypot(*u) for x in u]
    dual_true = os.path.join(TMP, "dual_true.json")
    json.dump(dual, open(dual_true, "w"))
    dual_bad = os.path.join(TMP, "dual_bad.json")
    json.dump(moved_rig(dual, [([20, -15, 16.6], [1, 2, 0.5]), ([-10, 25, -12], [-2, 1, 1])]), open(dual_bad, "w"))
    dshoot = os.path.join(TMP, "dual_shoot")
    ball_shoot(dual_true, dshoot)
    dcal = os.path.join(TMP, "dual_cal.json")
    run([SL, "calibrate", "--config", dual_bad, "--capture", dshoot, "--sphere-mm", "48", "-o", dcal])
    for i, (g, w) in enumerate(zip(json.load(open(dcal))["monitors"], dual["monitors"])):
        mm, deg = math.dist(g["center_mm"], w["center_mm"]), max(angle(g["normal"], w["normal"]), angle(g["up"], w["up"]))
        check(mm <= 2.0 and deg <= 0.5, "two monitors: monitor %d within 2 mm and 0.5 deg (%.2f mm, %.3f deg)" % (i, mm, deg))

    # Photos that are not where the plan put its patches (shuffled): the highlights fit no pose.
    mixed = os.path.join(TMP, "mixed")
    shutil.copytree(shoot, mixed)
    files = sorted(f for f in os.listdir(mixed + "/images") if f != "black.png")
    for a, b in zip(files, files[7:] + files[:7]):
        shutil.copy(os.path.join(shoot, "images", b), os.path.join(mixed, "images", a))
    out = os.path.join(TMP, "mixed_cal.json")
    r = run([SL, "calibrate", "--config", perturbed, "--capture", mixed, "--sphere-mm", "48", "-o", out], ok=False)
    check(one_line_error(r, "fit no pose", "deg RMS") and not os.path.exists(out),
          "shuffled photos: the residual said, nothing written (%s)" % r.stderr.strip())


{"cli": case_cli, "errors": case_errors, "calibrate": case_calibrate}[CASE]()
shutil.rmtree(TMP, ignore_errors=True)
checks.finish()
