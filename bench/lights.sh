#!/bin/bash
# SPDX-License-Identifier: MIT
# Lights from spheres against the simulator's truth (the issue's targets: one sphere of radius
# >= 40 px, lights 10-80 deg, noise, clipped highlights: median <= 0.5 deg, worst <= 1.5 deg; two
# spheres in a pinhole camera: positions within 3 % of their distance). Prints one line per rig,
# with the wall time of `screenlit lights`.
#   bench/lights.sh [BUILD_DIR]
set -euo pipefail
HERE=$(cd "$(dirname "$0")/.." && pwd)
SL=${1:-$HERE/build}/cli/screenlit
OUT=$(mktemp -d /tmp/screenlit-bench-lights.XXXXXX)
trap 'rm -rf "$OUT"' EXIT
export SCREENLIT_NO_PROGRESS=1
direction_errors() {  # truth.lp estimate.lp
  /usr/bin/python3 - "$1" "$2" <<'P'
import math, sys
def rd(p):
    L = open(p).read().split('\n')
    return [tuple(map(float, l.split()[-3:])) for l in L[1:1 + int(L[0])]]
e = sorted(math.degrees(math.acos(min(1, sum(x * y for x, y in zip(a, b))))) for a, b in zip(rd(sys.argv[1]), rd(sys.argv[2])))
print("median %.3f deg, worst %.3f deg over %d lights" % (e[len(e) // 2], e[-1], len(e)), end="")
P
}
for rig in dome_black_sphere dome_chrome_sphere; do
  "$SL" simulate --dome "$HERE/sample_configs/$rig.json" --out "$OUT/$rig" --photo-format png >/dev/null
  t0=$(date +%s.%N)
  "$SL" lights "$OUT/$rig/images" -o "$OUT/$rig/est.lp" >/dev/null
  t1=$(date +%s.%N)
  printf "%-20s " "$rig"; direction_errors "$OUT/$rig/lights.lp" "$OUT/$rig/est.lp"
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "; %.2f s\n", b - a }'
done
rig=dome_two_spheres
"$SL" simulate --dome "$HERE/sample_configs/$rig.json" --out "$OUT/$rig" --photo-format png >/dev/null
t0=$(date +%s.%N)
"$SL" lights "$OUT/$rig/images" --camera focal_mm=50,sensor_mm=36 --sphere-mm 40 -o "$OUT/$rig/est.lp" >/dev/null
t1=$(date +%s.%N)
printf "%-20s " "$rig"; direction_errors "$OUT/$rig/lights.lp" "$OUT/$rig/est.lp"
/usr/bin/python3 - "$OUT/$rig" <<'P'
import json, math, sys
t = json.load(open(sys.argv[1] + "/lights_truth.json")); e = json.load(open(sys.argv[1] + "/est.json"))
r = sorted(math.dist(a["position_mm"], b["light"]["position_mm"]) / math.hypot(*a["position_mm"]) for a, b in zip(t["shots"], e["shots"]))
print("; positions: median %.2f %%, worst %.2f %% of the distance" % (100 * r[len(r) // 2], 100 * r[-1]), end="")
P
awk -v a="$t0" -v b="$t1" 'BEGIN { printf "; %.2f s\n", b - a }'

# LARGE=1: the same two-ball rig at 12 MP (4608x2592, 24 JPEG photos; simulating takes ~3 min here),
# the wall time and peak memory of `screenlit lights`.
if [ "${LARGE:-0}" = 1 ]; then
  /usr/bin/python3 - "$HERE/sample_configs/dome_two_spheres.json" "$OUT/big.json" <<'P'
import json, sys
s = json.load(open(sys.argv[1]))
s["camera"]["resolution"] = [4608, 2592]
json.dump(s, open(sys.argv[2], "w"))
P
  "$SL" simulate --dome "$OUT/big.json" --out "$OUT/big" --photo-format png >/dev/null
  mkdir -p "$OUT/big/jpg"
  for f in "$OUT"/big/images/*.png; do oiiotool "$f" --compression jpeg:95 -o "$OUT/big/jpg/$(basename "$f" .png).jpg"; done
  /usr/bin/time -f "%e %M" -o "$OUT/time" "$SL" lights "$OUT/big/jpg" --camera focal_mm=50,sensor_mm=36 --sphere-mm 40 \
      -o "$OUT/big/est.lp" >/dev/null
  printf "%-20s " "12 MP two balls"; direction_errors "$OUT/big/lights.lp" "$OUT/big/est.lp"
  awk '{ printf "; %.2f s, peak %.0f MiB\n", $1, $2 / 1024 }' "$OUT/time"
fi

# MOUNTS=1: a dome as real ones are (sample_configs/dome_mounts_12mp.json; docs/simulator.md): two
# chrome balls of 64 px radius at 12 MP, each in a mount whose polished ring mirrors the lit LED,
# the dome's unlit LEDs as static dots, vignetting, dark cloth, JPEG at quality 92 (~2 min to simulate).
# Prints what `screenlit lights` finds by itself and from circles drawn around ball and ring.
if [ "${MOUNTS:-0}" = 1 ]; then
  "$SL" simulate --dome "$HERE/sample_configs/dome_mounts_12mp.json" --out "$OUT/mounts" --photo-format jpg >/dev/null
  printf "%-20s " "12 MP mounts, auto"
  if "$SL" lights "$OUT/mounts/images" --camera focal_mm=50,sensor_mm=36 --sphere-mm 5.6 -o "$OUT/mounts/est.lp" \
      >/dev/null 2>"$OUT/mounts/err"; then
    direction_errors "$OUT/mounts/lights.lp" "$OUT/mounts/est.lp"; echo
  else
    cut -c1-160 "$OUT/mounts/err"
  fi
  # Circles drawn by hand around ball and ring (radius 128 px), as a user of the real captures did.
  printf "%-20s " "12 MP mounts, hint"
  "$SL" lights "$OUT/mounts/images" --camera focal_mm=50,sensor_mm=36 --sphere-mm 5.6 --sphere 642,1181,128 \
      --sphere 3966,1411,128 -o "$OUT/mounts/hint.lp" >/dev/null
  direction_errors "$OUT/mounts/lights.lp" "$OUT/mounts/hint.lp"; echo
fi
