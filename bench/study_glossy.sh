#!/usr/bin/env bash
# The extrapolation study (issue 5) on a simulated glossy relief lit by distant lights in
# rings over the whole hemisphere (zenith 5..85 deg), as a light dome would capture it.
#   usage: bench/study_glossy.sh [WORKDIR] [extra study flags...]   (needs `make` first)
# Truth images come from `screenlit simulate --light` (exact distant lights, shadows,
# Blinn-Phong highlights), so every RMSE is against ground truth. ~2 min on 2 cores.
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-study-glossy}; shift || true
mkdir -p "$WORK/ring"
if [ ! -f "$WORK/ring/lights.lp" ]; then
  lp="$WORK/ring/lights.lp.tmp"; : > "$lp.body"; n=0
  for zen in 5 15 25 35 45 55 65 75 85; do
    k=$(( zen < 10 ? 4 : 12 ))
    for a in $(seq 0 $((k - 1))); do
      read -r x y z < <(awk -v t="$zen" -v a="$a" -v k="$k" 'BEGIN { d = atan2(0, -1) / 180;
        p = (360 / k * a + t) * d; printf "%.6f %.6f %.6f\n", sin(t*d)*cos(p), sin(t*d)*sin(p), cos(t*d) }')
      f=$(printf "%03d.exr" "$n")
      "$SL" simulate --config "$SRC/sample_configs/single_monitor.json" --scene relief --material glossy \
        --light "$x,$y,$z" -o "$WORK/ring/$f" --force > /dev/null
      echo "$f $x $y $z" >> "$lp.body"; n=$((n + 1))
    done
  done
  { echo "$n"; cat "$lp.body"; } > "$lp" && rm "$lp.body" && mv "$lp" "$WORK/ring/lights.lp"
fi
"$SL" study "$WORK/ring/lights.lp" --fit-below 45 --csv "$WORK/study.csv" --plot "$WORK/study.png" --force "$@"
echo "wrote $WORK/study.csv and $WORK/study.png"
