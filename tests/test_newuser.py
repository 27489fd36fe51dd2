#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""The first hour of a new user: the README's commands run exactly as printed, docs/cli.md
checked against every command's --help (so the two cannot drift), and the messages a new user
meets when a command line is wrong. Run by ctest with Debian's Python:
    test_newuser.py SCREENLIT_EXE SOURCE_DIR PLUGIN_DIR CASE
"""
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request

import checks
from checks import check, run

SL, SRC, PLUGIN_DIR, CASE = sys.argv[1:5]
ENV = dict(os.environ, SCREENLIT_NO_PROGRESS="1")
for k in ("SCREENLIT_LIGHT", "SCREENLIT_VIEWS", "OIIO_LIBRARY_PATH"):
    ENV.pop(k, None)
checks.ENV = ENV


def commands():
    """The command names, from `screenlit --help`."""
    out = run([SL, "--help"]).stdout
    names = re.findall(r"^\s{2}([a-z]+)\s{2,}", out.split("Subcommands:")[1], re.M)
    check(len(names) >= 18, "screenlit --help lists the commands (%d)" % len(names))
    return names


def help_options(cmd):
    """Every option of `screenlit CMD --help`: a list of alias lists (long names, '--' kept)."""
    out = run([SL, cmd, "--help"]).stdout
    opts = []
    for line in out.splitlines():
        m = re.match(r"^\s{2}((?:-[A-Za-z0-9],)?(?:--[a-z0-9][a-z0-9-]*,?)+)", line)
        if m:
            longs = re.findall(r"--[a-z0-9][a-z0-9-]*", m.group(1))
            if longs and longs != ["--help"]:
                opts.append(longs + re.findall(r"(?<![a-z0-9-])-[A-Za-z0-9](?=,)", m.group(1)))
    return opts


def case_clidocs():
    text = open(os.path.join(SRC, "docs", "cli.md")).read()
    sections = {}
    for m in re.finditer(r"^## `screenlit ([a-z]+)`\n(.*?)(?=^## |\Z)", text, re.M | re.S):
        sections[m.group(1)] = m.group(2)
    for cmd in commands():
        check(cmd in sections, "docs/cli.md has a section for `screenlit %s`" % cmd)
        if cmd not in sections:
            continue
        body = sections[cmd]
        opts = help_options(cmd)
        missing = [a[0] for a in opts
                   if not any(re.search(r"(?<![A-Za-z0-9-])" + re.escape(n) + r"(?![A-Za-z0-9-])", body) for n in a)]
        check(not missing, "cli.md's `screenlit %s` names every option of its --help (missing: %s)"
              % (cmd, ", ".join(missing) or "none"))
        # Every option in the section's synopsis lines exists.
        known = {n for a in opts for n in a} | {"--help"}
        synopsis = [l for l in re.findall(r"```(?:sh)?\n(.*?)```", body, re.S)
                    for l in l.splitlines() if l.startswith("screenlit " + cmd)]
        unknown = sorted({o for l in synopsis for o in re.findall(r"(?<![a-z0-9-])--[a-z0-9][a-z0-9-]*", l)} - known)
        check(not unknown, "cli.md's `screenlit %s` synopsis has only options that exist (unknown: %s)"
              % (cmd, ", ".join(unknown) or "none"))


def readme_blocks():
    text = open(os.path.join(SRC, "README.md")).read()
    return [b.strip().splitlines() for b in re.findall(r"```sh\n(.*?)```", text, re.S)]


def case_readme():
    """Every command of the README's ```sh blocks, run in the source tree exactly as printed
    (`make test` is the command CI runs: .ci/run)."""
    blocks = readme_blocks()
    lines = [l for b in blocks for l in b]
    check(any(l.startswith("make demo") for l in lines) and any(l.startswith("make test") for l in lines),
          "README: the two commands, make demo and make test")
    xvfb = shutil.which("Xvfb")
    if not xvfb or not shutil.which("xwd"):
        checks.skip("Xvfb or xwd not installed (the README's iv line)")
    disp = ":%d" % (600 + os.getpid() % 300)
    x = subprocess.Popen([xvfb, disp, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.5)
    env = dict(ENV, DISPLAY=disp)
    exported = {}
    try:
        for line in lines:
            cmd = re.sub(r"\s+#\s.*$", "", line).strip()
            if not cmd or cmd.startswith("make test"):
                continue
            full = dict(env, **exported)
            if cmd.startswith("export "):
                # The line as printed, then the variable it set, for the lines after it.
                r = subprocess.run(["bash", "-c", cmd + "; env -0"], cwd=SRC, env=full, capture_output=True)
                check(r.returncode == 0, "README: %s" % cmd)
                for kv in r.stdout.split(b"\0"):
                    k, _, v = kv.decode().partition("=")
                    if k and full.get(k) != v:
                        exported[k] = v
                continue
            if cmd.startswith("iv "):
                # iv detaches from the shell; it lives while the X display does.
                # (Its streams to /dev/null: the detached copy would hold a pipe open.)
                r = subprocess.run(["bash", "-c", cmd], cwd=SRC, env=full, stdout=subprocess.DEVNULL,
                                   stderr=subprocess.DEVNULL, timeout=60)
                time.sleep(6)
                xwd = subprocess.run(["xwd", "-root", "-silent"], env=full, capture_output=True).stdout
                pnm = subprocess.run(["xwdtopnm"], input=xwd, capture_output=True).stdout
                shot = os.path.join(tempfile.mkdtemp(prefix="screenlit-iv-"), "iv.pnm")
                with open(shot, "wb") as f:
                    f.write(pnm)
                import OpenImageIO as oiio
                px = oiio.ImageBuf(shot).get_pixels(oiio.FLOAT)
                shutil.rmtree(os.path.dirname(shot), ignore_errors=True)
                sd = float(px.std()) if px is not None else 0.0
                check(r.returncode == 0 and sd > 0.01,
                      "README: %s (rc %d, a window with an image on the display: std %.3f)" % (cmd, r.returncode, sd))
                continue
            if " view " in cmd:
                p = subprocess.Popen(["bash", "-c", "exec " + cmd], cwd=SRC, env=full, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, start_new_session=True)
                url = None
                t0 = time.time()
                while time.time() - t0 < 60 and url is None:
                    l = p.stdout.readline()
                    m = re.search(r"open (http://\S+)", l)
                    url = m.group(1) if m else url
                page = urllib.request.urlopen(url, timeout=30).read() if url else b""
                os.killpg(p.pid, signal.SIGINT)
                p.wait(timeout=30)
                check(url is not None and b"<html" in page.lower(), "README: %s (serves its page at %s)" % (cmd, url))
                continue
            r = subprocess.run(["bash", "-c", cmd], cwd=SRC, env=full, capture_output=True, text=True, timeout=3000)
            check(r.returncode == 0, "README: %s (rc %d)" % (cmd, r.returncode))
            if r.returncode != 0:
                print(r.stdout[-2000:] + r.stderr[-2000:])
        for out in ("relit.exr", "normals.exr"):
            p = os.path.join(SRC, out)
            r = run(["iinfo", p], ok=False)
            check(r.returncode == 0 and "subimages" not in r.stdout.replace("oiio:subimages: 1\n", ""),
                  "README's oiiotool wrote %s, one image (%s)" % (out, r.stdout.strip()[:80]))
            if os.path.exists(p):
                os.remove(p)
    finally:
        x.terminate()
        x.wait(timeout=10)
        # Any iv still there (it dies with its display; this is in case it did not).
        for pid in os.listdir("/proc"):
            try:
                cmdline = open("/proc/%s/cmdline" % pid, "rb").read()
            except OSError:
                continue
            if pid.isdigit() and cmdline.startswith(b"iv\0") and b"coin.rexr?views=all" in cmdline:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except OSError:
                    pass


def case_messages():
    d = tempfile.mkdtemp(prefix="screenlit-newuser-")
    try:
        def says(args, code, *want):
            r = run([SL] + args, ok=False)
            out = r.stdout + r.stderr
            line = out.strip().splitlines()[-1] if out.strip() else ""
            ok = r.returncode == code and all(w in out for w in want) and line.startswith("screenlit: error: ")
            check(ok, "screenlit %s -> exit %d, %s (got %d: %s)" % (" ".join(args), code, " / ".join(want),
                                                                  r.returncode, line))

        says(["frobnicate"], 2, "unknown command 'frobnicate'", "see screenlit --help")
        says(["relihgt", "x.rexr"], 2, "did you mean 'relight'?")
        says([], 2, "give a command: plan, simulate")
        says(["fit", "--order", "7", "x.json", "-o", d + "/x.rexr"], 2, "--order", "1-5", "see screenlit fit --help")
        says(["simulate"], 2, "see screenlit simulate --help")
        says(["simulate", "--config", os.path.join(SRC, "sample_configs", "single_monitor.json")], 2,
             "give either --out DIR", "see screenlit simulate --help")
        says(["relight", "x.rexr", "--light", "0,0,-1", "-o", d + "/x.exr"], 2, "below the surface",
             "see screenlit relight --help")
        says(["relight", "x.rexr", "--mode", "specular", "--ks", "lots", "-o", d + "/x.exr"], 2, "--ks", "see screenlit relight --help")
        says(["view", "x.rexr", "--memory-mb", "3"], 2, "--memory-mb", "see screenlit view --help")
        # A folder where a light file belongs: which manifest is inside it, or the way to find the lights.
        os.makedirs(d + "/photos/jpg")
        open(d + "/photos/lights.lp", "w").write("1\nimg.jpg 0 0 1\n")
        says(["fit", d + "/photos", "-o", d + "/f.rexr"], 1, "is a folder, not a capture.json or .lp",
             d + "/photos/lights.lp")
        says(["fit", d + "/photos/jpg", "-o", d + "/f.rexr"], 1, "is a folder", "--spheres auto")
        check(not os.path.exists(d + "/f.rexr"), "nothing written")
        # eval opens what relight opens (.rti/.ptm).
        run([SL, "simulate", "--config", os.path.join(SRC, "sample_configs", "single_monitor.json"), "--scene",
             "relief", "--material", "matte", "--out", d + "/cap"])
        fit = run([SL, "fit", d + "/cap/capture.json", "-o", d + "/f.rexr"]).stdout
        m = re.search(r"the file \(compact layout, (\d+) components\) fits its photos with RMSE ([0-9.]+) .*"
                      r"--layout full: ([0-9.]+), the compact encoding adds ([0-9.]+)", fit)
        check(m is not None and len(re.findall("RMSE", fit.split("leave-one-out")[0])) == 1,
              "fit prints one line on what the file holds, its RMSE and --layout full's")
        full = run([SL, "fit", d + "/cap/capture.json", "--layout", "full", "-o", d + "/full.rexr"]).stdout
        mf = re.search(r"the file \(full layout\) fits its photos with RMSE ([0-9.]+)", full)
        check(m and mf and abs(float(m.group(3)) - float(mf.group(1))) < 1e-3,
              "the compact fit's '--layout full' figure is what --layout full gives (%s vs %s)"
              % (m and m.group(3), mf and mf.group(1)))
        run([SL, "convert", d + "/f.rexr", "-o", d + "/f.rti"])
        r = run([SL, "eval", d + "/f.rti", d + "/cap/capture.json"], ok=False)
        check(r.returncode == 0 and re.search(r"rmse [0-9.]+", r.stdout) is not None,
              "eval reads an .rti (rc %d: %s)" % (r.returncode, (r.stdout + r.stderr).strip()[-120:]))
        # shape prints a wrote line for its main output; relight's alpha only where it blends.
        r = run([SL, "shape", d + "/f.rexr", "-o", d + "/h.exr"])
        check(("wrote " + d + "/h.exr") in r.stdout, "shape: 'wrote' its height map")
        r = run([SL, "relight", d + "/f.rexr", "--light", "0.3,0.2,0.93", "-o", d + "/r.exr"]).stdout
        check("blend alpha" in r, "relight (relit) prints its blend alpha")
        r = run([SL, "relight", d + "/f.rexr", "--mode", "normal", "-o", d + "/n.exr"]).stdout
        check("wrote" in r and "blend alpha" not in r, "relight --mode normal prints no blend alpha")
        # publish takes -o/--output like every command (and --out still).
        r = run([SL, "publish", d + "/f.rexr", "--output", d + "/site"], ok=False)
        check(r.returncode == 0 and os.path.isdir(d + "/site"), "publish --output")
        # help shows the defaults and the types.
        h = run([SL, "capture", "--help"]).stdout
        check(re.search(r"--port INT.*=8642", h) is not None, "capture --help: the port's default")
        h = run([SL, "bench", "--help"]).stdout
        check(re.search(r"--repeat INT.*=1", h) is not None, "bench --help: --repeat's default")
        h = run([SL, "relight", "--help"]).stdout
        check(all(re.search(r"--%s NUM" % o, h) for o in ("kd", "ks", "exp", "gain")), "relight --help: NUM values")
        h = run([SL, "view", "--help"]).stdout
        check("64 - 1048576" in h, "view --help: --memory-mb's range")
    finally:
        shutil.rmtree(d, ignore_errors=True)


{"clidocs": case_clidocs, "readme": case_readme, "messages": case_messages}[CASE]()
checks.finish()
print("all checks passed")
