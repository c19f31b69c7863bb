#!/usr/bin/env bash
# The first render of a freshly started `skybrick serve`, as a user meets it: the server started a
# moment before (--cache 4GiB, empty brick cache), then one curl of the 1385x500 view of the
# 565 MB cube (853x384x431, gen_cube's noise sigma 0.1) at the sparse window (3 to 20 sigma,
# opacity 0 -> 0.1, step 0.5), both modes; then warm renders of the same server. Beside it, VTK's
# first render of the same view (vtkFixedPointVolumeRayCastMapper, vtk_bench.py: its "first"
# excludes loading the array into VTK). With DROP=1 (root) also the page cache dropped before each
# server start, and what reading the level's shard files alone costs then (the disk). The server
# touches its brick memory ahead once it listens (--prefault, default auto); PREFAULT=0 measures
# without, IDLE=S lets the server sit S seconds before the request (default 0: at once).
#   bench/render/first_render.sh [WORKDIR] [RUNS]     (WORKDIR as bench/render/render_compare.sh's)
# Prints a Markdown table.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
. "$here/../common/env.sh"
work=${1:-/tmp/skybrick-render-compare}
runs=${2:-5}
raw="$work/proto.raw"
store="$work/proto.skyb"
[ -f "$raw" ] || "$bin/bench/gen_cube" 853 384 431 "$raw" >/dev/null
[ -d "$store" ] || "$bin/cmd/skybrick" ingest "$raw" "$store" --dims 853,384,431 2>/dev/null
py=/usr/bin/python3
port=$((20000 + RANDOM % 20000))
pid=
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; pid=; }
trap cleanup EXIT
drop() { sync; echo 3 > /proc/sys/vm/drop_caches; }
median() { sort -n | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
# One fresh server: prints "render_ms total_ms warm_ms" for its first render and the median of 3 warm.
fresh() {
  local mode=$1
  "$bin/cmd/skybrick" serve "$store" --port "$port" --cache 4GiB --prefault "${PREFAULT:-auto}" >/dev/null 2>&1 &
  pid=$!
  for _ in $(seq 400); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && break; sleep 0.025; done
  sleep "${IDLE:-0}"
  local u="http://127.0.0.1:$port/api/v1/cubes/proto/render?width=1385&height=500&vmin=0.3&vmax=2.0&opacity=0.1&step=0.5&mode=$mode&level=0"
  local h total
  h=$(mktemp)
  total=$(curl -sf -o /dev/null -D "$h" -w '%{time_total}' "$u")
  local first
  first=$(tr -d '\r' <"$h" | awk -F': ' 'tolower($1) == "x-skybrick-render-ms" { print $2 }')
  local warm
  warm=$(for _ in 1 2 3; do curl -sf -o /dev/null -D - "$u" | tr -d '\r' | awk -F': ' 'tolower($1) == "x-skybrick-render-ms" { print $2 }'; done | median)
  rm -f "$h"
  cleanup
  echo "$first $(awk "BEGIN { print $total * 1000 }") $warm"
}
echo "| mode | page cache | skybrick first render ms (median; range) | first answer ms (median) | skybrick warm ms | VTK first ms (median; range) | first: skybrick / VTK |"
echo "|---|---|---|---|---|---|---|"
for mode in composite mip; do
  vtk=$(for _ in 1 2 3; do xvfb-run -a "$py" "$here/vtk_bench.py" --opacity 0.1 "$raw" 853 384 431 0.3 2.0 "$mode" 1385 500 |
    sed -E 's/.*"first_ms": ?([0-9.]+).*/\1/'; done)
  vmed=$(echo "$vtk" | median); vlo=$(echo "$vtk" | sort -n | head -1); vhi=$(echo "$vtk" | sort -n | tail -1)
  for cache in warm ${DROP:+dropped}; do
    rs=(); ts=(); ws=()
    for _ in $(seq "$runs"); do
      [ "$cache" = dropped ] && drop
      read -r r t w < <(fresh "$mode")
      rs+=("$r"); ts+=("$t"); ws+=("$w")
    done
    rmed=$(printf '%s\n' "${rs[@]}" | median); rlo=$(printf '%s\n' "${rs[@]}" | sort -n | head -1)
    rhi=$(printf '%s\n' "${rs[@]}" | sort -n | tail -1)
    tmed=$(printf '%s\n' "${ts[@]}" | median); wmed=$(printf '%s\n' "${ws[@]}" | median)
    printf '| %s | %s | %.0f; %.0f-%.0f | %.0f | %.0f | %.0f; %.0f-%.0f | %.2f |\n' "$mode" "$cache" "$rmed" "$rlo" "$rhi" \
      "$tmed" "$wmed" "$vmed" "$vlo" "$vhi" "$(awk "BEGIN { print $rmed / $vmed }")"
  done
done
if [ -n "${DROP:-}" ]; then
  drop
  t0=$(date +%s.%N); cat "$store"/L0/*/* >/dev/null 2>&1 || cat $(find "$store/L0" -type f) >/dev/null; t1=$(date +%s.%N)
  bytes=$(du -sb "$store/L0" | cut -f1)
  echo
  echo "The disk alone (page cache dropped, cat of level 0's shard files): $(awk "BEGIN { printf \"%.0f ms for %.0f MB, %.0f MB/s\", ($t1 - $t0) * 1000, $bytes / 1e6, $bytes / 1e6 / ($t1 - $t0) }")."
fi
