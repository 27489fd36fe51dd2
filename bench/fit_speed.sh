#!/usr/bin/env bash
# Fit speed and memory against decoding: 41 JPEGs of 4608x2592 (12 MP), as in issue 3.
#   usage: bench/fit_speed.sh [WORKDIR]     (needs `make` first; ~0.5 GB of disk)
# The photos (bench/capture_12mp.sh): a simulated glossy relief, upscaled to 12 MP, with noise.
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-fit}
mkdir -p "$WORK"
bash "$SRC/bench/capture_12mp.sh" "$SL" "$WORK"
shift || true
"$SL" bench "$WORK/photos/lights.lp" "$@"
