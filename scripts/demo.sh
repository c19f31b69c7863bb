#!/usr/bin/env bash
# The main job: install what is missing, build, ingest the bundled sample cube, and show it.
# (Serving over HTTP arrives with `skybrick serve`; until then this prints `info` and reads a ROI.)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
bin=build/release/cmd/skybrick
mkdir -p build/stores
$bin ingest --force data-samples/l1448_13co.fits build/stores/l1448.skyb
$bin info build/stores/l1448.skyb
$bin roi build/stores/l1448.skyb --budget 100KB --method mean -o build/stores/l1448_lod.npy
echo "A 100 KB mean LOD of the cube is in build/stores/l1448_lod.npy (numpy.load reads it)."
