#!/usr/bin/env python3
"""Plots the render speed/accuracy trade measured by render_trade into docs/img/render-trade.png.

    build/release/bench/render_trade STORE > render-trade.md
    python3 bench/render/plot_render_trade.py render-trade.md docs/img
Needs matplotlib (Debian: python3-matplotlib); only for the docs, never for the build or tests.
"""
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def rows(text):
    out = []
    for line in text.splitlines():
        if not line.startswith("|") or line.startswith("|---") or line.startswith("| mode"):
            continue
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        out.append({"mode": c[0], "setting": c[1].replace("*", ""), "ms": float(c[3]),
                    "rmse": float(c[5]), "psnr": float(c[7]) if c[7] != "inf" else math.inf})
    return out


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    data = rows(open(sys.argv[1]).read())
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for ax, mode in zip(axes, ["composite", "mip"]):
        # "level 0, step 0.5" is the default's point when auto picks level 0: drawn once, as default.
        pts = [r for r in data if r["mode"] == mode and not r["setting"].startswith("reference")
               and r["setting"] != "level 0, step 0.5"]
        for r in pts:
            kind = ("o", "tab:blue")
            if r["setting"].startswith("level"):
                kind = ("s", "tab:orange")
            if r["setting"].startswith("termination"):
                kind = ("^", "tab:green")
            if r["setting"].startswith("budget"):
                kind = ("D", "tab:purple")
            if r["setting"].startswith("default"):
                kind = ("*", "tab:red")
            ax.scatter(r["ms"], r["psnr"], marker=kind[0], color=kind[1], s=120 if kind[0] == "*" else 40)
            ax.annotate(r["setting"].replace("slower: ", "").split(" (took")[0], (r["ms"], r["psnr"]), fontsize=7,
                        xytext=(4, 3), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("warm render time, ms (1385x500, 2 threads)")
        ax.set_ylabel("PSNR of the 8-bit image vs reference, dB")
        ax.set_title(f"{mode}: speed against accuracy")
        ax.grid(True, which="both", alpha=0.3)
    fig.text(0.5, 0.005, "reference: level 0, step 0.125, no early termination; circles: step, "
             "squares: level, triangles: termination, diamonds: budget, star: default", ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(f"{sys.argv[2]}/render-trade.png", dpi=110)
    return 0


if __name__ == "__main__":
    sys.exit(main())
