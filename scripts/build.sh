#!/usr/bin/env bash
# Configures and builds the release preset (build/release) with 2 jobs. SKYBRICK_WERROR=ON (as
# scripts/test.sh sets it) makes warnings errors; without it the build dir keeps its setting (off in
# a new one).
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset release ${SKYBRICK_WERROR:+-DSKYBRICK_WERROR=$SKYBRICK_WERROR} >/dev/null
cmake --build --preset release
