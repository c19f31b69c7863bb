// The viewer: a cube picker, the 3-D view (a LOD model ray-marched here, replaced by the server's
// HQ render of exactly the same view ~200 ms after the user stops), and the 2-D panel.
import * as api from './api.js';
import * as cam from './camera.js';
import { codeTable, toHalf, valueTable } from './transfer.js';
import { VolumeView } from './volume.js';
import { ChannelPanel } from './panel2d.js';
import { CropBox } from './cropbox.js';

const $ = (id) => document.getElementById(id);
let cropBox = null;
const state = { id: null, desc: null, view: null, crop: null, model: null, hqAbort: null, hqTimer: null, hqKey: '' };
window.skybrick = state;  // for tests and the console

const volume = new VolumeView($('view3d'));
const tf = () => ({
  colormap: $('colormap').value, stretch: $('stretch').value,
  vmin: Number($('vmin').value), vmax: Number($('vmax').value), opacity: Number($('opacity').value),
});
const panel = new ChannelPanel({
  canvas: $('map'), slider: $('chan'), play: $('play'), channel: $('chanLabel'), readout: $('readout'),
  spectrum: $('spec'), stats: $('stats'), status: $('status'),
}, tf);

function status(text) { $('status').textContent = text; }

function sizeCanvas() {
  const c = $('view3d'), r = c.getBoundingClientRect(), dpr = window.devicePixelRatio || 1;
  c.width = $('overlay').width = Math.max(1, Math.round(r.width * dpr));
  c.height = $('overlay').height = Math.max(1, Math.round(r.height * dpr));
}

function setCrop(crop) {
  state.crop = crop;
  ['x', 'y', 'z'].forEach((a, i) => { $(`crop${a}0`).value = crop[i][0]; $(`crop${a}1`).value = crop[i][1]; });
  changed();
}

function drawLod() {
  if (!state.model) return;
  const t0 = performance.now();
  const t = tf();
  if (state.model.half) volume.setTable(valueTable(t, 4096), t.vmin, t.vmax);
  else volume.setTable(codeTable(t, state.qmin, state.qmax));
  volume.draw(state.view, cam.frame(state.view), state.crop, $('mode').value, 0.5, 1e-3);
  $('lodInfo').textContent = `LOD level ${state.model.level}, ${state.model.shape.join('x')}, ` +
    `${(state.model.bytes / 1e6).toFixed(1)} MB in ${state.model.ms.toFixed(0)} ms; draw ${(performance.now() - t0).toFixed(1)} ms`;
}

// The /render parameters of what is on screen: the same camera, transfer function, crop and size.
function renderParams() {
  const c = $('view3d'), t = tf(), v = state.view;
  const p = {
    width: c.width, height: c.height, eye: cam.fmt(v.eye), center: cam.fmt(v.center), up: cam.fmt(v.up),
    mode: $('mode').value, colormap: t.colormap, stretch: t.stretch, vmin: t.vmin, vmax: t.vmax,
    method: $('method').value, crop: state.crop.map((r) => `${r[0]}:${r[1]}`).join(','),
  };
  if (v.ortho > 0) p.ortho = v.ortho; else p.fov = v.fov;
  if (p.mode === 'composite') p.opacity = t.opacity;
  return p;
}

// Interaction: show the LOD view at once, drop any HQ image and any request in flight, and ask
// for a new HQ render once the user has paused.
function changed() {
  if (cropBox) {
    if ($('showBox').checked) cropBox.draw();
    else $('overlay').getContext('2d').clearRect(0, 0, $('overlay').width, $('overlay').height);
  }
  const hq = $('hq');
  hq.style.opacity = 0;
  if (state.hqAbort) state.hqAbort.abort();
  clearTimeout(state.hqTimer);
  drawLod();
  state.hqTimer = setTimeout(requestHq, 200);
}

// The HQ image for what is on screen. With "quick HQ first", a render the server fits into a
// 100 ms budget (`budget=100`: a longer step or a coarser level) replaces the LOD view first, then
// the full render replaces it; when the budget needed no coarsening (X-Skybrick-Coarsened: 0) the
// quick image is the full one (its step alone does not tell: the budget may have taken a coarser
// level at the full step, which drew the silhouette a pixel off in the browser test now and then). state.hqShown counts full images, state.hqQuick quick ones.
async function requestHq() {
  if (!state.id) return;
  const params = renderParams();
  state.hqAbort = new AbortController();
  const signal = state.hqAbort.signal;
  const t0 = performance.now();
  const fetchShow = async (p) => {
    const url = api.renderUrl(state.id, p);
    const res = await api.authFetch(url, { signal });
    if (!res.ok) throw new Error((await res.json()).error.message);
    const blob = await res.blob();
    const hq = $('hq');
    const obj = URL.createObjectURL(blob);
    await new Promise((ok, bad) => { hq.onload = ok; hq.onerror = bad; hq.src = obj; });
    hq.style.opacity = 1;  // cross-fade (CSS transition)
    return { url, res };
  };
  const line = (what, res) => `${what} level ${res.headers.get('X-Skybrick-Level')}, step ${res.headers.get('X-Skybrick-Step')}, ` +
    `${res.headers.get('X-Skybrick-Render-Ms')} ms render, ${(performance.now() - t0).toFixed(0)} ms total, ` +
    `${res.headers.get('X-Skybrick-Bricks-Read')} bricks`;
  status('HQ render…');
  try {
    if ($('quick').checked) {
      const q = await fetchShow({ ...params, budget: 100 });
      state.hqQuick = (state.hqQuick || 0) + 1;
      if (q.res.headers.get('X-Skybrick-Coarsened') === '0') {
        state.hqKey = q.url;
        state.hqShown = (state.hqShown || 0) + 1;
        status(line('HQ', q.res));
        return;
      }
      status(line('quick HQ', q.res) + '; full render…');
    }
    const full = await fetchShow(params);
    state.hqKey = full.url;
    state.hqShown = (state.hqShown || 0) + 1;
    status(line('HQ', full.res));
  } catch (e) {
    if (e.name !== 'AbortError') status(`HQ render: ${e.message}`);
  }
}

// The cube's histogram (from the manifest) in log counts, with vmin and vmax marked; a click moves
// the nearer of the two to the clicked value.
function drawHistogram() {
  const c = $('hist'), ctx = c.getContext('2d'), h = state.hist;
  ctx.clearRect(0, 0, c.width, c.height);
  if (!h || !(h.hi > h.lo)) return;
  const n = h.counts.length, peak = Math.log1p(Math.max(...h.counts));
  ctx.fillStyle = '#6af';
  for (let k = 0; k < n; ++k) {
    const x = (k / n) * c.width, y = (Math.log1p(h.counts[k]) / peak) * c.height;
    ctx.fillRect(x, c.height - y, Math.max(1, c.width / n), y);
  }
  const at = (v) => ((v - h.lo) / (h.hi - h.lo)) * c.width;
  ctx.fillStyle = '#f80';
  ctx.fillRect(at(Number($('vmin').value)) - 1, 0, 2, c.height);
  ctx.fillRect(at(Number($('vmax').value)) - 1, 0, 2, c.height);
}

async function loadModel(box) {
  status('loading LOD model…');
  const budget = `${$('budget').value}MB`;
  state.qmin = state.desc.stats.min;
  state.qmax = state.desc.stats.max;
  try {
    const format = $('lodType').value;
    state.model = await api.lodModel(state.id, box, budget, $('method').value, state.qmin, state.qmax, undefined, format);
    if (format === 'f32') state.model.half = toHalf(state.model.values);
  } catch (e) {
    status(`LOD model: ${e.message}`);
    return;
  }
  state.model.flat = state.desc.dims.map((n) => n === 1);
  volume.setModel(state.model);
  status('');
  changed();
}

async function pick(id) {
  state.id = id;
  state.desc = await api.cube(id);
  const d = state.desc.dims;
  state.crop = d.map((n) => [0, n]);
  const [lo, hi] = state.desc.robust_range;
  $('vmin').value = lo;
  $('vmax').value = hi;
  state.hist = await api.histogram(id);
  drawHistogram();
  sizeCanvas();
  const c = $('view3d');
  state.view = cam.defaultView(state.crop, [1, 1, 1], c.width, c.height, 30, $('ortho').checked);
  ['x', 'y', 'z'].forEach((a, i) => {
    $(`crop${a}0`).max = $(`crop${a}1`).max = d[i];
    $(`crop${a}0`).value = 0;
    $(`crop${a}1`).value = d[i];
  });
  await loadModel(state.crop);
  await panel.setCube(id, state.desc);
}

async function init() {
  const list = await api.cubes();
  const sel = $('cube');
  for (const c of list.cubes) {
    const o = document.createElement('option');
    o.value = c.id;
    const mb = (c.dims[0] * c.dims[1] * c.dims[2] * 4) / 1e6;
    o.textContent = `${c.id} (${c.dims.join('x')}, ${mb.toFixed(mb < 10 ? 1 : 0)} MB)`;
    sel.appendChild(o);
  }
  sel.addEventListener('change', () => pick(sel.value));
  for (const id of ['colormap', 'stretch', 'vmin', 'vmax', 'opacity', 'mode']) $(id).addEventListener('input', changed);
  for (const id of ['vmin', 'vmax']) $(id).addEventListener('input', drawHistogram);
  $('hist').addEventListener('click', (e) => {
    const h = state.hist;
    if (!h || !(h.hi > h.lo)) return;
    const v = h.lo + (e.offsetX / $('hist').width) * (h.hi - h.lo);
    const near = Math.abs(v - Number($('vmin').value)) <= Math.abs(v - Number($('vmax').value)) ? 'vmin' : 'vmax';
    $(near).value = Number(v.toPrecision(6));
    drawHistogram();
    changed();
    panel.setChannel(panel.z);
  });
  for (const id of ['colormap', 'stretch', 'vmin', 'vmax']) $(id).addEventListener('change', () => panel.setChannel(panel.z));
  $('method').addEventListener('change', () => loadModel(state.crop));
  $('lodType').addEventListener('change', () => loadModel(state.crop));
  $('budget').addEventListener('change', () => loadModel(state.crop));
  $('ortho').addEventListener('change', () => {
    const c = $('view3d');
    state.view = cam.defaultView(state.crop, [1, 1, 1], c.width, c.height, 30, $('ortho').checked);
    changed();
  });
  for (const a of ['x', 'y', 'z']) for (const k of [0, 1]) $(`crop${a}${k}`).addEventListener('input', () => {
    const i = 'xyz'.indexOf(a);
    const lo = Number($(`crop${a}0`).value), hi = Number($(`crop${a}1`).value);
    if (lo < hi) state.crop[i] = [lo, hi];
    changed();
  });
  $('detail').addEventListener('click', () => loadModel(state.crop));
  $('whole').addEventListener('click', () => {
    state.crop = state.desc.dims.map((n) => [0, n]);
    ['x', 'y', 'z'].forEach((a, i) => { $(`crop${a}0`).value = 0; $(`crop${a}1`).value = state.desc.dims[i]; });
    loadModel(state.crop);
  });
  // Mouse: drag a crop-box handle to move that face; elsewhere drag rotates, shift-drag pans,
  // the wheel zooms.
  const c = $('view3d');
  let last = null;
  cropBox = new CropBox($('overlay'), () => ({ view: state.view, crop: state.crop, dims: state.desc && state.desc.dims,
                                                 enabled: $('showBox').checked }),
                        setCrop, (e) => { last = [e.clientX, e.clientY, e.shiftKey]; });
  window.skybrickCrop = cropBox;
  $('showBox').addEventListener('change', changed);
  window.addEventListener('mouseup', () => { last = null; });
  window.addEventListener('mousemove', (e) => {
    if (!last || !state.view) return;
    const dx = e.clientX - last[0], dy = e.clientY - last[1];
    const dpr = window.devicePixelRatio || 1;
    state.view = last[2] ? cam.pan(state.view, dx * dpr, dy * dpr, c.height) : cam.orbit(state.view, dx * 0.01, dy * 0.01);
    last = [e.clientX, e.clientY, last[2]];
    changed();
  });
  $('overlay').addEventListener('wheel', (e) => { e.preventDefault(); state.view = cam.zoom(state.view, e.deltaY < 0 ? 0.9 : 1.1); changed(); });
  window.addEventListener('resize', () => { sizeCanvas(); changed(); });
  if (list.cubes.length) await pick(list.cubes[0].id);
  else status('no cubes are served');
  document.body.dataset.ready = '1';
}

init().catch((e) => status(e.message));
