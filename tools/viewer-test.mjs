// Drives the browser viewer in Debian's headless Chromium (playwright-core, no browser
// download) and writes screenshots and measurements for the Rust test to check
// (crates/radiosity-cli/tests/viewer.rs).
//
// usage: node tools/viewer-test.mjs URL OUT_DIR WIDTH HEIGHT
// writes OUT_DIR/{smooth,flat,wireframe,falsecolour,moved,hud,hud-falsecolour}.png and OUT_DIR/result.json
// ({camera, errors, renderer, frames}); exits non-zero if the page never becomes ready.

import { chromium } from 'playwright-core';
import { writeFileSync } from 'node:fs';
import { join } from 'node:path';

const [url, out, w, h] = process.argv.slice(2);
const width = Number(w);
const height = Number(h);
const executablePath = process.env.CHROMIUM || '/usr/bin/chromium';

const browser = await chromium.launch({
  executablePath,
  headless: true,
  // Software WebGL (SwiftShader): the test machines have no GPU.
  args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist', '--no-sandbox'],
});
const errors = [];
const t0 = Date.now();
// Steps go to stderr with their time, so that a failure says where it stopped.
const step = (what) => process.stderr.write(`[viewer-test ${((Date.now() - t0) / 1000).toFixed(1)} s] ${what}\n`);
step('chromium started');
try {
  const page = await browser.newPage({ viewport: { width, height }, deviceScaleFactor: 1 });
  page.on('pageerror', (e) => errors.push(`page error: ${e.message}`));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });

  const frames = async (n) => {
    const start = await page.evaluate(() => window.radiosityViewer.frame);
    await page.waitForFunction((s) => window.radiosityViewer.frame >= s, start + n, { timeout: 30000 });
  };
  const shot = async (name) => page.screenshot({ path: join(out, `${name}.png`) });

  step(`loading ${url}?hud=0`);
  await page.goto(`${url}?hud=0`);
  await page.waitForFunction(() => window.radiosityViewer?.ready || window.radiosityViewer?.error, null, { timeout: 60000 });
  const loadError = await page.evaluate(() => window.radiosityViewer.error);
  if (loadError) throw new Error(`viewer failed to load the scene: ${loadError}`);
  step('scene ready');
  await frames(3);
  await shot('smooth');
  for (const [key, name] of [['2', 'flat'], ['3', 'wireframe'], ['4', 'falsecolour']]) {
    await page.keyboard.press(key);
    await frames(3);
    const mode = await page.evaluate(() => window.radiosityViewer.mode);
    if (mode !== name) throw new Error(`key ${key} gave mode ${mode}, not ${name}`);
    await shot(name);
  }
  step('display modes done');
  await page.keyboard.press('1');
  await frames(3);
  // Walk forward: hold W for a while.
  await page.keyboard.down('w');
  await page.waitForTimeout(600);
  await frames(2);
  await page.keyboard.up('w');
  await frames(3);
  await shot('moved');
  step('moved');
  await page.keyboard.press('c');
  await page.waitForFunction(() => window.radiosityViewer.lastCamera !== null, null, { timeout: 10000 });
  // Let the POST reach the server before the test reads its output.
  await page.waitForFunction(() => document.getElementById('status').textContent.includes('printed'), null, { timeout: 10000 });
  step('camera printed');
  const camera = await page.evaluate(() => window.radiosityViewer.lastCamera);
  // Walk mode: M switches, A strafes left.
  await page.keyboard.press('m');
  const nav = await page.evaluate(() => window.radiosityViewer.nav);
  if (nav !== 'walk') throw new Error(`M gave navigation ${nav}, not walk`);
  const before = await page.evaluate(() => window.radiosityViewer.eye());
  await page.keyboard.down('a');
  await page.waitForTimeout(300);
  await frames(2);
  await page.keyboard.up('a');
  const after = await page.evaluate(() => window.radiosityViewer.eye());
  if (Math.hypot(after[0] - before[0], after[1] - before[1], after[2] - before[2]) < 1e-3) {
    throw new Error(`A did not move the camera in walk mode (${before} -> ${after})`);
  }
  await page.keyboard.press('m');
  const renderer = await page.evaluate(() => {
    const gl = document.createElement('canvas').getContext('webgl2');
    return gl ? gl.getParameter(gl.RENDERER) : 'no webgl2';
  });
  // The page as a person sees it, with the panel, for the docs.
  await page.setViewportSize({ width: 960, height: 600 });
  for (const mode of ['smooth', 'falsecolour']) {
    await page.goto(`${url}?mode=${mode}`);
    await page.waitForFunction(() => window.radiosityViewer?.ready, null, { timeout: 60000 });
    await frames(3);
    await shot(mode === 'smooth' ? 'hud' : 'hud-falsecolour');
  }
  step('docs screenshots done');
  writeFileSync(join(out, 'result.json'), JSON.stringify({ camera, errors, renderer }, null, 1));
} finally {
  await browser.close();
}
