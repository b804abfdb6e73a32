// Load pages in headless Chromium and report what a person would see, for ismc_controller's
// tests. Node standard library only: Chromium is driven over the DevTools protocol on a pipe
// (--remote-debugging-pipe: fd 3 into the browser, fd 4 out of it, JSON messages ended by NUL).
//
//   node render.js CHROMIUM OUT_DIR PAGE.html [PAGE.html ...]
//
// For each page: the rendered text (document.body.innerText), the console messages and
// uncaught exceptions (with their level), the box of every <figure>'s drawing (its first
// <svg>), and a PNG screenshot of each such box (OUT_DIR/<page index>_<figure id>.png). Prints one JSON array, one object per page.
'use strict';

const { spawn } = require('child_process');
const fs = require('fs');
const os = require('os');
const path = require('path');
const { pathToFileURL } = require('url');

const [chromium, outDir, ...pages] = process.argv.slice(2);
if (!chromium || !outDir || pages.length === 0) {
  process.stderr.write('usage: node render.js CHROMIUM OUT_DIR PAGE.html [...]\n');
  process.exit(2);
}
fs.mkdirSync(outDir, { recursive: true });
const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'ismc-chromium-'));
const browser = spawn(chromium, [
  '--headless=new', '--no-sandbox', '--disable-gpu', '--disable-dev-shm-usage',
  '--hide-scrollbars', '--no-first-run', '--no-default-browser-check',
  '--disable-extensions', '--disable-background-networking', '--disable-sync',
  '--remote-debugging-pipe', `--user-data-dir=${profile}`, 'about:blank',
], { stdio: ['ignore', 'ignore', 'pipe', 'pipe', 'pipe'] });

let stderr = '';
browser.stderr.on('data', (chunk) => { stderr += chunk; });
const toBrowser = browser.stdio[3];
const fromBrowser = browser.stdio[4];
let nextId = 1;
const pending = new Map();
const listeners = [];
let buffer = '';
fromBrowser.on('data', (chunk) => {
  buffer += chunk.toString('utf8');
  let end;
  while ((end = buffer.indexOf('\0')) >= 0) {
    const message = JSON.parse(buffer.slice(0, end));
    buffer = buffer.slice(end + 1);
    if (message.id && pending.has(message.id)) {
      const { resolve, reject } = pending.get(message.id);
      pending.delete(message.id);
      if (message.error) { reject(new Error(JSON.stringify(message.error))); }
      else { resolve(message.result); }
    } else {
      for (const listener of listeners) { listener(message); }
    }
  }
});

function send(method, params = {}, sessionId = undefined) {
  const id = nextId++;
  const message = { id, method, params };
  if (sessionId) { message.sessionId = sessionId; }
  toBrowser.write(JSON.stringify(message) + '\0');
  return new Promise((resolve, reject) => { pending.set(id, { resolve, reject }); });
}

function waitFor(predicate, timeoutMs) {
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error('timed out waiting for the page')),
      timeoutMs);
    listeners.push((message) => {
      if (predicate(message)) { clearTimeout(timer); resolve(message); }
    });
  });
}

const MEASURE = `(() => {
  const figures = [...document.querySelectorAll('figure')].map((f) => {
    // The drawing itself (the figure's first svg; the whole figure if it has none), so that
    // a caption alone does not count as a rendered figure.
    const svg = f.querySelector('svg');
    const r = (svg || f).getBoundingClientRect();
    return { id: f.id, x: r.left + window.scrollX, y: r.top + window.scrollY,
      width: r.width, height: r.height, svgs: f.querySelectorAll('svg').length };
  });
  return JSON.stringify({ text: document.body.innerText, title: document.title, figures,
    width: document.documentElement.scrollWidth, height: document.documentElement.scrollHeight });
})()`;

async function render(page, index) {
  stamp('create target');
  const { targetId } = await send('Target.createTarget', { url: 'about:blank' });
  const { sessionId } = await send('Target.attachToTarget', { targetId, flatten: true });
  const result = { page, console: [], exceptions: [], figures: [] };
  listeners.push((message) => {
    if (message.sessionId !== sessionId) { return; }
    if (message.method === 'Runtime.consoleAPICalled') {
      result.console.push({ level: message.params.type,
        text: message.params.args.map((a) => a.value ?? a.description ?? '').join(' ') });
    } else if (message.method === 'Runtime.exceptionThrown') {
      result.exceptions.push(message.params.exceptionDetails.exception?.description
        ?? message.params.exceptionDetails.text);
    } else if (message.method === 'Log.entryAdded') {
      result.console.push({ level: message.params.entry.level, text: message.params.entry.text,
        source: message.params.entry.source });
    }
  });
  await send('Page.enable', {}, sessionId);
  await send('Runtime.enable', {}, sessionId);
  await send('Log.enable', {}, sessionId);
  await send('Emulation.setDeviceMetricsOverride',
    { width: 1280, height: 1000, deviceScaleFactor: 1, mobile: false }, sessionId);
  const loaded = waitFor((m) => m.sessionId === sessionId && m.method === 'Page.loadEventFired',
    60000);
  await send('Page.navigate', { url: pathToFileURL(path.resolve(page)).href }, sessionId);
  await loaded;
  stamp('loaded');
  const measured = await send('Runtime.evaluate', { expression: MEASURE, returnByValue: true },
    sessionId);
  const view = JSON.parse(measured.result.value);
  result.title = view.title;
  result.text = view.text;
  for (const box of view.figures) {
    const entry = { ...box, screenshot: null };
    if (box.width >= 1 && box.height >= 1) {
      const shot = await send('Page.captureScreenshot', { format: 'png',
        captureBeyondViewport: true,
        clip: { x: box.x, y: box.y, width: box.width, height: box.height, scale: 1 } },
      sessionId);
      entry.screenshot = path.join(outDir, `${index}_${box.id || 'figure'}.png`);
      fs.writeFileSync(entry.screenshot, Buffer.from(shot.data, 'base64'));
    }
    result.figures.push(entry);
  }
  await send('Target.closeTarget', { targetId });
  return result;
}

const t0 = Date.now();
function stamp(what) { if (process.env.RENDER_DEBUG) { process.stderr.write(`${(Date.now() - t0) / 1000}s ${what}\n`); } }
(async () => {
  const results = [];
  let code = 0;
  try {
    for (let i = 0; i < pages.length; i += 1) { results.push(await render(pages[i], i)); }
  } catch (error) {
    process.stderr.write(`render.js: ${error.message}\n${stderr.slice(-2000)}\n`);
    code = 1;
  }
  stamp('done');
  process.stdout.write(JSON.stringify(results) + '\n');
  try { await send('Browser.close'); } catch (error) { /* it is going anyway */ }
  setTimeout(() => { browser.kill('SIGKILL'); }, 2000).unref();
  browser.on('exit', () => {
    fs.rmSync(profile, { recursive: true, force: true });
    process.exit(code);
  });
})();
