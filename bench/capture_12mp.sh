#!/usr/bin/env bash
# Shared by the 12 MP benches: makes WORK/photos/ (41 JPEGs of 4608x2592 and lights.lp) once.
# The photos are a simulated glossy relief (42-patch grid, 41 shots used), upscaled to
# 12 MP, with sensor noise added after upscaling so that JPEG decoding does real work.
# SIZE (default 4608x2592) makes them larger: SIZE=13312x7488 for 100 MP (bench/view.sh).
#   usage: bench/capture_12mp.sh SCREENLIT WORK [SIZE]
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL=$1 WORK=$2 SIZE=${3:-4608x2592}
mkdir -p "$WORK"
[ -f "$WORK/photos/lights.lp" ] && exit 0
cfg="$WORK/config.json"
sed 's/"grid": { "rows": 4, "cols": 6, "fill": 0.8 }/"grid": { "rows": 6, "cols": 7, "fill": 0.8 }/; s/"resolution_px": \[256, 192\]/"resolution_px": [384, 216]/' \
  "$SRC/sample_configs/single_monitor.json" > "$cfg"
rm -rf "$WORK/sim" "$WORK/photos"
"$SL" simulate --config "$cfg" --scene relief --material glossy --out "$WORK/sim" > /dev/null
mkdir -p "$WORK/photos"
echo 41 > "$WORK/photos/lights.lp.tmp"
for i in $(seq 0 40); do
  n=$(printf "%03d" "$i")
  oiiotool "$WORK/sim/images/$n.exr" --resize "$SIZE" --noise:type=gaussian:stddev=0.01 \
    --colorconvert linear sRGB -d uint8 --quality 92 -o "$WORK/photos/$n.jpg"
  awk -v f="$n.jpg" -v k=$((i + 2)) 'NR==k {print f, $2, $3, $4}' "$WORK/sim/lights.lp" >> "$WORK/photos/lights.lp.tmp"
done
mv "$WORK/photos/lights.lp.tmp" "$WORK/photos/lights.lp"
