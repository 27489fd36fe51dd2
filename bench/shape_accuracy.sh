#!/usr/bin/env bash
# Shape from the normals against the simulator's truth: every scene, a few rigs, noise levels and
# materials, both methods. One line each: the RMS height error (the constant free) as % of the
# scene's depth (sphere: of its radius, on the sphere and within 0.95 R), and the step's height.
#   usage: bench/shape_accuracy.sh [WORKDIR]        (needs `make` first; ~2 min)
set -euo pipefail
SRC=$(cd "$(dirname "$0")/.." && pwd)
SL="$SRC/dist/bin/screenlit"
WORK=${1:-$SRC/build/bench-shape}
mkdir -p "$WORK"
cmp_py='
import sys, numpy as np, OpenImageIO as oiio
rd = lambda p: oiio.ImageBuf(p).get_pixels(oiio.FLOAT)[:, :, 0].astype(np.float64)
t, e, scene, field = rd(sys.argv[1]), rd(sys.argv[2]), sys.argv[3], float(sys.argv[4])
H, W = t.shape; pix = field / W
yy, xx = np.mgrid[0:H, 0:W]; X = (xx + .5) * pix - field / 2; Y = field * H / W / 2 - (yy + .5) * pix
def rms(where):
    d = (e - t)[where]; d = d - d.mean(); return np.sqrt((d ** 2).mean())
out = "all %6.2f %% of depth %.2f mm" % (100 * rms(np.ones_like(t, bool)) / (t.max() - t.min()), t.max() - t.min())
if scene == "sphere":
    R = 0.4 * min(field, field * H / W); r = np.hypot(X, Y)
    out += "; sphere %.2f %% of R, within 0.95 R %.2f %%" % (100 * rms(r < R) / R, 100 * rms(r < 0.95 * R) / R)
if scene == "step":
    i = (X > 3) & (X < 10) & (abs(Y) < 2); o = (X < -3) & (X > -10) & (abs(Y) < 2)
    st, se = t[i].mean() - t[o].mean(), e[i].mean() - e[o].mean()
    out += "; step %.3f mm of %.3f (%+.1f %%)" % (se, st, 100 * (se / st - 1))
print(out)'
printf "%-34s %-8s %s\n" "capture" "method" "error against truth"
for rig in single_monitor:matte:0.003 single_monitor:matte:0.01 dual_monitor:matte:0.003 single_monitor:glossy:0.003; do
  IFS=: read -r cfg mat noise <<< "$rig"
  field=$(/usr/bin/python3 -c "import json; print(json.load(open('$SRC/sample_configs/$cfg.json'))['camera']['field_width_mm'])")
  for scene in relief sphere stone step; do
    d="$WORK/$cfg-$mat-$noise-$scene"
    if [ ! -f "$d.rexr" ]; then
      "$SL" simulate --config "$SRC/sample_configs/$cfg.json" --scene "$scene" --material "$mat" --noise "$noise" \
        --quantize --out "$d" --force > /dev/null
      "$SL" fit "$d/capture.json" -o "$d.rexr" --force > /dev/null
    fi
    for m in poisson robust; do
      "$SL" shape "$d.rexr" -o "$WORK/h.exr" --method "$m" --mask none --force > /dev/null
      printf "%-34s %-8s %s\n" "$scene $cfg $mat $noise" "$m" \
        "$(/usr/bin/python3 -c "$cmp_py" "$d/truth/height.exr" "$WORK/h.exr" "$scene" "$field")"
    done
  done
done

# Captures that fail as real photographs do (docs/simulator.md): a ball on black velvet under a
# photometric-stereo rig's 96 calibrated lights and a rough fossil on black felt under a dome's 41,
# both photographed as a DSLR's JPEGs (noise, black level, flare, vignetting). The ball: its RMS
# deviation from a sphere of its silhouette's radius (as the real benchmark is measured); the
# fossil: the RMS height error on the rock (the constant free) as % of its thickness. Each with
# the default (--mask auto: the normals the fit trusts) and with --mask none (every pixel).
export PYTHONPATH="$SRC/tests"
/usr/bin/python3 -c "
import scenes
scenes.write_config('$SRC/sample_configs/single_monitor.json', '$WORK/ball.json', 612, 512)
scenes.write_config('$SRC/sample_configs/single_monitor.json', '$WORK/fossil.json', 640, 480)
scenes.ps96_lights('$WORK/ps96.json'); scenes.dome41_lights('$WORK/dome41.lp')"
for scene in ball fossil; do
  d="$WORK/$scene-cloth"
  if [ ! -f "$d.rexr" ]; then
    lights=$([ $scene = ball ] && echo "$WORK/ps96.json" || echo "$WORK/dome41.lp")
    "$SL" simulate --config "$WORK/$scene.json" --scene $scene --material matte --lights "$lights" \
      --camera dslr-jpeg --out "$d" --force > /dev/null
    "$SL" fit "$d/capture.json" -o "$d.rexr" --force > /dev/null
  fi
  for m in poisson robust; do
    for mask in auto none; do
      "$SL" shape "$d.rexr" -o "$WORK/h.exr" --method "$m" --mask $mask --units px --force > /dev/null
      printf "%-34s %-8s %s\n" "$scene on cloth, dslr-jpeg, mask $mask" "$m" "$(/usr/bin/python3 -c "
import scenes, numpy as np
if '$scene' == 'ball':
    e, R = scenes.ball_error('$d/truth/height.exr', '$WORK/h.exr')
    print('ball %.2f %% of its radius %.0f px' % (100 * e, R))
else:
    t = scenes.read_z('$d/truth/height.exr') / (80.0 / 640); z = scenes.read_z('$WORK/h.exr')
    rock = t > t.min() + 1e-6; d = (z - t)[rock]; d -= d.mean()
    print('rock %.2f %% of its thickness %.0f px' % (100 * np.sqrt((d ** 2).mean()) / (t.max() - t.min()), t.max() - t.min()))")"
    done
  done
done
