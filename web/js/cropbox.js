// The crop box drawn over the 3-D view, with a handle on each face: drag a handle to move that
// face along its axis (the per-axis sliders follow). Projection is the camera's (camera.js).
import { dot, frame, sub } from './camera.js';

// Display-space point -> canvas pixel (x right, y down), or null behind the eye.
export function project(view, width, height, p) {
  const { forward, right, trueUp } = frame(view);
  const r = sub(p, view.eye);
  const z = dot(r, forward);
  const aspect = width / height;
  let u, v;
  if (view.ortho > 0) {
    u = dot(r, right) / (0.5 * view.ortho);
    v = dot(r, trueUp) / (0.5 * view.ortho);
  } else {
    if (z <= 1e-9) return null;
    const t = Math.tan((view.fov * Math.PI) / 360);
    u = dot(r, right) / (z * t);
    v = dot(r, trueUp) / (z * t);
  }
  return [(u / aspect + 1) * (width / 2), (1 - v) * (height / 2)];
}

export class CropBox {
  // canvas: the overlay; get(): {view, crop, dims}; set(crop): apply a new crop.
  constructor(canvas, get, set, onOther) {
    this.canvas = canvas;
    this.get = get;
    this.set = set;
    this.drag = null;
    canvas.addEventListener('mousedown', (e) => {
      const h = this.handleAt(e);
      if (!h) return onOther(e);
      e.stopPropagation();
      this.drag = { ...h, x: e.clientX, y: e.clientY };
    });
    window.addEventListener('mousemove', (e) => {
      if (!this.drag) return;
      const { view, crop, dims } = this.get();
      const d = this.drag, dpr = window.devicePixelRatio || 1;
      // Pixels per voxel along the face's axis, at the handle.
      const at = (c) => {
        const p = this.faceCentre(crop, d.axis, d.side);
        p[d.axis] = c;
        return project(view, canvas.width, canvas.height, p);
      };
      const a = at(crop[d.axis][d.side]), b = at(crop[d.axis][d.side] + 1);
      if (!a || !b) return;
      const dir = [b[0] - a[0], b[1] - a[1]], len2 = dir[0] ** 2 + dir[1] ** 2;
      if (len2 < 1e-6) return;
      const mx = (e.clientX - d.x) * dpr, my = (e.clientY - d.y) * dpr;
      const steps = Math.round((mx * dir[0] + my * dir[1]) / len2);
      if (!steps) return;
      const next = crop.map((r) => [...r]);
      const v = next[d.axis][d.side] + steps;
      next[d.axis][d.side] = d.side === 0 ? Math.max(0, Math.min(v, next[d.axis][1] - 1))
                                          : Math.min(dims[d.axis], Math.max(v, next[d.axis][0] + 1));
      d.x = e.clientX;
      d.y = e.clientY;
      this.set(next);
    });
    window.addEventListener('mouseup', () => { this.drag = null; });
  }

  faceCentre(crop, axis, side) {
    const p = crop.map((r) => 0.5 * (r[0] + r[1]));
    p[axis] = crop[axis][side];
    return p;
  }

  // The canvas position (CSS pixels) of a face's handle, for tests and tooltips.
  handleScreen(axis, side) {
    const { view, crop } = this.get();
    const s = project(view, this.canvas.width, this.canvas.height, this.faceCentre(crop, axis, side));
    const dpr = window.devicePixelRatio || 1;
    return s ? [s[0] / dpr, s[1] / dpr] : null;
  }

  handleAt(e) {
    const { view, crop, enabled } = this.get();
    if (!view || !enabled) return null;
    const dpr = window.devicePixelRatio || 1;
    const x = e.offsetX * dpr, y = e.offsetY * dpr;
    let best = null;
    for (let axis = 0; axis < 3; ++axis)
      for (let side = 0; side < 2; ++side) {
        const s = project(view, this.canvas.width, this.canvas.height, this.faceCentre(crop, axis, side));
        if (!s) continue;
        const d2 = (s[0] - x) ** 2 + (s[1] - y) ** 2;
        if (d2 < (10 * dpr) ** 2 && (!best || d2 < best.d2)) best = { axis, side, d2 };
      }
    return best;
  }

  draw() {
    const { view, crop } = this.get();
    const c = this.canvas, ctx = c.getContext('2d');
    ctx.clearRect(0, 0, c.width, c.height);
    if (!view) return;
    const corner = (k) => [crop[0][k & 1], crop[1][(k >> 1) & 1], crop[2][k >> 2]];
    ctx.strokeStyle = 'rgba(120, 200, 255, 0.6)';
    ctx.lineWidth = 1;
    for (let k = 0; k < 8; ++k)
      for (const bit of [1, 2, 4]) {
        if (k & bit) continue;
        const a = project(view, c.width, c.height, corner(k)), b = project(view, c.width, c.height, corner(k | bit));
        if (!a || !b) continue;
        ctx.beginPath();
        ctx.moveTo(a[0], a[1]);
        ctx.lineTo(b[0], b[1]);
        ctx.stroke();
      }
    ctx.fillStyle = 'rgba(120, 200, 255, 0.9)';
    for (let axis = 0; axis < 3; ++axis)
      for (let side = 0; side < 2; ++side) {
        const s = project(view, c.width, c.height, this.faceCentre(crop, axis, side));
        if (s) ctx.fillRect(s[0] - 4, s[1] - 4, 8, 8);
      }
  }
}
