// The viewer in a real browser (Debian's chromium, headless, WebGL2 through SwiftShader), driven by
// playwright-core:  node viewer.test.mjs SKYBRICK_BINARY SAMPLE.fits [OUT_DIR]
// Ingests the sample, serves it on an ephemeral port, opens the page and checks: the LOD model is
// drawn (the canvas is not blank); a drag re-renders the LOD view at once and requests an HQ render
// for the new camera, which is shown; the HQ image and the LOD view of the same scene have the same
// silhouette centroid within one pixel, perspective and orthographic; the cursor readout equals
// /value. Screenshots land in OUT_DIR. Exit 0 on success, 1 with a message on the first failure.
import { spawn, execFileSync } from 'node:child_process';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

const [bin, sample, outDir = join(tmpdir(), 'skybrick-browser-out')] = process.argv.slice(2);
if (!bin || !sample) {
  console.error('usage: node viewer.test.mjs SKYBRICK_BINARY SAMPLE.fits [OUT_DIR]');
  process.exit(2);
}
mkdirSync(outDir, { recursive: true });
const work = mkdtempSync(join(tmpdir(), 'skybrick-browser-'));
let server, browser;
const fail = (msg) => { throw new Error(msg); };
const check = (ok, msg) => { if (!ok) fail(msg); console.log(`ok: ${msg}`); };

async function startServer() {
  mkdirSync(join(work, 'stores'));
  execFileSync(bin, ['ingest', sample, join(work, 'stores', 'cube.skyb')], { stdio: ['ignore', 'ignore', 'inherit'] });
  // A second, tiny cube listed first, so that the test has to pick "cube" in the picker.
  execFileSync(bin, ['ingest', sample.replace(/[^/]+$/, 'NGC6503_fv_datacube.fit'), join(work, 'stores', 'aaa.skyb')],
               { stdio: ['ignore', 'ignore', 'inherit'] });
  server = spawn(bin, ['serve', join(work, 'stores'), '--port', '0'], { stdio: ['ignore', 'ignore', 'pipe'] });
  return new Promise((resolve, reject) => {
    let err = '';
    server.stderr.on('data', (d) => {
      err += d;
      const m = err.match(/http:\/\/([0-9.]+):(\d+)\//);
      if (m) resolve(`http://${m[1]}:${m[2]}`);
    });
    server.on('exit', (code) => reject(new Error(`server exited ${code}: ${err}`)));
    setTimeout(() => reject(new Error(`server did not start: ${err}`)), 15000);
  });
}

// Centroid and count of the pixels whose alpha exceeds 0.1 in the WebGL canvas or in the HQ image.
const silhouette = (which) => {
  const src = document.getElementById(which === 'lod' ? 'view3d' : 'hq');
  const w = which === 'lod' ? src.width : src.naturalWidth, h = which === 'lod' ? src.height : src.naturalHeight;
  const c = document.createElement('canvas');
  c.width = w;
  c.height = h;
  const ctx = c.getContext('2d');
  ctx.drawImage(src, 0, 0, w, h);
  const d = ctx.getImageData(0, 0, w, h).data;
  let n = 0, sx = 0, sy = 0;
  for (let y = 0; y < h; ++y)
    for (let x = 0; x < w; ++x)
      if (d[(y * w + x) * 4 + 3] > 25) { ++n; sx += x; sy += y; }
  return { n, cx: n ? sx / n : NaN, cy: n ? sy / n : NaN, w, h };
};

// Waits until an HQ image newer than the one counted `after` is shown; returns its request URL
// and count.
async function waitHq(page, after) {
  await page.waitForFunction((after) => {
    const hq = document.getElementById('hq');
    return hq.complete && getComputedStyle(hq).opacity === '1' && (window.skybrick.hqShown || 0) > after;
  }, after.count || 0, { timeout: 60000 });
  await page.waitForTimeout(250);  // the cross-fade
  return page.evaluate(() => ({ url: window.skybrick.hqKey, count: window.skybrick.hqShown }));
}

try {
  const url = await startServer();
  browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
  });
  // bypassCSP: playwright's waitForFunction evaluates strings, which the viewer's CSP forbids.
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 }, deviceScaleFactor: 1, bypassCSP: true });
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  const renders = [];
  page.on('request', (r) => { if (r.url().includes('/render?')) renders.push(r.url()); });
  await page.goto(url + '/');
  await page.waitForSelector('body[data-ready="1"]', { timeout: 60000 });
  check(errors.length === 0, `the page loads without errors ${errors.join('; ')}`);
  const options = await page.locator('#cube option').allTextContents();
  check(options.length === 2 && options[1].startsWith('cube (105x105x53'), `the picker lists both cubes with dims and size (${options.join(' | ')})`);
  await waitHq(page, {});
  const shownBefore = await page.evaluate(() => window.skybrick.hqShown);
  await page.selectOption('#cube', 'cube');
  await page.waitForFunction(() => window.skybrick.id === 'cube' && window.skybrick.model && window.skybrick.model.shape[0] === 105,
                             null, { timeout: 30000 });
  const hq1 = await waitHq(page, { count: shownBefore });
  const lod = await page.evaluate(silhouette, 'lod');
  check(lod.n > 1000, `the LOD view is drawn (${lod.n} covered pixels of ${lod.w}x${lod.h})`);
  await page.screenshot({ path: join(outDir, 'viewer-initial.png') });
  let hq = await page.evaluate(silhouette, 'hq');
  check(hq.w === lod.w && hq.h === lod.h, `the HQ image has the canvas size (${hq.w}x${hq.h})`);
  check(Math.abs(hq.cx - lod.cx) <= 1 && Math.abs(hq.cy - lod.cy) <= 1,
        `perspective: HQ and LOD silhouettes agree within 1 px (centroid ${hq.cx.toFixed(2)},${hq.cy.toFixed(2)} vs ${lod.cx.toFixed(2)},${lod.cy.toFixed(2)})`);

  // Drag (crop box handles off): the LOD view follows at once, then an HQ render for the new
  // camera replaces it.
  await page.uncheck('#showBox');
  const box = await page.locator('#view3d').boundingBox();
  const before = renders.length;
  await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
  await page.mouse.down();
  for (let k = 1; k <= 5; ++k) await page.mouse.move(box.x + box.width / 2 + 12 * k, box.y + box.height / 2 + 4 * k);
  await page.mouse.up();
  check(await page.evaluate(() => getComputedStyle(document.getElementById('hq')).opacity !== '1'),
        'interaction returns to the LOD view at once');
  const hq2 = await waitHq(page, hq1);
  check(renders.length > before && hq2.url !== hq1.url && hq2.url.includes('eye='), 'after the drag an HQ render for the new camera is requested and shown');
  check(renders.slice(before).some((u) => u.includes('budget=100')), 'the first HQ request after a pause is the quick one (budget=100)');
  await page.screenshot({ path: join(outDir, 'viewer-after-drag.png') });
  const lod2 = await page.evaluate(silhouette, 'lod');
  hq = await page.evaluate(silhouette, 'hq');
  check(Math.abs(hq.cx - lod2.cx) <= 1 && Math.abs(hq.cy - lod2.cy) <= 1,
        `rotated: HQ and LOD silhouettes agree within 1 px (${hq.cx.toFixed(2)},${hq.cy.toFixed(2)} vs ${lod2.cx.toFixed(2)},${lod2.cy.toFixed(2)})`);

  // Orthographic.
  await page.check('#ortho');
  const hq3 = await waitHq(page, hq2);
  const lod3 = await page.evaluate(silhouette, 'lod');
  hq = await page.evaluate(silhouette, 'hq');
  check(hq3.url.includes('ortho='), 'the orthographic view asks for an orthographic render');
  check(Math.abs(hq.cx - lod3.cx) <= 1 && Math.abs(hq.cy - lod3.cy) <= 1,
        `orthographic: HQ and LOD silhouettes agree within 1 px (${hq.cx.toFixed(2)},${hq.cy.toFixed(2)} vs ${lod3.cx.toFixed(2)},${lod3.cy.toFixed(2)})`);
  await page.screenshot({ path: join(outDir, 'viewer-ortho.png') });

  // A float LOD model: the same alignment.
  await page.selectOption('#lodType', 'f32');
  await page.waitForFunction(() => window.skybrick.model && window.skybrick.model.half, null, { timeout: 30000 });
  const hq4 = await waitHq(page, hq3);
  const lod4 = await page.evaluate(silhouette, 'lod');
  hq = await page.evaluate(silhouette, 'hq');
  check(lod4.n > 1000 && Math.abs(hq.cx - lod4.cx) <= 1 && Math.abs(hq.cy - lod4.cy) <= 1,
        `float LOD: HQ and LOD silhouettes agree within 1 px (${hq.cx.toFixed(2)},${hq.cy.toFixed(2)} vs ${lod4.cx.toFixed(2)},${lod4.cy.toFixed(2)})`);

  // Drag the crop box's +x face handle inward: the crop follows and the HQ render is cropped.
  await page.check('#showBox');
  const handle = await page.evaluate(() => window.skybrickCrop.handleScreen(0, 1));
  const x1Before = await page.evaluate(() => window.skybrick.crop[0][1]);
  await page.mouse.move(box.x + handle[0], box.y + handle[1]);
  await page.mouse.down();
  for (let k = 1; k <= 8; ++k) await page.mouse.move(box.x + handle[0] - 10 * k, box.y + handle[1]);
  await page.mouse.up();
  const x1After = await page.evaluate(() => window.skybrick.crop[0][1]);
  check(x1After < x1Before, `dragging the +x handle moves the crop's x end (${x1Before} -> ${x1After})`);
  const hq5 = await waitHq(page, hq4);
  check(decodeURIComponent(hq5.url).includes(`crop=0:${x1After},`), 'the HQ render asked for the new crop');
  await page.screenshot({ path: join(outDir, 'viewer-cropped.png') });

  // The cursor readout against /value.
  const map = await page.locator('#map').boundingBox();
  await page.mouse.move(map.x + map.width * 0.4, map.y + map.height * 0.6);
  await page.waitForFunction(() => document.getElementById('readout').dataset.value !== undefined, null, { timeout: 20000 });
  const shown = await page.evaluate(() => ({
    text: document.getElementById('readout').textContent, value: document.getElementById('readout').dataset.value,
  }));
  const m = shown.text.match(/x (\d+)\s+y (\d+)\s+z (\d+)/);
  check(m !== null, `the readout names the voxel (${shown.text.split('\n')[0]})`);
  const direct = await (await fetch(`${url}/api/v1/cubes/cube/value?x=${m[1]}&y=${m[2]}&z=${m[3]}`)).json();
  check(String(direct.value) === shown.value, `the readout value ${shown.value} equals /value's ${direct.value}`);
  check(shown.text.includes('RA ') && shown.text.includes('Dec '), 'the readout gives RA and Dec');
  await page.screenshot({ path: join(outDir, 'viewer-readout.png') });
  console.log(`all checks passed; screenshots in ${outDir}`);
} catch (e) {
  console.error(`FAIL: ${e.message}`);
  process.exitCode = 1;
} finally {
  if (browser) await browser.close();
  if (server) server.kill('SIGTERM');
  rmSync(work, { recursive: true, force: true });
}
