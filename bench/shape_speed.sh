#!/usr/bin/env bash
# Shape from the normals at 12 MP: wall time and peak memory of `screenlit shape`, each method.
#   usage: bench/shape_speed.sh [WORKDIR]     (needs `make` first; ROBUST=0 skips the robust run)
# The normals come from the fit speed bench's capture (bench/fit_speed.sh builds it: 41 JPEGs of
# 4608x2592), fitted once here with the default options. Targets (issue 21): 12 MP normals ->
# height in <= 15 s, peak memory <= 1 GiB.
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-fit}
if [ ! -f "$WORK/photos/lights.lp" ]; then
  bash "$SRC/bench/fit_speed.sh" "$WORK" > /dev/null   # builds the photos (and prints the fit bench)
fi
[ -f "$WORK/shape.rexr" ] || "$SL" fit "$WORK/photos/lights.lp" -o "$WORK/shape.rexr" > /dev/null
timed() {  # LABEL ARGS...: one line, the command's own summary and /usr/bin/time's figures
  local label=$1
  shift
  /usr/bin/time -f "%e %M" -o "$WORK/shape.time" "$SL" shape "$WORK/shape.rexr" "$@" --units px --force \
    > "$WORK/shape.log"
  read -r wall kib < "$WORK/shape.time"
  printf "%-28s %8.1f s %8.0f MiB   %s\n" "$label" "$wall" "$((kib / 1024))" \
    "$(grep -o '[0-9]* passes, [0-9]* CG steps' "$WORK/shape.log" || echo 'one DCT solve')"
}
echo "screenlit shape on $(awk 'NR==1' "$WORK/photos/lights.lp") photos' fit, $("$SL" info "$WORK/shape.rexr" | awk '/size/ {print $2 "x" $4}') px (2 cores)"
printf "%-28s %10s %12s\n" "" "wall" "peak RSS"
timed "poisson (default)" -o "$WORK/shape_poisson.exr"
timed "poisson + mesh (2M tris)" -o "$WORK/shape_poisson.exr" --mesh "$WORK/shape.ply"
if [ "${ROBUST:-1}" != 0 ]; then
  timed "robust, 5 passes" -o "$WORK/shape_robust.exr" --method robust --passes 5
  timed "robust (default passes)" -o "$WORK/shape_robust.exr" --method robust
fi
echo "targets: <= 15 s and <= 1024 MiB for 12 MP with the default method"
