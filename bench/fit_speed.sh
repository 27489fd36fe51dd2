#!/usr/bin/env bash
# Fit speed, size and relit reads against decoding, on two 12 MP captures of 41 photos each
# (4608x2592 JPEGs), printed by one `screenlit bench` run:
#   1. bench/capture_12mp.sh: the synthetic capture of issue 3 (a glossy relief filling the
#      frame, upscaled from 384x216, noise added);
#   2. bench/capture_real12mp.sh: one that looks like a real dome capture (a rough fossil on
#      near-black cloth, ~13 % of the frame, a dome's 41 lights, a DSLR's noise and JPEGs).
#   usage: bench/fit_speed.sh [WORKDIR] [screenlit bench options]   (needs `make` first; ~1 GB of disk)
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-fit}
mkdir -p "$WORK"
bash "$SRC/bench/capture_12mp.sh" "$SL" "$WORK"
bash "$SRC/bench/capture_real12mp.sh" "$SL" "$WORK"
shift || true
"$SL" bench "$WORK/photos/lights.lp" "$WORK/real/lights.lp" "$@"
