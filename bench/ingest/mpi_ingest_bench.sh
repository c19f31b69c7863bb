#!/usr/bin/env bash
# Parallel ingest benchmark: a generated float32 cube (default 1024 x 1024 x 128, 512 MiB, raw and
# FITS) ingested serially (no mpirun; 1 and 2 threads) and with `mpirun -np N` for N = 1, 2, 4 (one
# thread a rank; 4 is oversubscribed on this 2-core machine), page cache warm; wall time, MB/s,
# parallel efficiency (the 1-thread serial time / (cores used x time), cores used = min(ranks x
# threads, cores)), and the peak RSS of every rank (GNU time inside mpirun). Each figure is the median of RUNS
# (default 3). Checks each parallel store's shards against the serial one's (cmp).
#   [RUNS=3] [KINDS="raw fits"] bench/ingest/mpi_ingest_bench.sh [WORKDIR] [NX NY NZ]
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-mpi-bench}
nx=${2:-1024} ny=${3:-1024} nz=${4:-128}
runs=${RUNS:-3}
mkdir -p "$work" "$out_dir"
out="$out_dir/mpi-ingest-$(date +%Y%m%d-%H%M).md"
mpirun=(mpirun --allow-run-as-root --oversubscribe --mca btl self,vader)

median() { sort -n | awk '{v[NR]=$1} END {print v[int((NR+1)/2)]}'; }

{
echo "| input | ranks x threads | wall s (median of $runs) | MB/s | efficiency | CPU s (all ranks) | peak RSS per rank MiB | shards = serial |"
echo "|---|---|---|---|---|---|---|---|"
} | tee "$out"

for kind in ${KINDS:-raw fits}; do
  in="$work/cube-${nx}x${ny}x${nz}.$kind"
  [ -f "$in" ] || "$bin/bench/gen_cube" "$nx" "$ny" "$nz" "$in" >/dev/null
  bytes=$(stat -c %s "$in")
  dims=()
  [ "$kind" = raw ] && dims=(--dims "$nx,$ny,$nz")
  # One store id for every run: each shard records its store's id, so shards compare equal only
  # between stores ingested with the same --store-uuid (as the serial and parallel runs here are).
  dims+=(--store-uuid 0f1e2d3c-4b5a-6978-8796-a5b4c3d2e1f0)
  cat "$in" >/dev/null  # warm
  serial_s=""
  cores=$(nproc)
  for config in "serial 1 1" "serial 1 2" "mpi 1 1" "mpi 2 1" "mpi 4 1"; do
    read -r how n threads <<<"$config"
    times=() rss="" cpus=()
    for ((r = 0; r < runs; ++r)); do
      store="$work/out-$how-$n-$threads.skyb"
      rm -rf "$store"
      sync
      if [ "$how" = serial ]; then
        t0=$(date +%s.%N)
        /usr/bin/time -f "rss %M %U %S" -o "$work/time.txt" "$bin/cmd/skybrick" ingest "$in" "$store" "${dims[@]}" --threads "$threads" -q
        t1=$(date +%s.%N)
      else
        t0=$(date +%s.%N)
        "${mpirun[@]}" -np "$n" bash -c '/usr/bin/time -f "rss %M %U %S" -o "$0.$OMPI_COMM_WORLD_RANK" "$@"' "$work/time.txt" \
          "$bin/cmd/skybrick" ingest "$in" "$store" "${dims[@]}" --threads "$threads" -q
        t1=$(date +%s.%N)
      fi
      times+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN {print b - a}')")
      if [ "$how" = serial ]; then files=("$work/time.txt"); else files=(); for ((k = 0; k < n; ++k)); do files+=("$work/time.txt.$k"); done; fi
      rss=$(awk '/^rss/ {printf "%d ", $2/1024}' "${files[@]}")
      cpus+=("$(awk '/^rss/ {s += $3 + $4} END {print s}' "${files[@]}")")
    done
    t=$(printf '%s\n' "${times[@]}" | median)
    cpu=$(printf '%s\n' "${cpus[@]}" | median)
    [ -z "$serial_s" ] && serial_s=$t  # the first: serial, one thread
    same="-"
    if [ "$how" != serial ]; then
      same=yes
      (cd "$work/out-serial-1-1.skyb" && find . -type f ! -name manifest.json) | while read -r f; do
        cmp -s "$work/out-serial-1-1.skyb/$f" "$store/$f" || { echo "differs: $f" >&2; exit 1; }
      done || same=NO
    fi
    used=$((n * threads < cores ? n * threads : cores))
    eff=$(awk -v s="$serial_s" -v t="$t" -v u="$used" 'BEGIN {print s / t / u}')
    label="$how"; [ "$how" = mpi ] && label="mpirun -np $n"
    printf '| %s %s | %s x %s (%s) | %.2f | %.0f | %.2f | %.1f | %s | %s |\n' "$kind" "$(numfmt --to=iec "$bytes")" \
      "$n" "$threads" "$label" "$t" "$(awk -v b="$bytes" -v t="$t" 'BEGIN {print b / 1e6 / t}')" "$eff" "$cpu" "${rss% }" "$same" | tee -a "$out"
  done
  rm -rf "$work"/out-*.skyb
done
echo "written $out" >&2
