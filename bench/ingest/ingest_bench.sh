#!/usr/bin/env bash
# Ingest benchmark: generated float32 cubes of 0.5, 2 and 8 GiB, raw and FITS, page cache warm and
# cold; ingest MB/s, peak RSS, store size against input size, beside `cat` of the same file.
# Each figure is the median of 3 runs (1 for 8 GiB), every run after `sync`.
#   [KINDS="raw fits"] bench/ingest/ingest_bench.sh [WORKDIR] [SIZES...]   sizes: 0.5 2 8 (GiB), default all
# Needs root for the cold runs (drop_caches); prints a Markdown table to stdout and bench/out/.
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-bench}
shift || true
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(0.5 2 8)
mkdir -p "$work" "$out_dir"
out="$out_dir/ingest-$(date +%Y%m%d-%H%M).md"

can_drop() { [ -w /proc/sys/vm/drop_caches ]; }
drop() { sync; echo 3 > /proc/sys/vm/drop_caches; }
secs() { /usr/bin/time -f "%e %M" "$@" 2>&1 >/dev/null | tail -1; }

dims_for() {
  case "$1" in
    0.5) echo "512 512 512" ;;
    2) echo "1024 1024 512" ;;
    8) echo "1024 1024 2048" ;;
    *) echo "unknown size $1" >&2; exit 2 ;;
  esac
}

{
echo "| cube | input | cache | cat MB/s | ingest s (median) | ingest MB/s | peak RSS MiB | store / input |"
echo "|---|---|---|---|---|---|---|---|"
} | tee "$out"

for size in "${sizes[@]}"; do
  read -r nx ny nz <<<"$(dims_for "$size")"
  for kind in ${KINDS:-raw fits}; do
    in="$work/cube-$size.$kind"
    "$bin/bench/gen_cube" "$nx" "$ny" "$nz" "$in"
    bytes=$(stat -c %s "$in")
    sync  # the generator's writeback must not run into the first measurement
    repeats=3
    [ "$size" = 8 ] && repeats=1
    for cache in warm cold; do
      if [ "$cache" = cold ]; then can_drop || continue; drop; else cat "$in" >/dev/null; fi
      read -r cat_s _ <<<"$(secs cat "$in")"
      extra=()
      [ "$kind" = raw ] && extra=(--dims "$nx,$ny,$nz")
      runs=""
      for _ in $(seq $repeats); do
        rm -rf "$work/s.skyb"
        sync  # the previous run's store writeback must not run into this one
        if [ "$cache" = cold ]; then drop; else cat "$in" >/dev/null; fi
        read -r one rss_kb <<<"$(secs "$bin/cmd/skybrick" ingest -q "$in" "$work/s.skyb" "${extra[@]}")"
        runs="$runs $one"
      done
      ing_s=$(tr ' ' '\n' <<<"$runs" | grep . | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
      store=$(du -sb "$work/s.skyb" | cut -f1)
      awk -v c="${nx}x${ny}x${nz} ($size GiB)" -v k="$kind" -v ca="$cache" -v b="$bytes" \
          -v cs="$cat_s" -v is="$ing_s" -v r="$rss_kb" -v st="$store" 'BEGIN {
        printf "| %s | %s | %s | %.0f | %.2f | %.0f | %.0f | %.2f |\n", c, k, ca,
          b / 1e6 / (cs > 0 ? cs : 1e-3), is, b / 1e6 / is, r / 1024, st / b }' | tee -a "$out"
    done
    rm -f "$in"
  done
  rm -rf "$work/s.skyb"
done
echo "written $out" >&2
