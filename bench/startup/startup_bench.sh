#!/usr/bin/env bash
# Startup cost of commands that write no image (issue #14): `skybrick --help`, `info`, a
# one-spectrum `roi` of the l1448 sample cube (53 values, level 0), and `ingest`: its start (an
# input that does not exist: arguments parsed, the input looked up, a one-line error) and a whole
# ingest of a 16^3 raw cube (writing loads OpenVDB, 35 ms of it), each run 10 times; per command
# the median wall time, user+system CPU time and peak RSS (ru_maxrss, which counts the pages of
# shared libraries the process touched), the shared objects it loaded (LD_DEBUG=files) and whether
# OpenImageIO and OpenVDB were among them.
# The same for an older build when given, side by side in one run.
#   bench/startup/startup_bench.sh [SKYBRICK] [OLD_SKYBRICK]
# Prints a Markdown table; needs python3.
set -euo pipefail
. "$(dirname "$0")/../common/env.sh"
new=${1:-$bin/cmd/skybrick}
old=${2:-}
work=$(mktemp -d /tmp/skybrick-startup.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$new" ingest "$root/data-samples/l1448_13co.fits" "$work/l1448.skyb" >/dev/null 2>&1
python3 -c "import random, struct, sys; random.seed(1); sys.stdout.buffer.write(struct.pack('<4096f', *[random.random() for _ in range(4096)]))" >"$work/t16.raw"
python3 - "$work" "$new" ${old:+"$old"} <<'PY'
import os, statistics, subprocess, sys, time, glob
work, bins = sys.argv[1], sys.argv[2:]
store = os.path.join(work, "l1448.skyb")
cmds = [("--help", ["--help"]), ("info", ["info", store]),
        ("roi, one spectrum", ["roi", store, "--box", "52:53,52:53,0:53", "--level", "0",
                               "--format", "f32", "-o", os.path.join(work, "spec.f32")]),
        ("ingest, its start (missing input)", ["ingest", os.path.join(work, "missing.raw"), os.path.join(work, "m.skyb"),
                                               "--dims", "16,16,16"]),
        ("ingest, 16^3 raw cube", ["ingest", os.path.join(work, "t16.raw"), os.path.join(work, "t16.skyb"),
                                   "--dims", "16,16,16", "--force"])]

def run(argv, env=None):
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    assert os.waitstatus_to_exitcode(status) == (1 if "missing.raw" in " ".join(argv) else 0), argv
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0

def objects(argv):
    out = os.path.join(work, "ld")
    for f in glob.glob(out + ".*"): os.remove(f)
    run(argv, dict(os.environ, LD_DEBUG="files", LD_DEBUG_OUTPUT=out))
    text = "".join(open(f, errors="replace").read() for f in glob.glob(out + ".*"))
    return text.count("calling init:"), "OpenImageIO" in text, "libopenvdb" in text

print("| build | command | wall ms (median of 10) | CPU ms | peak RSS MiB | shared objects | OpenImageIO | OpenVDB |")
print("|---|---|---|---|---|---|---|---|")
for label, b in zip(["this", "old"], bins):
    for name, args in cmds:
        argv = [b] + args
        run(argv)  # page cache warm
        rs = [run(argv) for _ in range(10)]
        n, oiio, vdb = objects(argv)
        print("| %s | %s | %.1f | %.1f | %.1f | %d | %s | %s |" % (
            label, name, 1e3 * statistics.median(r[0] for r in rs), 1e3 * statistics.median(r[1] for r in rs),
            statistics.median(r[2] for r in rs), n, "loaded" if oiio else "not loaded",
            "loaded" if vdb else "not loaded"))
PY
