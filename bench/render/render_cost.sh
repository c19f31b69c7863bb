#!/usr/bin/env bash
# Fits the render cost model behind `budget` (render/src/render.cpp, kNsPer*): times warm renders of
# the bench cube over image sizes, levels, steps, both modes and two views, and fits per-item
# nanoseconds of one core (per pixel, per ray, per brick run, per sample) by non-negative least
# squares on relative error. Prints the coefficients and how far the fit is from each run.
#   bench/render/render_cost.sh [STORE]   (default: the render_compare cube; about 10 minutes)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
. "$here/../common/env.sh"
render_bench="$bin/bench/render_bench"
store=${1:-/tmp/skybrick-render-compare/proto.skyb}
[ -d "$store" ] || { echo "no store at $store (bench/render/render_compare.sh makes it)" >&2; exit 1; }
mkdir -p "$out_dir"
data="$out_dir/render-cost-$(date +%Y%m%d-%H%M).txt"
for size in "512 512" "1385 500" "256 256"; do
  read -r w h <<<"$size"
  for m in mip composite; do
    for l in 0 1 2 3 4; do
      for st in 0.5 1 2; do
        [ "$l" = 0 ] && [ "$w" = 256 ] && continue
        echo "$w $h $m $l $st default $("$render_bench" "$store" --repeat 3 --mode $m --width $w --height $h --level $l --step $st)"
      done
    done
  done
done >"$data"
for m in mip composite; do
  for l in 0 1 2; do
    echo "512 512 $m $l 0.5 near $("$render_bench" "$store" --repeat 3 --mode $m --width 512 --height 512 --level $l --step 0.5 --eye 700,-200,500)"
  done
done >>"$data"
/usr/bin/python3 "$here/fit_render_cost.py" "$data"
echo "data in $data" >&2
