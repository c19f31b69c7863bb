// The transfer function, as render/src/transfer.cpp: value -> t (vmin/vmax, stretch) -> colour
// (256-entry tables, linear between entries) and opacity (piecewise linear, per level-0 voxel).
import { COLORMAPS } from './colormaps.js';

export function normalize(tf, v) {
  let t;
  if (tf.vmax > tf.vmin) t = Math.min(1, Math.max(0, (v - tf.vmin) / (tf.vmax - tf.vmin)));
  else t = v >= tf.vmin ? 1 : 0;
  switch (tf.stretch) {
    case 'sqrt': return Math.sqrt(t);
    case 'log': return Math.log10(1 + 1000 * t) / Math.log10(1001);
    case 'asinh': return Math.asinh(10 * t) / Math.asinh(10);
    default: return t;
  }
}

export function color(tf, t) {
  t = Math.min(1, Math.max(0, t));
  if (tf.colormap === 'grey') return [t, t, t];
  const table = COLORMAPS[tf.colormap];
  const x = t * 255, i = Math.min(254, Math.floor(x)), f = x - i;
  return [0, 1, 2].map((c) => table[i * 3 + c] * (1 - f) + table[(i + 1) * 3 + c] * f);
}

// A scalar opacity a is the ramp 0:0,1:a (as the server parses it).
export function opacity(tf, t) {
  const a = tf.opacity;
  if (t <= 0) return 0;
  return Math.min(1, Math.max(0, a * Math.min(1, t)));
}

// The 256-entry RGBA table for u8 codes of a LOD model quantised over [qmin, qmax] (code 0 blank,
// code c = 1 + 254 (v - qmin) / (qmax - qmin)); alpha is the opacity per level-0 voxel length.
export function codeTable(tf, qmin, qmax) {
  const out = new Float32Array(256 * 4);
  for (let c = 1; c < 256; ++c) {
    const v = qmin + ((c - 1) / 254) * (qmax - qmin);
    const t = normalize(tf, v);
    const rgb = color(tf, t);
    for (let k = 0; k < 3; ++k) out[c * 4 + k] = rgb[k];
    out[c * 4 + 3] = opacity(tf, t);
  }
  return out;
}

// The n-entry RGBA table for float models: entry i is the value vmin + i (vmax - vmin) / (n - 1);
// values below vmin take entry 0 (opacity 0 there), above vmax the last.
export function valueTable(tf, n) {
  const out = new Float32Array(n * 4);
  for (let i = 0; i < n; ++i) {
    const v = tf.vmin + (i / (n - 1)) * (tf.vmax - tf.vmin);
    const t = normalize(tf, v);
    const rgb = color(tf, t);
    for (let k = 0; k < 3; ++k) out[i * 4 + k] = rgb[k];
    out[i * 4 + 3] = opacity(tf, t);
  }
  return out;
}

// float32 -> IEEE half (round to nearest even), for R16F textures; NaN stays NaN.
export function toHalf(f32) {
  const out = new Uint16Array(f32.length);
  const fv = new Float32Array(1), iv = new Uint32Array(fv.buffer);
  for (let k = 0; k < f32.length; ++k) {
    fv[0] = f32[k];
    const x = iv[0], sign = (x >>> 16) & 0x8000, e = (x >>> 23) & 0xff, m = x & 0x7fffff;
    let h;
    if (e === 0xff) h = sign | 0x7c00 | (m ? 0x200 : 0);
    else {
      const ee = e - 127 + 15;
      if (ee >= 0x1f) h = sign | 0x7bff;  // beyond half range: the largest half
      else if (ee <= 0) {
        if (ee < -10) h = sign;
        else {
          const mm = (m | 0x800000) >> (1 - ee);
          h = sign | ((mm + 0x1000) >> 13);
        }
      } else {
        h = sign | (ee << 10) | (m >> 13);
        if ((m & 0x1fff) > 0x1000 || ((m & 0x1fff) === 0x1000 && (h & 1))) ++h;
      }
    }
    out[k] = h;
  }
  return out;
}
