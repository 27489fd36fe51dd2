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
# The demo's object: a satin relief (specular 0.15, Blinn-Phong exponent 30) — highlights that
# show its shape without turning a near-mirror into white blobs; the mirror-like glossy default
# (0.35, 60) is what `screenlit study` and `bench/` exercise. Images are shown at an exposure of
# 0.7 (the diffuse peak near 0.5, the brightest highlight under 1: nothing on the object clips).
SCENE=(--scene relief --material glossy --specular 0.15 --shininess 30)
EXPOSURE=0.7
FONT=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
# A tile for the sheets: linear EXR -> exposed, sRGB, labelled (when the font is there).
tile() {
  local in=$1 out=$2 label=$3
  if [ -f "$FONT" ]; then
    oiiotool "$in" --mulc $EXPOSURE --colorconvert linear sRGB \
      --text:x=6:y=18:size=14:color=1,1,1:font="$FONT" "$label" -d uint8 -o "$out"
  else
    oiiotool "$in" --mulc $EXPOSURE --colorconvert linear sRGB -d uint8 -o "$out"
  fi
}

echo "== simulate: a satin relief photographed under each pattern"
"$SL" simulate --config "$CFG" "${SCENE[@]}" --out "$OUT/capture"

echo "== fit: HSH + photometric stereo into a relightable EXR"
"$SL" fit "$OUT/capture/capture.json" -o "$OUT/coin.rexr"
"$SL" info "$OUT/coin.rexr"

echo "== relight: a sweep of lights around the object beside the simulator's truth, and the normal map"
mkdir -p "$OUT/relit" "$OUT/truth"
sheet=()
for zen in 25 60; do
  row_truth=() row_relit=()
  for az in 0 45 90 135 180 225 270 315; do
    l=$(awk -v a=$az -v z=$zen 'BEGIN{p=3.14159265358979/180; printf "%.5f,%.5f,%.5f", sin(z*p)*cos(a*p), sin(z*p)*sin(a*p), cos(z*p)}')
    n=$(printf "az%03d_zen%02d" $az $zen)
    "$SL" relight "$OUT/coin.rexr" --light "$l" -o "$OUT/relit/$n.exr" > /dev/null
    "$SL" simulate --config "$CFG" "${SCENE[@]}" --light "$l" -o "$OUT/truth/$n.exr" > /dev/null
    rmse=$(oiiotool "$OUT/relit/$n.exr" "$OUT/truth/$n.exr" --diff 2>/dev/null | awk '/RMS error/ {printf "%.2f", $4 * 255}' || true)
    printf "relit %-13s RMSE %s (0-255, linear) against the simulator's truth\n" "$n" "$rmse"
    tile "$OUT/truth/$n.exr" "$OUT/truth/$n.png" "truth ${az}/${zen}"
    tile "$OUT/relit/$n.exr" "$OUT/relit/$n.png" "relit  RMSE $rmse"
    row_truth+=("$OUT/truth/$n.png")
    row_relit+=("$OUT/relit/$n.png")
  done
  sheet+=("${row_truth[@]}" "${row_relit[@]}")
done
"$SL" relight "$OUT/coin.rexr" --mode normal -o "$OUT/normals.png" > /dev/null

# Contact sheets (oiiotool from openimageio-tools): photos, truth above relit, true normals.
shots=("$OUT"/capture/images/0{00,02,05,09,14,18,20,23}.exr)
oiiotool "${shots[@]}" --mosaic:pad=4 4x2 --mulc $EXPOSURE --colorconvert linear sRGB -d uint8 -o "$OUT/capture_sheet.png"
oiiotool "${sheet[@]}" --mosaic:pad=4 8x4 -o "$OUT/relit_sheet.png"
oiiotool "$OUT/capture/truth/normal.exr" --addc 1 --mulc 0.5 -d uint8 -o "$OUT/true_normals.png"

echo "== shape: the surface from the fitted normals (height in mm, a mesh, a shaded relief)"
"$SL" shape "$OUT/coin.rexr" -o "$OUT/height.exr" --mesh "$OUT/coin.ply" --preview "$OUT/shape.png" --force

echo "== convert: the same image for RTIViewer (.rti) and relight's web viewer, opened back relit"
"$SL" convert "$OUT/coin.rexr" -o "$OUT/coin.rti"
"$SL" convert "$OUT/coin.rexr" -o "$OUT/coin_web"
"$SL" relight "$OUT/coin.rti" --light 0.4,0.3,0.866 -o "$OUT/rti_relit.png" > /dev/null
"$SL" relight "$OUT/coin.rexr" --light 0.4,0.3,0.866 -o "$OUT/rexr_relit.png" > /dev/null
oiiotool "$OUT/rexr_relit.png" "$OUT/rti_relit.png" --mosaic:pad=4 2x1 -o "$OUT/rexr_vs_rti.png"

echo "== the RTI viewers' enhancement modes (docs/viewer.md): relit, specular, normal unsharp masking, multi-light detail"
modes=()
for m in relit specular normal-unsharp multi-light; do
  "$SL" relight "$OUT/coin.rexr" --light 0.6,0.2,0.77 --mode "$m" -o "$OUT/mode_$m.png" --force > /dev/null
  modes+=("$OUT/mode_$m.png")
done
oiiotool "${modes[@]}" --mosaic:pad=4 4x1 -o "$OUT/modes_sheet.png"

echo "== publish: a static web site of the coin (the viewer's page, relit in the browser)"
"$SL" publish "$OUT/coin.rexr" -o "$OUT/coin_site" --force

echo "== lights: highlight RTI — two glossy black balls in the photos, the lights found from them, then the fit"
"$SL" simulate --dome "$SRC/sample_configs/dome_two_spheres.json" --out "$OUT/dome" --photo-format png > /dev/null
"$SL" lights "$OUT/dome/images" --camera focal_mm=50,sensor_mm=36 --sphere-mm 40 -o "$OUT/dome_lights.lp" \
    --debug "$OUT/dome_debug"
"$SL" fit "$OUT/dome_lights.json" -o "$OUT/dome.rexr" > /dev/null
echo
echo "demo: patterns       $OUT/plan/patterns/ (show them full screen, one per photo)"
echo "demo: capture        $OUT/capture/ (images/*.exr, capture.json, lights.lp, truth/)"
echo "demo: relightable    $OUT/coin.rexr"
echo "demo: look at        $OUT/relit_sheet.png (8 azimuths; rows: truth and relit at 25 deg, truth and relit at 60 deg)"
echo "demo:                $OUT/normals.png (fitted) vs $OUT/true_normals.png, and $OUT/capture_sheet.png"
echo "demo: shape        $OUT/shape.png (shaded relief of $OUT/height.exr), $OUT/coin.ply (mesh with albedo colours)"
echo "demo: RTI tools     $OUT/coin.rti (RTIViewer), $OUT/coin_web/ (relight); $OUT/rexr_vs_rti.png compares them"
echo "demo: lights       $OUT/dome_lights.lp and .json (positions), $OUT/dome_debug/ (each ball's highlight, lights_polar.png), $OUT/dome.rexr"
echo "demo: modes        $OUT/modes_sheet.png (relit, specular, normal-unsharp, multi-light under one light)"
echo "demo: viewer       $DIST/bin/screenlit view $OUT/coin.rexr   (open the URL it prints: drag the light, every mode)"
echo "demo: web site     $OUT/coin_site/ (static: /usr/bin/python3 -m http.server -d $OUT/coin_site, then open http://localhost:8000/)"
echo "demo: in any OIIO app: OIIO_LIBRARY_PATH=$DIST/lib/screenlit/oiio-plugins iv \"$OUT/coin.rexr?light=0.5,0.3,0.8\""
