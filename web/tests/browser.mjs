// Shared setup of the browser tests: headless Chromium through playwright-core.
// Under CI=true a missing browser or demo server fails the tests; it never skips them.

import { existsSync, mkdirSync, writeFileSync, mkdtempSync } from 'node:fs';
import { spawnSync } from 'node:child_process';
import { join } from 'node:path';
import { tmpdir } from 'node:os';
import { chromium } from 'playwright-core';

export const inCI = process.env.CI === 'true' || process.env.CI === '1';
export const demoUrl = process.env.DEMO_URL ?? 'http://127.0.0.1:8080/';
/** Where screenshots go (kept as test artifacts). */
export const artifacts = process.env.BROWSER_ARTIFACTS ?? new URL('../../target/browser-artifacts/', import.meta.url).pathname;
/** The `prospect` binary: fixtures and the parity comparator. */
export const prospectBin = process.env.PROSPECT_BIN ?? new URL('../../target/debug/prospect', import.meta.url).pathname;
export const repoRoot = new URL('../../', import.meta.url).pathname;

const candidates = [process.env.CHROMIUM, '/usr/bin/chromium', '/usr/bin/chromium-browser'].filter(Boolean);
export const chromiumPath = candidates.find((p) => existsSync(p));

/** Why the tests cannot run here (null when they can). Under CI that is a failure. */
export function unavailable() {
  if (!chromiumPath) return `no Chromium found (tried ${candidates.join(', ')}); install Debian's chromium`;
  if (!existsSync(prospectBin)) return `no prospect binary at ${prospectBin} (cargo build -p prospect-cli, or set PROSPECT_BIN)`;
  return null;
}

/**
 * The `skip` option of this file's tests: false when they can run. Under CI a reason
 * not to run is a failing test, never a skip.
 */
export function gate(test, assert) {
  const reason = unavailable();
  if (reason && inCI) test('browser tests can run', () => assert.fail(`CI=true but ${reason}`));
  return reason ? `skipped (CI not set): ${reason}` : false;
}

/**
 * Chromium; `webgpu: false` leaves out --enable-unsafe-webgpu, so no adapter exists;
 * `gc: true` exposes `gc()` to pages (memory measurements).
 */
export async function launch({ webgpu = true, gc = false } = {}) {
  const args = [
    '--no-sandbox',
    '--disable-quic',
    '--no-first-run',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
  ];
  // WebGPU on a CPU-only machine: SwiftShader, which Chromium blocklists otherwise.
  if (webgpu) args.push('--enable-unsafe-webgpu');
  if (gc) args.push('--js-flags=--expose-gc', '--enable-precise-memory-info');
  return chromium.launch({ executablePath: chromiumPath, headless: true, args });
}

/** A page that records console errors, warnings and page errors. */
export async function newPage(browser) {
  const page = await browser.newPage({ viewport: { width: 1500, height: 900 } });
  const problems = [];
  const warnings = [];
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('console', (m) => {
    if (m.type() === 'error') problems.push(`console error: ${m.text()}`);
    if (m.type() === 'warning') warnings.push(m.text());
  });
  return { page, problems, warnings };
}

/** Opens the demo (with `query`) and waits until it drew its first prediction or failed. */
export async function openDemo(browser, query = '') {
  const opened = await newPage(browser);
  await opened.page.goto(new URL(query, demoUrl).href);
  await opened.page.waitForFunction(() => ['ready', 'error'].includes(document.body.dataset.state), null, { timeout: 60_000 });
  return opened;
}

export async function screenshot(page, name) {
  mkdirSync(artifacts, { recursive: true });
  await page.screenshot({ path: join(artifacts, `${name}.png`), fullPage: true });
}

/** Runs `prospect` with `args`; returns its output, failing loudly. */
export function prospect(args) {
  const r = spawnSync(prospectBin, args, { cwd: repoRoot, encoding: 'utf8' });
  if (r.status !== 0) throw new Error(`prospect ${args.join(' ')} failed (${r.status}): ${r.stderr}${r.stdout}`);
  return r.stdout;
}

/** A temporary file holding `text`. */
export function tempFile(name, text) {
  const dir = mkdtempSync(join(tmpdir(), 'prospect-browser-'));
  const path = join(dir, name);
  writeFileSync(path, text);
  return path;
}

/** The browser's predictions against the native CPU backend's, by `prospect compare`. */
export function compareWithNative(mode, weights, records) {
  const fixture = tempFile(`native-${mode}.jsonl`, '');
  prospect(['predict', 'data/demo', '--model', weights, '--mode', mode, '--backend', 'cpu', '--candidates', '--out', fixture]);
  const browserFile = tempFile(`browser-${mode}.jsonl`, records.map((r) => r.json).join('\n') + '\n');
  return prospect(['compare', fixture, browserFile]);
}
