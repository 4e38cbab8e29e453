// Screenshots the browser viewer in one display mode (Debian's headless Chromium through
// playwright-core), for the lightmap test in crates/radiosity-cli/tests/viewer.rs.
//
// usage: node tools/viewer-shot.mjs URL MODE WIDTH HEIGHT OUT.png
// prints {errors, apiError} as JSON; exits non-zero if the page never becomes ready.

import { chromium } from 'playwright-core';

const [url, mode, w, h, out] = process.argv.slice(2);
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: ['--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist', '--no-sandbox'],
});
const errors = [];
try {
  const page = await browser.newPage({ viewport: { width: Number(w), height: Number(h) }, deviceScaleFactor: 1 });
  page.on('pageerror', (e) => errors.push(`page error: ${e.message}`));
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  await page.goto(`${url}?hud=0&mode=${mode}`);
  await page.waitForFunction(() => window.radiosityViewer && window.radiosityViewer.ready, null, { timeout: 60000 });
  const start = await page.evaluate(() => window.radiosityViewer.frame);
  await page.waitForFunction((s) => window.radiosityViewer.frame >= s, start + 10, { timeout: 30000 });
  await page.screenshot({ path: out });
  const apiError = await page.evaluate(() => window.radiosityViewer.error);
  console.log(JSON.stringify({ errors, apiError, mode: await page.evaluate(() => window.radiosityViewer.mode) }));
} finally {
  await browser.close();
}
