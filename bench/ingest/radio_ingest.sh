#!/usr/bin/env bash
# Ingest speed and peak memory of the radio formats against FITS, on one generated cube:
#   bash bench/ingest/radio_ingest.sh [NX NY NZ] [MEMORY_LIMIT]   (default 512 512 256, 128MiB)
# Makes cube.fits with numpy (written plane by plane), its CASA image (python3-casacore saveas)
# and an IDIA-schema HDF5 copy (h5py, chunks 1x512x512 as fits2idia writes), then ingests each
# with --memory-limit and reports wall seconds and peak RSS (/usr/bin/time). Warm cache: each input
# is read once before it is timed.
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
skybrick=$bin/cmd/skybrick
nx=${1:-512}; ny=${2:-512}; nz=${3:-256}; mem=${4:-128MiB}
py=/usr/bin/python3
work=$(mktemp -d "${TMPDIR:-/tmp}/radio-bench-XXXXXX")
trap 'rm -rf "$work"' EXIT
$py - "$work" "$nx" "$ny" "$nz" <<'PY'
import sys, numpy as np
from astropy.io import fits
out, nx, ny, nz = sys.argv[1], *map(int, sys.argv[2:])
h = fits.Header()
h["SIMPLE"] = True; h["BITPIX"] = -32; h["NAXIS"] = 3
h["NAXIS1"], h["NAXIS2"], h["NAXIS3"] = nx, ny, nz
h["BUNIT"] = "Jy/beam"; h["BMAJ"] = 1e-3; h["BMIN"] = 8e-4; h["BPA"] = 10.0
for k, v in (("CTYPE1", "RA---SIN"), ("CRVAL1", 200.0), ("CDELT1", -1e-4), ("CRPIX1", nx / 2), ("CUNIT1", "deg"),
             ("CTYPE2", "DEC--SIN"), ("CRVAL2", -30.0), ("CDELT2", 1e-4), ("CRPIX2", ny / 2), ("CUNIT2", "deg"),
             ("CTYPE3", "FREQ"), ("CRVAL3", 1.4e9), ("CDELT3", 1e5), ("CRPIX3", 1.0), ("CUNIT3", "Hz"),
             ("RESTFRQ", 1.420405752e9), ("SPECSYS", "LSRK")):
    h[k] = v
f = fits.StreamingHDU(out + "/cube.fits", h)
rng = np.random.default_rng(1)
yy, xx = np.mgrid[0:ny, 0:nx]
for z in range(nz):
    plane = rng.normal(0, 1e-3, (ny, nx)).astype(">f4")
    plane += (np.exp(-((xx - nx / 2) ** 2 + (yy - ny / 2 - z) ** 2) / 800.0)).astype(">f4")
    f.write(plane)
f.close()
import casacore.images as ci
ci.image(out + "/cube.fits").saveas(out + "/cube.image")
import h5py
with fits.open(out + "/cube.fits", memmap=True) as hd, h5py.File(out + "/cube.h5", "w") as g5:
    g = g5.create_group("0")
    for c in hd[0].header.cards:
        v = c.value
        g.attrs[c.keyword] = np.bytes_(v) if isinstance(v, str) else v
    d = g.create_dataset("DATA", (nz, ny, nx), "<f4", chunks=(1, min(512, ny), min(512, nx)))
    for z in range(nz):
        d[z] = hd[0].data[z]
PY
echo "cube ${nx}x${ny}x${nz} float32 ($(( nx * ny * nz * 4 / 1048576 )) MiB), --memory-limit $mem, $(nproc) cores"
echo "| input | ingest s | MB/s | peak RSS MiB |"
echo "|---|---|---|---|"
for input in cube.fits cube.image cube.h5; do
  cat "$work/$input" >/dev/null 2>&1 || find "$work/$input" -type f -exec cat {} + >/dev/null
  /usr/bin/time -f "%e %M" -o "$work/time" "$skybrick" ingest "$work/$input" "$work/out.skyb" --force -q --memory-limit "$mem"
  read -r secs kib < "$work/time"
  mbs=$(awk -v s="$secs" -v b=$(( nx * ny * nz * 4 )) 'BEGIN { printf "%.0f", b / 1e6 / s }')
  echo "| $input | $secs | $mbs | $(( kib / 1024 )) |"
done
