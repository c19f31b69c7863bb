#!/usr/bin/env bash
# skybrick's ray caster against VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) in the same
# run: the same cube (853x384x431 float32, the prototype's largest), view (skybrick's default
# camera), transfer function (grey, robust range, opacity 0 -> 0.05 per voxel) and image sizes.
#   bench/render_compare.sh [WORKDIR]
# Needs python3-vtk9 and xvfb (apt-get install python3-vtk9 xvfb). Prints a Markdown table.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin="$here/../build/release"
work=${1:-/tmp/skybrick-render-compare}
mkdir -p "$work" "$here/out"
out="$here/out/render-compare-$(date +%Y%m%d-%H%M).md"
raw="$work/proto.raw"
store="$work/proto.skyb"
[ -f "$raw" ] || "$bin/bench/gen_cube" 853 384 431 "$raw" >/dev/null
[ -d "$store" ] || "$bin/cmd/skybrick" ingest "$raw" "$store" --dims 853,384,431 2>/dev/null
read -r vmin vmax < <("$bin/cmd/skybrick" info --json "$store" |
  /usr/bin/python3 -c 'import json,sys; r=json.load(sys.stdin)["robust_range"]; print(r[0], r[1])')
py=/usr/bin/python3  # Debian's python3-vtk9 is built for the system interpreter

{
echo "| image | mode | skybrick first ms | skybrick warm ms | VTK first ms | VTK warm ms | skybrick / VTK (warm) |"
echo "|---|---|---|---|---|---|---|"
} | tee "$out"
for size in "1385 500" "512 512"; do
  read -r w h <<<"$size"
  for mode in composite mip; do
    ours=$("$bin/bench/render_bench" "$store" --repeat 3 --mode "$mode" --width "$w" --height "$h")
    vtk=$(xvfb-run -a "$py" "$here/vtk_bench.py" "$raw" 853 384 431 "$vmin" "$vmax" "$mode" "$w" "$h")
    field() { echo "$1" | sed -E "s/.*\"$2\": ?([0-9.]+).*/\1/"; }
    of=$(field "$ours" first_ms); ow=$(field "$ours" warm_ms)
    vf=$(field "$vtk" first_ms); vw=$(field "$vtk" warm_ms)
    printf '| %sx%s | %s | %.0f | %.0f | %.0f | %.0f | %.2f |\n' "$w" "$h" "$mode" "$of" "$ow" "$vf" "$vw" \
      "$(awk "BEGIN { print $ow / $vw }")" | tee -a "$out"
  done
done
echo "written $out" >&2
