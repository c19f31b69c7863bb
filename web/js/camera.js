// The camera, exactly as render/src/camera.cpp computes it (docs/rendering.md gives the formulas),
// so that the LOD view drawn here and the server's HQ render of the same view line up pixel for
// pixel. Space: level-0 voxel space scaled per axis by `scale` ("display space").

export const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const length = (a) => Math.sqrt(dot(a, a));
export const normalize = (a) => {
  const l = length(a);
  return l > 0 ? mul(a, 1 / l) : a;
};

// The default view of `box` (level-0 [lo, hi) per axis): centre = the box centre, eye along
// (1, -2, 1.5) at the distance where the bounding sphere fits the smaller field of view, up +z;
// orthographic: visible height = the sphere's diameter, eye 3 radii away.
export function defaultView(box, scale, width, height, fovDeg, ortho) {
  const lo = [box[0][0] * scale[0], box[1][0] * scale[1], box[2][0] * scale[2]];
  const hi = [box[0][1] * scale[0], box[1][1] * scale[1], box[2][1] * scale[2]];
  const mid = mul(add(lo, hi), 0.5);
  const radius = Math.max(1e-9, 0.5 * length(sub(hi, lo)));
  const aspect = width / height;
  const tanHalf = Math.tan((fovDeg * Math.PI) / 360);
  const dir = normalize([1, -2, 1.5]);
  let dist;
  if (ortho) dist = 3 * radius;
  else dist = radius / Math.sin(Math.atan(tanHalf * Math.min(1, aspect)));
  return { eye: add(mid, mul(dir, dist)), center: mid, up: [0, 0, 1], fov: fovDeg, ortho: ortho ? 2 * radius : 0 };
}

// The frame the renderer derives from eye, center and up.
export function frame(view) {
  const forward = normalize(sub(view.center, view.eye));
  const right = normalize(cross(forward, view.up));
  const trueUp = cross(right, forward);
  return { forward, right, trueUp };
}

// The ray through pixel (i, j) (i left to right, j top to bottom) of a width x height image.
export function ray(view, width, height, i, j) {
  const { forward, right, trueUp } = frame(view);
  const aspect = width / height;
  const u = ((2 * (i + 0.5)) / width - 1) * aspect;
  const v = 1 - (2 * (j + 0.5)) / height;
  if (view.ortho > 0) {
    return { origin: add(view.eye, mul(add(mul(right, u), mul(trueUp, v)), 0.5 * view.ortho)), dir: forward };
  }
  const t = Math.tan((view.fov * Math.PI) / 360);
  return { origin: view.eye, dir: normalize(add(forward, mul(add(mul(right, u), mul(trueUp, v)), t))) };
}

// Orbit about the centre: dx, dy in radians (yaw about true up, pitch about right).
export function orbit(view, dx, dy) {
  const { right, trueUp } = frame(view);
  const rot = (p, axis, a) => {
    const c = Math.cos(a), s = Math.sin(a);
    return add(add(mul(p, c), mul(cross(axis, p), s)), mul(axis, dot(axis, p) * (1 - c)));
  };
  let off = sub(view.eye, view.center);
  off = rot(off, trueUp, -dx);
  off = rot(off, right, -dy);
  const up = rot(rot(trueUp, trueUp, -dx), right, -dy);
  return { ...view, eye: add(view.center, off), up };
}

// Zoom: move the eye toward the centre by `factor` (< 1 closer); ortho scales the visible height.
export function zoom(view, factor) {
  if (view.ortho > 0) return { ...view, ortho: view.ortho * factor };
  return { ...view, eye: add(view.center, mul(sub(view.eye, view.center), factor)) };
}

// Pan by (dx, dy) pixels of a height-pixel image: eye and centre move together in the view plane.
export function pan(view, dx, dy, height) {
  const { right, trueUp } = frame(view);
  const dist = length(sub(view.eye, view.center));
  const perPixel = view.ortho > 0 ? view.ortho / height : (2 * dist * Math.tan((view.fov * Math.PI) / 360)) / height;
  const move = add(mul(right, -dx * perPixel), mul(trueUp, dy * perPixel));
  return { ...view, eye: add(view.eye, move), center: add(view.center, move) };
}

export const fmt = (v) => v.map((x) => Number(x.toPrecision(10))).join(',');
