#!/usr/bin/env python3
"""Plots the speed/accuracy trade measured by trade_bench into docs/img/*.png.

    build/release/bench/trade_bench STORE > trade.md
    python3 bench/roi/plot_trade.py trade.md docs/img
Needs matplotlib (Debian: python3-matplotlib); only for the docs, never for the build or tests.
"""
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def tables(text):
    out, cur = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if not set("".join(cells)) <= set("-"):
                cur.append(cells)
        elif cur:
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def num(s):
    return float(s.replace("%", "").strip())


levels, zfp = tables(open(sys.argv[1]).read())[:2]
outdir = sys.argv[2]

fig, ax = plt.subplots(1, 2, figsize=(11, 4))
rows = levels[1:]
mb = [num(r[2]) for r in rows]
ax[0].semilogx(mb, [num(r[6]) for r in rows], "o-", label="mean: peaks still detected")
ax[0].semilogx(mb, [num(r[7]) for r in rows], "s-", label="max: peaks still detected")
for r, x in zip(rows, mb):
    ax[0].annotate("L" + r[0], (x, num(r[6])), textcoords="offset points", xytext=(4, -12))
ax[0].set_xlabel("payload (MB, whole cube at that level)")
ax[0].set_ylabel("% of bright peaks above threshold")
ax[0].set_title("Pyramid level: mean keeps flux, max keeps peaks")
ax[0].invert_xaxis()
ax[0].legend()
ax[0].grid(True, which="both", alpha=0.3)

rows = [r for r in zfp[1:] if r[1] != "lossless"]
rel = [num(r[1]) for r in rows]
ax[1].loglog(rel, [num(r[5]) for r in rows], "o-", label="max error")
ax[1].loglog(rel, [num(r[6]) for r in rows], "s-", label="RMS error")
ax[1].loglog(rel, [num(r[0]) for r in rows], "k--", label="tolerance (the bound)")
ax2 = ax[1].twinx()
ax2.semilogx(rel, [num(r[2]) for r in rows], "^-", color="tab:green", label="compression ratio")
ax2.set_ylabel("compression ratio", color="tab:green")
ax[1].set_xlabel("tolerance / data range")
ax[1].set_ylabel("absolute error")
ax[1].set_title("zfp: error stays under the tolerance")
ax[1].legend(loc="upper left")
ax[1].grid(True, which="both", alpha=0.3)
fig.tight_layout()
fig.savefig(outdir + "/trade.png", dpi=110)
print("wrote", outdir + "/trade.png")
