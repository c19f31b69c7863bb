#!/usr/bin/env bash
# The test command: install what is missing, build (warnings are errors), run the whole suite, then
# the unit tests under ASan and UBSan and a fuzz smoke run (both in build/fuzz).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
SKYBRICK_WERROR=ON bash scripts/build.sh
# playwright-core for the browser test, exactly as locked (from npm's registry; no browser download).
PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --prefix tests/browser --no-audit --no-fund --loglevel=error
ctest --test-dir build/release -j2 --output-on-failure --timeout 600
# The GoogleTest unit tests built with clang, ASan and UBSan (scripts/sanitize.sh).
bash scripts/sanitize.sh
# A short fuzz smoke run: every target for 10 s with libFuzzer, ASan and UBSan (clang), from the
# saved corpora (the full runs are tests/fuzz/run.sh with a longer time; see tests/fuzz/README.md).
FUZZ_SMOKE=1 bash tests/fuzz/run.sh 10
