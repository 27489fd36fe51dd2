#!/usr/bin/env bash
# Extrapolation beyond the sampled cone, per zenith bin, on several captures: the default
# relit mode ("blend") against the paper's eq. 3 blend of HSH order 2 and Lambert ("paper")
# and Lambert alone — the table of `screenlit study` for each, and one summary line per bin.
#   usage: bench/extrapolation.sh [WORKDIR]        (needs `make` first)
# Captures: the shared lion (240 real dome lights) fitted within 35, 45 and 55 degrees, and
# simulated dome captures (41 lights from 6 to 82 degrees, as a museum dome) of a rough carved
# stone (cast shadows), the relief and the sphere, matte and glossy, each fitted within 45 degrees:
# these are the truth images themselves, without camera noise (until December 2026 this script
# passed --noise and --quantize to `simulate --light`, which ignored them; now it refuses them);
# and two captures as a DSLR photographs them (below).
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL=${SCREENLIT:-"$SRC/dist/bin/screenlit"}
WORK=${1:-$SRC/build/bench-extrapolation}
CFG="$SRC/sample_configs/single_monitor.json"
LION="$SRC/../shared/data/lion-real-rti/lights.lp"
mkdir -p "$WORK"

# 41 dome directions: rings of 1, 6, 6, 6 lights within 45 degrees, 7, 7, 4, 4 beyond.
dome_lights() {
  awk 'BEGIN {
    split("6 18 30 42 54 66 76 82", zen, " "); split("1 6 6 6 7 7 4 4", cnt, " ");
    p = 3.14159265358979 / 180;
    for (r = 1; r <= 8; ++r)
      for (i = 0; i < cnt[r]; ++i) {
        az = (360 / cnt[r]) * i + 17 * r;
        printf "%.6f %.6f %.6f\n", sin(zen[r] * p) * cos(az * p), sin(zen[r] * p) * sin(az * p), cos(zen[r] * p)
      }
  }'
}

dome_capture() {  # NAME SIMULATE-ARGS...
  local name=$1
  shift
  local dir="$WORK/$name"
  if [ ! -f "$dir/lights.lp" ]; then
    mkdir -p "$dir"
    local i=0 lp="$dir/lights.lp.tmp"
    echo 41 > "$lp"
    while read -r x y z; do
      local f
      f=$(printf "%02d.exr" $i)
      "$SL" simulate --config "$CFG" "$@" --light "$x,$y,$z" -o "$dir/$f" --force > /dev/null
      echo "$f $x $y $z" >> "$lp"
      i=$((i + 1))
    done < <(dome_lights)
    mv "$lp" "$dir/lights.lp"
  fi
}

# Captures that fail as real photographs do (docs/simulator.md): the same dome's 41 lights, the
# photos as a DSLR's JPEGs (noise, black level, flare, vignetting), a rough fossil on dark cloth
# (the real fossil's study: fitted within 45 degrees) and the stone.
real_capture() {  # NAME SIMULATE-ARGS...
  local name=$1
  shift
  if [ ! -f "$WORK/$name/lights.lp" ]; then
    PYTHONPATH="$SRC/tests" /usr/bin/python3 -c "import scenes; scenes.dome41_lights('$WORK/dome41.lp')"
    "$SL" simulate --config "$CFG" "$@" --lights "$WORK/dome41.lp" --camera dslr-jpeg --out "$WORK/$name" --force > /dev/null
  fi
}
real_capture fossil-cloth --scene fossil --material matte
real_capture stone-dslr --scene stone --material matte

dome_capture stone-matte --scene stone --material matte
dome_capture stone-glossy --scene stone --material glossy --specular 0.15 --shininess 30
dome_capture relief-matte --scene relief --material matte
dome_capture relief-glossy --scene relief --material glossy
dome_capture sphere-matte --scene sphere --material matte

summary="$WORK/summary.txt"
: > "$summary"
run_study() {  # LABEL LP CONE
  echo "== $1 (fitted within $3 deg)"
  "$SL" study "$2" --fit-below "$3" --csv "$WORK/$1-$3.csv" --force | tee "$WORK/$1-$3.txt"
  awk -v l="$1" -v c="$3" '$NF ~ /%$/ || /%   \(all/ {
      for (i = 1; i <= NF; ++i) if ($i ~ /%$/) v = $i;
      printf "%-14s %3s  %-8s %s\n", l, c, $1, v }' "$WORK/$1-$3.txt" >> "$summary"
  echo
}
for cone in 35 45 55; do
  run_study lion "$LION" $cone
done
for c in stone-matte stone-glossy relief-matte relief-glossy sphere-matte fossil-cloth stone-dslr; do
  run_study "$c" "$WORK/$c/lights.lp" 45
done
echo "== blend against the better of paper and lambert, per bin beyond the cone (negative: blend is better)"
cat "$summary"
