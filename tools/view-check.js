// Drives Debian's chromium (headless) over the DevTools protocol on a pipe
// to check a `wisp view` page: load it, wait until it shows a frame,
// screenshot, move the scrubber (its real input event) to each further
// frame, screenshot again; every console error, uncaught exception and
// failed load is collected. For `wisp watch`, a step may instead wait for
// what an edit brings: `gN` until a frame of generation N is on screen,
// `error` until the page shows an error (each screenshot too).
// Usage: node view-check.js URL OUT_PREFIX STEP...   (STEP: a frame number,
// gN or error; the first STEP is the frame the page opens on). Writes
// OUT_PREFIX<step>.png per step and prints {"errors": [...], "frames": [...],
// "ms": [...], "banner": "..."} (ms: until each step was on screen, polled
// every 100 ms; banner: the error shown at the end). Exit 1 on a timeout.
'use strict';
const { spawn } = require('child_process');
const fs = require('fs');

const [url, prefix, ...frameArgs] = process.argv.slice(2);
if (!url || !prefix || frameArgs.length === 0) {
  console.error('usage: node view-check.js URL OUT_PREFIX FRAME...');
  process.exit(2);
}
const frames = frameArgs.map((f) => (/^\d+$/.test(f) ? Number(f) : f));
const browser = spawn(process.env.CHROMIUM || 'chromium', [
  '--headless', '--no-sandbox', '--remote-debugging-pipe', '--no-first-run',
  '--enable-unsafe-swiftshader', '--window-size=960,640', '--hide-scrollbars', 'about:blank',
], { stdio: ['ignore', 'ignore', 'ignore', 'pipe', 'pipe'] });
const toBrowser = browser.stdio[3];
const fromBrowser = browser.stdio[4];

let nextId = 1;
const waiting = new Map();
const errors = [];
let buffer = Buffer.alloc(0);
fromBrowser.on('data', (chunk) => {
  buffer = Buffer.concat([buffer, chunk]);
  let end;
  while ((end = buffer.indexOf(0)) >= 0) {
    const message = JSON.parse(buffer.subarray(0, end).toString());
    buffer = buffer.subarray(end + 1);
    if (message.id && waiting.has(message.id)) {
      const { resolve, reject } = waiting.get(message.id);
      waiting.delete(message.id);
      if (message.error) reject(new Error(JSON.stringify(message.error)));
      else resolve(message.result);
    } else {
      collect(message);
    }
  }
});

function collect({ method, params }) {
  if (method === 'Runtime.consoleAPICalled' && (params.type === 'error' || params.type === 'assert')) {
    errors.push('console.' + params.type + ': ' + params.args.map((a) => a.value ?? a.description).join(' '));
  } else if (method === 'Runtime.exceptionThrown') {
    const d = params.exceptionDetails;
    errors.push('exception: ' + (d.exception && d.exception.description || d.text));
  } else if (method === 'Log.entryAdded' && params.entry.level === 'error') {
    errors.push('log: ' + params.entry.text + (params.entry.url ? ' ' + params.entry.url : ''));
  }
}

function send(method, params = {}, sessionId) {
  const id = nextId++;
  toBrowser.write(JSON.stringify({ id, method, params, sessionId }) + '\0');
  return new Promise((resolve, reject) => waiting.set(id, { resolve, reject }));
}

async function evaluate(session, expression) {
  const r = await send('Runtime.evaluate', { expression, returnByValue: true, awaitPromise: true }, session);
  return r.result.value;
}

async function waitFor(session, expression, what) {
  const deadline = Date.now() + 60000;
  while (Date.now() < deadline) {
    if (await evaluate(session, expression)) return;
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error('timed out waiting for ' + what);
}

async function shoot(session, path) {
  // Two animation frames so what was drawn is on screen.
  await evaluate(session, 'new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))');
  const shot = await send('Page.captureScreenshot', { format: 'png' }, session);
  fs.writeFileSync(path, Buffer.from(shot.data, 'base64'));
}

async function main() {
  const { targetId } = await send('Target.createTarget', { url: 'about:blank' });
  const { sessionId: s } = await send('Target.attachToTarget', { targetId, flatten: true });
  await Promise.all([send('Runtime.enable', {}, s), send('Log.enable', {}, s), send('Page.enable', {}, s)]);
  const sep = url.includes('?') ? '&' : '?';
  const started = Date.now();
  await send('Page.navigate', { url: `${url}${sep}frame=${frames[0]}` }, s);
  const shown = [];
  const ms = []; // from navigating or moving the scrubber to the frame on screen
  for (const [i, f] of frames.entries()) {
    const asked = Date.now();
    if (typeof f === 'string') {
      const ready = f === 'error'
        ? "document.body.dataset.error === '1'"
        : `document.body.dataset.state === 'ready' && document.body.dataset.generation === '${f.slice(1)}'`;
      await waitFor(s, ready, f);
      ms.push(Date.now() - asked);
      await shoot(s, `${prefix}${f}.png`);
      shown.push(f);
      continue;
    }
    if (i > 0) {
      await evaluate(s, `(() => { const e = document.getElementById('scrubber');
        e.value = ${f}; e.dispatchEvent(new Event('input', { bubbles: true })); })()`);
    }
    await waitFor(s, `document.body.dataset.state === 'ready' && document.body.dataset.frame === '${f}'`, `frame ${f}`);
    ms.push(Date.now() - (i === 0 ? started : asked));
    await shoot(s, `${prefix}${f}.png`);
    shown.push(Number(await evaluate(s, 'document.body.dataset.frame')));
  }
  const banner = await evaluate(s, "document.getElementById('error').textContent");
  console.log(JSON.stringify({ errors, frames: shown, ms, banner }));
}

main().then(() => { browser.kill(); process.exit(0); }, (e) => {
  console.log(JSON.stringify({ errors, failure: e.message }));
  browser.kill();
  process.exit(1);
});
