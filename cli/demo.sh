#!/usr/bin/env bash
# `make demo`: the whole pipeline on the embedded default, a simulated monitor capture.
#   usage: demo.sh DIST_DIR DEMO_DIR
set -euo pipefail
DIST=$1
OUT=$2
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$DIST/bin/screenlit"
CFG="$SRC/sample_configs/single_monitor.json"

rm -rf "$OUT"
mkdir -p "$OUT"
echo "== plan: patterns to show on the monitor"
"$SL" plan --config "$CFG" --out "$OUT/plan"
echo "== simulate: a glossy relief photographed under each pattern"
"$SL" simulate --config "$CFG" --scene relief --material glossy --out "$OUT/capture"

# A contact sheet of the simulated photos (sRGB for viewing) and the true normal map.
shots=("$OUT"/capture/images/0{00,02,05,09,14,18,20,23}.exr)
oiiotool "${shots[@]}" --mosaic:pad=4 4x2 --colorconvert linear sRGB -o "$OUT/capture_sheet.png"
oiiotool "$OUT/capture/truth/normal.exr" --addc 1 --mulc 0.5 -d uint8 -o "$OUT/true_normals.png"
echo
echo "demo: patterns       $OUT/plan/patterns/ (show them full screen, one per photo)"
echo "demo: capture        $OUT/capture/ (images/*.exr, capture.json, lights.lp, truth/)"
echo "demo: look at        $OUT/capture_sheet.png  and  $OUT/true_normals.png"
