#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Glossy objects and the reflectance layer (issue 34), end to end against the simulator's truth.
Run by ctest with Debian's Python:
    test_glossy.py SCREENLIT_EXE CONFIG CASE        (CASE: metal | dielectric | matte | export)
Every capture is a museum dome's 41 lights (every third held out, 27 fitted: the issue's real coin),
photographed as a DSLR's quality-92 JPEGs (noise, black level, flare, vignetting, clipped highlights).
metal:      the bimetallic coin (two metals' coloured lobes, scratches, a polished rim): the default fit's
            normals against truth (the Lambertian fit is pulled towards the highlights); its held-out
            error (screenlit eval: clipped photo values censored) no worse than --no-reflectance.
dielectric: the glossy relief (white lobe, exponent 60): normals (the issue's target, median <= 5 deg,
            90th percentile <= 15), held-out error >= 20 % below --no-reflectance, the lobes' exponent
            and specular albedo near the simulator's; relight --mode brdf; a .rti conversion bakes the
            lobes.
matte:      a matte sphere: no lobes (the file is byte-for-byte the --no-reflectance fit, version 2).
export:     export --pbr of the relief: the maps' sizes and encodings, roughness from the exponent, the
            glTF's names; a matte file exports roughness 1; bad input leaves nothing.
"""
import json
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
TMP = tempfile.mkdtemp(prefix="screenlit-glossy-")
SIZE = 256


def read(path, sub=0):
    i = oiio.ImageInput.open(path)
    if not i:
        raise SystemExit(oiio.geterror())
    i.seek_subimage(sub, 0)
    a = i.read_image(oiio.FLOAT).astype(np.float64)
    i.close()
    return a


def capture(scene, material):
    cam = scenes.write_config(CONFIG, os.path.join(TMP, "cam.json"), SIZE, SIZE, 40.0)
    dome = scenes.dome41_lights(os.path.join(TMP, "dome41.lp"))
    d = os.path.join(TMP, scene + "-" + material)
    run([SL, "simulate", "--config", cam, "--scene", scene, "--material", material, "--lights", dome,
         "--camera", "dslr-jpeg", "--out", d])
    lines = open(os.path.join(d, "lights.lp")).read().split("\n")
    body = [l for l in lines[1:1 + int(lines[0])]]
    for name, keep in (("fit.lp", lambda i: i % 3 != 1), ("held.lp", lambda i: i % 3 == 1)):
        sel = [l for i, l in enumerate(body) if keep(i)]
        open(os.path.join(d, name), "w").write("%d\n%s\n" % (len(sel), "\n".join(sel)))
    return d


def fit(d, name, *extra):
    out = os.path.join(TMP, name + ".rexr")
    r = run([SL, "fit", os.path.join(d, "fit.lp"), "-o", out] + list(extra))
    print(r.stdout.strip())
    return out, r.stdout


def held_out(rexr, d, mode="relit"):
    r = run([SL, "eval", rexr, os.path.join(d, "held.lp"), "--mode", mode])
    return float(r.stdout.strip().split("\n")[-1].split()[-1])


def object_mask(d):
    h = read(os.path.join(d, "truth", "height.exr"))[:, :, 0]
    return h > np.percentile(h, 5) + 0.2


def normal_errors(rexr, d):
    out = os.path.join(TMP, "n.exr")
    run([SL, "relight", rexr, "--mode", "normal", "-o", out, "--force"])
    n = read(out)[:, :, :3]
    t = read(os.path.join(d, "truth", "normal.exr"))[:, :, :3]
    cos = (n * t).sum(2) / np.linalg.norm(n, axis=2)
    e = np.degrees(np.arccos(np.clip(cos, -1, 1)))[object_mask(d)]
    return float(np.median(e)), float(np.percentile(e, 90))


def lobes(rexr):
    """The reflectance part's planes (specular R, G, B, exponent), or None."""
    link = os.path.join(TMP, "_r.exr")
    if os.path.exists(link):
        os.remove(link)
    os.symlink(rexr, link)
    i = oiio.ImageInput.open(link)
    k = 0
    while i.seek_subimage(k, 0):
        s = i.spec()
        if s.get_string_attribute("name") == "reflectance":
            a = i.read_image(oiio.FLOAT)
            names = list(s.channelnames)
            i.close()
            return {n: a[:, :, names.index(n)] for n in names}
        k += 1
    i.close()
    return None


def version(rexr):
    r = run([SL, "info", rexr])
    return "(version 3)" in r.stdout


if CASE == "metal":
    d = capture("coin", "glossy")
    lobe, out = fit(d, "coin")
    plain, _ = fit(d, "coin-plain", "--no-reflectance")
    check("reflectance: a specular lobe" in out, "the coin's fit keeps a reflectance layer")
    m, p90 = normal_errors(lobe, d)
    m0, p0 = normal_errors(plain, d)
    print("coin normals: median %.2f, p90 %.2f deg (--no-reflectance: %.2f, %.2f)" % (m, p90, m0, p0))
    # Simulated at 512 px: 0.78 / 7.5 against 5.3 / 17.0. The Lambertian fit is pulled towards
    # the coloured highlights that no specular-free chroma removes.
    check(m <= 2.0 and p90 <= 12.0, "coin normals median %.2f <= 2, p90 %.2f <= 12 deg" % (m, p90))
    check(m < 0.5 * m0, "coin normals at least twice as good as the Lambertian fit's (median %.2f vs %.2f)" % (m, m0))
    e, e0 = held_out(lobe, d), held_out(plain, d)
    print("coin held-out rmse %.3f (--no-reflectance %.3f)" % (e, e0))
    # The coin's highlights are sharp (exponents 90-400) and seen by one or two of 27 lights: a
    # lobe between lights is placed only as well as the normal is known. No worse than HSH alone.
    check(e <= 1.02 * e0, "coin held-out %.3f within 2 %% of --no-reflectance %.3f or better" % (e, e0))
    check(version(lobe) and not version(plain), "lobes make a version-3 file, --no-reflectance a version-2 one")

elif CASE == "dielectric":
    d = capture("relief", "glossy")
    lobe, out = fit(d, "relief")
    plain, _ = fit(d, "relief-plain", "--no-reflectance")
    m, p90 = normal_errors(lobe, d)
    m0, p0 = normal_errors(plain, d)
    print("relief normals: median %.2f, p90 %.2f deg (--no-reflectance: %.2f, %.2f)" % (m, p90, m0, p0))
    check(m <= 5.0 and p90 <= 15.0, "relief normals median %.2f <= 5, p90 %.2f <= 15 deg (the issue's target)" % (m, p90))
    check(p90 < p0, "the lobes' normals better at the 90th percentile than the Lambertian fit's")
    e, e0 = held_out(lobe, d), held_out(plain, d)
    print("relief held-out rmse %.3f (--no-reflectance %.3f): %.1f %% lower" % (e, e0, 100 * (1 - e / e0)))
    check(e <= 0.8 * e0, "relief held-out %.3f at least 20 %% below --no-reflectance %.3f" % (e, e0))
    L = lobes(lobe)
    check(L is not None, "the file has a reflectance part")
    obj = object_mask(d)
    on = (L["exponent"] > 0) & obj
    check(on.mean() > 0.3 * obj.mean(), "lobes on %.0f %% of the relief" % (100 * on.sum() / obj.sum()))
    med_e = float(np.median(L["exponent"][on]))
    med_k = float(np.median(L["specular.G"][on]))
    print("lobes: median exponent %.1f (simulated 60), specular %.3f (simulated 0.35)" % (med_e, med_k))
    # The exponent is broadened by each normal's own error and pulled towards the capture's typical one
    # where a highlight is clipped: within an octave of the truth, and k_s within 40 %.
    check(30 <= med_e <= 120, "median exponent %.1f within an octave of 60" % med_e)
    check(0.21 <= med_k <= 0.49, "median specular albedo %.3f within 40 %% of 0.35" % med_k)
    # relight --mode brdf: the physical model alone, Lambert + lobe: it exceeds --mode lambert by
    # exactly the lobe, which is 0 where a pixel has none and never negative.
    b, lm = os.path.join(TMP, "brdf.exr"), os.path.join(TMP, "lambert.exr")
    run([SL, "relight", lobe, "--mode", "brdf", "--light=0.3,0.2,0.93", "-o", b])
    run([SL, "relight", lobe, "--mode", "lambert", "--light=0.3,0.2,0.93", "-o", lm])
    diff = read(b)[:, :, :3] - read(lm)[:, :, :3]
    none = L["exponent"] == 0
    check(np.abs(diff[none]).max() < 1e-6 and diff.min() > -1e-6 and diff[~none].max() > 0.1,
          "brdf = lambert + the lobe (0 without one: max %.2g; lobes up to %.2f)" % (np.abs(diff[none]).max(), diff.max()))
    eb = held_out(lobe, d, "brdf")
    print("relief held-out, --mode brdf: %.3f" % eb)
    check(eb < e0, "the physical model alone (brdf %.3f) beats HSH alone (%.3f) on the held-out lights" % (eb, e0))
    # A .rti has no reflectance layer: the lobes are baked into its refit (display-encoded).
    rti, rti0 = os.path.join(TMP, "relief.rti"), os.path.join(TMP, "relief-plain.rti")
    run([SL, "convert", lobe, "-o", rti])
    run([SL, "convert", plain, "-o", rti0])
    r_rti, r_rti0 = held_out(rti, d), held_out(rti0, d)
    print(".rti held-out: from the lobes %.3f, from --no-reflectance %.3f" % (r_rti, r_rti0))
    check(r_rti <= 1.1 * r_rti0, "the .rti of the lobes' file (baked) is as good as the HSH file's (%.3f vs %.3f)"
          % (r_rti, r_rti0))
    res = os.path.join(TMP, "resid.rexr")
    run([SL, "convert", lobe, "-o", res])  # rexr to rexr keeps the layer
    check(version(res) and abs(held_out(res, d) - e) < 0.05 * e, "convert .rexr -> .rexr keeps the lobes")

elif CASE == "matte":
    d = capture("sphere", "matte")
    lobe, out = fit(d, "sphere")
    plain, _ = fit(d, "sphere-plain", "--no-reflectance")
    check("reflectance: none" in out or "reflectance" not in out, "no reflectance layer on a matte sphere")
    check(open(lobe, "rb").read() == open(plain, "rb").read(),
          "the matte fit is byte for byte the --no-reflectance fit (matte captures lose nothing)")
    check(not version(lobe), "a version-2 file")

elif CASE == "export":
    d = capture("relief", "glossy")
    lobe, _ = fit(d, "relief")
    pbr = os.path.join(TMP, "pbr")
    r = run([SL, "export", lobe, "--pbr", pbr, "--directx", "--exr"])
    print(r.stdout.strip())
    want = ["basecolor.png", "metallic.png", "roughness.png", "metallicRoughness.png", "specular.png", "normal.png",
            "normal_directx.png", "basecolor.exr", "roughness.exr", "metallic.exr", "plane.bin", "material.gltf",
            "material.json"]
    check(sorted(os.listdir(pbr)) == sorted(want), "the texture set's files: %s" % sorted(os.listdir(pbr)))
    for f in want[:7]:
        s = oiio.ImageInput.open(os.path.join(pbr, f)).spec()
        check(s.width == SIZE and s.height == SIZE, f + " is the image's size")
    check(oiio.ImageInput.open(os.path.join(pbr, "normal.png")).spec().format == oiio.UINT16, "normal.png is 16-bit")
    L = lobes(lobe)
    rough = read(os.path.join(pbr, "roughness.exr"))[:, :, 0]
    e = L["exponent"]
    on = e > 0
    expect = (2.0 / (e[on] + 2.0)) ** 0.25
    check(np.abs(rough[on] - expect).max() < 2e-3, "roughness = (2/(e+2))^(1/4) of the stored exponent (half EXR)")
    check(np.all(rough[~on] == 1.0), "pixels without a lobe have roughness 1")
    n_gl = read(os.path.join(pbr, "normal.png"))[:, :, :3]
    n_dx = read(os.path.join(pbr, "normal_directx.png"))[:, :, :3]
    check(np.abs(n_gl[:, :, 1] + n_dx[:, :, 1] - 1.0).max() < 2e-4 and np.abs(n_gl[:, :, 0] - n_dx[:, :, 0]).max() == 0,
          "DirectX's green is OpenGL's flipped, red the same")
    tn = read(os.path.join(d, "truth", "normal.exr"))[:, :, :3]
    dec = n_gl * 2 - 1
    err = np.degrees(np.arccos(np.clip((dec * tn).sum(2) / np.linalg.norm(dec, axis=2), -1, 1)))[object_mask(d)]
    check(np.median(err) < 5.0, "the OpenGL normal map decodes to the truth's normals (median %.2f deg)" % np.median(err))
    g = json.load(open(os.path.join(pbr, "material.gltf")))
    check(g["asset"]["version"] == "2.0", "a glTF 2.0 asset")
    check([im["uri"] for im in g["images"]] == ["basecolor.png", "metallicRoughness.png", "normal.png"],
          "the glTF names its textures")
    check(os.path.getsize(os.path.join(pbr, "plane.bin")) == g["buffers"][0]["byteLength"], "the buffer's length")
    # A matte file: roughness 1 everywhere, metallic 0.
    ds = capture("sphere", "matte")
    matte, _ = fit(ds, "sphere")
    mp = os.path.join(TMP, "pbr-matte")
    run([SL, "export", matte, "--pbr", mp, "--exr"])
    check(np.all(read(os.path.join(mp, "roughness.exr")) == 1.0) and np.all(read(os.path.join(mp, "metallic.exr")) == 0.0),
          "a matte file: roughness 1, metallic 0")
    # Bad input: one line naming the file, nothing written; an existing folder kept.
    bad = os.path.join(TMP, "bad.rexr")
    open(bad, "wb").write(b"not an exr")
    r = run([SL, "export", bad, "--pbr", os.path.join(TMP, "pbr-bad")], ok=False)
    check(r.returncode != 0 and "bad.rexr" in r.stderr and len(r.stderr.strip().split("\n")) == 1,
          "a bad file: one line naming it (%s)" % r.stderr.strip())
    check(not os.path.exists(os.path.join(TMP, "pbr-bad")), "nothing written for a bad file")
    r = run([SL, "export", lobe, "--pbr", pbr], ok=False)
    check(r.returncode != 0 and "exists" in r.stderr, "an existing folder needs --force")
    check(os.path.exists(os.path.join(pbr, "material.gltf")), "and is kept")

else:
    raise SystemExit("unknown case " + CASE)

shutil.rmtree(TMP, ignore_errors=True)
checks.finish()
