#!/usr/bin/env bash
# The 2-D / 1-D products, in process and over HTTP: a generated 256x256x4096 float32 cube (1 GiB)
# is ingested, then products_bench (products_bench.cpp) times each product (first call after
# dropping the page cache, then warm), and curl times the same requests through `skybrick serve`
# (median of 20 warm).
#   bench/products/products_bench.sh [WORKDIR]
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-products-bench}
mkdir -p "$work" "$out_dir"
out="$out_dir/products-$(date +%Y%m%d-%H%M).md"
store="$work/spec.skyb"
if [ ! -d "$store" ]; then
  "$bin/bench/gen_cube" 256 256 4096 "$work/spec.raw" >/dev/null
  "$bin/cmd/skybrick" ingest "$work/spec.raw" "$store" --dims 256,256,4096 2>/dev/null
  rm -f "$work/spec.raw"
fi
sync
[ -w /proc/sys/vm/drop_caches ] && echo 3 > /proc/sys/vm/drop_caches
"$bin/bench/products_bench" "$store" | tee "$out"
sync
[ -w /proc/sys/vm/drop_caches ] && echo 3 > /proc/sys/vm/drop_caches
{
echo
echo "Moment-0 map of the whole 1 GiB cube, level 0, cold page cache, the store's default 256 MiB"
echo "brick cache, its own process (/usr/bin/time -v):"
echo
/usr/bin/time -v "$bin/bench/products_bench" "$store" --moment-only 2>"$work/time.log"
echo "peak RSS: $(awk '/Maximum resident/ { printf "%.0f MiB", $6 / 1024 }' "$work/time.log")"
} | tee -a "$out"

port=18093
"$bin/cmd/skybrick" serve "$store" --port $port --cache 2GiB 2>/dev/null &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.1; done
base="http://127.0.0.1:$port/api/v1/cubes/spec"
median_ms() {  # URL: warm once, then the median of 20 curl total times, in ms
  curl -s -o /dev/null "$1"
  for _ in $(seq 20); do curl -s -o /dev/null -w '%{time_total}\n' -H 'Cache-Control: no-cache' "$1"; done |
    sort -n | awk '{ a[NR] = $1 } END { printf "%.2f", a[int((NR + 1) / 2)] * 1000 }'
}
{
echo
echo "| HTTP request (curl, keep-alive off, warm) | median ms of 20 |"
echo "|---|---|"
echo "| GET /tiles/z/2048/0/0/0 (PNG, 256x256) | $(median_ms "$base/tiles/z/2048/0/0/0") |"
echo "| GET /tiles/z/2048/0/0/0?format=f32 | $(median_ms "$base/tiles/z/2048/0/0/0?format=f32") |"
echo "| GET /spectrum?x=128&y=128 (4096 channels, JSON) | $(median_ms "$base/spectrum?x=128&y=128") |"
echo "| GET /spectrum?x=128&y=128&format=csv | $(median_ms "$base/spectrum?x=128&y=128&format=csv") |"
echo "| GET /histogram (whole cube, manifest) | $(median_ms "$base/histogram") |"
echo "| GET /value?x=128&y=128&z=2048 | $(median_ms "$base/value?x=128&y=128&z=2048") |"
} | tee -a "$out"
echo "written $out" >&2
