// The browser test of `ivray view`: starts the viewer on examples/lecture.iv, drives the page in
// Debian's headless chromium (playwright-core, no browser download of its own) and checks what
// a person would see:
//   - the first image arrives, and while the camera rests its sample count rises to 4;
//   - a left drag shows small moving frames, then a different image and a new camera readout;
//   - "copy camera" gives flags with which `ivray render` draws the page's image byte for
//     byte, and a PerspectiveCamera node that draws the same view;
//   - the wheel zooms in, a shift drag pans, the shading menu changes the image;
//   - the page logs no error.
// Screenshots go to target/view-test/; UPDATE_SCREENSHOT=1 also writes the committed
// crates/ivray-cli/src/view/screenshot.png.
//
// Environment: IVRAY_BIN (default $CARGO_TARGET_DIR/debug/ivray, target/debug/ivray), CHROMIUM (default /usr/bin/chromium).
import { spawn, spawnSync } from 'node:child_process';
import { mkdtempSync, mkdirSync, readFileSync, writeFileSync, rmSync, existsSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname, resolve } from 'node:path';
import { fileURLToPath } from 'node:url';
import assert from 'node:assert/strict';
import { chromium } from 'playwright-core';

const here = dirname(fileURLToPath(import.meta.url));
const root = resolve(here, '../../../../..');
// Where cargo put its build: CARGO_TARGET_DIR (relative to the workspace root) when set.
const targetDir = resolve(root, process.env.CARGO_TARGET_DIR || 'target');
const bin = process.env.IVRAY_BIN || join(targetDir, 'debug/ivray');
const browserPath = process.env.CHROMIUM || '/usr/bin/chromium';
const outDir = join(root, 'target/view-test');
const scene = 'examples/lecture.iv';
const started = Date.now();

let viewer;

// The whole test stops itself: a hung page or server fails it instead of hanging CI.
// (`viewer` is set below; the server must not outlive the test.)
const deadline = setTimeout(() => {
  console.error('view browser test: FAILED: still running after 120 s');
  if (viewer) viewer.child.kill();
  process.exit(1);
}, 120_000);

if (!existsSync(bin)) {
  console.error(`view browser test: FAILED: no ivray binary at ${bin} (build it with cargo build -p ivray-cli, or set IVRAY_BIN)`);
  process.exit(1);
}
mkdirSync(outDir, { recursive: true });
const scratch = mkdtempSync(join(tmpdir(), 'ivray-view-test-'));

function startViewer() {
  const child = spawn(bin, ['view', scene, '--port', '0'], { cwd: root, stdio: ['ignore', 'pipe', 'inherit'] });
  return new Promise((resolveUrl, reject) => {
    let out = '';
    child.stdout.on('data', (d) => {
      out += d;
      const m = out.match(/http:\/\/[^\s]+/);
      if (m) resolveUrl({ child, url: m[0] });
    });
    child.on('exit', (code) => reject(new Error(`ivray view exited (${code}) before serving: ${out}`)));
  });
}

// Runs `ivray render` with the words of a copied command line (`ivray` dropped, -o replaced).
function renderWith(words, output) {
  const args = words.slice(1);
  const o = args.indexOf('-o');
  assert.ok(o >= 0, `no -o in ${words.join(' ')}`);
  args[o + 1] = output;
  const r = spawnSync(bin, args, { cwd: root, encoding: 'utf8' });
  assert.equal(r.status, 0, `ivray ${args.join(' ')}: ${r.stderr}`);
  return readFileSync(output);
}

const status = async (page) => page.$eval('#status', (s) => ({ ...s.dataset, text: s.textContent }));
const readout = async (page) => page.$eval('#camera', (c) => c.textContent);

async function waitDone(page, previousGen) {
  await page.waitForFunction(
    (g) => {
      const s = document.getElementById('status').dataset;
      return s.state === 'done' && Number(s.gen) > g;
    },
    previousGen,
    { timeout: 60_000 },
  );
  return status(page);
}

// The image on screen as base64 PNG bytes, straight from the blob the server sent.
async function shownPng(page) {
  return page.evaluate(async () => {
    const r = await fetch(document.getElementById('view').src);
    const bytes = new Uint8Array(await r.arrayBuffer());
    let s = '';
    for (const b of bytes) s += String.fromCharCode(b);
    return btoa(s);
  });
}

// The share of pixels (0..1) whose colour differs by more than `tol` in some channel between
// two PNGs of the same size, decoded by the browser.
async function pixelDifference(page, aBase64, bBase64, tol = 8) {
  return page.evaluate(async ([a, b, t]) => {
    const load = (s) => new Promise((ok, fail) => {
      const im = new Image();
      im.onload = () => ok(im);
      im.onerror = () => fail(new Error('cannot decode a PNG'));
      im.src = 'data:image/png;base64,' + s;
    });
    const [ia, ib] = await Promise.all([load(a), load(b)]);
    if (ia.naturalWidth !== ib.naturalWidth || ia.naturalHeight !== ib.naturalHeight) return 1;
    const px = (im) => {
      const c = document.createElement('canvas');
      c.width = im.naturalWidth;
      c.height = im.naturalHeight;
      const g = c.getContext('2d');
      g.drawImage(im, 0, 0);
      return g.getImageData(0, 0, c.width, c.height).data;
    };
    const [da, db] = [px(ia), px(ib)];
    let differ = 0;
    for (let i = 0; i < da.length; i += 4) {
      if (Math.abs(da[i] - db[i]) > t || Math.abs(da[i + 1] - db[i + 1]) > t || Math.abs(da[i + 2] - db[i + 2]) > t) differ += 1;
    }
    return differ / (da.length / 4);
  }, [aBase64, bBase64, tol]);
}

async function drag(page, from, by, { shift = false, steps = 12 } = {}) {
  await page.mouse.move(from.x, from.y);
  if (shift) await page.keyboard.down('Shift');
  await page.mouse.down();
  for (let i = 1; i <= steps; i++) {
    await page.mouse.move(from.x + (by.x * i) / steps, from.y + (by.y * i) / steps);
    await page.waitForTimeout(40);
  }
  return async () => {
    await page.mouse.up();
    if (shift) await page.keyboard.up('Shift');
  };
}

let context;
let checks = 0;
const check = (cond, msg) => {
  assert.ok(cond, msg);
  checks += 1;
  if (process.env.VERBOSE) console.log(`  ${((Date.now() - started) / 1000).toFixed(1)} s: ${msg}`);
};
try {
  viewer = await startViewer();
  context = await chromium.launchPersistentContext(join(scratch, 'profile'), {
    executablePath: browserPath,
    headless: true,
    viewport: { width: 480, height: 360 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const page = context.pages()[0] || (await context.newPage());
  const problems = [];
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });

  await page.goto(viewer.url + '?samples=4');
  // The first image: one sample, full size, the file's own camera.
  await page.waitForFunction(() => Number(document.getElementById('status').dataset.spp) >= 1, null, { timeout: 60_000 });
  const first = await page.evaluate(() => window.ivrayFrames[0]);
  check(first.spp === 1 && !first.preview, `the first image has 1 spp (${JSON.stringify(first)})`);
  const areaBox = await page.$eval('#view-area', (a) => ({ w: a.clientWidth, h: a.clientHeight }));
  check(first.w === areaBox.w && first.h === areaBox.h,
    `the first image is ${first.w}×${first.h}, the view ${areaBox.w}×${areaBox.h}`);
  // Resting: the samples rise to the 4 the address asked for.
  const rested = await waitDone(page, first.gen - 1);
  check(Number(rested.spp) === 4, `after resting the image has 4 spp (${rested.text})`);
  check(rested.text.includes('4 spp'), `the status shows the samples: ${rested.text}`);
  const before = await shownPng(page);
  const cameraBefore = await readout(page);
  await page.screenshot({ path: join(outDir, 'before.png') });

  // The first image is the camera `ivray render` uses for the file, byte for byte.
  const fileRender = renderWith(['ivray', 'render', scene, '--size', `${rested.width}x${rested.height}`, '--spp', '4', '-o', 'x'], join(scratch, 'file.png'));
  check(fileRender.toString('base64') === before, 'the resting first image is `ivray render`\'s');

  // Orbit: a left drag to the right and a little down.
  const box = await page.$eval('#view-area', (a) => { const r = a.getBoundingClientRect(); return { x: r.x, y: r.y, w: r.width, h: r.height }; });
  const centre = { x: box.x + box.w / 2, y: box.y + box.h / 2 };
  const release = await drag(page, centre, { x: 160, y: 50 });
  // While the mouse is down the page shows small frames of one sample.
  await page.waitForFunction((w) => Number(document.getElementById('status').dataset.width) < w, areaBox.w, { timeout: 30_000 });
  const moving = await status(page);
  check(Number(moving.spp) === 1 && moving.text.includes('(moving)'), `a moving frame: ${moving.text}`);
  await page.screenshot({ path: join(outDir, 'moving.png') });
  await release();
  const afterOrbit = await waitDone(page, Number(moving.gen) - 1);
  check(Number(afterOrbit.width) === areaBox.w && Number(afterOrbit.spp) === 4, `after the drag: ${afterOrbit.text}`);
  const ladder = await page.evaluate((g) => window.ivrayFrames.filter((f) => f.gen === g && !f.preview).map((f) => f.spp), Number(afterOrbit.gen));
  check(JSON.stringify(ladder) === '[1,4]', `the resting camera refined 1 then 4 spp (${ladder})`);
  const after = await shownPng(page);
  const cameraAfter = await readout(page);
  check(cameraAfter !== cameraBefore, `the camera readout changed: ${cameraAfter}`);
  const eyeOf = (text) => text.match(/eye (\S+)/)[1].split(',').map(Number);
  const lookOf = (text) => text.match(/look-at (\S+)/)[1].split(',').map(Number);
  // Dragging right turns the scene right: the eye swings to the left (−x) of the file's
  // camera, and dragging down raises it.
  const [e0, e1] = [eyeOf(cameraBefore), eyeOf(cameraAfter)];
  check(e1[0] < e0[0] - 1 && e1[1] > e0[1], `the eye moved left and up: ${e0} → ${e1}`);
  const changedShare = await pixelDifference(page, before, after);
  check(changedShare > 0.03, `the image changed after the drag (${(changedShare * 100).toFixed(1)}% of pixels)`);

  // Copy camera: the flags reproduce the image exactly; the node gives the same view.
  await page.click('#copy');
  const flags = await page.$eval('#camera-flags', (p) => p.textContent);
  const node = await page.$eval('#camera-node', (p) => p.textContent);
  check(/--eye \S+ --look-at \S+ --up \S+ --fov \S+/.test(flags), `flags: ${flags}`);
  check(node.startsWith('PerspectiveCamera {') && node.includes('orientation'), `node: ${node}`);
  const byFlags = renderWith(flags.split(/\s+/), join(scratch, 'flags.png'));
  check(byFlags.toString('base64') === after, `\`${flags}\` renders the page's image byte for byte`);
  const withNode = join(scratch, 'with-camera.iv');
  writeFileSync(withNode, `#Inventor V2.1 ascii\nSeparator {\n${node}\nFile { name "${join(root, scene)}" }\n}\n`);
  const words = flags.split(/\s+/);
  const cut = words.indexOf('--eye');
  const nodeWords = [...words.slice(0, cut), '-o', 'x', '--allow-outside-includes'];
  nodeWords[2] = withNode;
  const byNode = renderWith(nodeWords, join(scratch, 'node.png'));
  const nodeShare = await pixelDifference(page, byNode.toString('base64'), after, 16);
  check(nodeShare < 0.01, `the PerspectiveCamera node renders the same view (${(nodeShare * 100).toFixed(2)}% of pixels differ)`);
  await page.screenshot({ path: join(outDir, 'copy-camera.png') });
  await page.click('#close-panel');

  // The wheel zooms in: the eye comes closer to the look-at point.
  const dist = (t) => Math.hypot(...eyeOf(t).map((x, i) => x - lookOf(t)[i]));
  await page.mouse.move(centre.x, centre.y);
  await page.mouse.wheel(0, -300);
  const afterZoom = await waitDone(page, Number(afterOrbit.gen));
  const cameraZoom = await readout(page);
  check(dist(cameraZoom) < dist(cameraAfter) * 0.8, `the wheel zoomed in: ${cameraAfter} → ${cameraZoom}`);

  // A shift drag pans: the look-at point moves, the distance stays.
  const releasePan = await drag(page, centre, { x: -80, y: 0 }, { shift: true, steps: 6 });
  await releasePan();
  const afterPan = await waitDone(page, Number(afterZoom.gen));
  const cameraPan = await readout(page);
  const [l0, l1] = [lookOf(cameraZoom), lookOf(cameraPan)];
  check(Math.hypot(l1[0] - l0[0], l1[1] - l0[1], l1[2] - l0[2]) > 0.1, `the shift drag panned: ${l0} → ${l1}`);
  check(Math.abs(dist(cameraPan) - dist(cameraZoom)) < 1e-3 * dist(cameraZoom), 'panning keeps the distance');

  // The shading menu: normal shading draws a different image, and says so.
  const beforeShading = await shownPng(page);
  await page.selectOption('#shading', 'normal');
  const normal = await waitDone(page, Number(afterPan.gen));
  check(normal.text.startsWith('normal · 4 spp'), `the status names the shading: ${normal.text}`);
  const shadingShare = await pixelDifference(page, beforeShading, await shownPng(page));
  check(shadingShare > 0.05, `normal shading changed the image (${(shadingShare * 100).toFixed(1)}%)`);

  // "save PNG" offers the image on screen.
  const saveHref = await page.$eval('#save', (a) => a.href);
  const shownSrc = await page.$eval('#view', (i) => i.src);
  check(saveHref === shownSrc, 'save PNG links the image shown');

  if (process.env.UPDATE_SCREENSHOT === '1') {
    // The committed picture: a bigger window, phong, the camera panel open.
    await page.setViewportSize({ width: 800, height: 600 });
    await page.selectOption('#shading', 'phong');
    await page.selectOption('#samples', '16');
    await page.click('#reset');
    const big = await page.$eval('#view-area', (a) => { const r = a.getBoundingClientRect(); return { x: r.x + r.width / 2, y: r.y + r.height / 2 }; });
    const last = await status(page);
    const up = await drag(page, big, { x: 70, y: 40 }, { steps: 4 });
    await up();
    await waitDone(page, Number(last.gen));
    await page.click('#copy');
    await page.screenshot({ path: join(here, '..', 'screenshot.png') });
  }

  check(problems.length === 0, `the page logged no errors: ${problems.join('; ')}`);
  console.log(`view browser test: ok, ${checks} checks in ${((Date.now() - started) / 1000).toFixed(1)} s (screenshots in ${outDir})`);
} catch (e) {
  console.error(`view browser test: FAILED: ${e.stack || e}`);
  process.exitCode = 1;
} finally {
  if (context) await context.close().catch(() => {});
  if (viewer) viewer.child.kill();
  rmSync(scratch, { recursive: true, force: true });
  clearTimeout(deadline);
}
