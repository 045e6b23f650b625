// Shared setup of the browser tests: headless Chromium through playwright-core.
// Under CI=true a missing browser or demo server fails the tests; it never skips them.

import { existsSync } from 'node:fs';
import { chromium } from 'playwright-core';

export const inCI = process.env.CI === 'true' || process.env.CI === '1';
export const demoUrl = process.env.DEMO_URL ?? 'http://127.0.0.1:8080/';

const candidates = [process.env.CHROMIUM, '/usr/bin/chromium', '/usr/bin/chromium-browser'].filter(Boolean);
export const chromiumPath = candidates.find((p) => existsSync(p));

/** Why the tests cannot run here (null when they can). Under CI that is a failure. */
export function unavailable() {
  if (!chromiumPath) return `no Chromium found (tried ${candidates.join(', ')}); install Debian's chromium`;
  return null;
}

export async function launch() {
  return chromium.launch({
    executablePath: chromiumPath,
    headless: true,
    args: [
      '--no-sandbox',
      '--disable-quic',
      '--no-first-run',
      '--disable-background-networking',
      '--disable-component-update',
      '--disable-sync',
      // WebGPU on a CPU-only machine: SwiftShader, which Chromium blocklists otherwise.
      '--enable-unsafe-webgpu',
    ],
  });
}

/** Opens the demo and waits until it has drawn its first scenario. */
export async function openDemo(browser) {
  const page = await browser.newPage();
  const problems = [];
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('console', (m) => { if (m.type() === 'error') problems.push(`console error: ${m.text()}`); });
  await page.goto(demoUrl);
  await page.waitForFunction(() => document.body.dataset.ready, null, { timeout: 30_000 });
  return { page, problems };
}
