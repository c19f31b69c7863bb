#!/usr/bin/env bash
# Runs every fuzz target for a bounded time with libFuzzer, ASan and UBSan (clang, the fuzz preset),
# growing the corpus in tests/fuzz/corpus/NAME and keeping any crash input there too (as
# crash-*), so that `ctest -R Fuzz` replays it in every build from then on.
#   tests/fuzz/run.sh [SECONDS_PER_TARGET=60] [TARGET...]
# With FUZZ_SMOKE=1 (scripts/test.sh, CI) each target fuzzes a scratch copy of its corpus, so the
# tree is left as it was; a crash input is still copied into tests/fuzz/corpus/NAME.
set -euo pipefail
cd "$(dirname "$0")/../.."
secs=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(text_parsers request_params zfp_container manifest ingest_plan fits_source shard_file server)
command -v clang++ >/dev/null || { echo "fuzz: needs clang (apt-get install clang)"; exit 2; }
cmake --preset fuzz >/dev/null
cmake --build --preset fuzz --target $(printf 'fuzz_%s ' "${targets[@]}") >/dev/null
status=0
scratch=""
if [ "${FUZZ_SMOKE:-0}" = 1 ]; then
  scratch=$(mktemp -d)
  trap 'rm -rf "$scratch"' EXIT
fi
for t in "${targets[@]}"; do
  corpus=tests/fuzz/corpus/$t
  mkdir -p "$corpus"
  if [ -n "$scratch" ]; then
    cp -r "$corpus" "$scratch/$t"
    run_corpus=$scratch/$t
  else
    run_corpus=$corpus
  fi
  echo "fuzz: $t for ${secs}s"
  # -max_len bounds inputs; crashes land in the corpus folder as crash-<sha1>.
  # The server target keeps a running server (its worker and TBB threads) for the whole process;
  # LeakSanitizer's stop-the-world tracer faults on those threads at exit (seen here: "Tracer
  # caught signal 11" after a clean run), so that target runs with ASan and UBSan but no leak check.
  leaks=1
  [ "$t" = server ] && leaks=0
  if ! ASAN_OPTIONS=detect_leaks=$leaks UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
      build/fuzz/tests/fuzz/fuzz_$t "$run_corpus" -max_total_time="$secs" -max_len=65536 \
      -artifact_prefix="$corpus/" -print_final_stats=1 2>"build/fuzz/fuzz_$t.log"; then
    echo "fuzz: $t FOUND A CRASH (see build/fuzz/fuzz_$t.log and $corpus/crash-*)"
    status=1
  fi
  grep -E "stat::number_of_executed_units|cov:" "build/fuzz/fuzz_$t.log" | tail -2 || true
done
exit $status
