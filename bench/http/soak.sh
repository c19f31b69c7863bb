#!/usr/bin/env bash
# The soak: mixed traffic for a few minutes against `skybrick serve` on a generated 512x512x512
# cube (0.5 GiB) with a 256 MiB brick cache, 16 client threads on loopback (enough to keep both
# cores busy): per-route request counts, errors, p50/p99/max latency, and the server's RSS over
# time (it must level off at its limits, not grow).
#   bench/http/soak.sh [SECONDS=180] [WORKDIR]
# With a hostile share (issue 13): SOAK_OPTS="--hostile 0.1" bench/http/soak.sh 60 adds hostile
# clients (ranges, deep JSON, huge widths, long paths, abandoned renders, slow reads, trickled
# headers) and counts the normal clients apart; soak.cpp beside this script lists the kinds.
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
secs=${1:-180}
work=${2:-/tmp/skybrick-soak}
mkdir -p "$work/stores" "$out_dir"
out="$out_dir/soak-$(date +%Y%m%d-%H%M).md"
if [ ! -d "$work/stores/soak.skyb" ]; then
  "$bin/bench/gen_cube" 512 512 512 "$work/soak.raw" >/dev/null
  "$bin/cmd/skybrick" ingest "$work/soak.raw" "$work/stores/soak.skyb" --dims 512,512,512 2>/dev/null
  rm -f "$work/soak.raw"
fi
port=18517
"$bin/cmd/skybrick" serve "$work/stores" --port $port --cache 256MiB --max-inflight 512MiB -q ${SERVE_OPTS:-} 2>"$work/serve.log" &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.05; done
"$bin/bench/soak" 127.0.0.1 $port soak $pid --seconds "$secs" --clients 16 ${SOAK_OPTS:-} | tee "$out"
echo "written $out" >&2
