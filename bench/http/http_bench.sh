#!/usr/bin/env bash
# ROI-LOD over HTTP: latency for 1, 10 and 100 MB budgets on 0.5 and 4 GiB cubes, cold (page cache
# dropped, server just started) and warm (median of 10); throughput with 32 concurrent clients
# (wrk, loopback); server RSS under sustained random requests against its cache budget.
#   bench/http/http_bench.sh [WORKDIR]          needs root for the cold runs, and wrk
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-http}
mkdir -p "$work/stores" "$out_dir"
out="$out_dir/http-$(date +%Y%m%d-%H%M).md"
port=18431
base="http://127.0.0.1:$port/api/v1/cubes"
drop() { sync; echo 3 > /proc/sys/vm/drop_caches; }
start() {  # start CACHE [more serve options]
  local cache=$1; shift
  "$bin/cmd/skybrick" serve "$work/stores" --port $port --cache "$cache" -q "$@" 2>"$work/serve.log" &
  server=$!
  for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && return; sleep 0.05; done
  echo "server did not start" >&2; cat "$work/serve.log" >&2; exit 1
}
stop() { kill "$server"; wait "$server" || true; }
t() { curl -s -o /dev/null -w '%{time_total}' "$1"; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }

for spec in "c512 512" "c1024 1024"; do
  read -r name n <<<"$spec"
  if [ ! -d "$work/stores/$name.skyb" ]; then
    "$bin/bench/gen_cube" "$n" "$n" "$n" "$work/$name.raw"
    "$bin/cmd/skybrick" ingest -q "$work/$name.raw" "$work/stores/$name.skyb" --dims "$n,$n,$n"
    rm -f "$work/$name.raw"
  fi
done

{
echo "| cube | request | level | payload MB | cold ms | warm ms (median of 10) |"
echo "|---|---|---|---|---|---|"
} | tee "$out"
for spec in "c512 512 0.5" "c1024 1024 4"; do
  read -r name n gib <<<"$spec"
  c=$((n / 2 - 68))
  for q in "budget=1MB" "budget=10MB" "budget=100MB" "box=$c:$((c+136)),$c:$((c+136)),$c:$((c+136))&level=0"; do
    url="$base/$name/roi?$q"
    drop
    start 1GiB
    cold=$(t "$url")
    level=$(curl -s -D - -o /dev/null "$url" | tr -d '\r' | awk -F': ' 'tolower($1)=="x-skybrick-level"{print $2}')
    bytes=$(curl -s -o /dev/null -w '%{size_download}' "$url")
    warm=$(for i in $(seq 10); do t "$url"; done | median)
    stop
    awk -v c="$name ($gib GiB)" -v q="$q" -v l="$level" -v b="$bytes" -v co="$cold" -v w="$warm" \
      'BEGIN {printf "| %s | %s | %s | %.1f | %.0f | %.1f |\n", c, q, l, b/1e6, co*1000, w*1000}' | tee -a "$out"
  done
done

echo | tee -a "$out"
echo "| cube | request | clients | requests/s | p50 ms | p99 ms | MB/s |" | tee -a "$out"
echo "|---|---|---|---|---|---|---|" | tee -a "$out"
for name in c512 c1024; do
  start 1GiB
  for q in "budget=1MB" "budget=10MB"; do
    curl -s -o /dev/null "$base/$name/roi?$q"
    res=$(wrk -t2 -c32 -d10s --latency "$base/$name/roi?$q" 2>&1)
    rps=$(awk '/Requests\/sec/ {print $2}' <<<"$res")
    p50=$(awk '$1=="50%" {print $2}' <<<"$res")
    p99=$(awk '$1=="99%" {print $2}' <<<"$res")
    mbs=$(awk '/Transfer\/sec/ {v=$2; if (v ~ /GB/) v*=1000; else if (v ~ /KB/) v/=1000; else v+=0; print v}' <<<"$res")
    echo "| $name | $q | 32 | $rps | $p50 | $p99 | $mbs |" | tee -a "$out"
  done
  stop
done

# Sustained random boxes and budgets with a 256 MiB cache, 64 MiB of open shards per store and
# 256 MiB for answers in flight: RSS sampled every 2 s.
cat > "$work/random.lua" <<'LUA'
math.randomseed(7)
local budgets = {"100KB", "1MB", "5MB", "20MB"}
request = function()
  local x = math.random(0, 900); local y = math.random(0, 900); local z = math.random(0, 900)
  local w = math.random(8, 124)
  local path = string.format("/api/v1/cubes/c1024/roi?box=%d:%d,%d:%d,%d:%d&budget=%s&method=%s",
    x, x + w, y, y + w, z, z + w, budgets[math.random(1, 4)], math.random() < 0.5 and "max" or "mean")
  return wrk.format("GET", path)
end
LUA
start 256MiB --max-inflight 256MiB --shard-memory 64MiB
wrk -t2 -c32 -d40s -s "$work/random.lua" "http://127.0.0.1:$port" > "$work/random.txt" 2>&1 &
w=$!
peak=0
samples=""
for i in $(seq 20); do
  sleep 2
  rss=$(awk '/VmRSS/ {print int($2/1024)}' /proc/$server/status)
  samples="$samples $rss"
  [ "$rss" -gt "$peak" ] && peak=$rss
done
wait $w || true
errs=$(curl -s "http://127.0.0.1:$port/metrics" | awk '/^skybrick_requests_total/ && $1 !~ /status="200"/ {s+=$2} END {print s+0}')
stop
{
echo
echo "Sustained random ROI requests on c1024 (40 s, 32 clients; --cache 256MiB, --shard-memory 64MiB,"
echo "--max-inflight 256MiB): $(awk '/Requests\/sec/ {print "requests/s " $2}' "$work/random.txt"), non-200 answers: $errs."
echo "RSS every 2 s (MiB):$samples; peak $peak MiB against the bound 256 + 2 x 64 + 256 = 640 MiB plus the base."
} | tee -a "$out"
echo "written $out" >&2
