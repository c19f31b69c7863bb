#!/usr/bin/env bash
# The test command: install what is missing, build, run the whole suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
# playwright-core for the browser test, exactly as locked (from npm's registry; no browser download).
PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --prefix tests/browser --no-audit --no-fund --loglevel=error
ctest --test-dir build/release -j2 --output-on-failure --timeout 600
