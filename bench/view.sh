#!/usr/bin/env bash
# `screenlit view` on a 12 MP default .rexr (the fit of bench/capture_12mp.sh's photos), in
# headless Chromium at a 1920x1080 canvas: time to the first relit view (the file's overview)
# and to the first full view (the whole model read), light moves → repainted, a zoom into a corner → the first
# full-resolution view, the server's peak memory; the same under a small --memory-mb (the
# finer levels read on demand, as a 100 MP file's would be).
# PUBLISH=1: also the published site (`screenlit publish`) from a static server, relit in the page.
# SCHOLAR=1: the tools for scholars on the same file: 200 annotations of 24 points beside it,
# then the split and side-by-side comparisons (two views relit a repaint); publish --iiif.
# LARGE=1: the same at 100 MP (13312x7488; making the photos and the fit takes ~15 min here).
#   usage: [LARGE=1] bench/view.sh [WORKDIR]   (needs `make` first, and `make test` once for
#                                               puppeteer-core in build/web-test/node_modules)
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
if [ -n "${LARGE:-}" ]; then
  SIZE=13312x7488 WORK=${1:-$SRC/build/bench-100mp} FILE=view100.rexr
else
  SIZE=4608x2592 WORK=${1:-$SRC/build/bench-fit} FILE=view12.rexr
fi
NODE_MODULES=${NODE_MODULES:-$SRC/build/web-test/node_modules}
[ -d "$NODE_MODULES/puppeteer-core" ] || { echo "bench/view.sh: no $NODE_MODULES/puppeteer-core (run make test once)"; exit 1; }
bash "$SRC/bench/capture_12mp.sh" "$SL" "$WORK" "$SIZE"
[ -f "$WORK/$FILE" ] || "$SL" fit "$WORK/photos/lights.lp" -o "$WORK/$FILE" > /dev/null
if [ -n "${SCHOLAR:-}" ]; then
  rm -f "$WORK/$FILE.annotations.json"
  ONLY_DEFAULT=1 NODE_PATH="$NODE_MODULES" node "$SRC/bench/view_bench.cjs" "$SL" "$WORK/$FILE" /usr/bin/chromium "$WORK/view-bench"
  /usr/bin/python3 - "$WORK/$FILE" <<'PY'
import json, math, sys
items = []
for i in range(200):
    cx, cy, r = 300 + (i % 20) * 200, 300 + (i // 20) * 200, 60
    pts = " ".join("%.1f,%.1f" % (cx + r * math.cos(2 * math.pi * k / 24), cy + r * math.sin(2 * math.pi * k / 24)) for k in range(24))
    items.append({"id": "urn:uuid:bench-%d" % i, "type": "Annotation", "motivation": "commenting", "screenlit:kind": "polygon",
                  "body": {"type": "TextualBody", "value": "note %d" % i},
                  "target": {"type": "SpecificResource", "source": "view12.rexr",
                             "selector": {"type": "SvgSelector", "value": '<svg xmlns="http://www.w3.org/2000/svg"><polygon points="%s"/></svg>' % pts}}})
json.dump({"type": "AnnotationPage", "items": items}, open(sys.argv[1] + ".annotations.json", "w"))
PY
  SCHOLAR=1 NODE_PATH="$NODE_MODULES" node "$SRC/bench/view_bench.cjs" "$SL" "$WORK/$FILE" /usr/bin/chromium "$WORK/view-bench"
  /usr/bin/time -f "  publish --iiif: %e s, peak %M KiB" "$SL" publish "$WORK/$FILE" -o "$WORK/site-iiif" --iiif http://127.0.0.1:8000/ --force
  echo "  IIIF part: $(du -sm "$WORK/site-iiif/iiif" | cut -f1) MB, $(find "$WORK/site-iiif/iiif" -name '*.jpg' | wc -l) JPEGs"
  rm -f "$WORK/$FILE.annotations.json"
  exit 0
fi
NODE_PATH="$NODE_MODULES" node "$SRC/bench/view_bench.cjs" "$SL" "$WORK/$FILE" /usr/bin/chromium "$WORK/view-bench"
# PUBLISH=1: also `screenlit publish` (8 and 16 bits: time, size) and the 8-bit site's page.
if [ -n "${PUBLISH:-}" ]; then
  for bits in 8 16; do
    /usr/bin/time -f "  publish --bits $bits: %e s, peak %M KiB" "$SL" publish "$WORK/$FILE" -o "$WORK/site$bits" --bits "$bits" --force
  done
  SITE="$WORK/site8" NODE_PATH="$NODE_MODULES" node "$SRC/bench/view_bench.cjs" "$SL" "$WORK/$FILE" /usr/bin/chromium "$WORK/view-bench"
fi
