// Loads a report.html in headless Chromium and checks it (docs/report.md):
//   - no console error, no uncaught exception, no request that leaves the machine (only file:, data:, blob:);
//   - the 3-D canvas is not blank: a PNG screenshot of it has enough pixels that differ from the background;
//   - the layer toggles work: all off -> the canvas is blank, each layer alone -> pixels, back to the defaults
//     -> the first screenshot's pixel count again.
// No dependencies: the DevTools protocol over --remote-debugging-pipe (fd 3 / fd 4, NUL-separated JSON), PNG
// decoded with node's zlib. Exit 0 pass, 1 fail, 77 skip (ctest SKIP_RETURN_CODE).
//
//   node tests/report_browser.mjs --html OUT/report.html [--shots DIR] [--name PREFIX] [--no-toggles]
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import zlib from 'node:zlib';

const args = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = args.indexOf(name);
  return i >= 0 && i + 1 < args.length ? args[i + 1] : dflt;
};
const htmlPath = opt('--html');
const shots = opt('--shots', '');
const prefix = opt('--name', 'report');
const checkToggles = !args.includes('--no-toggles');
if (!htmlPath || !fs.existsSync(htmlPath)) {
  console.error(`FAIL: report ${htmlPath} not found`);
  process.exit(1);
}

function findChromium() {
  const names = process.env.CHROMIUM ? [process.env.CHROMIUM] : ['chromium', 'chromium-browser', 'google-chrome'];
  for (const n of names) {
    const r = spawnSync('sh', ['-c', `command -v "${n}"`], { encoding: 'utf8' });
    if (r.status === 0 && r.stdout.trim()) return r.stdout.trim();
  }
  return null;
}
const chromium = findChromium();
if (!chromium) {
  console.log('SKIP: no chromium on PATH (Debian package chromium; scripts/setup.sh installs it)');
  process.exit(77);
}

const failures = [];
const fail = (m) => { failures.push(m); console.error(`FAIL: ${m}`); };

// Static check: no attribute or stylesheet reference to the network in the page's own markup.
const html = fs.readFileSync(htmlPath, 'utf8');
for (const re of [/\b(?:src|href|action|poster)\s*=\s*["']?\s*(?:https?:)?\/\//gi, /url\(\s*["']?\s*(?:https?:)?\/\//gi, /@import/gi]) {
  const m = html.match(re);
  if (m) fail(`the page references the network: ${m.slice(0, 3).join(', ')}`);
}

// ---- DevTools protocol over a pipe ----
const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'rgbdslam-chromium-'));
const proc = spawn(chromium, [
  '--headless=new', '--no-sandbox', '--remote-debugging-pipe', `--user-data-dir=${profile}`,
  '--no-first-run', '--no-default-browser-check', '--disable-extensions', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--mute-audio',
  // Software WebGL: the test machine has no GPU.
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
  '--allow-file-access-from-files', 'about:blank',
], { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'] });
let stderr = '';
proc.stderr.on('data', (d) => { stderr += d; });
const toChrome = proc.stdio[3], fromChrome = proc.stdio[4];
let nextId = 1;
const pending = new Map();
const listeners = [];
let buffer = Buffer.alloc(0);
fromChrome.on('data', (chunk) => {
  buffer = Buffer.concat([buffer, chunk]);
  let end;
  while ((end = buffer.indexOf(0)) >= 0) {
    const msg = JSON.parse(buffer.subarray(0, end).toString('utf8'));
    buffer = buffer.subarray(end + 1);
    if (msg.id && pending.has(msg.id)) {
      const { resolve, reject, method } = pending.get(msg.id);
      pending.delete(msg.id);
      if (msg.error) reject(new Error(`${method}: ${msg.error.message}`));
      else resolve(msg.result);
    } else if (msg.method) {
      for (const l of listeners) l(msg);
    }
  }
});
function send(method, params = {}, sessionId) {
  const id = nextId++;
  const msg = { id, method, params };
  if (sessionId) msg.sessionId = sessionId;
  toChrome.write(JSON.stringify(msg) + '\0');
  return new Promise((resolve, reject) => pending.set(id, { resolve, reject, method }));
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const timer = setTimeout(() => { fail('timed out after 120 s'); finish(); }, 120000);

// ---- PNG: decode and count pixels that are not the viewer's background (#20262e) ----
function decodePng(buf) {
  if (buf.readUInt32BE(0) !== 0x89504e47) throw new Error('not a PNG');
  let off = 8, width = 0, height = 0, colourType = 0, bitDepth = 0;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off), type = buf.toString('ascii', off + 4, off + 8);
    const body = buf.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') {
      width = body.readUInt32BE(0); height = body.readUInt32BE(4); bitDepth = body[8]; colourType = body[9];
      if (body[12] !== 0) throw new Error('interlaced PNG');
    } else if (type === 'IDAT') idat.push(body);
    off += 12 + len;
  }
  if (bitDepth !== 8 || (colourType !== 2 && colourType !== 6)) throw new Error(`PNG type ${colourType}/${bitDepth}`);
  const bpp = colourType === 6 ? 4 : 3, stride = width * bpp;
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const out = Buffer.alloc(stride * height);
  for (let y = 0; y < height; ++y) {
    const f = raw[y * (stride + 1)], src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; ++x) {
      const a = x >= bpp ? out[y * stride + x - bpp] : 0, b = y ? out[(y - 1) * stride + x] : 0;
      const c = x >= bpp && y ? out[(y - 1) * stride + x - bpp] : 0;
      let v = src[x];
      if (f === 1) v += a;
      else if (f === 2) v += b;
      else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) { const p = a + b - c, pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c); v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c; }
      out[y * stride + x] = v & 255;
    }
  }
  return { width, height, bpp, pixels: out };
}
function foreground(png) {
  let n = 0;
  for (let i = 0; i < png.width * png.height; ++i) {
    const r = png.pixels[i * png.bpp], g = png.pixels[i * png.bpp + 1], b = png.pixels[i * png.bpp + 2];
    if (Math.abs(r - 0x20) + Math.abs(g - 0x26) + Math.abs(b - 0x2e) > 30) ++n;
  }
  return n;
}

let finished = false;
function finish() {
  if (finished) return;
  finished = true;
  clearTimeout(timer);
  try { proc.kill('SIGKILL'); } catch (e) { /* gone */ }
  // Chromium's helper processes may still be writing the profile after the main process was killed (ENOTEMPTY
  // once in CI): retry, and never let the clean-up decide the test.
  try {
    fs.rmSync(profile, { recursive: true, force: true, maxRetries: 10, retryDelay: 200 });
  } catch (e) {
    console.error(`note: the Chromium profile ${profile} was not removed (${e.code})`);
  }
  if (failures.length) {
    if (stderr) console.error(`chromium stderr (tail):\n${stderr.slice(-3000)}`);
    console.error(`${failures.length} failure(s)`);
    process.exit(1);
  }
  console.log('PASS');
  process.exit(0);
}

async function main() {
  const { targetId } = await send('Target.createTarget', { url: 'about:blank' });
  const { sessionId } = await send('Target.attachToTarget', { targetId, flatten: true });
  const s = (method, params) => send(method, params, sessionId);
  const events = [];
  listeners.push((m) => {
    if (m.sessionId !== sessionId) return;
    events.push(m.method);
    if (m.method === 'Runtime.exceptionThrown') fail(`uncaught exception: ${JSON.stringify(m.params.exceptionDetails).slice(0, 600)}`);
    if (m.method === 'Runtime.consoleAPICalled' && (m.params.type === 'error' || m.params.type === 'assert'))
      fail(`console.${m.params.type}: ${m.params.args.map((a) => a.value ?? a.description).join(' ').slice(0, 600)}`);
    if (m.method === 'Log.entryAdded' && m.params.entry.level === 'error') fail(`console error: ${m.params.entry.text} ${m.params.entry.url || ''}`);
    if (m.method === 'Network.requestWillBeSent') {
      const u = m.params.request.url;
      if (!/^(file|data|blob|about):/.test(u)) fail(`network request: ${u}`);
    }
  });
  await s('Runtime.enable');
  await s('Log.enable');
  await s('Network.enable');
  await s('Page.enable');
  await s('Emulation.setDeviceMetricsOverride', { width: 1280, height: 1800, deviceScaleFactor: 1, mobile: false });
  const url = pathToFileURL(path.resolve(htmlPath)).href;
  await s('Page.navigate', { url });
  const evaluate = async (expr) => {
    const r = await s('Runtime.evaluate', { expression: expr, returnByValue: true, awaitPromise: true });
    if (r.exceptionDetails) throw new Error(`${expr}: ${r.exceptionDetails.text} ${JSON.stringify(r.exceptionDetails.exception?.description ?? '')}`);
    return r.result.value;
  };
  let state = null;
  for (let i = 0; i < 600 && !state; ++i) {
    await sleep(100);
    try { state = await evaluate("document.body && document.body.dataset.viewer || null"); } catch (e) { /* loading */ }
  }
  if (state !== 'ready') {
    const err = await evaluate('window.rgbdslamReport && window.rgbdslamReport.error').catch(() => null);
    fail(`3-D view not ready: ${state} ${err || ''}`);
    return;
  }
  const summaryRows = await evaluate("document.querySelectorAll('#summary-data tr').length");
  if (!(summaryRows > 5)) fail(`summary table has ${summaryRows} rows`);
  const rect = await evaluate("(() => { const r = document.getElementById('canvas').getBoundingClientRect(); return {x: r.x + scrollX, y: r.y + scrollY, width: r.width, height: r.height}; })()");
  const canvasShot = async (file) => {
    await evaluate('window.rgbdslamReport.render(), true');
    await sleep(50);
    const { data } = await s('Page.captureScreenshot', { format: 'png', clip: { ...rect, scale: 1 }, captureBeyondViewport: true });
    const buf = Buffer.from(data, 'base64');
    if (file && shots) fs.writeFileSync(path.join(shots, file), buf);
    return foreground(decodePng(buf));
  };
  const total = Math.round(rect.width) * Math.round(rect.height);
  if (shots) fs.mkdirSync(shots, { recursive: true });
  const initial = await canvasShot(`${prefix}_view.png`);
  console.log(`canvas ${Math.round(rect.width)}x${Math.round(rect.height)}: ${initial} non-background pixels (${(100 * initial / total).toFixed(1)} %)`);
  if (initial < 0.02 * total) fail(`3-D view looks blank: ${initial} of ${total} pixels differ from the background`);
  if (shots) {
    const { data } = await s('Page.captureScreenshot', { format: 'png', clip: { x: 0, y: 0, width: 1280, height: 1800, scale: 1 }, captureBeyondViewport: true });
    fs.writeFileSync(path.join(shots, `${prefix}_page.png`), Buffer.from(data, 'base64'));
  }

  if (checkToggles) {
    const layers = await evaluate('window.rgbdslamReport.state()');
    console.log(`layers: ${layers.map((l) => `${l.id}${l.visible ? '' : ' (off)'}`).join(', ')}`);
    if (!layers.some((l) => l.id.endsWith('.mesh'))) fail('no mesh layer');
    if (!layers.some((l) => l.id.endsWith('.trajectory'))) fail('no trajectory layer');
    for (const l of layers) {
      const v = await evaluate(`window.rgbdslamReport.setLayer(${JSON.stringify(l.id)}, false)`);
      const box = await evaluate(`document.querySelector('input[data-layer="${l.id}"]').checked`);
      if (v !== false || box !== false) fail(`layer ${l.id} did not turn off`);
    }
    const none = await canvasShot('');
    console.log(`all layers off: ${none} non-background pixels`);
    if (none > 0.001 * total) fail(`all layers off, yet ${none} pixels are drawn`);
    for (const l of layers) {
      await evaluate(`window.rgbdslamReport.setLayer(${JSON.stringify(l.id)}, true)`);
      const alone = await canvasShot(l.id.endsWith('.mesh') ? `${prefix}_mesh_only.png` : '');
      console.log(`only ${l.id}: ${alone} pixels`);
      if (alone < 10) fail(`layer ${l.id} alone draws nothing (${alone} pixels)`);
      await evaluate(`window.rgbdslamReport.setLayer(${JSON.stringify(l.id)}, false)`);
    }
    for (const l of layers) await evaluate(`window.rgbdslamReport.setLayer(${JSON.stringify(l.id)}, ${l.visible})`);
    const again = await canvasShot('');
    if (Math.abs(again - initial) > 0.01 * total) fail(`back to the default layers: ${again} pixels, first ${initial}`);
  }
  await sleep(200);  // late console messages
}

main().then(finish, (e) => { fail(e.stack || String(e)); finish(); });
