#!/usr/bin/env bash
# Configures and builds the release preset (build/release) with 2 jobs.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake --preset release >/dev/null
cmake --build --preset release
