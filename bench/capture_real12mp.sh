#!/usr/bin/env bash
# Shared by the 12 MP benches: makes WORK/real/ (41 JPEGs of 4608x2592, capture.json, lights.lp) once:
# a capture that looks like the real dome captures of docs/simulator.md and
# ../shared/reference/real-captures.md — a rough fossil on near-black textured cloth (the rock
# ~13 % of the frame, the cloth ~0.011 linear), a museum dome's 41 lights up to 82 degrees, a
# DSLR's noise, black level, flare and vignetting, the lens's and demosaicing's blur (0.8 px), and
# 8-bit sRGB JPEG at quality 90 (~1.4 MB a photo here; the real ones are ~1.07 MB). Rendered at
# full resolution (the cloth's fibres are per pixel), about 3 minutes on two cores.
#   usage: bench/capture_real12mp.sh SCREENLIT WORK
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL=$1 WORK=$2
mkdir -p "$WORK"
[ -f "$WORK/real/lights.lp" ] && exit 0
PYTHONPATH="$SRC/tests" /usr/bin/python3 -c "
import scenes
scenes.write_config('$SRC/sample_configs/single_monitor.json', '$WORK/real-camera.json', 4608, 2592, 120.0)
scenes.dome41_lights('$WORK/dome41.lp')"
rm -rf "$WORK/real.tmp"
"$SL" simulate --config "$WORK/real-camera.json" --scene fossil --material matte --lights "$WORK/dome41.lp" \
  --camera dslr-jpeg --blur 0.8 --jpeg-quality 90 --out "$WORK/real.tmp" --force > /dev/null
rm -rf "$WORK/real.tmp/truth"   # 12 MP float truth images: not needed by the benches
mv "$WORK/real.tmp" "$WORK/real"
