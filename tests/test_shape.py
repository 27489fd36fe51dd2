#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""`screenlit shape`, end to end against the simulator's truth. Run by ctest with Debian's Python:
    test_shape.py SCREENLIT_EXE CONFIG CASE        (CASE: truth | outputs | errors)
truth:   matte relief, sphere and step captures (noise and 8-bit quantisation as a camera's), fitted,
         integrated, compared with truth/height.exr (the constant is free: compared after
         removing the mean difference). The issue's targets: relief RMS <= 2 % of its depth with
         the default method; the sphere <= 1 % of its radius; the step's height within 5 % with
         the robust method, while Poisson smears it (misses it by more than 15 %).
outputs: the height EXR's channel and header, the mesh (PLY and OBJ) within its budget and mask,
         the preview, a .ptm's derived normals said so, and --store: the height as the .rexr's Z
         layer, read back by relight and the OIIO plugin (mode=height) as written, every other
         pixel of the file unchanged, kept by convert.
errors:  a mask of the wrong size or all background, mm without a pixel size, an existing output,
         the input as output: one-line errors, nothing written or lost.
cloth:   a ball on black velvet (scene ball) under a photometric-stereo rig's 96 calibrated lights,
         photographed as a DSLR's JPEGs (noise, black level, flare, vignetting; docs/simulator.md):
         the cloth's normals are noise with a bias, as on real photographs. The issue's target:
         the ball's RMS deviation from a sphere of its silhouette's radius <= 1 % of the radius
         with the default method, with --mask auto and with the exact mask.
"""
import os
import shutil
import sys
import tempfile

import numpy as np
import OpenImageIO as oiio

import checks
import scenes
from checks import check, run

SL, CONFIG, CASE = sys.argv[1:4]
PLUGIN_DIR = sys.argv[4] if len(sys.argv) > 4 else ""
TMP = tempfile.mkdtemp(prefix="screenlit-shape-")
FIELD_MM, WIDTH_PX = 80.0, 256  # the single-monitor sample config's camera
PIX = FIELD_MM / WIDTH_PX


def height(path):
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise SystemExit(buf.geterror())
    return buf.get_pixels(oiio.FLOAT)[:, :, 0].astype(np.float64), buf.spec()


def capture(scene):
    d = os.path.join(TMP, scene)
    run([SL, "simulate", "--config", CONFIG, "--scene", scene, "--material", "matte", "--noise", "0.003",
         "--quantize", "--out", d])
    run([SL, "fit", d + "/capture.json", "-o", d + ".rexr"])
    return d


def shape(rexr, out, *extra):
    r = run([SL, "shape", rexr, "-o", out] + list(extra))
    print(r.stdout.strip())
    return height(out)


def grid(shape_):
    H, W = shape_
    yy, xx = np.mgrid[0:H, 0:W]
    return (xx + 0.5) * PIX - FIELD_MM / 2, FIELD_MM * H / W / 2 - (yy + 0.5) * PIX


def rms_free_offset(est, truth, where=None):
    d = (est - truth) if where is None else (est - truth)[where]
    d = d - d.mean()
    return float(np.sqrt((d ** 2).mean()))


def step_height(z, X, Y):
    """Across the crack (x = 0) at its middle: 3 to 10 mm either side, |y| < 2 mm."""
    inside = (X > 3) & (X < 10) & (np.abs(Y) < 2)
    outside = (X < -3) & (X > -10) & (np.abs(Y) < 2)
    return float(z[inside].mean() - z[outside].mean())


def one_line_error(r, text, what):
    err = r.stdout + r.stderr
    # A usage error (the line ends "(see screenlit CMD --help)") exits 2, any other 1 (docs/cli.md).
    code = 2 if "--help)" in err else 1
    check(r.returncode == code and err.startswith("screenlit: error: ") and err.count("\n") == 1 and text in err,
          "%s: %r" % (what, err.strip()))


def case_truth():
    relief = capture("relief")
    truth, _ = height(relief + "/truth/height.exr")
    est, spec = shape(relief + ".rexr", TMP + "/relief_h.exr")
    depth = truth.max() - truth.min()
    e = rms_free_offset(est, truth)
    check(spec.getattribute("screenlit:heightUnits") == "mm", "relief: heights in mm (the capture knows its field)")
    check(e <= 0.02 * depth, "relief, default method: RMS %.4f mm <= 2 %% of its depth %.3f mm (%.2f %%)"
          % (e, depth, 100 * e / depth))

    sphere = capture("sphere")
    truth, _ = height(sphere + "/truth/height.exr")
    X, Y = grid(truth.shape)
    R = 0.4 * min(FIELD_MM, FIELD_MM * truth.shape[0] / truth.shape[1])
    on = np.hypot(X, Y) < R
    # On the sphere with a free offset: its rim is a wall under a pixel wide, which no overhead
    # normal sees, so the sphere's height above the table is not in the normals.
    for method in ("poisson", "robust"):
        est, _ = shape(sphere + ".rexr", TMP + "/sphere_%s.exr" % method, "--method", method)
        e = rms_free_offset(est, truth, on)
        check(e <= 0.01 * R, "sphere, %s: RMS %.3f mm on the sphere <= 1 %% of R = %.0f mm (%.2f %%)"
              % (method, e, R, 100 * e / R))

    step = capture("step")
    truth, _ = height(step + "/truth/height.exr")
    X, Y = grid(truth.shape)
    true_step = step_height(truth, X, Y)
    est_r, _ = shape(step + ".rexr", TMP + "/step_r.exr", "--method", "robust")
    est_p, _ = shape(step + ".rexr", TMP + "/step_p.exr", "--method", "poisson")
    sr, sp = step_height(est_r, X, Y), step_height(est_p, X, Y)
    check(abs(sr - true_step) <= 0.05 * true_step, "step, robust: %.3f mm against %.3f (%+.1f %%, within 5 %%)"
          % (sr, true_step, 100 * (sr / true_step - 1)))
    # Poisson spreads the crack's contradiction (weighted by the normals' confidence it bends
    # less where the lifted side's shadows cost the fit samples: -17 % against -30 % unweighted).
    check(abs(sp - true_step) > 0.15 * true_step, "step, poisson smears it: %.3f mm against %.3f (%+.1f %%)"
          % (sp, true_step, 100 * (sp / true_step - 1)))


def case_outputs():
    relief = capture("relief")
    est, spec = shape(relief + ".rexr", TMP + "/h.exr", "--mesh", TMP + "/m.ply", "--max-triangles", "20000",
                      "--preview", TMP + "/p.png")
    check(spec.nchannels == 1 and spec.channelnames[0] == "Z", "one Z channel: %s" % list(spec.channelnames))
    check(spec.format == oiio.FLOAT, "float heights")
    check(abs(float(spec.getattribute("screenlit:pixelSizeMm")) - PIX) < 1e-6, "the pixel size recorded")
    check(spec.getattribute("screenlit:heightZero") == "background median", "zero: the table (auto mask found it)")
    table = est[:5, :].ravel()
    check(abs(np.median(table)) < 0.02, "the table is at 0 mm: median %.4f" % np.median(table))
    with open(TMP + "/m.ply", "rb") as f:
        raw = f.read()
    head = raw.split(b"end_header\n")[0].decode()
    body = raw[len(head) + len("end_header\n"):]
    faces = int(head.split("element face ")[1].split()[0])
    nv = int(head.split("element vertex ")[1].split()[0])
    check(0 < faces <= 20000, "PLY: %d triangles within the budget of 20000" % faces)
    check("property uchar red" in head, "PLY: vertex colours")
    # Every vertex is a pixel of the height map, at its height (mm), x right and y up about the
    # image centre; every face's indices name vertices.
    vt = np.frombuffer(body[:nv * 15], dtype=np.dtype([("p", "<f4", 3), ("rgb", "u1", 3)]))
    fc = np.frombuffer(body[nv * 15:], dtype=np.dtype([("n", "u1"), ("i", "<i4", 3)]))
    Hh, Ww = est.shape
    col = vt["p"][:, 0] / PIX + (Ww - 1) / 2.0
    row = (Hh - 1) / 2.0 - vt["p"][:, 1] / PIX
    on_grid = np.all(np.abs(col - np.round(col)) < 1e-3) and np.all(np.abs(row - np.round(row)) < 1e-3)
    ci, ri = np.round(col).astype(int), np.round(row).astype(int)
    inside = on_grid and ci.min() >= 0 and ci.max() < Ww and ri.min() >= 0 and ri.max() < Hh
    dz = np.abs(vt["p"][:, 2] - est[ri.clip(0, Hh - 1), ci.clip(0, Ww - 1)]).max() if inside else 1e9
    check(len(fc) == faces and np.all(fc["n"] == 3) and fc["i"].min() >= 0 and fc["i"].max() < nv,
          "PLY: %d faces of three indices into %d vertices" % (len(fc), nv))
    check(inside and dz < 1e-5, "PLY: every vertex on a pixel of the height map, at its height (worst %.2g mm)" % dz)
    r = run([SL, "shape", relief + ".rexr", "-o", TMP + "/h2.exr", "--mesh", TMP + "/m.obj", "--mask", "none"])
    obj = open(TMP + "/m.obj").read()
    check("mtllib m.mtl" in obj and os.path.exists(TMP + "/m.mtl") and os.path.exists(TMP + "/m_albedo.png"),
          "OBJ + MTL + albedo texture")
    nf = sum(1 for line in obj.splitlines() if line.startswith("f "))
    check(nf == 2 * 255 * 191, "OBJ, no mask, 2M budget: every pixel's two triangles (%d)" % nf)
    h2, _ = height(TMP + "/h2.exr")
    v = np.array([[float(t) for t in line.split()[1:4]] for line in obj.splitlines() if line.startswith("v ")])
    check(len(v) == 256 * 192, "OBJ: a vertex per pixel (%d)" % len(v))
    # Each vertex at its pixel's height (mm, printed to 6 significant digits).
    ci = np.round(v[:, 0] / PIX + 255 / 2.0).astype(int).clip(0, 255)
    ri = np.round(191 / 2.0 - v[:, 1] / PIX).astype(int).clip(0, 191)
    err = np.abs(v[:, 2] - h2[ri, ci]).max()
    check(err < 1e-5 * max(1.0, np.abs(h2).max()) and len(set(zip(ci, ri))) == len(v),
          "OBJ: every pixel once, each vertex at its height (worst %.2g mm)" % err)
    png = oiio.ImageBuf(TMP + "/p.png")
    check(png.spec().width == 256 and png.spec().nchannels == 3, "preview written")
    # A .ptm stores no normals: they are derived, and said so.
    run([SL, "convert", relief + ".rexr", "-o", TMP + "/r.ptm"])
    r = run([SL, "shape", TMP + "/r.ptm", "-o", TMP + "/ptm_h.exr"])
    check("stores no normals" in r.stdout and "units" not in r.stderr, "a .ptm: derived normals said so")
    _, spec = height(TMP + "/ptm_h.exr")
    check(spec.getattribute("screenlit:heightUnits") == "px", "a .ptm has no pixel size: heights in pixels")
    # --store: the height as a layer of the .rexr.
    z = TMP + "/z.rexr"
    est, _ = shape(relief + ".rexr", TMP + "/hz.exr", "--store", z)
    info = run([SL, "info", z]).stdout
    check("height Z (mm)" in info, "info names the height layer")
    run([SL, "relight", z, "--mode", "height", "-o", TMP + "/zr.exr"])
    zr = oiio.ImageBuf(TMP + "/zr.exr").get_pixels(oiio.FLOAT)
    check(np.array_equal(zr[:, :, 0], est.astype(np.float32)) and np.array_equal(zr[:, :, 2], zr[:, :, 0]),
          "relight --mode height gives the stored heights exactly")
    for f in (relief + ".rexr", z):
        run([SL, "relight", f, "--light", "0.3,-0.2,0.93", "-o", f + ".lit.exr"])
    a = oiio.ImageBuf(relief + ".rexr.lit.exr").get_pixels(oiio.FLOAT)
    b = oiio.ImageBuf(z + ".lit.exr").get_pixels(oiio.FLOAT)
    check(np.array_equal(a, b), "the stored file relights exactly as its source")
    run([SL, "convert", z, "-o", TMP + "/zc.rexr", "--layout", "full"])
    run([SL, "relight", TMP + "/zc.rexr", "--mode", "height", "-o", TMP + "/zc.exr"])
    check(np.array_equal(oiio.ImageBuf(TMP + "/zc.exr").get_pixels(oiio.FLOAT), zr), "convert keeps the height layer")
    if PLUGIN_DIR:
        env = dict(checks.ENV, OIIO_LIBRARY_PATH=PLUGIN_DIR)
        code = ("import sys, numpy as np, OpenImageIO as oiio\n"
                "b = oiio.ImageBuf(sys.argv[1] + '?mode=height')\n"
                "p = b.get_pixels(oiio.FLOAT)\n"
                "np.save(sys.argv[2], p) if not b.has_error else print(b.geterror())\n"
                "print(b.spec().getattribute('screenlit:heightUnits'), b.spec().getattribute('oiio:ColorSpace'))\n")
        r = run(["/usr/bin/python3", "-c", code, z, TMP + "/pz.npy"], env=env)
        pz = np.load(TMP + "/pz.npy")
        check(np.array_equal(pz, zr) and "mm raw" in r.stdout, "the plugin's mode=height: the same heights, "
              "raw, in mm (%s)" % r.stdout.strip())
        r = run(["/usr/bin/python3", "-c", code, relief + ".rexr", TMP + "/pz2.npy"], env=env)
        check("no height layer" in r.stdout, "the plugin's mode=height on a file without one: %s" % r.stdout.strip())


def case_errors():
    relief = capture("relief")
    out = TMP + "/h.exr"
    small = TMP + "/small.png"
    buf = oiio.ImageBuf(oiio.ImageSpec(10, 10, 1, oiio.UINT8))
    buf.write(small)
    one_line_error(run([SL, "shape", relief + ".rexr", "-o", out, "--mask", small], ok=False), "the mask is 10x10",
                   "a mask of the wrong size")
    empty = TMP + "/empty.png"
    oiio.ImageBuf(oiio.ImageSpec(256, 192, 1, oiio.UINT8)).write(empty)
    one_line_error(run([SL, "shape", relief + ".rexr", "-o", out, "--mask", empty], ok=False), "no pixel as object",
                   "an all-background mask")
    full = TMP + "/full.png"
    fb = oiio.ImageBuf(oiio.ImageSpec(256, 192, 1, oiio.UINT8))
    oiio.ImageBufAlgo.fill(fb, (1.0,))
    fb.write(full)
    one_line_error(run([SL, "shape", relief + ".rexr", "-o", out, "--mask", full], ok=False), "every pixel as object",
                   "an all-object mask")
    check(not os.path.exists(out), "nothing written after the errors")
    run([SL, "fit", relief + "/lights.lp", "-o", TMP + "/lp.rexr"])
    one_line_error(run([SL, "shape", TMP + "/lp.rexr", "-o", out, "--units", "mm"], ok=False), "pixel size is unknown",
                   "mm without a pixel size")
    run([SL, "shape", relief + ".rexr", "-o", out])
    before = open(out, "rb").read()
    one_line_error(run([SL, "shape", relief + ".rexr", "-o", out], ok=False), "exists", "an existing output")
    check(open(out, "rb").read() == before, "the existing output is untouched")
    src = open(relief + ".rexr", "rb").read()
    one_line_error(run([SL, "shape", relief + ".rexr", "-o", relief + ".rexr", "--force"], ok=False), "",
                   "the input as output")
    check(open(relief + ".rexr", "rb").read() == src, "the input is untouched")
    one_line_error(run([SL, "shape", relief + ".rexr", "-o", TMP + "/h.png"], ok=False), "float EXR",
                   "a height map that is not an EXR")
    open(TMP + "/junk.rexr", "wb").write(b"not an image")
    one_line_error(run([SL, "shape", TMP + "/junk.rexr", "-o", TMP + "/j.exr"], ok=False), "junk.rexr",
                   "a file that is not a relightable")
    one_line_error(run([SL, "relight", relief + ".rexr", "--mode", "height", "-o", TMP + "/x.exr"], ok=False),
                   "no height layer", "relight --mode height without a height layer")
    run([SL, "convert", relief + ".rexr", "-o", TMP + "/r.ptm"])
    one_line_error(run([SL, "shape", TMP + "/r.ptm", "-o", TMP + "/p.exr", "--store", TMP + "/p.rexr"], ok=False),
                   "convert an .rti or .ptm", "--store from a .ptm")
    leftovers = [f for f in os.listdir(TMP) if ".tmp-" in f]
    check(not leftovers, "no temporaries left: %s" % leftovers)


def case_cloth():
    d = TMP + "/ball"
    cfg = scenes.write_config(CONFIG, TMP + "/ball.json", 612, 512)
    lights = scenes.ps96_lights(TMP + "/ps96.json")
    run([SL, "simulate", "--config", cfg, "--scene", "ball", "--material", "matte", "--lights", lights,
         "--camera", "dslr-jpeg", "--out", d])
    run([SL, "fit", d + "/capture.json", "-o", d + ".rexr"])
    truth = d + "/truth/height.exr"
    t, _ = height(truth)
    mask = TMP + "/ball_mask.png"
    m = oiio.ImageBuf(oiio.ImageSpec(t.shape[1], t.shape[0], 1, oiio.UINT8))
    m.set_pixels(oiio.ROI(), ((t > t.min() + 1e-6) * 255).astype(np.uint8).reshape(t.shape[0], t.shape[1], 1))
    m.write(mask)
    for what, extra in (("--mask auto", []), ("the exact mask", ["--mask", mask])):
        out = TMP + "/ball_h.exr"
        shape(d + ".rexr", out, "--units", "px", "--force", *extra)
        e, R = scenes.ball_error(truth, out)
        check(e <= 0.01, "ball on cloth, poisson, %s: %.2f %% of its radius %.0f px (<= 1 %%)" % (what, 100 * e, R))


try:
    {"truth": case_truth, "outputs": case_outputs, "errors": case_errors, "cloth": case_cloth}[CASE]()
finally:
    shutil.rmtree(TMP, ignore_errors=True)
checks.finish()
