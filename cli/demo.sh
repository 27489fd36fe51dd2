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

echo "== fit: HSH + photometric stereo into a relightable EXR"
"$SL" fit "$OUT/capture/capture.json" -o "$OUT/coin.rexr"
"$SL" info "$OUT/coin.rexr"

echo "== relight: a sweep of lights around the object, and the normal map"
mkdir -p "$OUT/relit"
sweep=()
i=0
for zen in 25 60; do
  for az in 0 45 90 135 180 225 270 315; do
    l=$(awk -v a=$az -v z=$zen 'BEGIN{p=3.14159265358979/180; printf "%.5f,%.5f,%.5f", sin(z*p)*cos(a*p), sin(z*p)*sin(a*p), cos(z*p)}')
    f=$(printf "%s/relit/%02d_az%03d_zen%02d.png" "$OUT" $i $az $zen)
    "$SL" relight "$OUT/coin.rexr" --light "$l" -o "$f" > /dev/null
    sweep+=("$f")
    i=$((i+1))
  done
done
"$SL" relight "$OUT/coin.rexr" --mode normal -o "$OUT/normals.png" > /dev/null

# Contact sheets (oiiotool from openimageio-tools): photos, relit sweep, true normals.
shots=("$OUT"/capture/images/0{00,02,05,09,14,18,20,23}.exr)
oiiotool "${shots[@]}" --mosaic:pad=4 4x2 --colorconvert linear sRGB -o "$OUT/capture_sheet.png"
oiiotool "${sweep[@]}" --mosaic:pad=4 8x2 -o "$OUT/relit_sheet.png"
oiiotool "$OUT/capture/truth/normal.exr" --addc 1 --mulc 0.5 -d uint8 -o "$OUT/true_normals.png"

echo "== convert: the same image for RTIViewer (.rti) and relight's web viewer, opened back relit"
"$SL" convert "$OUT/coin.rexr" -o "$OUT/coin.rti"
"$SL" convert "$OUT/coin.rexr" -o "$OUT/coin_web"
"$SL" relight "$OUT/coin.rti" --light 0.4,0.3,0.866 -o "$OUT/rti_relit.png" > /dev/null
"$SL" relight "$OUT/coin.rexr" --light 0.4,0.3,0.866 -o "$OUT/rexr_relit.png" > /dev/null
oiiotool "$OUT/rexr_relit.png" "$OUT/rti_relit.png" --mosaic:pad=4 2x1 -o "$OUT/rexr_vs_rti.png"
echo
echo "demo: patterns       $OUT/plan/patterns/ (show them full screen, one per photo)"
echo "demo: capture        $OUT/capture/ (images/*.exr, capture.json, lights.lp, truth/)"
echo "demo: relightable    $OUT/coin.rexr"
echo "demo: look at        $OUT/relit_sheet.png (8 azimuths x zenith 25/60 deg; top row 25 deg)"
echo "demo:                $OUT/normals.png (fitted) vs $OUT/true_normals.png, and $OUT/capture_sheet.png"
echo "demo: RTI tools     $OUT/coin.rti (RTIViewer), $OUT/coin_web/ (relight); $OUT/rexr_vs_rti.png compares them"
echo "demo: in any OIIO app: OIIO_LIBRARY_PATH=$DIST/lib/screenlit/oiio-plugins iv \"$OUT/coin.rexr?light=0.5,0.3,0.8\""
