#!/usr/bin/env bash
# Batch and tiled fits against plain fits, in one run (the machine is shared: ratios, pair by pair).
#   usage: bench/batch.sh [WORKDIR] [PAIRS]     (needs `make` first)
# 1. 8 small captures (4 scenes x matte/glossy, 384x288 8-bit PNGs, 24 photos): fitting them one
#    after another (`screenlit fit`, all cores each) against `screenlit batch --local 2`; the
#    issue's target is a ratio <= 0.6 on two cores.
# 2. The 12 MP capture of bench/fit_speed.sh, when it is there (WORKDIR/../bench-fit/photos):
#    one fit against `fit --tiles 4 --local 2` (wall, and CPU of all jobs: the issue's target is
#    <= 1.15x a single fit's), the two files compared byte for byte; and --tiles 16.
# 3. With SLURM_CONF of a running cluster: the batch through Slurm (--wait), its overhead.
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-batch}
PAIRS=${2:-3}
mkdir -p "$WORK"
export SCREENLIT_NO_PROGRESS=1
cfg="$WORK/config.json"
sed 's/"resolution_px": \[256, 192\]/"resolution_px": [384, 288]/' "$SRC/sample_configs/single_monitor.json" > "$cfg"
caps=()
for scene in relief sphere stone step; do
  for mat in matte glossy; do
    d="$WORK/cap-$scene-$mat"
    [ -f "$d/capture.json" ] || "$SL" simulate --config "$cfg" --scene "$scene" --material "$mat" --noise 0.003 \
      --quantize --photo-format png --out "$d" --force > /dev/null
    caps+=("$d")
  done
done
now() { date +%s.%N; }
calc() { awk "BEGIN { print $1 }"; }
ratios=()
for p in $(seq "$PAIRS"); do
  rm -rf "$WORK/seq" "$WORK/par"; mkdir -p "$WORK/seq"
  t0=$(now)
  for d in "${caps[@]}"; do "$SL" fit "$d/capture.json" -o "$WORK/seq/$(basename "$d").rexr" > /dev/null; done
  t1=$(now)
  "$SL" batch "${caps[@]}" --out "$WORK/par" --local 2 > /dev/null
  t2=$(now)
  seq_s=$(calc "$t1 - $t0"); par_s=$(calc "$t2 - $t1")
  same=yes
  for d in "${caps[@]}"; do
    n=$(basename "$d")
    cmp -s "$WORK/seq/$n.rexr" "$WORK/par/$n.rexr" || same=no
  done
  r=$(calc "$par_s / $seq_s")
  ratios+=("$r")
  printf "pair %d: 8 fits one after another %.2f s, batch --local 2 %.2f s: ratio %.3f (outputs byte-equal: %s)\n" \
    "$p" "$seq_s" "$par_s" "$r" "$same"
done
printf "batch --local 2 / sequential, median of %d pairs: %.3f (target <= 0.6)\n" "$PAIRS" \
  "$(printf "%s\n" "${ratios[@]}" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')"
peak=$(/usr/bin/python3 -c 'import json,glob,sys; r=[json.load(open(f)) for f in glob.glob(sys.argv[1]+"/*.json")]; print("%.0f" % max(x["peakRssMiB"] for x in r))' "$WORK/par")
echo "batch jobs' largest peak RSS: $peak MiB"

# Wall and CPU seconds (user + system, the command and every process it waited for) of a command.
timed_cpu() {
  /usr/bin/python3 -c 'import resource, subprocess, sys, time
t = time.time(); subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, check=True)
r = resource.getrusage(resource.RUSAGE_CHILDREN)
print("%.2f %.2f" % (time.time() - t, r.ru_utime + r.ru_stime))' "$@"
}
BIG="$WORK/../bench-fit/photos/lights.lp"
if [ -f "$BIG" ]; then
  rm -f "$WORK/big-one.rexr" "$WORK/big-tiled.rexr"
  read -r w1 c1 < <(timed_cpu "$SL" fit "$BIG" -o "$WORK/big-one.rexr")
  read -r w2 c2 < <(timed_cpu "$SL" fit "$BIG" -o "$WORK/big-tiled.rexr" --tiles 4 --local 2)
  cmp -s "$WORK/big-one.rexr" "$WORK/big-tiled.rexr" && same=yes || same=no
  printf "12 MP (41 JPEGs): one fit %.1f s wall, %.1f s CPU; --tiles 4 --local 2 %.1f s wall, %.1f s CPU (all jobs): CPU ratio %.3f (target <= 1.15), byte-equal: %s\n" \
    "$w1" "$c1" "$w2" "$c2" "$(calc "$c2 / $c1")" "$same"
  read -r w3 c3 < <(timed_cpu "$SL" fit "$BIG" -o "$WORK/big-tiled.rexr" --tiles 16 --local 2 --force)
  printf "12 MP --tiles 16 --local 2: %.1f s wall, %.1f s CPU: CPU ratio %.3f\n" "$w3" "$c3" "$(calc "$c3 / $c1")"
else
  echo "12 MP tiled fit: skipped (run bench/fit_speed.sh first to make $BIG)"
fi

if [ -n "${SLURM_CONF:-}" ] && sinfo -h > /dev/null 2>&1; then
  rm -rf "$WORK/slurm"
  t0=$(now); "$SL" batch "${caps[@]}" --out "$WORK/slurm" --slurm --wait > /dev/null; t1=$(now)
  printf "8 captures through Slurm (job array, 1 CPU each, --wait): %.2f s\n" "$(calc "$t1 - $t0")"
else
  echo "Slurm: skipped (no SLURM_CONF of a running cluster; tests/slurm/cluster.sh start makes one)"
fi
