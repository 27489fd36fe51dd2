#!/usr/bin/env bash
# Accuracy on real photos (issue 3's target): fit 24 of the lion's lights within 45 deg of
# zenith, relight the other lights within 45 deg and compare with the photos.
#   usage: bench/lion_accuracy.sh [WORKDIR] [extra fit flags...]   (needs `make` first)
# The 24 are spread over the inside lights by index (every 104/24-th of them, in the .lp's
# order, which sweeps the dome ring by ring). Prints default, plain 9-term and Lambert RMSE.
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
LION="$SRC/../shared/data/lion-real-rti"
[ -f "$LION/lights.lp" ] || { echo "lion_accuracy: $LION/lights.lp not found (needs ../shared)" >&2; exit 2; }
WORK=${1:-$SRC/build/bench-lion}; shift || true
mkdir -p "$WORK"
# Inside lights (z >= cos 45deg), absolute paths; choose 24 evenly, test on the rest.
awk -v dir="$LION" 'NR > 1 && $4 >= 0.70710678 { print dir "/" $1, $2, $3, $4 }' "$LION/lights.lp" > "$WORK/inside.txt"
n=$(wc -l < "$WORK/inside.txt")
awk -v n="$n" -v k=24 'BEGIN { for (j = 0; j < k; ++j) pick[int(j * n / k) + 1] = 1 }
  { if (NR in pick) print > (out "/fit.body"); else print > (out "/test.body") }' out="$WORK" "$WORK/inside.txt"
for s in fit test; do { wc -l < "$WORK/$s.body"; cat "$WORK/$s.body"; } > "$WORK/$s.lp"; done
echo "lion: $(wc -l < "$WORK/fit.body") lights fitted, $(wc -l < "$WORK/test.body") held out, all within 45 deg"
run() {  # name, fit flags...
  local name=$1; shift
  "$SL" fit "$WORK/fit.lp" -o "$WORK/$name.rexr" --force "$@" > "$WORK/$name.fit.txt"
  local mode=relit
  [ "$name" = lambert ] && mode=lambert
  printf '%-10s rmse %s   (%s)\n' "$name" \
    "$("$SL" eval "$WORK/$name.rexr" "$WORK/test.lp" --mode "$mode" | awk '/^rmse/ {print $2}')" \
    "$(grep -m1 -i 'order' "$WORK/$name.fit.txt" | sed 's/^ *//')"
}
run default "$@"
run plain9 --order 2 --lambda 0 --lambert-prior 0
run lambert
