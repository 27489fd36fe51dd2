#!/usr/bin/env bash
# `screenlit view` on a 12 MP default .rexr (the fit of bench/capture_12mp.sh's photos), in
# headless Chromium at a 1920x1080 canvas: time to the first picture (the file's preview) and
# to the first view from the model, light moves → repainted, a zoom into a corner → the first
# full-resolution view, the server's peak memory; the same under a small --memory-mb (the
# finer levels read on demand, as a 100 MP file's would be).
#   usage: bench/view.sh [WORKDIR]      (needs `make` first, and `make test` once for
#                                        puppeteer-core in build/web-test/node_modules)
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-fit}
NODE_MODULES=${NODE_MODULES:-$SRC/build/web-test/node_modules}
[ -d "$NODE_MODULES/puppeteer-core" ] || { echo "bench/view.sh: no $NODE_MODULES/puppeteer-core (run make test once)"; exit 1; }
bash "$SRC/bench/capture_12mp.sh" "$SL" "$WORK"
[ -f "$WORK/view12.rexr" ] || "$SL" fit "$WORK/photos/lights.lp" -o "$WORK/view12.rexr" > /dev/null
NODE_PATH="$NODE_MODULES" node "$SRC/bench/view_bench.cjs" "$SL" "$WORK/view12.rexr" /usr/bin/chromium "$WORK/view-bench"
