#!/usr/bin/python3
# SPDX-License-Identifier: MIT
"""`screenlit batch` and `screenlit fit --tiles`, end to end. Run by ctest with Debian's Python:
    test_batch.py SCREENLIT_EXE CONFIG CASE SOURCE_DIR     (CASE: local | slurm | errors)
local:  4 simulated captures, one broken (a truncated photo), --local 2: the 3 .rexr byte-equal
        to direct `screenlit fit` runs, the broken one failed with its reason in its record and
        in --status (table and --json), exit 1; a rerun submits nothing; a removed output is
        the only one refitted; a changed photo or other options refit (and say so); an output
        without a record (someone else's) kept until --force;
        `fit --tiles 4 --local 2` byte-equal to the single fit, a removed tile part the only
        one redone.
slurm:  the same against a real Slurm (SLURM_CONF of a running cluster; else, as root, a
        single-node cluster started by tests/slurm/cluster.sh for this test; else skipped, 77):
        the batch through a job array (the scheduler's states in --status), scancel of a running
        job then a rerun that fits only what is missing, a rerun with nothing missing that submits
        nothing, `fit --tiles 4 --slurm` byte-equal to the single fit, a lost part redone alone.
errors: a missing capture, two captures with one name, one listed twice, an output folder of
        someone else's files, --slurm with no Slurm to reach, --status of a folder that is not a
        batch's, --local without --tiles, a damaged tile part: one-line errors.
"""
import filecmp
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import checks
from checks import check, run

SL, CONFIG, CASE, SRC = sys.argv[1:5]
TMP = tempfile.mkdtemp(prefix="screenlit-batch-")


def simulate(name, scene, config=CONFIG):
    d = os.path.join(TMP, name)
    run([SL, "simulate", "--config", config, "--scene", scene, "--material", "matte", "--noise", "0.003",
         "--quantize", "--photo-format", "png", "--out", d])
    return d


def captures():
    caps = [simulate(n, s) for n, s in (("relief", "relief"), ("sphere", "sphere"), ("stone", "stone"))]
    broken = simulate("broken", "step")
    photo = sorted(glob.glob(broken + "/images/*.png"))[2]
    with open(photo, "rb") as f:
        head = f.read(3000)
    with open(photo, "wb") as f:
        f.write(head)  # a truncated photo
    direct = {}
    for c in caps:
        out = c + ".direct.rexr"
        run([SL, "fit", c + "/capture.json", "-o", out])
        direct[os.path.basename(c)] = out
    return caps, broken, direct


def big_captures():
    """Three captures of 640x480 (a fit of a few seconds: long enough to be caught running), one
    simulated and copied (the simulator is the slow part)."""
    cfg = json.load(open(CONFIG))
    cfg["camera"]["resolution_px"] = [640, 480]
    big_cfg = os.path.join(TMP, "big.json")
    json.dump(cfg, open(big_cfg, "w"))
    first = simulate("big0", "relief", big_cfg)
    for i in (1, 2):
        shutil.copytree(first, os.path.join(TMP, "big%d" % i))
    return [os.path.join(TMP, "big%d" % i) for i in range(3)]


def status(out):
    r = run([SL, "batch", "--status", out, "--json"], ok=False)
    return {c["name"]: c for c in json.loads(r.stdout)["captures"]}, r.returncode


def check_batch(out, direct, label):
    for name, ref in direct.items():
        check(filecmp.cmp(os.path.join(out, name + ".rexr"), ref, shallow=False),
              "%s: %s.rexr byte-equal to a direct fit" % (label, name))
        rec = json.load(open(os.path.join(out, name + ".json")))
        check(rec["status"] == "done" and rec["fitRMSE"] > 0 and rec["peakRssMiB"] > 10 and rec["wallSeconds"] > 0
              and rec["bytes"] == os.path.getsize(ref) and len(rec["inputsHash"]) == 16,
              "%s: %s's record: done, RMSE %.3f, %.0f MiB peak, %.2f s" % (label, name, rec["fitRMSE"],
                                                                       rec["peakRssMiB"], rec["wallSeconds"]))
    rec = json.load(open(os.path.join(out, "broken.json")))
    check(rec["status"] == "failed" and "002.png" in rec["reason"] and "\n" not in rec["reason"],
          "%s: the broken capture failed, its reason one line naming the photo: %s" % (label, rec["reason"][:90]))
    check(not os.path.exists(os.path.join(out, "broken.rexr")), label + ": no output for the broken capture")
    st, rc = status(out)
    check(rc == 1 and st["broken"]["status"] == "failed" and all(st[n]["status"] == "done" for n in direct),
          label + ": --status: 3 done, 1 failed, exit 1")
    return st


def tiles_case(cap, runner, label):
    ref = cap + ".direct.rexr"
    out = os.path.join(TMP, "tiled-%s.rexr" % label)
    r = run([SL, "fit", cap + "/capture.json", "-o", out, "--tiles", "4", "--keep-tiles"] + runner)
    check(filecmp.cmp(out, ref, shallow=False), "%s: fit --tiles 4 byte-equal to the single fit" % label)
    parts = sorted(glob.glob(out + ".tiles/tile-*.part"))
    check(len(parts) == 4, "%s: 4 tile parts" % label)
    # A lost part (a killed tile job): the rerun redoes that tile alone.
    stamps = {p: os.stat(p).st_mtime_ns for p in parts}
    os.remove(parts[2])
    r = run([SL, "fit", cap + "/capture.json", "-o", out, "--tiles", "4", "--keep-tiles", "--force"] + runner)
    redone = [p for p in parts if not os.path.exists(p) or os.stat(p).st_mtime_ns != stamps[p]]
    check(redone == [parts[2]], "%s: after a lost part only that tile is refitted (%s)" %
          (label, [os.path.basename(p) for p in redone]))
    check(filecmp.cmp(out, ref, shallow=False), "%s: the reassembled file byte-equal again" % label)
    r = run([SL, "fit", cap + "/capture.json", "-o", out, "--tiles", "4", "--force"] + runner)
    check(not os.path.exists(out + ".tiles"), "%s: the tiles' folder removed after assembly" % label)
    return r


def case_local():
    caps, broken, direct = captures()
    out = os.path.join(TMP, "out")
    r = run([SL, "batch"] + caps + [broken, "--out", out, "--local", "2"], ok=False)
    check(r.returncode == 1, "local: exit 1 when a capture failed")
    check_batch(out, direct, "local")
    stamps = {n: os.stat(os.path.join(out, n + ".rexr")).st_mtime_ns for n in direct}
    r = run([SL, "batch"] + caps + ["--out", out, "--local", "2"])
    check("0 to fit, 3 already done" in r.stdout, "local: a rerun of the done ones fits nothing")
    os.remove(os.path.join(out, "sphere.rexr"))
    r = run([SL, "batch"] + caps + ["--out", out, "--local", "2"])
    check("1 to fit, 2 already done" in r.stdout, "local: a removed output is the only one refitted")
    check(all(os.stat(os.path.join(out, n + ".rexr")).st_mtime_ns == stamps[n] for n in ("relief", "stone")),
          "local: finished outputs not rewritten")
    # A changed photo: that capture refitted, and said; the others not.
    photo = sorted(glob.glob(caps[2] + "/images/*.png"))[0]
    shutil.copy(sorted(glob.glob(caps[0] + "/images/*.png"))[0], photo)
    r = run([SL, "batch"] + caps + ["--out", out])
    check("stone: its photos or manifest changed since stone.rexr was fitted: refitting" in r.stdout and
          "1 to fit (1 of them changed since fitted)" in r.stdout and
          os.stat(os.path.join(out, "stone.rexr")).st_mtime_ns != stamps["stone"] and
          os.stat(os.path.join(out, "relief.rexr")).st_mtime_ns == stamps["relief"],
          "local: changed inputs: that capture refitted and said so, the others kept")
    r = run([SL, "batch"] + caps + ["--out", out, "--order", "2"])
    check("3 to fit (3 of them changed since fitted)" in r.stdout and "the fit options changed" in r.stdout,
          "local: other fit options: refitted and said so")
    r = run([SL, "batch"] + caps + ["--out", out, "--order", "2", "--force"])
    check("3 to fit, 0 already done" in r.stdout, "local: --force refits the done ones too")
    # An output without a record (someone else's file) is never replaced without --force.
    shutil.copy(os.path.join(out, "relief.rexr"), os.path.join(out, "orphan.rexr"))
    orphan = simulate("orphan", "relief")
    r = run([SL, "batch", orphan, "--out", out], ok=False)
    check(r.returncode == 1 and "exists without a record of its fit: kept" in r.stdout,
          "local: an output without a record is kept (--force to replace it)")
    # @list and a folder's manifest; the table names every capture.
    lst = os.path.join(TMP, "list.txt")
    with open(lst, "w") as f:
        f.write("# captures\n%s\n\n%s/capture.json\n" % (caps[0], caps[1]))
    r = run([SL, "batch", "@" + lst, "--out", os.path.join(TMP, "out2")])
    check("2 to fit" in r.stdout and "relief" in r.stdout and "sphere" in r.stdout, "local: @list of captures")
    r = run([SL, "batch", "--status", out], ok=False)
    check("relief" in r.stdout and "done" in r.stdout and "failed" in r.stdout, "local: --status table")
    tiles_case(caps[0], ["--local", "2"], "local")
    # A worker killed while it fits (a crash): that capture reported, the rest fitted by a new worker.
    big = big_captures()
    out = os.path.join(TMP, "out-crash")
    p = subprocess.Popen([SL, "batch"] + big + ["--out", out, "--local", "1"], env=checks.ENV,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = False
    t0 = time.time()
    while p.poll() is None and time.time() - t0 < 300 and not killed:
        try:
            if json.load(open(os.path.join(out, "big1.json")))["status"] == "running":
                pid = int(json.load(open(os.path.join(out, "big1.json")))["job"].split(":")[1].split("@")[0])
                os.kill(pid, 9)
                killed = True
        except (OSError, ValueError, KeyError):
            time.sleep(0.02)
    so, se = p.communicate()
    st, rc = status(out)
    check(killed and p.returncode == 1 and st["big0"]["status"] == "done" and st["big2"]["status"] == "done" and
          st["big1"]["status"] == "failed" and "killed" in st["big1"]["reason"],
          "local: a worker killed mid-fit: that capture failed (%s), the others done" % st["big1"]["reason"])
    r = run([SL, "batch"] + big + ["--out", out, "--local", "1"])
    check("1 to fit, 2 already done" in r.stdout and not [f for f in os.listdir(out) if ".tmp-" in f],
          "local: the rerun fits the killed one alone and clears its temporary")


def slurm_up(env):
    return subprocess.run(["sinfo", "-h"], env=env, capture_output=True).returncode == 0


def case_slurm():
    own = None
    if not (os.environ.get("SLURM_CONF") and slurm_up(checks.ENV)):
        if os.geteuid() != 0 or not shutil.which("slurmctld", path=os.environ["PATH"] + ":/usr/sbin"):
            checks.skip("no running Slurm (SLURM_CONF) and not root with slurm-wlm to start one")
        own = os.path.join(TMP, "slurm")
        run(["bash", os.path.join(SRC, "tests/slurm/cluster.sh"), "start", own])
        checks.ENV["SLURM_CONF"] = os.path.join(own, "slurm.conf")
    try:
        slurm_cases()
    finally:
        if own:
            run(["bash", os.path.join(SRC, "tests/slurm/cluster.sh"), "stop", own], ok=False)


def wait_queue_empty(limit=120):
    for _ in range(limit * 10):
        if not run(["squeue", "-h"]).stdout.strip():
            return True
        time.sleep(0.1)
    return False


def slurm_cases():
    caps, broken, direct = captures()
    out = os.path.join(TMP, "out-slurm")
    r = run([SL, "batch"] + caps + [broken, "--out", out, "--slurm", "--max-running", "2", "--wait"], ok=False)
    check(r.returncode == 1 and "submitted job array" in r.stdout, "slurm: one job array, exit 1 (a capture failed)")
    st = check_batch(out, direct, "slurm")
    check(all("COMPLETED" in st[n]["scheduler"] for n in direct) and "FAILED" in st["broken"]["scheduler"],
          "slurm: --status shows the scheduler's view (COMPLETED x3, FAILED): %s" % st["broken"]["scheduler"])
    scripts = glob.glob(out + "/.batch/sbatch-*.sh")
    r = run([SL, "batch"] + caps + ["--out", out, "--slurm", "--wait"])
    check("0 to fit" in r.stdout and glob.glob(out + "/.batch/sbatch-*.sh") == scripts and
          "submitted" not in r.stdout, "slurm: a rerun with nothing missing submits nothing")

    # scancel of a running job: larger captures, one at a time.
    big = big_captures()
    out = os.path.join(TMP, "out-cancel")
    r = run([SL, "batch"] + big + ["--out", out, "--slurm", "--max-running", "1"])
    array = r.stdout.split("submitted job array ")[1].split()[0]
    t0 = time.time()
    while time.time() - t0 < 300:
        recs = {}
        for n in ("big0", "big1"):
            p = os.path.join(out, n + ".json")
            if os.path.exists(p):
                try:
                    recs[n] = json.load(open(p))["status"]
                except ValueError:
                    pass
        if recs.get("big0") == "done" and recs.get("big1") == "running":
            break
        time.sleep(0.05)
    run(["scancel", array])
    check(wait_queue_empty(), "slurm: the cancelled array left the queue")
    st, _ = status(out)
    check(st["big0"]["status"] == "done" and st["big1"]["status"] == "failed" and "killed" in st["big1"]["reason"]
          and st["big2"]["status"] == "failed",
          "slurm: after scancel: big0 done, big1 killed (%s), big2 never ran (%s)" %
          (st["big1"]["reason"], st["big2"]["reason"]))
    check(not glob.glob(out + "/.big1*tmp*") and not os.path.exists(os.path.join(out, "big1.rexr")),
          "slurm: the killed job left no output and no temporary")
    stamp = os.stat(os.path.join(out, "big0.rexr")).st_mtime_ns
    r = run([SL, "batch"] + big + ["--out", out, "--slurm", "--wait"])
    check("2 to fit, 1 already done" in r.stdout and os.stat(os.path.join(out, "big0.rexr")).st_mtime_ns == stamp,
          "slurm: the rerun fits only what is missing")
    st, rc = status(out)
    check(rc == 0 and all(st[n]["status"] == "done" for n in ("big0", "big1", "big2")), "slurm: all done after the rerun")
    r = tiles_case(caps[0], ["--slurm"], "slurm")
    check("submitted to Slurm" in r.stdout, "slurm: the tiled fit went through sbatch")


def case_errors():
    cap = simulate("relief", "relief")
    r = run([SL, "batch", os.path.join(TMP, "nope"), "--out", os.path.join(TMP, "o")], ok=False)
    check(r.returncode == 1 and r.stderr.count("\n") == 1 and "nope" in r.stderr, "errors: a missing capture: " + r.stderr.strip())
    os.makedirs(os.path.join(TMP, "b"))
    shutil.copytree(cap, os.path.join(TMP, "b", "relief"))
    r = run([SL, "batch", cap, os.path.join(TMP, "b", "relief"), "--out", os.path.join(TMP, "o")], ok=False)
    check(r.returncode == 1 and "name" in r.stderr and r.stderr.count("\n") == 1, "errors: two captures with one name: " + r.stderr.strip())
    r = run([SL, "batch", cap, "--out", TMP], ok=False)
    check(r.returncode == 1 and "not a screenlit batch's" in r.stderr and r.stderr.count("\n") == 1,
          "errors: an output folder of someone else's files: " + r.stderr.strip())
    r = run([SL, "batch", cap, cap + "/capture.json", "--out", os.path.join(TMP, "o")], ok=False)
    check(r.returncode == 1 and "listed twice" in r.stderr, "errors: a capture listed twice: " + r.stderr.strip())
    env = dict(checks.ENV, SLURM_CONF=os.path.join(TMP, "no-slurm.conf"), PATH=checks.ENV["PATH"] + ":/usr/sbin")
    if shutil.which("squeue", path=env["PATH"]):
        # A cluster whose controller is not running (Slurm's client retries for ~20 s).
        dead = os.path.join(TMP, "dead.conf")
        with open(dead, "w") as f:
            f.write("ClusterName=dead\nSlurmctldHost=localhost\nSlurmctldPort=6999\nAuthType=auth/munge\n"
                    "NodeName=localhost CPUs=1\nPartitionName=p Nodes=ALL Default=YES\n")
        r = run([SL, "batch", cap, "--out", os.path.join(TMP, "o3"), "--slurm"], ok=False,
                env=dict(env, SLURM_CONF=dead))
        check(r.returncode == 1 and "does not answer" in r.stderr and "--local" in r.stderr and
              r.stderr.count("\n") == 1 and not os.path.exists(os.path.join(TMP, "o3")),
              "errors: --slurm with its controller down: " + r.stderr.strip())
    r = run([SL, "batch", cap, "--out", os.path.join(TMP, "o3"), "--slurm"], ok=False, env=env)
    check(r.returncode == 1 and "--local" in r.stderr and r.stderr.count("\n") == 1 and
          not os.path.exists(os.path.join(TMP, "o3")),
          "errors: --slurm without a reachable Slurm: " + r.stderr.strip())
    r = run([SL, "fit", cap + "/capture.json", "-o", os.path.join(TMP, "s.rexr"), "--tiles", "2", "--slurm"],
            ok=False, env=env)
    check(r.returncode == 1 and "--local" in r.stderr and r.stderr.count("\n") == 1,
          "errors: fit --tiles --slurm without a reachable Slurm: " + r.stderr.strip())
    r = run([SL, "batch", "--status", TMP], ok=False)
    check(r.returncode == 1 and "not a batch folder" in r.stderr, "errors: --status of another folder: " + r.stderr.strip())
    r = run([SL, "fit", cap + "/capture.json", "-o", os.path.join(TMP, "x.rexr"), "--local", "2"], ok=False)
    check(r.returncode == 2 and "--tiles" in r.stderr, "errors: --local without --tiles: " + r.stderr.strip())
    # A damaged part: the assembly refuses it, nothing written.
    out = os.path.join(TMP, "t.rexr")
    run([SL, "fit", cap + "/capture.json", "-o", out, "--tiles", "3", "--keep-tiles"])
    os.remove(out)
    part = sorted(glob.glob(out + ".tiles/tile-*.part"))[1]
    with open(part, "r+b") as f:
        f.truncate(os.path.getsize(part) // 2)
    r = run([SL, "fit", cap + "/capture.json", "-o", out, "--tiles", "3", "--stage", "assemble", "--work",
             out + ".tiles"], ok=False)
    check(r.returncode == 1 and "truncated" in r.stderr and not os.path.exists(out) and r.stderr.count("\n") == 1,
          "errors: a truncated tile part: " + r.stderr.strip())
    left = [f for f in os.listdir(TMP) if ".tmp-" in f]
    check(not left, "errors: no temporaries left (%s)" % left)


{"local": case_local, "slurm": case_slurm, "errors": case_errors}[CASE]()
shutil.rmtree(TMP, ignore_errors=True)
checks.finish()
