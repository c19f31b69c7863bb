// The 2-D panel: a channel map built from f32 tiles (coloured here with the same transfer
// function), a channel slider with play, the value and world coordinates under the cursor, the
// spectrum at the cursor, and the statistics of a shift-dragged box.
import * as api from './api.js';
import { color, normalize } from './transfer.js';

export class ChannelPanel {
  constructor(els, getTf) {
    this.els = els;
    this.getTf = getTf;
    this.ctx = els.canvas.getContext('2d');
    this.zoom = 1;
    this.offset = [0, 0];
    this.abort = null;
    this.hover = null;
    els.canvas.addEventListener('mousemove', (e) => this.onMove(e));
    els.canvas.addEventListener('wheel', (e) => {  // zoom about the cursor
      e.preventDefault();
      const k = e.deltaY < 0 ? 1.25 : 0.8;
      this.offset = [e.offsetX - (e.offsetX - this.offset[0]) * k, e.offsetY - (e.offsetY - this.offset[1]) * k];
      this.zoom *= k;
      this.paint();
    });
    els.canvas.addEventListener('mousedown', (e) => this.onDown(e));
    els.slider.addEventListener('input', () => this.setChannel(Number(els.slider.value)));
    els.play.addEventListener('click', () => this.togglePlay());
  }

  async setCube(id, desc) {
    this.id = id;
    this.desc = desc;
    // Velocity where a rest frequency is known: the server translates the spectral axis (wcslib).
    this.spectral = desc.wcs && desc.wcs.restfrq ? { spectral: 'vrad' } : {};
    const d = desc.dims;
    this.els.slider.max = d[2] - 1;
    this.els.slider.value = Math.floor(d[2] / 2);
    // The coarsest level whose plane still covers the canvas at one level voxel per pixel.
    const c = this.els.canvas;
    let level = 0;
    while (level + 1 < desc.levels.length && Math.max(d[0], d[1]) / 2 ** (level + 1) >= Math.min(c.width, c.height)) ++level;
    this.level = level;
    this.zoom = Math.min(c.width / d[0], c.height / d[1]);
    this.offset = [(c.width - d[0] * this.zoom) / 2, (c.height - d[1] * this.zoom) / 2];
    await this.setChannel(Number(this.els.slider.value));
  }

  async setChannel(z) {
    this.z = z;
    this.els.channel.textContent = `channel ${z}`;
    if (this.abort) this.abort.abort();
    this.abort = new AbortController();
    const signal = this.abort.signal;
    const lv = this.desc.levels[this.level].dims;
    const tu = Math.ceil(lv[0] / 256), tv = Math.ceil(lv[1] / 256);
    const img = new ImageData(lv[0], lv[1]);
    const tf = this.getTf();
    try {
      const tiles = [];
      for (let v = 0; v < tv; ++v) for (let u = 0; u < tu; ++u) tiles.push([u, v, api.tile(this.id, z, this.level, u, v, signal)]);
      for (const [u, v, p] of tiles) {
        const t = await p;
        for (let y = 0; y < t.height; ++y)
          for (let x = 0; x < t.width; ++x) {
            const val = t.values[y * t.width + x];
            const X = u * 256 + x, Y = v * 256 + y;
            const o = ((lv[1] - 1 - Y) * lv[0] + X) * 4;  // north up
            if (Number.isNaN(val)) continue;
            const rgb = color(tf, normalize(tf, val));
            img.data[o] = rgb[0] * 255; img.data[o + 1] = rgb[1] * 255; img.data[o + 2] = rgb[2] * 255; img.data[o + 3] = 255;
          }
      }
    } catch (e) {
      if (e.name !== 'AbortError') this.els.status.textContent = `channel map: ${e.message}`;
      return;
    }
    this.bitmap = await createImageBitmap(img);
    this.paint();
  }

  paint() {
    const c = this.els.canvas, ctx = this.ctx;
    ctx.clearRect(0, 0, c.width, c.height);
    if (!this.bitmap) return;
    const d = this.desc.dims;
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(this.bitmap, this.offset[0], this.offset[1], d[0] * this.zoom, d[1] * this.zoom);
    if (this.box) {
      ctx.strokeStyle = '#0f0';
      const [x0, y0, x1, y1] = this.box;
      const p0 = this.toCanvas(x0, y1), p1 = this.toCanvas(x1, y0);
      ctx.strokeRect(p0[0], p0[1], p1[0] - p0[0], p1[1] - p0[1]);
    }
  }

  // Canvas pixel -> level-0 voxel (x, y), north up.
  toVoxel(px, py) {
    const d = this.desc.dims;
    return [Math.floor((px - this.offset[0]) / this.zoom), Math.floor(d[1] - (py - this.offset[1]) / this.zoom)];
  }
  toCanvas(x, y) {
    const d = this.desc.dims;
    return [this.offset[0] + x * this.zoom, this.offset[1] + (d[1] - y) * this.zoom];
  }

  async onMove(e) {
    const [x, y] = this.toVoxel(e.offsetX, e.offsetY);
    const d = this.desc.dims;
    if (x < 0 || y < 0 || x >= d[0] || y >= d[1]) return;
    if (this.hover && this.hover[0] === x && this.hover[1] === y) return;
    this.hover = [x, y];
    if (this.readAbort) this.readAbort.abort();
    this.readAbort = new AbortController();
    try {
      const [v, sp] = await Promise.all([api.value(this.id, x, y, this.z, this.readAbort.signal, this.spectral),
                                         api.spectrum(this.id, x, y, this.readAbort.signal, this.spectral)]);
      this.showValue(v);
      this.plotSpectrum(sp);
    } catch (err) {
      if (err.name !== 'AbortError') this.els.readout.textContent = err.message;
    }
  }

  showValue(v) {
    const w = v.world;
    let text = `x ${v.x}  y ${v.y}  z ${v.z}   value ${v.value === null ? 'blank' : v.value.toPrecision(6)}${v.unit ? ' ' + v.unit : ''}`;
    if (w && w.ra_deg !== undefined) text += `\nRA ${w.ra_hms} (${w.ra_deg.toFixed(5)}°)  Dec ${w.dec_dms} (${w.dec_deg.toFixed(5)}°)`;
    if (w && w.spectral) {
      const kms = w.spectral.unit === 'm/s' ? ` = ${(w.spectral.value / 1000).toFixed(3)} km/s` : '';
      text += `\n${w.spectral.type} ${w.spectral.value.toPrecision(8)} ${w.spectral.unit}${kms}`;
    }
    if (w && w.radio_velocity_m_s !== null && w.radio_velocity_m_s !== undefined && !(w.spectral && w.spectral.type.startsWith('VRAD')))
      text += `   v_radio ${(w.radio_velocity_m_s / 1000).toFixed(3)} km/s`;
    if (!w && v.wcs_message) text += `\n(${v.wcs_message})`;
    this.els.readout.textContent = text;
    this.els.readout.dataset.value = v.value === null ? 'NaN' : String(v.value);
  }

  plotSpectrum(sp) {
    const c = this.els.spectrum, ctx = c.getContext('2d');
    ctx.clearRect(0, 0, c.width, c.height);
    const vals = sp.values.filter((v) => v !== null);
    if (!vals.length) return;
    const lo = Math.min(...vals), hi = Math.max(...vals), n = sp.values.length;
    ctx.strokeStyle = '#8cf';
    ctx.beginPath();
    sp.values.forEach((v, i) => {
      if (v === null) return;
      const X = (i / Math.max(1, n - 1)) * (c.width - 10) + 5;
      const Y = c.height - 5 - ((v - lo) / (hi - lo || 1)) * (c.height - 10);
      if (i === 0) ctx.moveTo(X, Y); else ctx.lineTo(X, Y);
    });
    ctx.stroke();
    const X = (this.z / Math.max(1, n - 1)) * (c.width - 10) + 5;
    ctx.strokeStyle = '#f80';
    ctx.beginPath(); ctx.moveTo(X, 0); ctx.lineTo(X, c.height); ctx.stroke();
    // The axis's ends in velocity (km/s) when the spectral axis is one.
    const wv = sp.world;
    if (wv && wv.unit === 'm/s' && wv.values.length && wv.values[0] !== null && wv.values[n - 1] !== null) {
      ctx.fillStyle = '#ccc';
      ctx.font = '10px sans-serif';
      ctx.fillText(`${(wv.values[0] / 1000).toFixed(1)}`, 4, c.height - 4);
      const last = `${(wv.values[n - 1] / 1000).toFixed(1)} km/s (${wv.type.slice(0, 4)})`;
      ctx.fillText(last, c.width - 4 - ctx.measureText(last).width, c.height - 4);
    }
  }

  onDown(e) {
    if (!e.shiftKey) {  // drag pans the map
      let last = [e.offsetX, e.offsetY];
      const move = (ev) => {
        this.offset = [this.offset[0] + ev.offsetX - last[0], this.offset[1] + ev.offsetY - last[1]];
        last = [ev.offsetX, ev.offsetY];
        this.paint();
      };
      const up = () => {
        this.els.canvas.removeEventListener('mousemove', move);
        window.removeEventListener('mouseup', up);
      };
      this.els.canvas.addEventListener('mousemove', move);
      window.addEventListener('mouseup', up);
      return;
    }
    const start = this.toVoxel(e.offsetX, e.offsetY);
    const move = (ev) => {
      const p = this.toVoxel(ev.offsetX, ev.offsetY);
      this.box = [Math.min(start[0], p[0]), Math.min(start[1], p[1]), Math.max(start[0], p[0]) + 1, Math.max(start[1], p[1]) + 1];
      this.paint();
    };
    const up = async () => {
      this.els.canvas.removeEventListener('mousemove', move);
      window.removeEventListener('mouseup', up);
      if (!this.box) return;
      const d = this.desc.dims;
      const b = this.box.map((v, i) => Math.max(0, Math.min(v, d[i % 2])));
      try {
        const s = await api.stats(this.id, `${b[0]}:${b[2]},${b[1]}:${b[3]},${this.z}:${this.z + 1}`);
        this.els.stats.textContent = `box ${s.box}: min ${s.min?.toPrecision(5)} max ${s.max?.toPrecision(5)} ` +
          `mean ${s.mean?.toPrecision(5)} std ${s.std?.toPrecision(5)} sum ${s.sum?.toPrecision(6)} ` +
          `finite ${s.finite} blank ${s.blank}${s.flux_jy !== null ? ` flux ${s.flux_jy.toPrecision(5)} Jy` : ''}`;
      } catch (err) { this.els.stats.textContent = err.message; }
    };
    this.els.canvas.addEventListener('mousemove', move);
    window.addEventListener('mouseup', up);
  }

  togglePlay() {
    if (this.timer) { clearInterval(this.timer); this.timer = null; this.els.play.textContent = '▶'; return; }
    this.els.play.textContent = '❚❚';
    this.timer = setInterval(() => {
      const z = (this.z + 1) % (this.desc.dims[2]);
      this.els.slider.value = z;
      this.setChannel(z);
    }, 150);
  }
}
