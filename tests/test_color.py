#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Colour end to end: a gray card photographed under a tinted monitor white becomes an OCIO
config (`screenlit graycard`) that OCIO's own tools accept and that brings the card to its
reflectance; a capture photographed under the same tint, fitted through that config, gets
the true albedo back. Run by ctest with Debian's Python:
    test_color.py SCREENLIT_EXE CONFIG CASE        (CASE: card | fit | sim | errors)
The `sim` case runs the whole chain inside the simulator: a warm monitor white and a gray
card on the table (sample_configs/single_monitor_graycard.json), 8-bit sRGB photos,
`graycard capture.json`, a rig config naming the calibration, a shoot, a fit with no flags.
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import OpenImageIO as oiio

import checks
from checks import check, run, srgb_encode

SL, CONFIG, CASE = sys.argv[1:4]
ENV = dict(os.environ, SCREENLIT_NO_PROGRESS="1")
ENV.pop("OCIO", None)
checks.ENV = ENV
TINT = np.array([1.3, 1.0, 0.62], np.float32)  # a warm webcam white balance under a bluish monitor


def write_png8(path, linear):
    out = oiio.ImageOutput.create(path)
    h, w = linear.shape[:2]
    out.open(path, oiio.ImageSpec(w, h, 3, "uint8"))
    out.write_image(np.round(srgb_encode(linear) * 255).astype(np.uint8))
    out.close()


def read(path):
    return oiio.ImageBuf(path).get_pixels(oiio.FLOAT)


EXPOSURE = 0.6  # keeps the brightest sphere pixels (albedo 0.72 x 1.3 tint) below clipping


def card_photo(path, exposure=EXPOSURE, clip_speck=True):
    rng = np.random.default_rng(7)
    a = np.full((150, 200, 3), 0.05, np.float32)
    a[40:100, 60:140] = 0.18 * exposure * TINT * (1 + 0.01 * rng.standard_normal((60, 80, 1)))
    if clip_speck:
        a[70:74, 100:104] = 1.0  # a specular speck: clipped, must be rejected
    write_png8(path, a)


tmp = tempfile.mkdtemp(prefix="screenlit-color-")
try:
    card = tmp + "/card.png"
    card_photo(card)
    if CASE == "card":
        r = run([SL, "graycard", card, "--roi", "60,40,80,60", "--out", tmp + "/cal"])
        print(r.stdout)
        cfg = tmp + "/cal/config.ocio"
        for f in ("config.ocio", "graycard.clf", "graycard.json"):
            check(os.path.exists(tmp + "/cal/" + f), "graycard writes " + f)
        oc = subprocess.run(["ociocheck", "--iconfig", cfg], capture_output=True, text=True)
        check(oc.returncode == 0 and "Tests complete" in oc.stdout + oc.stderr
              and "ERROR" not in oc.stdout + oc.stderr, "ociocheck accepts the config")
        # oiiotool, through the config: the card comes out at 0.18 in every channel (±1.5%).
        run(["oiiotool", "--colorconfig", cfg, card, "--colorconvert", "capture", "linear",
             "-o", tmp + "/lin.exr"])
        lin = read(tmp + "/lin.exr")[45:65, 65:95].reshape(-1, 3).mean(axis=0)
        print("card through the config:", lin)
        check(np.all(np.abs(lin / 0.18 - 1) < 0.015), "card -> 0.18 +-1.5%% per channel (got %s)" % lin)
        j = json.load(open(tmp + "/cal/graycard.json"))
        check(j["pixels_rejected"] >= 16, "the clipped speck is rejected (%d)" % j["pixels_rejected"])
        # gains = 0.18 / (0.18 * exposure * tint); 8-bit sRGB steps limit them to ~0.5%.
        want = 1 / (EXPOSURE * TINT)
        check(np.allclose(j["gains"], want, rtol=0.01), "gains %s vs %s" % (j["gains"], want))
        # Through the display: linear 0.18 -> sRGB 0.4614.
        run(["oiiotool", "--colorconfig", cfg, tmp + "/lin.exr", "--ociodisplay", "sRGB", "Standard",
             "-o", tmp + "/disp.exr"])
        d = read(tmp + "/disp.exr")[45:65, 65:95].reshape(-1, 3).mean(axis=0)
        check(np.all(np.abs(d - 0.4614) < 0.01), "display sRGB/Standard encodes 0.18 as 0.4614 (got %s)" % d)
    elif CASE == "fit":
        run([SL, "graycard", card, "--roi", "60,40,80,60", "--out", tmp + "/cal"])
        cfg = tmp + "/cal/config.ocio"
        run([SL, "simulate", "--config", CONFIG, "--scene", "sphere", "--material", "matte", "--out", tmp + "/sim"])
        # The same capture as a webcam would record it: tinted, exposed like the card, 8-bit sRGB.
        lines = open(tmp + "/sim/lights.lp").read().split("\n")
        os.makedirs(tmp + "/cam")
        out = [lines[0]]
        for ln in lines[1:]:
            if not ln.strip():
                continue
            f, x, y, z = ln.split()
            name = os.path.splitext(os.path.basename(f))[0] + ".png"
            write_png8(tmp + "/cam/" + name, read(tmp + "/sim/" + f) * EXPOSURE * TINT)
            out.append(" ".join([name, x, y, z]))
        open(tmp + "/cam/lights.lp", "w").write("\n".join(out) + "\n")
        run([SL, "fit", tmp + "/cam/lights.lp", "--ocio-config", cfg, "--input-colorspace", "capture",
             "-o", tmp + "/cal.rexr"])
        run([SL, "fit", tmp + "/cam/lights.lp", "-o", tmp + "/raw.rexr"])
        run([SL, "fit", tmp + "/sim/lights.lp", "-o", tmp + "/ref.rexr"])  # the untinted linear photos
        info = run([SL, "info", tmp + "/cal.rexr"]).stdout
        check("capture (OCIO" in info, "the .rexr records the input colour space")
        run([SL, "relight", tmp + "/ref.rexr", "--mode", "albedo", "-o", tmp + "/ref_a.exr"])
        truth = read(tmp + "/ref_a.exr")[86:106, 118:138].reshape(-1, 3).mean(axis=0)
        for name, expect_ok in (("cal", True), ("raw", False)):
            run([SL, "relight", tmp + "/" + name + ".rexr", "--mode", "albedo", "-o", tmp + "/" + name + "_a.exr"])
            a = read(tmp + "/" + name + "_a.exr")[86:106, 118:138].reshape(-1, 3).mean(axis=0)
            err = np.abs(a / truth - 1)
            print(name, "albedo", a, "truth", truth, "relative error", err)
            if expect_ok:
                # Calibration undoes tint and exposure: the albedo is that of the untinted linear
                # photos, up to 8-bit sRGB steps and the 1% card noise.
                check(np.all(err < 0.015), "calibrated fit recovers the albedo within 1.5%% (%s)" % err)
            else:
                check(np.any(err > 0.2), "without calibration the tint stays (%s)" % err)
        # eval through the same decode: the calibrated model predicts its own photos well,
        # in the calibrated space (the sphere capture's fit RMSE is ~1 on 0-255).
        ev = run([SL, "eval", tmp + "/cal.rexr", tmp + "/cam/lights.lp", "--ocio-config", cfg,
                  "--input-colorspace", "capture"]).stdout
        rm = float(ev.strip().split("\n")[-1].split()[1])
        check(rm < 4.0, "eval through the calibration: rmse %.3f < 4" % rm)
        # A display-encoded relight through the config.
        run([SL, "relight", tmp + "/cal.rexr", "--ocio-config", cfg, "--display", "sRGB", "--view", "Standard",
             "-o", tmp + "/r.png"])
        check(os.path.exists(tmp + "/r.png"), "relight writes a display-encoded PNG through OCIO")
    elif CASE == "sim":
        gc_cfg = os.path.join(os.path.dirname(CONFIG), "single_monitor_graycard.json")
        white = np.array(json.load(open(gc_cfg))["monitors"][0]["white_rgb"])
        sim = [SL, "simulate", "--scene", "relief", "--material", "matte", "--photo-format", "png",
               "--noise", "0.004"]
        # 1. The calibration shoot: the card lies on the table in every photo.
        run(sim + ["--config", gc_cfg, "--out", tmp + "/calshoot"])
        r = run([SL, "graycard", tmp + "/calshoot/capture.json", "--out", tmp + "/calib"])
        print(r.stdout)
        j = json.load(open(tmp + "/calib/graycard.json"))
        check(j.get("black_frame", "").endswith("black.png"), "graycard subtracts the capture's black frame")
        # The gains undo the monitor's white exactly (1/white_rgb): the card is flat on the
        # object plane, where the light field the fit uses is exact. 8-bit steps, dithered by
        # the noise, leave ~0.2%.
        want = 1 / white
        check(np.allclose(j["gains"], want, rtol=0.01), "gains %s vs 1/white_rgb %s (1%%)" % (j["gains"], want))
        # 2. The rig's config names the calibration; every shoot after that uses it.
        rig = json.load(open(gc_cfg))
        rig["color"] = {"ocio_config": "calib/config.ocio", "input_colorspace": "capture"}
        json.dump(rig, open(tmp + "/rig.json", "w"), indent=1)
        run(sim + ["--config", tmp + "/rig.json", "--seed", "2", "--out", tmp + "/shoot"])
        cj = json.load(open(tmp + "/shoot/capture.json"))
        check(cj.get("color", {}).get("ocio_config") == "../calib/config.ocio",
              "capture.json names the calibration relative to itself (%s)" % cj.get("color"))
        r = run([SL, "fit", tmp + "/shoot/capture.json", "-o", tmp + "/cal.rexr"])
        check("capture (OCIO" in r.stdout, "fit decodes through the capture's calibration: " + r.stdout.split("\n")[0])
        run([SL, "fit", tmp + "/shoot/capture.json", "--input-colorspace", "sRGB", "-o", tmp + "/raw.rexr"])
        # 3. The reference: the same rig with a neutral white, no calibration.
        ref = json.load(open(gc_cfg))
        del ref["monitors"][0]["white_rgb"]
        json.dump(ref, open(tmp + "/neutral.json", "w"), indent=1)
        run(sim + ["--config", tmp + "/neutral.json", "--seed", "2", "--out", tmp + "/neutral"])
        run([SL, "fit", tmp + "/neutral/capture.json", "-o", tmp + "/ref.rexr"])
        albedo = {}
        for name in ("cal", "raw", "ref"):
            run([SL, "relight", tmp + "/" + name + ".rexr", "--mode", "albedo", "-o", tmp + "/" + name + "_a.exr"])
            albedo[name] = read(tmp + "/" + name + "_a.exr")[60:130, 90:170].reshape(-1, 3).mean(axis=0)
        truth = read(tmp + "/shoot/truth/albedo.exr")[60:130, 90:170].reshape(-1, 3).mean(axis=0)
        for name in ("cal", "raw"):
            err = albedo[name] / albedo["ref"] - 1
            print(name, "albedo", albedo[name], "neutral-rig fit", albedo["ref"], "truth", truth, "rel", err)
        err = np.abs(albedo["cal"] / albedo["ref"] - 1)
        check(np.all(err < 0.015), "calibrated albedo = the neutral rig's within 1.5%% (%s)" % err)
        raw = albedo["raw"] / albedo["ref"]
        check(np.allclose(raw, white, rtol=0.02), "uncalibrated albedo keeps the tint %s (%s)" % (white, raw))
        # The eval of the calibrated model decodes the shoot the same way, so it scores like the
        # neutral rig's model on its own shoot (same geometry and near-field error; the blue
        # gain of 1.57 amplifies 8-bit steps and noise, hence the 25% allowance).
        def rmse(args):
            return float(run([SL, "eval"] + args).stdout.strip().split("\n")[-1].split()[1])
        rm_cal = rmse([tmp + "/cal.rexr", tmp + "/shoot/capture.json"])
        rm_ref = rmse([tmp + "/ref.rexr", tmp + "/neutral/capture.json"])
        check(rm_cal < 1.25 * rm_ref, "eval through the capture's calibration: rmse %.3f vs neutral rig %.3f"
              % (rm_cal, rm_ref))
        # A calibration the capture names but that is gone: one-line error naming the capture.
        shutil.rmtree(tmp + "/calib")
        r = run([SL, "fit", tmp + "/shoot/capture.json", "-o", tmp + "/gone.rexr"], ok=False)
        err = r.stdout + r.stderr
        check(r.returncode != 0 and "capture.json: color:" in err and err.count("\n") == 1,
              "missing calibration: %r" % err.strip())
    elif CASE == "errors":
        def one_line_error(r, text, what):
            err = r.stdout + r.stderr
            check(r.returncode != 0 and err.startswith("screenlit: error: ") and err.count("\n") == 1
                  and text in err, "%s: %r" % (what, err.strip()))
        one_line_error(run([SL, "graycard", card, "--roi", "150,100,80,60", "--out", tmp + "/o"], ok=False),
                       "is not inside the 200x150 image", "ROI outside the image")
        one_line_error(run([SL, "graycard", card, "--roi", "60,40,80", "--out", tmp + "/o"], ok=False),
                       "is not x,y,w,h", "malformed ROI")
        bright = tmp + "/bright.png"
        card_photo(bright, exposure=20.0)
        one_line_error(run([SL, "graycard", bright, "--roi", "60,40,80,60", "--out", tmp + "/o"], ok=False),
                       "the gray card is clipped", "clipped card")
        black = tmp + "/black.png"
        write_png8(black, np.zeros((50, 50, 3), np.float32))
        one_line_error(run([SL, "graycard", black, "--roi", "10,10,20,20", "--out", tmp + "/o"], ok=False),
                       "the gray card is black", "black card")
        check(not os.path.exists(tmp + "/o"), "nothing written on errors")
        # A strongly coloured target: a warning, but a config.
        red = tmp + "/red.png"
        a = np.full((50, 50, 3), 0.05, np.float32)
        a[10:30, 10:30] = (0.4, 0.05, 0.04)
        write_png8(red, a)
        r = run([SL, "graycard", red, "--roi", "10,10,20,20", "--out", tmp + "/red"], ok=False)
        check(r.returncode == 0 and "warning" in r.stderr and "neutral" in r.stderr, "non-neutral card warns")
        run([SL, "graycard", card, "--roi", "60,40,80,60", "--out", tmp + "/cal"])
        one_line_error(run([SL, "fit", "x.lp", "--ocio-config", tmp + "/cal/config.ocio", "--input-colorspace",
                            "nonesuch", "-o", tmp + "/x.rexr"], ok=False), "unknown colour space 'nonesuch'",
                       "unknown colour space in the config")
        one_line_error(run([SL, "fit", "x.lp", "--input-colorspace", "ACEScg", "-o", tmp + "/x.rexr"], ok=False),
                       "unknown colour space 'ACEScg'", "unknown colour space without a config")
        open(tmp + "/bad.ocio", "w").write("ocio_profile_version: 2.1\ncolorspaces: [oops\n")
        one_line_error(run([SL, "fit", "x.lp", "--ocio-config", tmp + "/bad.ocio", "--input-colorspace", "capture",
                            "-o", tmp + "/x.rexr"], ok=False), "not a usable OCIO config", "unreadable config")
        check(not os.path.exists(tmp + "/x.rexr"), "no .rexr on errors")
        # An existing output folder is refused.
        one_line_error(run([SL, "graycard", card, "--roi", "60,40,80,60", "--out", tmp + "/cal"], ok=False),
                       "already exists", "existing output")
    else:
        raise SystemExit("unknown case " + CASE)
finally:
    shutil.rmtree(tmp, ignore_errors=True)
checks.finish()
