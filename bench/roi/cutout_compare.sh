#!/usr/bin/env bash
# Level-0 cutouts over HTTP (/roi?level=0, f32 and npy) against astropy memmap slicing and cfitsio
# (python3-fitsio) reads of the same FITS file, same run: an 8 MiB box, a 64 MiB box, one plane and
# one spectrum of the 853x384x431 float32 cube (565 MB; gen_cube makes it as FITS, ingested from
# that file). Warm: median of 5 after a first read (server and Python process kept, so both
# page cache and brick cache are warm). Cold: page cache dropped (`echo 3 > drop_caches`, root) and
# a fresh server / a fresh file open, one read. "astropy open+slice" is astropy warm as a script
# or notebook cell that opens the file for its cutout meets it (open, slice, copy, close; page
# cache warm), beside the kept open memmap. Python timings exclude the interpreter's start (the
# file open is included); ours are curl's time_total (request to last byte on loopback).
#   bench/roi/cutout_compare.sh [WORKDIR]        needs root for the cold runs
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
work=${1:-/tmp/skybrick-cutout}
mkdir -p "$work/stores" "$out_dir"
out="$out_dir/cutout-compare-$(date +%Y%m%d-%H%M).md"
fits="$work/proto.fits"
store="$work/stores/proto.skyb"
py=/usr/bin/python3  # Debian's python3-astropy and python3-fitsio
port=18517
base="http://127.0.0.1:$port/api/v1/cubes/proto"
[ -f "$fits" ] || "$bin/bench/gen_cube" 853 384 431 "$fits" >/dev/null
[ -d "$store" ] || "$bin/cmd/skybrick" ingest -q "$fits" "$store"
drop() { sync; echo 3 > /proc/sys/vm/drop_caches; }
start() {
  "$bin/cmd/skybrick" serve "$work/stores" --port $port --cache 2GiB -q 2>"$work/serve.log" &
  server=$!
  for _ in $(seq 200); do curl -sf "http://127.0.0.1:$port/healthz" >/dev/null && return; sleep 0.05; done
  echo "server did not start" >&2; cat "$work/serve.log" >&2; exit 1
}
stop() { kill "$server"; wait "$server" || true; }
t() { curl -sf -o /dev/null -w '%{time_total}' "$1"; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
# python: MODE(astropy|fitsio) X0 X1 Y0 Y1 Z0 Z1 REPEAT -> "first_s median_of_rest_s"
pyread() {
  "$py" - "$fits" "$@" <<'PY'
import sys, time, statistics
import numpy as np
path, mode = sys.argv[1], sys.argv[2]
x0, x1, y0, y1, z0, z1, rep = map(int, sys.argv[3:10])
times = []
t0 = time.perf_counter()
if mode == "astropy":
    from astropy.io import fits
    f = fits.open(path, memmap=True)
    d = f[0].data
    get = lambda: np.array(d[z0:z1, y0:y1, x0:x1], dtype=np.float32)
elif mode == "astropy_open":
    # What a script or a notebook cell that opens the file for its cutout pays: open, slice, close.
    from astropy.io import fits
    def get():
        with fits.open(path, memmap=True) as f:
            return np.array(f[0].data[z0:z1, y0:y1, x0:x1], dtype=np.float32)
else:
    import fitsio
    f = fitsio.FITS(path)
    h = f[0]
    get = lambda: h[z0:z1, y0:y1, x0:x1]
a = get()
times.append(time.perf_counter() - t0)
for _ in range(rep):
    t1 = time.perf_counter()
    a = get()
    times.append(time.perf_counter() - t1)
assert a.size == (x1 - x0) * (y1 - y0) * (z1 - z0)
print(times[0], statistics.median(times[1:]) if rep else times[0])
PY
}

shapes=("8 MiB box:300:428:100:228:150:278" "64 MiB box:200:456:64:320:100:356"
        "one plane:0:853:0:384:215:216" "one spectrum:400:401:200:201:0:431")
{
echo "| shape | MB | ours f32 warm ms | ours npy warm ms | astropy warm ms | astropy open+slice warm ms | fitsio warm ms | ours f32 cold ms | ours npy cold ms | astropy cold ms | fitsio cold ms | warm ours/astropy | warm ours/astropy open+slice | cold ours/astropy |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
} | tee "$out"
for s in "${shapes[@]}"; do
  IFS=: read -r name x0 x1 y0 y1 z0 z1 <<<"$s"
  mb=$(awk "BEGIN { printf \"%.2f\", ($x1-$x0)*($y1-$y0)*($z1-$z0)*4/1048576 }")
  box="$x0:$x1,$y0:$y1,$z0:$z1"
  declare -A cold warm
  for fmt in f32 npy; do
    drop; start
    cold[$fmt]=$(t "$base/roi?box=$box&level=0&format=$fmt")
    warm[$fmt]=$(for _ in 1 2 3 4 5; do t "$base/roi?box=$box&level=0&format=$fmt"; echo; done | median)
    stop
  done
  drop; read -r ac _ < <(pyread astropy "$x0" "$x1" "$y0" "$y1" "$z0" "$z1" 0)
  read -r _ aw < <(pyread astropy "$x0" "$x1" "$y0" "$y1" "$z0" "$z1" 5)
  read -r _ ow < <(pyread astropy_open "$x0" "$x1" "$y0" "$y1" "$z0" "$z1" 5)
  drop; read -r fc _ < <(pyread fitsio "$x0" "$x1" "$y0" "$y1" "$z0" "$z1" 0)
  read -r _ fw < <(pyread fitsio "$x0" "$x1" "$y0" "$y1" "$z0" "$z1" 5)
  awk -v n="$name" -v mb="$mb" -v owf="${warm[f32]}" -v own="${warm[npy]}" -v aw="$aw" -v ow="$ow" -v fw="$fw" \
      -v ocf="${cold[f32]}" -v ocn="${cold[npy]}" -v ac="$ac" -v fc="$fc" 'BEGIN {
    printf "| %s | %s | %.1f | %.1f | %.3f | %.1f | %.1f | %.0f | %.0f | %.0f | %.0f | %.2f | %.2f | %.2f |\n",
      n, mb, owf*1e3, own*1e3, aw*1e3, ow*1e3, fw*1e3, ocf*1e3, ocn*1e3, ac*1e3, fc*1e3, owf/aw, owf/ow, ocf/ac }' | tee -a "$out"
done
"$bin/bench/crc_bench" 2>/dev/null | tee -a "$out"
echo "written $out" >&2
