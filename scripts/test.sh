#!/usr/bin/env bash
# The test command: install what is missing, build, run the whole suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
ctest --test-dir build/release -j2 --output-on-failure --timeout 600
