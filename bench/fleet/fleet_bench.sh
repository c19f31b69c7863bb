#!/usr/bin/env bash
# The fleet benchmark: the soak mix (bench/http/soak.cpp, 16 clients) for SECONDS against one
# `skybrick serve` directly, then through HAProxy (deploy/local-fleet.sh) with 1, 2 and 3 replicas,
# on the soak's 512^3 cube with a 256 MiB brick cache per replica; and what the balancer adds to a
# request: wrk on one connection and on 16, /healthz and the cube's metadata, direct and through
# the balancer. Prints Markdown to stdout and bench/out/.
#   bench/fleet/fleet_bench.sh [SECONDS=30] [WORKDIR]
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
secs=${1:-30}
work=${2:-/tmp/skybrick-soak}
fleet="$root/deploy/local-fleet.sh"
mkdir -p "$work/stores" "$out_dir"
out="$out_dir/fleet-$(date +%Y%m%d-%H%M).md"
if [ ! -d "$work/stores/soak.skyb" ]; then
  "$bin/bench/gen_cube" 512 512 512 "$work/soak.raw" >/dev/null
  "$bin/cmd/skybrick" ingest "$work/soak.raw" "$work/stores/soak.skyb" --dims 512,512,512 -q
  rm -f "$work/soak.raw"
fi
free_port() { /usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
serve_opts=(--cache 256MiB --max-inflight 512MiB)

# One soak run: prints "req/s errors p99(metadata) p99(roi 1MB) p99(tile) p99(render)".
soak() {
  local port=$1 pid=$2 log=$3
  "$bin/bench/soak" 127.0.0.1 "$port" soak "$pid" --seconds "$secs" --clients 16 >"$log"
  local totals
  totals=$(sed -n 's/.*(\([0-9]*\)\/s), \([0-9]*\) failed.*/\1 \2/p' "$log")
  echo "$totals $(awk -F'|' '
    /^\| metadata / {m=$6} /^\| roi 1MB / {r=$6} /^\| tile / {t=$6} /^\| render/ {g=$6}
    END {gsub(/ /, "", m); gsub(/ /, "", r); gsub(/ /, "", t); gsub(/ /, "", g); print m, r, t, g}' "$log")"
}

{
echo "Soak mix, 16 clients, $secs s each, 256 MiB cache per replica; 2 cores shared by everything."
echo
echo "| setup | requests/s | errors | p99 metadata ms | p99 roi 1MB ms | p99 tile ms | p99 render 256x256 ms |"
echo "|---|---|---|---|---|---|---|"
} | tee "$out"

# Direct: one server, no balancer.
port=$(free_port)
"$bin/cmd/skybrick" serve "$work/stores" --bind 127.0.0.1 --port "$port" -q "${serve_opts[@]}" 2>"$work/direct.log" &
pid=$!
trap 'kill $pid 2>/dev/null || true' EXIT
for _ in $(seq 200); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.05; done
read -r rate err m r t g <<<"$(soak "$port" "$pid" "$work/soak-direct.txt")"
echo "| one server, direct | $rate | $err | $m | $r | $t | $g |" | tee -a "$out"
direct_port=$port

# The balancer's own cost: wrk, one connection (latency) and 16 (throughput), small answers.
overhead=()
bport=$(free_port)
"$fleet" start "$work/stores" --replicas 1 --port "$bport" --run-dir "$work/fleet-wrk" --bin "$bin/cmd/skybrick" -- "${serve_opts[@]}" 2>/dev/null
for path in /healthz /api/v1/cubes/soak; do
  for c in 1 16; do
    for target in "$direct_port" "$bport"; do
      res=$(wrk -t1 -c$c -d5s --latency "http://127.0.0.1:$target$path" | awk '/Latency/ && !l {l=$2} /^ +99%/ {p=$2} /Requests\/sec/ {r=$2} END {print l "/" p, r}')
      overhead+=("$path c=$c port=$target $res")
    done
  done
done
"$fleet" stop --run-dir "$work/fleet-wrk"
kill $pid 2>/dev/null || true
wait $pid 2>/dev/null || true
trap - EXIT

for n in 1 2 3; do
  bport=$(free_port)
  run="$work/fleet-$n"
  "$fleet" start "$work/stores" --replicas "$n" --port "$bport" --run-dir "$run" --bin "$bin/cmd/skybrick" -- "${serve_opts[@]}" 2>/dev/null
  trap '"$fleet" stop --run-dir "$run"' EXIT
  read -r rate err m r t g <<<"$(soak "$bport" "$(cat "$run/balancer.pid")" "$work/soak-fleet-$n.txt")"
  per=""
  for ((i = 1; i <= n; ++i)); do
    per+="$(curl -s "http://127.0.0.1:$(cat "$run/replica-$i.port")/metrics" | awk '/^skybrick_requests_total/ {s += $2} END {print s}') "
  done
  echo "| HAProxy + $n replica(s) (requests per replica: ${per% }) | $rate | $err | $m | $r | $t | $g |" | tee -a "$out"
  "$fleet" stop --run-dir "$run"
  trap - EXIT
done

{
echo
echo "What the balancer adds (wrk, 5 s each; latency = wrk's mean / p99; direct port $direct_port):"
echo
echo "| path | connections | direct: latency, req/s | through HAProxy: latency, req/s |"
echo "|---|---|---|---|"
for ((k = 0; k < ${#overhead[@]}; k += 2)); do
  read -r p c _ l1 r1 <<<"${overhead[k]}"
  read -r _ _ _ l2 r2 <<<"${overhead[k + 1]}"
  echo "| $p | ${c#c=} | $l1, $r1 | $l2, $r2 |"
done
} | tee -a "$out"
echo "written $out" >&2
