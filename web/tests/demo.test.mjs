// The web demo in headless Chromium: it loads the wasm binding, lists and draws the
// bundled scenarios, reports WebGPU, and turns bad input into readable errors.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { demoUrl, inCI, launch, openDemo, unavailable } from './browser.mjs';

const reason = unavailable();
if (reason && inCI) {
  test('browser tests can run', () => assert.fail(`CI=true but ${reason}`));
}
const skip = reason ? `skipped (CI not set): ${reason}` : false;

let browser;
before(async () => { if (!reason) browser = await launch(); });
after(async () => { await browser?.close(); });

test('the demo starts and draws the first bundled scenario', { skip }, async () => {
  const { page, problems } = await openDemo(browser);
  assert.equal(await page.evaluate(() => document.body.dataset.ready), 'true', await page.textContent('#error'));
  const names = await (await fetch(new URL('scenarios/index.json', demoUrl))).json();
  assert.ok(names.length >= 1, 'the demo bundles scenarios');
  assert.equal(await page.locator('#scenario-list li').count(), names.length);
  const svg = page.locator('#view svg');
  await svg.waitFor();
  const markup = await svg.evaluate((e) => e.outerHTML);
  assert.match(markup, /Agent A history/);
  assert.match(markup, /#2ca02c/, 'agent A is green');
  assert.match(markup, /#8e44ad/, 'agent B is violet');
  assert.equal(await page.getAttribute('#view', 'data-scenario-id'), names[0].replace(/\.json$/, ''));
  assert.match(await page.textContent('#wasm-version'), /prospect-wasm \d+\.\d+\.\d+/);
  assert.deepEqual(problems, []);
  await page.close();
});

test('choosing another scenario and frame redraws', { skip }, async () => {
  const { page } = await openDemo(browser);
  const items = page.locator('#scenario-list li');
  if ((await items.count()) < 2) return assert.fail('the demo should bundle several scenarios');
  const before = await page.locator('#view svg').evaluate((e) => e.outerHTML);
  await items.nth(1).click();
  const second = await items.nth(1).getAttribute('data-file');
  await page.waitForFunction((id) => document.getElementById('view').dataset.scenarioId === id, second.replace(/\.json$/, ''));
  const after = await page.locator('#view svg').evaluate((e) => e.outerHTML);
  assert.notEqual(after, before);
  await page.selectOption('#frame-select', 'world');
  const world = await page.locator('#view svg').evaluate((e) => e.outerHTML);
  assert.notEqual(world, after, 'the world frame draws differently');
  await page.close();
});

test('WebGPU has an adapter', { skip }, async () => {
  const { page } = await openDemo(browser);
  const gpu = await page.evaluate(() => window.prospect.gpuInfo());
  assert.ok(gpu.available, `no WebGPU adapter in the browser: ${gpu.description}`);
  await page.waitForFunction(() => /WebGPU:/.test(document.getElementById('gpu-status').textContent));
  await page.close();
});

test('bad scenarios reject with readable messages', { skip }, async () => {
  const { page } = await openDemo(browser);
  const message = (text) => page.evaluate(
    (t) => window.prospect.loadScenarioText(t).then(() => 'resolved', (e) => `${e instanceof Error}:${e.message}`),
    text,
  );
  assert.match(await message('{"format_version": 1'), /^true:invalid scenario JSON at line 1/);
  const good = await (await fetch(new URL('scenarios/index.json', demoUrl))).json()
    .then((names) => fetch(new URL(`scenarios/${names[0]}`, demoUrl)))
    .then((r) => r.json());
  const missingPair = structuredClone(good);
  missingPair.interactive_pair[1] = 999;
  assert.equal(await message(JSON.stringify(missingPair)), 'true:interactive_pair: track 999 does not exist');
  const nan = structuredClone(good);
  nan.tracks[0].x[40] = null;
  assert.equal(
    await message(JSON.stringify(nan)),
    `true:track ${good.tracks[0].id}: \`x\` at step 40 is not a finite number`,
  );
  assert.equal(await message(JSON.stringify(good)), 'resolved');

  // Through the UI: an uploaded bad file shows the error and keeps the last picture.
  const shown = await page.getAttribute('#view', 'data-scenario-id');
  await page.setInputFiles('#file-input', { name: 'broken.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify(missingPair)) });
  await page.waitForSelector('#error:not([hidden])');
  assert.equal(await page.textContent('#error'), 'broken.json: interactive_pair: track 999 does not exist');
  assert.equal(await page.getAttribute('#view', 'data-scenario-id'), shown);
  await page.close();
});

test('an uploaded valid scenario is drawn', { skip }, async () => {
  const { page } = await openDemo(browser);
  const names = await (await fetch(new URL('scenarios/index.json', demoUrl))).json();
  const last = await (await fetch(new URL(`scenarios/${names.at(-1)}`, demoUrl))).text();
  await page.setInputFiles('#file-input', { name: 'mine.json', mimeType: 'application/json', buffer: Buffer.from(last) });
  await page.waitForFunction((id) => document.getElementById('view').dataset.scenarioId === id, JSON.parse(last).scenario_id);
  assert.equal(await page.isHidden('#error'), true);
  await page.close();
});
