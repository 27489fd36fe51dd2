#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""Fault injection, end to end. Run by ctest with Debian's Python:
    test_faults.py SCREENLIT_EXE CONFIG CASE        (CASE: kill | disk | inputs)
kill:   `screenlit fit` killed with SIGKILL at 100 random moments: never a final .rexr that is
        not the whole, correct file; only hidden temporaries, which the next run removes; the
        inputs untouched. SIGTERM and SIGINT leave nothing at all.
disk:   a full disk (a file-size limit, `ulimit -f`) under fit, relight, convert and simulate:
        a one-line error naming the output, exit 1, no output and no temporary left.
inputs: photos missing, unreadable, a folder, truncated, of another size, NaN/Inf pixels,
        changed while the fit runs; a truncated capture.json: one-line errors naming the file.
"""
import glob
import hashlib
import json
import os
import random
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np
import OpenImageIO as oiio

import checks
from checks import check

SL, CONFIG, CASE = sys.argv[1:4]
ENV = checks.ENV
tmp = tempfile.mkdtemp(prefix="screenlit-faults-")


def run(args, **kw):
    return subprocess.run([SL] + args, env=ENV, capture_output=True, text=True, **kw)


def digest(paths):
    h = hashlib.sha256()
    for p in sorted(paths):
        h.update(p.encode())
        with open(p, "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def channels(path):
    """All channels of a file as float, or None when it does not read whole."""
    inp = oiio.ImageInput.open(path)
    if inp is None:
        oiio.geterror()
        return None
    px = inp.read_image(oiio.FLOAT)
    inp.close()
    return px


def one_line_error(r, *needles):
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    ok = r.returncode == 1 and len(lines) == 1 and lines[0].startswith("screenlit: error: ") and \
        all(n in lines[0] for n in needles)
    if not ok:
        print("  rc=%d stderr=%r" % (r.returncode, r.stderr))
    return ok


def leftovers(folder, keep=()):
    return sorted(set(os.listdir(folder)) - set(keep))


# A small simulated capture: EXR photos (OpenEXR reads scanlines lazily, so changes while
# the fit runs are seen), 25 shots with the black frame.
cap = os.path.join(tmp, "cap")
r = run(["simulate", "--config", CONFIG, "--scene", "relief", "--out", cap])
assert r.returncode == 0, r.stderr
capture = os.path.join(cap, "capture.json")
inputs = glob.glob(os.path.join(cap, "**", "*"), recursive=True)
inputs = [p for p in inputs if os.path.isfile(p)]
before = digest(inputs)

if CASE == "kill":
    out_dir = os.path.join(tmp, "out")
    os.makedirs(out_dir)
    ref = os.path.join(tmp, "ref.rexr")
    t0 = time.monotonic()
    r = run(["fit", capture, "-o", ref, "--order", "3"])
    T = time.monotonic() - t0
    check(r.returncode == 0, "reference fit (%.2f s)" % T)
    ref_px = channels(ref)
    out = os.path.join(out_dir, "k.rexr")
    rng = random.Random(20261215)
    finals = temps = complete_temps = bad = most = 0
    for k in range(100):
        # Moments over the whole run and a little beyond (some kills land after the rename).
        delay = rng.uniform(0.0, 1.15 * T)
        p = subprocess.Popen([SL, "fit", capture, "-o", out, "--order", "3", "--force"], env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        p.send_signal(signal.SIGKILL)
        p.wait()
        if os.path.exists(out):
            finals += 1
            px = channels(out)
            if px is None or not np.array_equal(px, ref_px):
                bad += 1
                print("  kill %d at %.3f s: the final .rexr is not the whole file" % (k, delay))
            os.remove(out)
        # Each run removes what the killed one before it left: at most two temporaries here (a
        # fit with cast shadows writes its model first, then the file again with its horizon).
        now = [f for f in os.listdir(out_dir) if f.startswith(".k.tmp-") and f.endswith(".rexr")]
        most = max(most, len(now))
        if now:
            temps += 1
            if channels(os.path.join(out_dir, now[0])) is not None:
                complete_temps += 1
        for f in os.listdir(out_dir):
            if f not in now:
                bad += 1
                print("  unexpected file after a kill: " + f)
    left = [f for f in os.listdir(out_dir) if f.startswith(".k.tmp-")]
    print("100 kills over 0-%.2f s: %d left a complete final .rexr (killed after the rename), "
          "%d a hidden temporary (%d of them a readable EXR; at most %d at a time), %d corrupt" %
          (1.15 * T, finals, temps, complete_temps, most, bad))
    check(bad == 0, "100 SIGKILLs during fit: 0 corrupt or unexpected outputs")
    check(temps > 0 and most <= 2, "kills left temporaries (the test reached the writes), each removed by the next run")
    r = run(["fit", capture, "-o", out, "--order", "3"])
    check(r.returncode == 0 and r.stderr.count("left by an interrupted run") == len(left),
          "the next run removes the %d temporaries and says so" % len(left))
    check(os.listdir(out_dir) == ["k.rexr"], "only the finished output remains")
    check(np.array_equal(channels(out), ref_px), "and it equals the uninterrupted fit")
    # A polite stop (SIGTERM from a job scheduler, Ctrl-C) leaves nothing at all.
    os.remove(out)
    for sig in (signal.SIGTERM, signal.SIGINT):
        p = subprocess.Popen([SL, "fit", capture, "-o", out, "--order", "3"], env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 30
        while not any(f.startswith(".k.tmp-") for f in os.listdir(out_dir)) and time.monotonic() < deadline:
            time.sleep(0.005)
        p.send_signal(sig)
        p.wait()
        check(p.returncode == -sig and os.listdir(out_dir) == [],
              "%s while writing: the process ends by the signal and leaves nothing (rc %d, %s)" %
              (signal.Signals(sig).name, p.returncode, os.listdir(out_dir)))
    check(digest(inputs) == before, "the inputs are untouched")

elif CASE == "disk":
    limit = 64 * 1024  # bytes: every output below is larger

    def small_disk():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    rexr = os.path.join(tmp, "full.rexr")
    r = run(["fit", capture, "-o", rexr, "--order", "2"])
    check(r.returncode == 0, "a fit without the limit")
    jobs = [("fit", ["fit", capture, "-o", os.path.join(tmp, "d", "x.rexr"), "--order", "2"], "x.rexr"),
            ("relight", ["relight", rexr, "--light", "0.3,0.2,0.93", "-o", os.path.join(tmp, "d", "x.exr")], "x.exr"),
            ("convert", ["convert", rexr, "-o", os.path.join(tmp, "d", "x.rti")], "x.rti"),
            ("simulate", ["simulate", "--config", CONFIG, "--out", os.path.join(tmp, "d", "shoot")], "shoot")]
    for name, args, target in jobs:
        os.makedirs(os.path.join(tmp, "d"), exist_ok=True)
        r = subprocess.run([SL] + args, env=ENV, capture_output=True, text=True, preexec_fn=small_disk)
        check(one_line_error(r, target) and ("File too large" in r.stderr or "space" in r.stderr),
              "%s on a full disk: one line naming %s (%s)" % (name, target, r.stderr.strip()))
        check(os.listdir(os.path.join(tmp, "d")) == [], "%s: nothing left behind" % name)
        shutil.rmtree(os.path.join(tmp, "d"))
    check(digest(inputs) == before, "the inputs are untouched")

elif CASE == "inputs":
    out = os.path.join(tmp, "o.rexr")
    shots = json.load(open(capture))["shots"]
    victim = os.path.join(cap, shots[3]["file"])
    saved = victim + ".saved"
    shutil.copy(victim, saved)

    def restore():
        if os.path.isdir(victim):
            shutil.rmtree(victim)
        elif os.path.exists(victim):
            os.chmod(victim, 0o644)
            os.remove(victim)
        shutil.copy(saved, victim)

    def fit_fails(what, *needles):
        r = run(["fit", capture, "-o", out, "--order", "2"])
        check(one_line_error(r, *needles) and not os.path.exists(out) and leftovers(tmp, ["cap"]) == [],
              "%s: one-line error, no output (%s)" % (what, r.stderr.strip()))

    name = os.path.basename(victim)
    os.remove(victim)
    fit_fails("a missing photo", name)
    restore()
    os.remove(victim)
    os.makedirs(victim)
    fit_fails("a folder where a photo should be", name)
    restore()
    os.chmod(victim, 0)
    if os.geteuid() != 0:
        fit_fails("an unreadable photo", name)
    else:
        # Permissions do not stop root: the fit runs as nobody (setpriv, util-linux), with the
        # capture readable and the output's folder writable by it, the photo still mode 0.
        os.chmod(tmp, 0o777)
        for d, dirs, files in os.walk(cap):
            os.chmod(d, 0o755)
            for f in files:
                if os.path.join(d, f) != victim:
                    os.chmod(os.path.join(d, f), 0o644)
        r = subprocess.run(["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", SL, "fit", capture, "-o", out,
                            "--order", "2"], env=ENV, capture_output=True, text=True)
        check(one_line_error(r, name) and not os.path.exists(out) and leftovers(tmp, ["cap"]) == [],
              "an unreadable photo (the fit as nobody): one-line error, no output (%s)" % r.stderr.strip())
        os.chmod(tmp, 0o700)
    restore()
    data = open(saved, "rb").read()
    with open(victim, "wb") as f:
        f.write(data[:len(data) // 2])
    fit_fails("a truncated photo", name)
    restore()
    oiio.ImageBufAlgo.resize(oiio.ImageBuf(saved), roi=oiio.ROI(0, 100, 0, 80)).write(victim)
    fit_fails("a photo of another size", name, "100x80")
    restore()
    for bad, label in ((float("nan"), "a NaN"), (float("inf"), "an Inf")):
        buf = oiio.ImageBuf(saved)
        px = buf.get_pixels(oiio.FLOAT)
        px[57, 31, 1] = bad
        o = oiio.ImageOutput.create(victim)  # (ImageBuf.set_pixels with a NaN: SIGFPE in OIIO 2.4)
        o.open(victim, buf.spec())
        o.write_image(px)
        o.close()
        fit_fails("%s pixel in an EXR photo" % label, name, "x=31, y=57")
        restore()
    # A capture.json cut short, or not JSON.
    text = open(capture).read()
    cut = os.path.join(cap, "cut.json")
    with open(cut, "w") as f:
        f.write(text[:len(text) // 3])
    r = run(["fit", cut, "-o", out])
    check(one_line_error(r, "cut.json") and not os.path.exists(out), "a truncated capture.json (%s)" % r.stderr.strip())
    os.remove(cut)
    # Changed while the fit runs: replaced by a photo of another size (a new file: the fit
    # keeps reading the one it opened, or stops with an error), or cut short in place.
    ref = os.path.join(tmp, "ref.rexr")
    t0 = time.monotonic()
    check(run(["fit", capture, "-o", ref, "--order", "2"]).returncode == 0, "reference fit")
    T = time.monotonic() - t0
    small = os.path.join(tmp, "small.exr")
    oiio.ImageBufAlgo.resize(oiio.ImageBuf(saved), roi=oiio.ROI(0, 100, 0, 80)).write(small)
    ref_px = channels(ref)
    for how in ("replaced", "truncated"):
        outcomes = {"same": 0, "error": 0, "bad": 0}
        for k in range(6):
            p = subprocess.Popen([SL, "fit", capture, "-o", out, "--order", "2"], env=ENV,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            time.sleep(T * (0.1 + 0.15 * k))
            if how == "replaced":
                shutil.copy(small, victim + ".new")
                os.replace(victim + ".new", victim)
            else:
                with open(victim, "r+b") as f:
                    f.truncate(os.path.getsize(victim) // 3)
            err = p.communicate()[1]
            lines = [l for l in err.splitlines() if l.strip()]
            if p.returncode == 0 and np.array_equal(channels(out), ref_px):
                outcomes["same"] += 1
            elif p.returncode == 1 and len(lines) == 1 and name in lines[0] and not os.path.exists(out):
                outcomes["error"] += 1
            else:
                outcomes["bad"] += 1
                print("  %s photo, run %d: rc=%d %r" % (how, k, p.returncode, err))
            if os.path.exists(out):
                os.remove(out)
            restore()
        check(outcomes["bad"] == 0 and leftovers(tmp, ["cap", "ref.rexr", "small.exr"]) == [],
              "a photo %s during the fit: the whole fit of the photos opened, or a one-line error "
              "naming it; never a wrong output (%s)" % (how, outcomes))
    os.remove(saved)
    check(digest(inputs) == before, "the inputs are untouched")

shutil.rmtree(tmp)
checks.finish()
