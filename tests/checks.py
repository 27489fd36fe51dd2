# SPDX-License-Identifier: MIT
"""What the Python end-to-end tests share: check() records a named assertion, run() runs a
command (failing the test when it must succeed), srgb_encode(), finish() exits non-zero
when a check failed. Each test sets checks.ENV to the environment its commands need."""
import os
import subprocess
import sys

import numpy as np

ENV = dict(os.environ, SCREENLIT_NO_PROGRESS="1")
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def run(args, ok=True, env=None):
    r = subprocess.run(args, env=env or ENV, capture_output=True, text=True)
    if ok and r.returncode != 0:
        raise SystemExit("command failed: %s\n%s%s" % (" ".join(args), r.stdout, r.stderr))
    return r


def srgb_encode(a):
    """IEC 61966-2-1, clamped to [0, 1] as 8-bit files and viewers clamp."""
    a = np.clip(a, 0, 1)
    return np.where(a <= 0.0031308, 12.92 * a, 1.055 * np.power(a, 1 / 2.4) - 0.055)


def skip(reason):
    """This test cannot run here: exit 77 (ctest's SKIP_RETURN_CODE), or under SCREENLIT_STRICT
    (CI: a skipped test is a failed one) fail with the reason."""
    if os.environ.get("SCREENLIT_STRICT"):
        print("FAIL (SCREENLIT_STRICT: a skip is a failure): " + reason)
        sys.exit(1)
    print("SKIP: " + reason)
    sys.exit(77)


def finish():
    if failures:
        print("%d check(s) failed" % len(failures))
        sys.exit(1)
