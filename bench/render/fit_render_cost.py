"""Fits render/src/render.cpp's cost model to the runs of render_cost.sh (beside this file)."""
import json
import sys

import numpy as np
from scipy.optimize import nnls

rows = []
for line in open(sys.argv[1]):
    parts = line.split(' ', 6)
    if len(parts) < 7 or not parts[6].startswith('{'):
        continue
    w, h, mode, _level, _step, view = parts[:6]
    r = json.loads(parts[6])
    # Pixels whose rays are started (render_bench's est_pixels; older runs: the whole image).
    rows.append((r.get('est_pixels', int(w) * int(h)), mode, view, r))
threads = 2
for mode in ['composite', 'mip']:
    runs = [r for r in rows if r[1] == mode]
    a = np.array([[r[0], r[3]['est_rays'], r[3]['est_runs'], r[3]['est_samples']] for r in runs], float)
    t = np.array([r[3]['warm_ms'] * threads * 1e6 for r in runs])  # ns of one core
    x, _ = nnls(a / t[:, None], np.ones(len(t)))
    err = (a @ x) / t - 1
    print(f'{mode}: ns per pixel {x[0]:.1f}, per ray {x[1]:.1f}, per brick run {x[2]:.1f}, per sample {x[3]:.2f}; '
          f'fit error median {np.median(np.abs(err)):.0%}, from {err.min():+.0%} to {err.max():+.0%} over {len(t)} runs')
    for r, e in zip(runs, err):
        if abs(e) > 0.25:
            print(f'    off by {e:+.0%}: {r[0]} px, {r[2]} view, level {r[3]["level"]}, step {r[3]["step"]}, {r[3]["warm_ms"]} ms')
