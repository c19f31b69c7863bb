#!/usr/bin/env python3
"""Plots render cost against the visible share of voxels (the second table render_compare.sh
prints) as an SVG, without third-party modules.

    python3 bench/render/plot_visible_share.py bench/out/render-compare-*.md docs/img/render-visible-share.svg
"""
import sys


def rows(text):
    out = []
    for line in text.splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if len(c) == 6 and c[0].replace(".", "").isdigit():
            out.append((float(c[0]), float(c[1]), float(c[2]), float(c[4])))
    return out


def main():
    if len(sys.argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    data = rows(open(sys.argv[1]).read())
    if not data:
        print("no sweep rows in " + sys.argv[1], file=sys.stderr)
        return 1
    w, h, l, r, t, b = 640, 400, 70, 20, 30, 60
    xmax = max(d[1] for d in data) * 1.05 or 1
    ymax = max(max(d[2], d[3]) for d in data) * 1.1 or 1
    X = lambda v: l + (w - l - r) * v / xmax
    Y = lambda v: h - b - (h - t - b) * v / ymax
    s = ['<svg xmlns="http://www.w3.org/2000/svg" width="%d" height="%d" font-family="sans-serif" font-size="12">' % (w, h),
         '<rect width="100%" height="100%" fill="white"/>',
         '<line x1="%d" y1="%d" x2="%d" y2="%d" stroke="black"/>' % (l, h - b, w - r, h - b),
         '<line x1="%d" y1="%d" x2="%d" y2="%d" stroke="black"/>' % (l, t, l, h - b)]
    for k in range(6):
        xv, yv = xmax * k / 5, ymax * k / 5
        s.append('<text x="%.1f" y="%d" text-anchor="middle">%.0f</text>' % (X(xv), h - b + 16, xv))
        s.append('<text x="%d" y="%.1f" text-anchor="end">%.0f</text>' % (l - 6, Y(yv) + 4, yv))
    s.append('<text x="%d" y="%d" text-anchor="middle">visible voxels (%% of finite voxels above the lower bound)</text>' % ((l + w - r) / 2, h - 18))
    s.append('<text x="16" y="%d" transform="rotate(-90 16 %d)" text-anchor="middle">warm render ms (1385x500)</text>' % ((t + h - b) / 2, (t + h - b) / 2))
    for idx, (name, colour) in enumerate((("composite", "#1f77b4"), ("MIP", "#d62728"))):
        pts = sorted((d[1], d[2 + idx]) for d in data)
        s.append('<polyline fill="none" stroke="%s" stroke-width="2" points="%s"/>' % (colour, " ".join("%.1f,%.1f" % (X(a), Y(v)) for a, v in pts)))
        for (a, v), d in zip(pts, sorted(data, key=lambda d: d[1])):
            s.append('<circle cx="%.1f" cy="%.1f" r="3" fill="%s"/>' % (X(a), Y(v), colour))
            if idx == 0:
                s.append('<text x="%.1f" y="%.1f" font-size="10">%g&#963;</text>' % (X(a) + 4, Y(v) - 6, d[0]))
        s.append('<text x="%d" y="%d" fill="%s">%s</text>' % (w - r - 90, t + 16 + 16 * idx, colour, name))
    s.append('</svg>')
    open(sys.argv[2], "w").write("\n".join(s) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
