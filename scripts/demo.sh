#!/usr/bin/env bash
# The main job: install what is missing, build, ingest the bundled sample cubes, and serve them on
# http://127.0.0.1:8080/ until Ctrl-C. PORT=... picks another port.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
bin=build/release/cmd/skybrick
mkdir -p build/stores
$bin ingest --force data-samples/l1448_13co.fits build/stores/l1448.skyb
$bin ingest --force data-samples/NGC6503_fv_datacube.fit build/stores/ngc6503.skyb
$bin info build/stores/l1448.skyb
port=${PORT:-8080}
cat <<MSG

Open http://127.0.0.1:$port/ in a browser for the viewer, or try, from another terminal:
  curl -s http://127.0.0.1:$port/api/v1/cubes
  curl -s http://127.0.0.1:$port/api/v1/cubes/l1448 | python3 -m json.tool | head -30
  curl -o cut.fits 'http://127.0.0.1:$port/api/v1/cubes/l1448/roi?box=20:80,20:80,10:40&level=0&format=fits'
  curl -o lod.npy  'http://127.0.0.1:$port/api/v1/cubes/ngc6503/roi?budget=100KB&method=mean'
  curl -s 'http://127.0.0.1:$port/api/v1/cubes/ngc6503/value?x=32&y=32&z=15'
  curl -o mom1.png 'http://127.0.0.1:$port/api/v1/cubes/ngc6503/moment?order=1&clip=20&format=png&colormap=viridis'

MSG
exec $bin serve build/stores --port "$port"
