#!/usr/bin/env bash
# skybrick's ray caster against VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) in the same
# run: the same cube (853x384x431 float32, the prototype's largest; gen_cube's noise has sigma 0.1),
# view (skybrick's default camera), step 0.5 and image sizes, with two transfer functions (grey):
#   default: the robust range, opacity 0 -> 0.05 per voxel (early termination does the work);
#   sparse:  3 sigma to 20 sigma (0.3 to 2.0), opacity 0 -> 0.1 per voxel: the astronomer's
#            window, where most voxels are transparent (skipping does the work).
# "first" is the first render of a fresh process (empty brick cache, page cache warm: a fresh
# server's first render); VTK's "first" excludes loading the array into VTK (its setup).
# Then how skybrick's cost grows with the visible share of voxels (lower bound 0..5 sigma).
#   bench/render/render_compare.sh [WORKDIR]
# Needs python3-vtk9 and xvfb (scripts/install-deps.sh). Prints Markdown tables.
set -euo pipefail
# render_bench runs as `skybrick serve` and `skybrick render` do (they exec themselves with this
# tunable: transparent huge pages for malloc's large regions, docs/operations.md); VTK's Python
# runs as it is. THP=glibc.malloc.hugetlb=0 measures ours without.
thp=${THP:-glibc.malloc.hugetlb=1}
here=$(cd "$(dirname "$0")" && pwd)
. "$here/../common/env.sh"
work=${1:-/tmp/skybrick-render-compare}
mkdir -p "$work" "$out_dir"
out="$out_dir/render-compare-$(date +%Y%m%d-%H%M).md"
raw="$work/proto.raw"
store="$work/proto.skyb"
sigma=0.1
[ -f "$raw" ] || "$bin/bench/gen_cube" 853 384 431 "$raw" >/dev/null
[ -d "$store" ] || "$bin/cmd/skybrick" ingest "$raw" "$store" --dims 853,384,431 2>/dev/null
read -r rmin rmax < <("$bin/cmd/skybrick" info --json "$store" |
  /usr/bin/python3 -c 'import json,sys; r=json.load(sys.stdin)["robust_range"]; print(r[0], r[1])')
smin=$(awk "BEGIN { print 3 * $sigma }"); smax=$(awk "BEGIN { print 20 * $sigma }")
py=/usr/bin/python3  # Debian's python3-vtk9 is built for the system interpreter
field() { echo "$1" | sed -E "s/.*\"$2\": ?([0-9.]+).*/\1/"; }

{
echo "| window | image | mode | skybrick first ms | skybrick warm ms | VTK first ms | VTK warm ms | skybrick / VTK (warm) | bricks read / skipped |"
echo "|---|---|---|---|---|---|---|---|---|"
} | tee "$out"
for window in default sparse; do
  if [ "$window" = default ]; then vmin=$rmin vmax=$rmax a=0.05; sizes=("1385 500" "512 512")
  else vmin=$smin vmax=$smax a=0.1; sizes=("1385 500"); fi
  for size in "${sizes[@]}"; do
    read -r w h <<<"$size"
    for mode in composite mip; do
      ours=$(GLIBC_TUNABLES=$thp "$bin/bench/render_bench" "$store" --repeat 3 --mode "$mode" --width "$w" --height "$h" \
        --vmin "$vmin" --vmax "$vmax" --opacity "$a" --step 0.5)
      vtk=$(xvfb-run -a "$py" "$here/vtk_bench.py" --opacity "$a" "$raw" 853 384 431 "$vmin" "$vmax" "$mode" "$w" "$h")
      of=$(field "$ours" first_ms); ow=$(field "$ours" warm_ms)
      vf=$(field "$vtk" first_ms); vw=$(field "$vtk" warm_ms)
      br=$(field "$ours" bricks_read); bs=$(field "$ours" skipped)
      printf '| %s | %sx%s | %s | %.0f | %.0f | %.0f | %.0f | %.2f | %s / %s |\n' "$window" "$w" "$h" "$mode" \
        "$of" "$ow" "$vf" "$vw" "$(awk "BEGIN { print $ow / $vw }")" "$br" "$bs" | tee -a "$out"
    done
  done
done

# Cost against the visible share: the share of finite voxels above the window's lower bound.
echo | tee -a "$out"
{
echo "| lower bound (sigma) | visible voxels % | composite warm ms | composite samples | MIP warm ms | MIP samples |"
echo "|---|---|---|---|---|---|"
} | tee -a "$out"
for k in 0 1 2 3 4 5; do
  vmin=$(awk "BEGIN { print $k * $sigma }")
  share=$("$py" -c "import numpy as np; d=np.fromfile('$raw', dtype='<f4'); f=d[np.isfinite(d)]; print('%.3f' % (100.0 * np.count_nonzero(f > $vmin) / f.size))")
  row="| $k | $share"
  for mode in composite mip; do
    ours=$(GLIBC_TUNABLES=$thp "$bin/bench/render_bench" "$store" --repeat 3 --mode "$mode" --width 1385 --height 500 \
      --vmin "$vmin" --vmax "$smax" --opacity 0.1 --step 0.5)
    row="$row | $(printf '%.0f' "$(field "$ours" warm_ms)") | $(field "$ours" samples)"
  done
  echo "$row |" | tee -a "$out"
done
echo "written $out" >&2
