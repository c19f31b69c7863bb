#!/usr/bin/env bash
# How render cost grows with the cube: the same default view (the whole cube framed, 1385x500,
# auto level) of generated float32 cubes of 0.5, 4 and 16 GiB, composite and MIP.
#   bench/render/render_scaling.sh [WORKDIR] [SIZES...]     sizes: 0.5 4 16 (GiB), default all
# Each cube is generated, ingested, its raw file deleted, rendered with render_bench (first
# render = bricks decoded from disk into an empty cache; warm = median of 3 with the bricks
# cached), then deleted. Needs about 2.4 x the largest size free in WORKDIR. Prints a Markdown
# table to stdout and bench/out/.
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-render-scaling}
shift || true
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(0.5 4 16)
mkdir -p "$work" "$out_dir"
out="$out_dir/render-scaling-$(date +%Y%m%d-%H%M).md"

dims_for() {
  case "$1" in
    0.5) echo "512 512 512" ;;
    4) echo "1024 1024 1024" ;;
    16) echo "2048 2048 1024" ;;
    *) echo "unknown size $1" >&2; exit 2 ;;
  esac
}

{
echo "| cube | mode | level (auto) | first ms | warm ms | bricks read | samples |"
echo "|---|---|---|---|---|---|---|"
} | tee "$out"

for size in "${sizes[@]}"; do
  read -r nx ny nz <<<"$(dims_for "$size")"
  raw="$work/cube-$size.raw"
  store="$work/cube-$size.skyb"
  "$bin/bench/gen_cube" "$nx" "$ny" "$nz" "$raw" >/dev/null
  "$bin/cmd/skybrick" ingest "$raw" "$store" --dims "$nx,$ny,$nz" --force 2>/dev/null
  rm -f "$raw"
  for mode in composite mip; do
    sync
    [ -w /proc/sys/vm/drop_caches ] && echo 3 > /proc/sys/vm/drop_caches
    j=$("$bin/bench/render_bench" "$store" --repeat 3 --mode "$mode")
    field() { echo "$j" | sed -E "s/.*\"$1\":([0-9.]+).*/\1/"; }
    printf '| %sx%sx%s (%s GiB) | %s | %s | %.0f | %.0f | %s | %.1f M |\n' "$nx" "$ny" "$nz" "$size" "$mode" \
      "$(field level)" "$(field first_ms)" "$(field warm_ms)" "$(field bricks_read)" \
      "$(awk "BEGIN { print $(field samples) / 1e6 }")" | tee -a "$out"
  done
  rm -rf "$store"
done
echo "written $out" >&2
