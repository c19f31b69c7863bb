#!/usr/bin/env bash
# Brick and shard sizes, measured: for each (brick, shard) pair, ingest a 0.5 GiB cube and time
# typical reads cold (page cache dropped, store just opened) and warm (decoded bricks cached).
#   bench/store/layout_bench.sh [WORKDIR]
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-layout}
mkdir -p "$work" "$out_dir"
out="$out_dir/layout-$(date +%Y%m%d-%H%M).md"
in="$work/c512.raw"
[ -f "$in" ] || "$bin/bench/gen_cube" 512 512 512 "$in"
drop() { sync; echo 3 > /proc/sys/vm/drop_caches; }
reads=("136:272,136:272,136:272 0 10 MB box at level 0"
       "all budget:10MB whole cube at 10 MB"
       "256:257,256:257,0:512 0 point spectrum"
       "0:512,0:512,300:301 0 one plane")
{
echo "| brick | shard | ingest s | files | store MiB | read | bricks | shards opened | cold ms | warm ms |"
echo "|---|---|---|---|---|---|---|---|---|---|"
} | tee "$out"
for brick in 16 32 64; do
  for shard in 128 256 512; do
    [ "$shard" -ge $((brick * 2)) ] || continue
    rm -rf "$work/s.skyb"
    cat "$in" > /dev/null
    t=$( { /usr/bin/time -f "%e" "$bin/cmd/skybrick" ingest -q "$in" "$work/s.skyb" --dims 512,512,512 \
          --brick "$brick" --shard "$shard" >/dev/null; } 2>&1 | tail -1)
    files=$(find "$work/s.skyb" -name '*.vdb' | wc -l)
    mib=$(du -sm "$work/s.skyb" | cut -f1)
    for r in "${reads[@]}"; do
      read -r box level label <<<"$r"
      drop
      json=$("$bin/bench/roi_bench" "$work/s.skyb" "$box" "$level" --repeat 5)
      cold=$(sed 's/.*"first_ms":\([0-9.]*\).*/\1/' <<<"$json")
      warm=$(sed 's/.*"warm_ms":\([0-9.]*\).*/\1/' <<<"$json")
      bricks=$(sed 's/.*"bricks":\([0-9]*\).*/\1/' <<<"$json")
      shards=$(sed 's/.*"shards_opened":\([0-9]*\).*/\1/' <<<"$json")
      echo "| $brick | $shard | $t | $files | $mib | $label | $bricks | $shards | $cold | $warm |" | tee -a "$out"
    done
  done
done
rm -rf "$work/s.skyb"
echo "written $out" >&2
