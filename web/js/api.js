// The skybrick HTTP API (docs/http-api.md), as small async functions. Every error becomes an
// Error whose message is the server's JSON message.

async function check(res) {
  if (res.ok) return res;
  let msg = `${res.status} ${res.statusText}`;
  try {
    const j = await res.json();
    if (j.error && j.error.message) msg = j.error.message;
  } catch (e) { /* not JSON */ }
  throw new Error(msg);
}

// A server started with --token-file needs "Authorization: Bearer <token>": open the viewer as
// http://host:port/#token=... and the token is kept for this tab (never sent in a URL).
const hashToken = new URLSearchParams(location.hash.slice(1)).get('token');
if (hashToken) {
  sessionStorage.setItem('skybrick-token', hashToken);
  history.replaceState(null, '', location.pathname + location.search);
}
const TOKEN = sessionStorage.getItem('skybrick-token');
export function authFetch(url, opts = {}) {
  if (!TOKEN) return fetch(url, opts);
  return fetch(url, { ...opts, headers: { ...(opts.headers || {}), Authorization: `Bearer ${TOKEN}` } });
}

export const base = (id) => `/api/v1/cubes/${encodeURIComponent(id)}`;
export const query = (params) =>
  Object.entries(params).filter(([, v]) => v !== undefined && v !== null && v !== '')
    .map(([k, v]) => `${encodeURIComponent(k)}=${encodeURIComponent(v)}`).join('&');

export async function cubes() { return (await check(await authFetch('/api/v1/cubes'))).json(); }
export async function cube(id) { return (await check(await authFetch(base(id)))).json(); }

// A LOD model of `box` (level-0 [[x0,x1],[y0,y1],[z0,z1]]) at the finest level within `budget`
// bytes: u8 codes quantised over [qmin, qmax] (format 'u8'), or float32 values ('f32').
export async function lodModel(id, box, budget, method, qmin, qmax, signal, format = 'u8') {
  const b = box.map((r) => `${r[0]}:${r[1]}`).join(',');
  const q = format === 'u8' ? { box: b, budget, method, format, vmin: qmin, vmax: qmax } : { box: b, budget, method, format };
  const url = `${base(id)}/roi?${query(q)}`;
  const t0 = performance.now();
  const res = await check(await authFetch(url, { signal }));
  const shape = res.headers.get('X-Skybrick-Shape').split(',').map(Number);
  const covered = res.headers.get('X-Skybrick-Box').split(',').map((r) => r.split(':').map(Number));
  const level = Number(res.headers.get('X-Skybrick-Level'));
  const buf = await res.arrayBuffer();
  const out = { shape, box0: covered, level, bytes: buf.byteLength, ms: performance.now() - t0 };
  if (format === 'u8') out.codes = new Uint8Array(buf);
  else out.values = new Float32Array(buf);
  return out;
}

export function renderUrl(id, params) { return `${base(id)}/render?${query(params)}`; }

// `extra`: e.g. { spectral: 'vrad' } for the spectral axis as radio velocity (docs/http-api.md).
export async function value(id, x, y, z, signal, extra = {}) {
  return (await check(await authFetch(`${base(id)}/value?${query({ x, y, z, ...extra })}`, { signal }))).json();
}
export async function spectrum(id, x, y, signal, extra = {}) {
  return (await check(await authFetch(`${base(id)}/spectrum?${query({ x, y, ...extra })}`, { signal }))).json();
}
export async function stats(id, box, signal) {
  return (await check(await authFetch(`${base(id)}/stats?${query({ box })}`, { signal }))).json();
}
export async function histogram(id) { return (await check(await authFetch(`${base(id)}/histogram`))).json(); }

// A float32 tile of the z plane `z` at `level`: {width, height, values}.
export async function tile(id, z, level, tu, tv, signal) {
  const res = await check(await authFetch(`${base(id)}/tiles/z/${z}/${level}/${tu}/${tv}?format=f32`, { signal }));
  const [width, height] = res.headers.get('X-Skybrick-Shape').split(',').map(Number);
  return { width, height, values: new Float32Array(await res.arrayBuffer()) };
}
