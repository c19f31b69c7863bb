#!/usr/bin/env bash
# `cmake --install BUILD --prefix P` gives a P/bin/skybrick that works from any directory: its
# libraries and modules come from P (the dynamic loader's own record, LD_DEBUG=libs, says so; none
# from the build tree), and its answers are the build tree's, byte for byte.
#   install_test.sh BUILD_DIR BUILD_SKYBRICK SOURCE_DIR
set -euo pipefail
build=$1 built=$2 src=$3
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

prefix=$tmp/prefix
cmake --install "$build" --prefix "$prefix" >"$tmp/install.log" || { cat "$tmp/install.log"; fail "cmake --install"; }
[ -x "$prefix/bin/skybrick" ] || fail "no $prefix/bin/skybrick"
for m in vdb_codec image_codecs; do
  [ -f "$prefix/lib/skybrick/libskybrick_$m.so" ] || fail "module $m not installed"
done

# Another directory, with the modules' override variables unset: only the install's own paths count.
unset SKYBRICK_VDB_CODEC SKYBRICK_IMAGE_CODECS SKYBRICK_RADIO_SOURCES LD_LIBRARY_PATH
mkdir "$tmp/elsewhere" "$tmp/ref"
cd "$tmp/elsewhere"
export PATH="$prefix/bin:$PATH"
run() { LD_DEBUG=libs LD_DEBUG_OUTPUT="$tmp/ld" skybrick "$@"; }

run --version | grep -q "^skybrick " || fail "--version"
run ingest -q --store-uuid 00000000-0000-0000-0000-000000000024 "$src/data-samples/l1448_13co.fits" l1448.skyb
run info --verify l1448.skyb >/dev/null || fail "info --verify"
run roi l1448.skyb --box 10:50,20:60,5:25 --level 0 --format fits -o cut.fits 2>/dev/null
run render l1448.skyb --width 96 --height 64 --mode mip -o mip.png 2>/dev/null
[ "$(head -c 8 mip.png | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ] || fail "mip.png is not a PNG"

# The same answers from the build tree's binary.
"$built" ingest -q --store-uuid 00000000-0000-0000-0000-000000000024 "$src/data-samples/l1448_13co.fits" \
  "$tmp/ref/l1448.skyb"
"$built" roi "$tmp/ref/l1448.skyb" --box 10:50,20:60,5:25 --level 0 --format fits -o "$tmp/ref/cut.fits" 2>/dev/null
"$built" render "$tmp/ref/l1448.skyb" --width 96 --height 64 --mode mip -o "$tmp/ref/mip.png" 2>/dev/null
cmp cut.fits "$tmp/ref/cut.fits" || fail "the installed roi differs from the build tree's"
cmp mip.png "$tmp/ref/mip.png" || fail "the installed render differs from the build tree's"

# The radio readers, when installed: an IDIA HDF5 cube, else a CASA image, made from the bundled
# cube by the tests' own script (radio_inputs.py; exit 3 when its Python module is missing).
radio=""
if [ -f "$prefix/lib/skybrick/libskybrick_radio_sources.so" ]; then
  py=/usr/bin/python3
  [ -x "$py" ] || py=python3
  # 0: made; 3: a Python module is missing (noted, not a failure); anything else fails the test.
  make_inputs() {
    local rc=0
    "$py" "$src/tests/ingest/radio_inputs.py" "$@" 2>>"$tmp/radio.err" >/dev/null || rc=$?
    [ $rc = 0 ] || [ $rc = 3 ] || { cat "$tmp/radio.err" >&2; fail "radio_inputs.py $1 (exit $rc)"; }
    return $rc
  }
  mkdir "$tmp/radio"
  if make_inputs fits "$src/data-samples/l1448_13co.fits" "$tmp/radio"; then
    if make_inputs hdf5 "$tmp/radio"; then
      radio="$tmp/radio/cube.h5"
    elif make_inputs casa "$tmp/radio"; then
      radio="$tmp/radio/cube.image"
    fi
  fi
  if [ -n "$radio" ]; then
    run ingest -q "$radio" radio.skyb
    run info --verify radio.skyb >/dev/null || fail "info --verify of the radio store"
  else
    echo "note: radio ingest not run: $(tr '\n' ' ' <"$tmp/radio.err")"
  fi
fi

# Every skybrick library and module the loader started came from the prefix, and each module did.
cat "$tmp"/ld.* | sed -n 's/.*calling init: \(.*libskybrick_[a-z_]*\.so\)$/\1/p' | sort -u >"$tmp/loaded"
while read -r lib; do
  case "$(realpath "$lib")" in
    "$(realpath "$prefix")"/lib/skybrick/*) ;;
    *) fail "$lib was loaded from outside the prefix" ;;
  esac
done <"$tmp/loaded"
modules="vdb_codec image_codecs"
[ -n "$radio" ] && modules="$modules radio_sources"
for m in $modules store; do
  grep -q "/libskybrick_$m.so$" "$tmp/loaded" || fail "libskybrick_$m.so was never loaded"
done
echo "installed skybrick: ran from $PWD; loaded $(wc -l <"$tmp/loaded") skybrick libraries, all from the prefix${radio:+; ingested $(basename "$radio")}"
