# SPDX-License-Identifier: MIT
"""Realistic simulated captures shared by the tests and the benches (docs/simulator.md):
the light layouts of real rigs, the camera config of a scene, and the shape metric the issues
measure real photographs with. Imported by tests/test_shape.py and bench/*.sh (PYTHONPATH)."""
import json
import math

import numpy as np
import OpenImageIO as oiio


def write_config(base_config, path, width, height, field_mm=80.0):
    """A copy of a sample config with the camera's resolution and field changed."""
    c = json.load(open(base_config))
    c["camera"]["resolution_px"] = [width, height]
    c["camera"]["field_width_mm"] = field_mm
    with open(path, "w") as f:
        json.dump(c, f, indent=1)
    return path


def _write_lp(path, dirs):
    with open(path, "w") as f:
        f.write("%d\n" % len(dirs))
        for k, (x, y, z) in enumerate(dirs):
            f.write("l%03d %.6f %.6f %.6f\n" % (k, x, y, z))
    return path


def ps96_lights(path):
    """96 lights as a photometric-stereo benchmark's: an 8 x 12 grid of LEDs on a plane in front
    of the object, up to 44 degrees from the view axis, its centre a little off the axis, each
    LED's brightness calibrated (they differ: -25 % to +25 % across the grid, +-8 % from LED to
    LED). Written as a light file with intensities (capture.json's shots)."""
    shots = []
    for i in range(12):
        for j in range(8):
            x = (i - 5.5) / 5.5 * 0.72 + 0.05
            y = (j - 3.5) / 3.5 * 0.55 - 0.04
            n = math.sqrt(x * x + y * y + 1)
            k = 1.0 + 0.25 * (i - 5.5) / 5.5 + 0.08 * math.sin(12.9898 * i + 78.233 * j)
            shots.append({"file": "l%03d" % len(shots),
                          "light": {"direction": [x / n, y / n, 1 / n], "intensity": round(k, 6)}})
    with open(path, "w") as f:
        json.dump({"shots": shots}, f, indent=1)
    return path


def dome41_lights(path):
    """41 dome directions as a museum dome's: rings of 1, 6, 6, 6 lights within 45 degrees and
    7, 7, 4, 4 beyond, up to 82 degrees from the zenith."""
    zen = [6, 18, 30, 42, 54, 66, 76, 82]
    cnt = [1, 6, 6, 6, 7, 7, 4, 4]
    dirs = []
    for r in range(8):
        for i in range(cnt[r]):
            az = math.radians(360.0 / cnt[r] * i + 17 * (r + 1))
            z = math.radians(zen[r])
            dirs.append((math.sin(z) * math.cos(az), math.sin(z) * math.sin(az), math.cos(z)))
    return _write_lp(path, dirs)


def read_z(path):
    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise SystemExit(buf.geterror())
    return buf.get_pixels(oiio.FLOAT)[:, :, 0].astype(np.float64)


def ball_error(truth_height_exr, height_px_exr):
    """The ball's shape error as the real benchmark is measured: the RMS deviation of the height
    (in pixels) over the ball's silhouette from a sphere of the silhouette's radius, the offset
    free, as a fraction of the radius. The silhouette is where the truth stands above the cloth."""
    t = read_z(truth_height_exr)
    e = read_z(height_px_exr)
    ball = t > t.min() + 1e-6
    H, W = t.shape
    yy, xx = np.mgrid[0:H, 0:W]
    cx, cy = xx[ball].mean() + 0.5, yy[ball].mean() + 0.5
    R = math.sqrt(ball.sum() / math.pi)
    r2 = (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2
    sphere = np.sqrt(np.maximum(R * R - r2, 0.0))
    d = (e - sphere)[ball & np.isfinite(e)]
    d = d - d.mean()
    return float(np.sqrt((d ** 2).mean()) / R), R
