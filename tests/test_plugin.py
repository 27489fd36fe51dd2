#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""The OIIO plugin end to end: files written by `screenlit fit`, opened relit through the
real oiiotool, iinfo and Python OpenImageIO, by every door (config hint, REST name,
environment), compared with `screenlit relight`. Run by ctest with Debian's Python:
    test_plugin.py SCREENLIT_EXE PLUGIN_DIR CONFIG CASE
"""
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import threading

import numpy as np
import OpenImageIO as oiio

import checks
from checks import check, run

SL, PLUGIN_DIR, CONFIG, CASE = sys.argv[1:5]
ENV = dict(os.environ, OIIO_LIBRARY_PATH=PLUGIN_DIR, SCREENLIT_NO_PROGRESS="1")
ENV.pop("SCREENLIT_LIGHT", None)
oiio.attribute("plugin_searchpath", PLUGIN_DIR)
checks.ENV = ENV


def pixels(path, config=None, subimage=0):
    inp = oiio.ImageInput.open(path, config) if config is not None else oiio.ImageInput.open(path)
    if inp is None:
        raise SystemExit("cannot open %s: %s" % (path, oiio.geterror()))
    if subimage:
        assert inp.seek_subimage(subimage, 0)
    spec = inp.spec()
    px = inp.read_image(subimage, 0, 0, spec.nchannels, "float")
    inp.close()
    return spec, px


def exr_pixels(path):
    buf = oiio.ImageBuf(path)
    return buf.get_pixels(oiio.FLOAT)


tmp = tempfile.mkdtemp(prefix="screenlit-plugin-")
try:
    run([SL, "simulate", "--config", CONFIG, "--scene", "relief", "--material", "glossy", "--out", tmp + "/cap"])
    coin = tmp + "/coin.rexr"
    run([SL, "fit", tmp + "/cap/capture.json", "-o", coin])
    L = "0.3,0.2,0.93"
    run([SL, "relight", coin, "--light", L, "-o", tmp + "/cli.exr"])
    ref = exr_pixels(tmp + "/cli.exr")

    if CASE == "doors":
        # REST name, environment, string config: the same parse as the CLI, same pixels.
        run(["oiiotool", coin + "?light=" + L, "-o", tmp + "/rest.exr"])
        check(np.array_equal(exr_pixels(tmp + "/rest.exr"), ref), "oiiotool REST name == screenlit relight (exact)")
        run(["oiiotool", coin, "-o", tmp + "/env.exr"], env=dict(ENV, SCREENLIT_LIGHT=L))
        check(np.array_equal(exr_pixels(tmp + "/env.exr"), ref), "SCREENLIT_LIGHT == screenlit relight (exact)")
        run(["oiiotool", "-iconfig", "screenlit:light", L, coin, "-o", tmp + "/cfgs.exr"])
        check(np.array_equal(exr_pixels(tmp + "/cfgs.exr"), ref), "oiiotool -iconfig string == screenlit relight (exact)")
        # float[3] arrives in single precision: equal up to that rounding of the light.
        run(["oiiotool", "-iconfig:type=float[3]", "screenlit:light", L, coin, "-o", tmp + "/cfgf.exr"])
        d = np.abs(exr_pixels(tmp + "/cfgf.exr") - ref).max()
        check(d < 1e-5, "oiiotool -iconfig:type=float[3] == screenlit relight within 1e-5 (max diff %.2g)" % d)
        # Config beats the file name, which beats the environment.
        spec, px = pixels(coin + "?light=0,0,1", None)
        check(spec.getattribute("screenlit:lightSource") == "filename", "REST name beats the default light")
        cfg = oiio.ImageSpec()
        cfg.attribute("screenlit:light", "float[3]", (0.3, 0.2, 0.93))
        os.environ["SCREENLIT_LIGHT"] = "0,0,1"
        spec, px = pixels(coin + "?light=0,0,1", cfg)
        del os.environ["SCREENLIT_LIGHT"]
        check(spec.getattribute("screenlit:lightSource") == "config", "config hint beats REST name and environment")
        check(np.abs(px - ref).max() < 1e-5, "Python ImageInput.open with config == screenlit relight")
        lt = spec.getattribute("screenlit:light")
        check(abs(lt[0] - 0.30077) < 1e-4 and abs(lt[2] - 0.93238) < 1e-4, "spec carries the normalised light used")
        check(spec.getattribute("oiio:ColorSpace") == "Linear", "spec carries oiio:ColorSpace")
        check(spec.getattribute("screenlit:order") is not None, "file metadata passed through")
        # Modes through the REST name and config.
        for mode in ("hsh", "lambert", "normal", "albedo"):
            run([SL, "relight", coin, "--light", L, "--mode", mode, "-o", tmp + "/m_%s.exr" % mode])
            run(["oiiotool", coin + "?light=" + L + "&mode=" + mode, "-o", tmp + "/p_%s.exr" % mode])
            check(np.array_equal(exr_pixels(tmp + "/p_%s.exr" % mode), exr_pixels(tmp + "/m_%s.exr" % mode)),
                  "mode=%s == screenlit relight --mode %s" % (mode, mode))
        run([SL, "relight", coin, "--light", L, "--intensity", "2.5", "-o", tmp + "/int.exr"])
        run(["oiiotool", coin + "?light=" + L + "&intensity=2.5", "-o", tmp + "/pint.exr"])
        check(np.array_equal(exr_pixels(tmp + "/pint.exr"), exr_pixels(tmp + "/int.exr")), "intensity=2.5 == --intensity 2.5")

    elif CASE == "subimages":
        # One image by default (what a pipeline or an oiiotool script expects); the sweep and
        # the maps when asked for, by every door.
        r = run(["iinfo", "-a", "-v", coin])
        check("oiio:subimages: 1\n" in r.stdout and r.stdout.count("float rexr") == 1, "iinfo: one subimage by default")
        run(["oiiotool", "-iconfig:type=float[3]", "screenlit:light", L, coin, "-o", tmp + "/one.exr"])
        check(oiio.ImageInput.open(tmp + "/one.exr").spec().getattribute("oiio:subimages") in (None, 1)
              and not oiio.ImageInput.open(tmp + "/one.exr").seek_subimage(1, 0), "oiiotool writes one image")
        run(["oiiotool", "-iconfig:type=float[3]", "screenlit:light", L, coin, "-o", tmp + "/one.png"])
        r = run(["iinfo", "-a", "-v", coin + "?views=all"])
        check("19 subimages" in r.stdout, "iinfo ?views=all: 19 subimages")
        check('oiio:subimagename: "az045_zen30"' in r.stdout, "iinfo: named sweep subimages")
        check(r.stdout.count("float rexr") >= 1, "iinfo: format rexr")
        r = run(["iinfo", coin], env=dict(ENV, SCREENLIT_VIEWS="normal,albedo"))
        check("3 subimages" in r.stdout, "SCREENLIT_VIEWS=normal,albedo: 3 subimages")
        cfg = oiio.ImageSpec()
        cfg.attribute("screenlit:views", "sweep")
        inp = oiio.ImageInput.open(coin + "?views=normal", cfg)
        n = 0
        while inp.seek_subimage(n, 0):
            n += 1
        inp.close()
        check(n == 17, "config screenlit:views=sweep beats the name's views=normal: 17 subimages (got %d)" % n)
        spec, normal = pixels(coin + "?views=normal", None, 1)
        check(spec.getattribute("oiio:subimagename") == "normal", "?views=normal: subimage 1 is the normal map")
        spec, normal = pixels(coin + "?views=all", None, 17)
        check(spec.getattribute("oiio:subimagename") == "normal", "subimage 17 is the normal map")
        run([SL, "relight", coin, "--mode", "normal", "-o", tmp + "/n.exr"])
        check(np.array_equal(normal, exr_pixels(tmp + "/n.exr")), "normal subimage == relight --mode normal")
        spec, sweep = pixels(coin + "?views=all", None, 2)
        run([SL, "relight", coin, "--light", "%.17g,%.17g,%.17g" % tuple(spec.getattribute("screenlit:light")),
             "-o", tmp + "/s.exr"])
        check(np.abs(sweep - exr_pixels(tmp + "/s.exr")).max() < 1e-5, "sweep subimage == relight at its light")
        # Tiled .rexr: retile the raw EXR with iconvert (the openexr reader: .exr name).
        shutil.copy(coin, tmp + "/raw.exr")
        run(["iconvert", "--tile", "32", "32", tmp + "/raw.exr", tmp + "/tiled.exr"])
        r = run(["iinfo", "-v", tmp + "/tiled.exr"])
        check("tile size" in r.stdout, "iconvert made a tiled EXR")
        os.rename(tmp + "/tiled.exr", tmp + "/tiled.rexr")
        spec, tp = pixels(tmp + "/tiled.rexr?light=" + L)
        check(np.array_equal(tp, ref), "tiled .rexr reads the same relit pixels")
        # Reads from 8 threads through one shared ImageCache give the serial pixels.
        every = coin + "?views=all"
        serial = [oiio.ImageBuf(every, s, 0).get_pixels(oiio.FLOAT) for s in range(8)]
        results = [None] * 8

        def work(k):
            b = oiio.ImageBuf(every, k, 0)
            results[k] = b.get_pixels(oiio.FLOAT)

        ts = [threading.Thread(target=work, args=(k,)) for k in range(8)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        check(all(np.array_equal(results[k], serial[k]) for k in range(8)), "8 threads == serial")

    elif CASE == "errors":
        for name, want in ((coin + "?light=foo", "expected three numbers"),
                           (coin + "?light=0,0,0", "zero or invalid vector"),
                           (coin + "?mode=shiny", "unknown mode 'shiny'")):
            r = run(["iinfo", name], ok=False)
            check(r.returncode != 0 and want in (r.stdout + r.stderr), "bad hint %s -> error '%s'" % (name, want))
            # oiiotool says the plugin's message, not "File does not exist" (plugin.md).
            r = run(["oiiotool", name, "-o", tmp + "/bad.exr"], ok=False)
            out = r.stdout + r.stderr
            check(r.returncode != 0 and want in out and "does not exist" not in out
                  and not os.path.exists(tmp + "/bad.exr"), "oiiotool %s -> error '%s'" % (name, want))
        r = run(["oiiotool", coin + "?light=0.2,0.1,-0.9", "-o", tmp + "/below.exr"], ok=False)
        check(r.returncode != 0 and "points below the surface" in (r.stdout + r.stderr),
              "light below the surface -> error, not a black image")
        r = run(["oiiotool", coin, "-o", tmp + "/below.exr"], env=dict(ENV, SCREENLIT_LIGHT="0,0,-1"), ok=False)
        check(r.returncode != 0 and "SCREENLIT_LIGHT" in (r.stdout + r.stderr) and "below the surface" in (r.stdout + r.stderr),
              "SCREENLIT_LIGHT below the surface -> error naming the variable")
        r = run(["iinfo", coin + "?views=maps"], ok=False)
        check(r.returncode != 0 and "unknown view 'maps'" in (r.stdout + r.stderr), "bad views -> error")
        r = run(["oiiotool", tmp + "/none.rexr?light=0,0,1", "-o", tmp + "/none.exr"], ok=False)
        check(r.returncode != 0 and "none.rexr: no such file" in (r.stdout + r.stderr), "missing file -> no such file")
        buf = oiio.ImageBuf(coin + "?light=foo")
        check(not buf.read() and "expected three numbers" in buf.geterror(), "Python ImageBuf.geterror() has the message")
        cfg = oiio.ImageSpec()
        cfg.attribute("screenlit:light", "int", 3)
        check(oiio.ImageInput.open(coin, cfg) is None and "expected float[3]" in oiio.geterror(),
              "config light of the wrong type -> error")
        with open(tmp + "/junk.rexr", "wb") as f:
            f.write(b"not an exr at all")
        r = run(["iinfo", tmp + "/junk.rexr"], env=dict(ENV, OPENIMAGEIO_OPTIONS="try_all_readers=0"), ok=False)
        check(r.returncode != 0 and "no EXR magic number" in (r.stdout + r.stderr), "junk .rexr -> clear error")
        # A plain EXR with a .rexr name: no screenlit header.
        run(["oiiotool", "--create", "8x8", "3", "-o", tmp + "/plain.exr"])
        os.rename(tmp + "/plain.exr", tmp + "/plain.rexr")
        r = run(["iinfo", tmp + "/plain.rexr"], env=dict(ENV, OPENIMAGEIO_OPTIONS="try_all_readers=0"), ok=False)
        check(r.returncode != 0 and "not a screenlit relightable EXR" in (r.stdout + r.stderr),
              "plain EXR named .rexr -> clear error")
        # A compact file whose basis does not match its planes, or holds a NaN: the host program
        # gets the one-line error, from iinfo and from Python, and no crash.
        data = open(coin, "rb").read()
        check(b"screenlit:compactComponents\0int\0" in data, "the sample file is compact")
        key = b"screenlit:compactComponents\0int\0\x04\0\0\0"
        at = data.index(key) + len(key)
        k = struct.unpack("<i", data[at:at + 4])[0]
        bkey = b"screenlit:compactBasis\0floatvector\0"
        bat = data.index(bkey) + len(bkey) + 4
        for label, patched, want in (
                ("K + 1", data[:at] + struct.pack("<i", k + 1) + data[at + 4:], "screenlit:compactBasis has"),
                ("K = 0", data[:at] + struct.pack("<i", 0) + data[at + 4:], "screenlit:compactComponents 0 is outside"),
                ("NaN", data[:bat] + struct.pack("<f", float("nan")) + data[bat + 4:], "not finite")):
            bad = tmp + "/bad.rexr"
            with open(bad, "wb") as f:
                f.write(patched)
            r = run(["iinfo", bad], env=dict(ENV, OPENIMAGEIO_OPTIONS="try_all_readers=0"), ok=False)
            out = r.stdout + r.stderr
            check(r.returncode not in (0, -11, -6, 134, 139) and want in out and bad in out,
                  "compact basis %s -> iinfo error '%s'" % (label, want))
            check(oiio.ImageInput.open(bad + "?light=0.3,0.2,0.93") is None and want in oiio.geterror(),
                  "compact basis %s -> Python open fails with the message" % label)
        # Truncated file: an error, not a crash.
        with open(tmp + "/cut.rexr", "wb") as f:
            f.write(data[: len(data) // 2])
        r = run(["oiiotool", tmp + "/cut.rexr", "-o", tmp + "/cut.exr"],
                env=dict(ENV, OPENIMAGEIO_OPTIONS="try_all_readers=0"), ok=False)
        check(r.returncode not in (0, -11, -6, 134, 139), "truncated .rexr -> error exit, no crash (rc %d)" % r.returncode)

    elif CASE == "iv":
        xvfb = shutil.which("Xvfb")
        if not xvfb or not shutil.which("xwd") or not shutil.which("xdotool"):
            checks.skip("Xvfb, xwd or xdotool not installed")
        import time
        disp = ":%d" % (90 + os.getpid() % 500)
        x = subprocess.Popen([xvfb, disp, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.5)
        if x.poll() is not None:
            checks.skip("Xvfb cannot run here")
        env = dict(ENV, DISPLAY=disp)
        # -F: in the foreground. Without it iv forks a detached copy of itself and returns, and
        # that copy outlived every run of this test (found after the suite: one iv per run).
        iv = subprocess.Popen(["iv", "-F", coin + "?views=all"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              start_new_session=True)

        def shot(name):
            xwd = subprocess.run(["xwd", "-root", "-silent"], env=env, capture_output=True).stdout
            pnm = subprocess.run(["xwdtopnm"], input=xwd, capture_output=True).stdout
            with open(tmp + "/" + name + ".pnm", "wb") as f:
                f.write(pnm)
            return oiio.ImageBuf(tmp + "/" + name + ".pnm").get_pixels(oiio.FLOAT)

        try:
            time.sleep(4)
            a = shot("sub0")
            win = subprocess.run(["xdotool", "search", "--onlyvisible", "--class", "iv"], env=env,
                                 capture_output=True, text=True).stdout.split()
            if win:
                subprocess.run(["xdotool", "windowactivate", "--sync", win[0]], env=env)
            for _ in range(2):
                subprocess.run(["xdotool", "key", "--clearmodifiers", "greater"], env=env)
                time.sleep(1.0)
            b = shot("sub2")
            out = os.environ.get("SCREENLIT_TEST_SHOTS")
            if out:
                os.makedirs(out, exist_ok=True)
                for n in ("sub0", "sub2"):
                    run(["oiiotool", tmp + "/" + n + ".pnm", "-o", os.path.join(out, "iv_" + n + ".png")])
            check(a.std() > 0.01, "iv window shows an image (not a blank screen)")
            check(np.abs(a - b).mean() > 1e-3, "iv shows different pixels on another subimage (mean diff %.4f)"
                  % np.abs(a - b).mean())
        finally:
            # iv's whole process group is asked to stop, then killed, before Xvfb goes.
            import signal
            for sig in (signal.SIGTERM, signal.SIGKILL):
                try:
                    os.killpg(iv.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    iv.wait(timeout=5)
                    break
                except subprocess.TimeoutExpired:
                    pass
            x.terminate()
            x.wait(timeout=10)
    else:
        raise SystemExit("unknown case " + CASE)
finally:
    shutil.rmtree(tmp, ignore_errors=True)

checks.finish()
print("all checks passed")
