#!/usr/bin/env bash
# The sanitizer leg of scripts/test.sh: the GoogleTest unit tests (ctest label "unit") built in the
# fuzz preset's build dir (build/fuzz: clang, AddressSanitizer and UndefinedBehaviorSanitizer), whose
# libraries tests/fuzz/run.sh builds anyway, so this adds only the tests' own objects. Any report
# fails the case: UBSan halts on its first finding, ASan always does.
#   scripts/sanitize.sh [CTEST_ARGS...]   e.g. -R Store
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang++ >/dev/null || { echo "sanitize: needs clang (apt-get install clang)"; exit 2; }
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz --target unit_tests >build/fuzz/unit_tests_build.log ||
  { tail -60 build/fuzz/unit_tests_build.log; exit 1; }
# LeakSanitizer is off: its tracer faults at exit in processes with many TBB threads (seen here:
# "Tracer caught signal 11" after a passing case), it cannot run under strace (a Cli case traces
# the binary), and Open MPI's plug-ins leak at init. ASAN_OPTIONS=detect_leaks=1 turns it on.
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=0}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
# Left out, to stay within CI's time: MpiIngest (mpirun's ranks, 130 s here), HardeningTest (slow
# clients and deadlines, 125 s; the fuzz smoke's server target runs the server under ASan), and
# StokesAll (50 s; the same readers as RadioCasa and RadioHdf5, which run).
ctest --test-dir build/fuzz -L unit -E '^(MpiIngest|HardeningTest|StokesAll)\.' -j2 --output-on-failure \
  --timeout 600 "$@"
