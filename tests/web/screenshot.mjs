// Opens a Rerun web viewer in headless Chromium, waits until its layout has
// rendered, saves a screenshot and prints pixel statistics of the regions it
// is given, as one line of JSON on stdout (progress goes to stderr).
//
//   node tests/web/screenshot.mjs --url URL --out FILE.png
//     [--viewport 1600x1000] [--timeout 300] [--interval 3] [--settle 3]
//     [--regions JSON] [--min-std 2] [--chromium /usr/bin/chromium]
//     [--node-modules DIR] [--user-data-dir DIR]
//   node tests/web/screenshot.mjs --png FILE.png [--regions JSON]
//
// --regions is a JSON list of {"name": ..., "box": [x0, y0, x1, y1]} with
// the box in fractions of the viewport (0..1, left/top to right/bottom);
// without it the whole page is one region. The page counts as loaded when
// every region's luminance standard deviation is at least --min-std and no
// region's statistics changed over --settle polls in a row (--interval s
// apart); after --timeout s the last screenshot is kept and reported with
// "settled": false. Per region: the mean and standard deviation of the
// luminance (0..255), the number of distinct colours, the fraction of pixels
// that differ from the region's most common colour (its background), and
// the fraction of coloured pixels (max - min channel > 32: data, where the
// UI's text and lines are grey).
//
// The regions and their thresholds live in tests/tests/viewer_screenshot.rs
// (PANELS); to adjust them against a kept screenshot without a browser:
//   node tests/web/screenshot.mjs --png target/tmp/viewer-screenshot/viewer.png \
//     --regions "$(jq -c '[.regions[] | {name, box}]' target/tmp/viewer-screenshot/viewer.json)"
//
// playwright-core is found under --node-modules (default: the
// DURIAN_NODE_MODULES variable, else ~/.cache/durian/node/node_modules);
// tests/web/package.json pins its version. It drives the Chromium at
// --chromium; it never downloads a browser.

import { createRequire } from 'node:module';
import { inflateSync } from 'node:zlib';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir, homedir } from 'node:os';
import { join } from 'node:path';

const opts = parseArgs(process.argv.slice(2));
const [width, height] = opts.viewport.split('x').map(Number);
const regions = opts.regions
  ? JSON.parse(opts.regions)
  : [{ name: 'page', box: [0, 0, 1, 1] }];

// --png FILE: only the statistics of a screenshot taken before (to adjust
// the regions without a browser).
if (opts.png) {
  const stats = regionStats(decodePng(readFileSync(opts.png)), regions);
  process.stdout.write(JSON.stringify({ png: opts.png, regions: stats }) + '\n');
  process.exit(0);
}

const require = createRequire(join(opts.nodeModules, 'playwright-core', 'package.json'));
const { chromium } = require('playwright-core');

const userDataDir = opts.userDataDir ?? mkdtempSync(join(tmpdir(), 'durian-chromium-'));
const log = (msg) => process.stderr.write(`screenshot: ${msg}\n`);
const t0 = Date.now();
const seconds = () => (Date.now() - t0) / 1000;

// Chromium's crash handler keeps its database under XDG_CONFIG_HOME: kept
// inside the profile too, so that every process of this browser names the
// profile's path in its command line (the test finds leftovers by it).
const xdg = join(userDataDir, 'xdg');
const context = await chromium.launchPersistentContext(userDataDir, {
  executablePath: opts.chromium,
  env: { ...process.env, XDG_CONFIG_HOME: join(xdg, 'config'), XDG_CACHE_HOME: join(xdg, 'cache') },
  headless: true,
  viewport: { width, height },
  deviceScaleFactor: 1,
  args: [
    '--headless',
    '--no-sandbox',
    '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--no-first-run',
    '--disable-quic',
  ],
});
// A SIGTERM (the test's timeout) closes the browser before exiting.
let stopping = false;
process.on('SIGTERM', () => {
  stopping = true;
  context.close().finally(() => process.exit(143));
});
let result;
try {
  // Only the served viewer on this machine: the page's requests elsewhere
  // (version checks, fonts, examples) are refused at once.
  await context.route(
    (url) => !['127.0.0.1', 'localhost', '[::1]'].includes(url.hostname),
    (route) => route.abort('blockedbyclient'),
  );
  const page = context.pages()[0] ?? (await context.newPage());
  const errors = new Set();
  const error = (text) => errors.size < 10 && errors.add(text.split('\n')[0].slice(0, 200));
  page.on('pageerror', (e) => error(String(e)));
  page.on('console', (m) => m.type() === 'error' && error(m.text()));
  await page.goto(opts.url, { timeout: opts.timeout * 1000 });
  log(`page opened after ${seconds().toFixed(1)} s`);

  let png, stats, previous;
  let same = 0;
  let polls = 0;
  let settled = false;
  let readySince = null;
  while (true) {
    await page.waitForTimeout(opts.interval * 1000);
    if (seconds() > opts.timeout) break;
    try {
      // While the viewer ingests a large recording its page is too busy to
      // be captured: that poll is skipped.
      png = await page.screenshot({ type: 'png', timeout: 30000 });
    } catch (e) {
      if (e.name !== 'TimeoutError') throw e;
      log(`${seconds().toFixed(0)} s: the page is busy (no screenshot within 30 s)`);
      continue;
    }
    stats = regionStats(decodePng(png), regions);
    polls++;
    const ready = stats.every((r) => r.std >= opts.minStd);
    same = ready && previous && unchanged(previous, stats) ? same + 1 : 0;
    if (ready && readySince === null) readySince = seconds();
    if (!ready) readySince = null;
    const changed = !previous || !unchanged(previous, stats);
    previous = stats;
    if (changed || ready || polls % 10 === 0)
      log(
        `${seconds().toFixed(0)} s: ` +
          stats.map((r) => `${r.name} std ${r.std.toFixed(1)}`).join(', ') +
          (ready ? ` (every region has content; unchanged for ${same} polls)` : ''),
      );
    if (same >= opts.settle) {
      settled = true;
      break;
    }
    if (seconds() > opts.timeout) break;
  }
  if (!png) png = await page.screenshot({ type: 'png', timeout: 60000 });
  if (!stats) stats = regionStats(decodePng(png), regions);
  writeFileSync(opts.out, png);
  log(
    `saved ${opts.out}: ${settled ? 'settled' : 'NOT settled'} after ${seconds().toFixed(0)} s` +
      (readySince === null ? ', some region still blank' : `, every region had content at ${readySince.toFixed(0)} s`),
  );
  result = {
    url: opts.url,
    out: opts.out,
    viewport: [width, height],
    settled,
    // When every region first had content (the recording had loaded).
    loaded_s: readySince,
    elapsed_s: seconds(),
    polls,
    page_errors: [...errors],
    regions: stats,
  };
} catch (e) {
  if (stopping) await new Promise(() => {}); // the SIGTERM handler exits
  throw e;
} finally {
  await context.close();
  if (!opts.userDataDir) rmSync(userDataDir, { recursive: true, force: true });
}
process.stdout.write(JSON.stringify(result) + '\n');

function parseArgs(argv) {
  const o = {
    viewport: '1600x1000',
    timeout: 300,
    interval: 3,
    settle: 3,
    minStd: 2,
    chromium: '/usr/bin/chromium',
    nodeModules:
      process.env.DURIAN_NODE_MODULES ?? join(homedir(), '.cache', 'durian', 'node', 'node_modules'),
  };
  const names = {
    '--url': 'url',
    '--out': 'out',
    '--viewport': 'viewport',
    '--timeout': 'timeout',
    '--interval': 'interval',
    '--settle': 'settle',
    '--regions': 'regions',
    '--min-std': 'minStd',
    '--chromium': 'chromium',
    '--node-modules': 'nodeModules',
    '--user-data-dir': 'userDataDir',
    '--png': 'png',
  };
  for (let i = 0; i < argv.length; i += 2) {
    const key = names[argv[i]];
    if (!key || i + 1 >= argv.length) die(`unknown or incomplete option ${argv[i]}`);
    o[key] = argv[i + 1];
  }
  for (const k of ['timeout', 'interval', 'settle', 'minStd']) o[k] = Number(o[k]);
  if (!o.png && (!o.url || !o.out)) die('--url and --out are required');
  if (!/^\d+x\d+$/.test(o.viewport)) die(`--viewport ${o.viewport}: expected WxH`);
  return o;
}

function die(msg) {
  process.stderr.write(`screenshot: ${msg}\n`);
  process.exit(2);
}

// Whether two polls' statistics agree (the page has stopped changing).
function unchanged(a, b) {
  return a.every((r, i) => {
    const s = b[i];
    return (
      Math.abs(r.mean - s.mean) < 0.5 &&
      Math.abs(r.std - s.std) < 0.5 &&
      Math.abs(r.colors - s.colors) <= Math.max(2, 0.02 * r.colors)
    );
  });
}

function regionStats(img, regions) {
  return regions.map(({ name, box }) => {
    const clamp = (f, size) => Math.min(size, Math.max(0, Math.round(f * size)));
    const [x0, y0, x1, y1] = [
      clamp(box[0], img.width),
      clamp(box[1], img.height),
      clamp(box[2], img.width),
      clamp(box[3], img.height),
    ];
    const counts = new Map();
    let sum = 0;
    let sum2 = 0;
    let n = 0;
    let colored = 0;
    for (let y = y0; y < y1; y++) {
      for (let x = x0; x < x1; x++) {
        const i = (y * img.width + x) * 3;
        const [r, g, b] = [img.rgb[i], img.rgb[i + 1], img.rgb[i + 2]];
        const lum = 0.2126 * r + 0.7152 * g + 0.0722 * b;
        sum += lum;
        sum2 += lum * lum;
        n++;
        if (Math.max(r, g, b) - Math.min(r, g, b) > 32) colored++;
        const key = (r << 16) | (g << 8) | b;
        counts.set(key, (counts.get(key) ?? 0) + 1);
      }
    }
    const mean = n ? sum / n : 0;
    const std = n ? Math.sqrt(Math.max(0, sum2 / n - mean * mean)) : 0;
    let background = 0;
    for (const c of counts.values()) background = Math.max(background, c);
    return {
      name,
      box,
      box_px: [x0, y0, x1, y1],
      mean: round(mean),
      std: round(std),
      colors: counts.size,
      non_background: n ? round(1 - background / n, 4) : 0,
      colored: n ? round(colored / n, 4) : 0,
    };
  });
}

function round(x, digits = 2) {
  const f = 10 ** digits;
  return Math.round(x * f) / f;
}

// A minimal PNG decoder for what Chromium writes: 8-bit RGB or RGBA, not
// interlaced. Returns {width, height, rgb} (alpha dropped).
function decodePng(buf) {
  if (buf.readUInt32BE(0) !== 0x89504e47) throw new Error('not a PNG');
  let off = 8;
  let width, height, colorType;
  const idat = [];
  while (off < buf.length) {
    const len = buf.readUInt32BE(off);
    const type = buf.toString('latin1', off + 4, off + 8);
    const data = buf.subarray(off + 8, off + 8 + len);
    if (type === 'IHDR') {
      width = data.readUInt32BE(0);
      height = data.readUInt32BE(4);
      const [depth, ct, , , interlace] = data.subarray(8, 13);
      if (depth !== 8 || (ct !== 2 && ct !== 6) || interlace !== 0)
        throw new Error(`unsupported PNG (depth ${depth}, colour type ${ct}, interlace ${interlace})`);
      colorType = ct;
    } else if (type === 'IDAT') {
      idat.push(data);
    } else if (type === 'IEND') {
      break;
    }
    off += 12 + len;
  }
  const bpp = colorType === 6 ? 4 : 3;
  const stride = width * bpp;
  const raw = inflateSync(Buffer.concat(idat));
  const out = Buffer.alloc(stride * height);
  for (let y = 0; y < height; y++) {
    const filter = raw[y * (stride + 1)];
    const src = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    const row = out.subarray(y * stride, (y + 1) * stride);
    const up = y > 0 ? out.subarray((y - 1) * stride, y * stride) : null;
    for (let i = 0; i < stride; i++) {
      const a = i >= bpp ? row[i - bpp] : 0;
      const b = up ? up[i] : 0;
      const c = up && i >= bpp ? up[i - bpp] : 0;
      let v = src[i];
      if (filter === 1) v += a;
      else if (filter === 2) v += b;
      else if (filter === 3) v += (a + b) >> 1;
      else if (filter === 4) {
        const p = a + b - c;
        const pa = Math.abs(p - a);
        const pb = Math.abs(p - b);
        const pc = Math.abs(p - c);
        v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      } else if (filter !== 0) throw new Error(`bad PNG filter ${filter}`);
      row[i] = v & 0xff;
    }
  }
  if (bpp === 3) return { width, height, rgb: out };
  const rgb = Buffer.alloc(width * height * 3);
  for (let p = 0; p < width * height; p++) out.copy(rgb, p * 3, p * 4, p * 4 + 3);
  return { width, height, rgb };
}
