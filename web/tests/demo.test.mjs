// The web demo in headless Chromium: both shipped models predict the first bundled
// scenario at once, drawn side by side; the scrubber re-predicts; bad input becomes a
// readable error and the page goes on predicting.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { demoUrl, gate, launch, openDemo, screenshot } from './browser.mjs';

const skip = gate(test, assert);

let browser;
before(async () => { if (!skip) browser = await launch(); });
after(async () => { await browser?.close(); });

const names = () => fetch(new URL('scenarios/index.json', demoUrl)).then((r) => r.json());

test('the demo predicts the first scenario with both models at once', { skip }, async () => {
  const { page, problems } = await openDemo(browser);
  assert.equal(await page.evaluate(() => document.body.dataset.state), 'ready', await page.textContent('#error'));
  assert.equal(await page.evaluate(() => document.body.dataset.backend), 'webgpu', 'WebGPU (SwiftShader) is used when it exists');
  const list = await names();
  assert.equal(await page.locator('#scenario-list li').count(), list.length);
  assert.equal(await page.getAttribute('#view', 'data-scenario-id'), list[0].replace(/\.json$/, ''));
  const markup = await page.locator('#view svg').first().evaluate((e) => e.outerHTML);
  assert.match(markup, /Marginal \(6 pairs\)/);
  assert.match(markup, /Joint \(6 pairs\)/);
  assert.match(markup, /#2ca02c/, 'agent A is green');
  assert.match(markup, /#8e44ad/, 'agent B is violet');
  const metrics = await page.locator('#metrics tr').allTextContents();
  assert.ok(metrics.some((row) => /^JointminFDE\d/.test(row.replace(/\s/g, ''))), metrics.join(' | '));
  assert.match(await page.textContent('#latency'), /Joint \d+ ms on webgpu/);
  assert.match(await page.textContent('#wasm-version'), /prospect-wasm \d+\.\d+\.\d+/);
  await screenshot(page, 'demo-first-scenario');
  assert.deepEqual(problems, []);
  await page.close();
});

test('the scrubber replays the scene and re-predicts at each step', { skip }, async () => {
  const { page } = await openDemo(browser);
  const at10 = await page.locator('#view svg').first().evaluate((e) => e.outerHTML);
  const max = Number(await page.getAttribute('#scrubber', 'max'));
  assert.ok(max > 30, `the first scene replays (max step ${max})`);
  const scrub = (step) => page.evaluate((s) => {
    const slider = document.getElementById('scrubber');
    slider.value = String(s);
    slider.dispatchEvent(new Event('input'));
  }, step);
  for (const step of [15, 30]) {
    await scrub(step);
    await page.waitForFunction((s) => document.getElementById('view').dataset.step === String(s), step, { timeout: 60_000 });
  }
  const at30 = await page.locator('#view svg').first().evaluate((e) => e.outerHTML);
  assert.notEqual(at30, at10, 'another step, another prediction');
  assert.equal(await page.textContent('#step-label'), 't = 2.0 s');
  // Late in the scene the 8 s truth no longer exists: its metrics are dashes.
  await scrub(max);
  await page.waitForFunction((s) => document.getElementById('view').dataset.step === String(s), max, { timeout: 60_000 });
  const rows = await page.locator('#metrics tr').allTextContents();
  assert.ok(rows.some((r) => r.includes('—')), rows.join(' | '));
  await screenshot(page, 'demo-scrubbed');
  await page.close();
});

test('choosing another scenario and frame redraws', { skip }, async () => {
  const { page } = await openDemo(browser);
  const items = page.locator('#scenario-list li');
  const before = await page.locator('#view svg').first().evaluate((e) => e.outerHTML);
  await items.nth(1).click();
  const second = await items.nth(1).getAttribute('data-file');
  await page.waitForFunction((id) => document.getElementById('view').dataset.scenarioId === id, second.replace(/\.json$/, ''));
  const after = await page.locator('#view svg').first().evaluate((e) => e.outerHTML);
  assert.notEqual(after, before);
  await page.selectOption('#frame-select', 'world');
  const world = await page.locator('#view svg').first().evaluate((e) => e.outerHTML);
  assert.notEqual(world, after, 'the world frame draws differently');
  await page.close();
});

test('bad scenarios reject with a kind and a readable message; the page predicts after', { skip }, async () => {
  const { page } = await openDemo(browser);
  const outcome = (text) => page.evaluate(
    (t) => window.prospect.loadScenarioText(t).then(() => 'resolved', (e) => `${e.kind}:${e.message}`),
    text,
  );
  assert.match(await outcome('{"format_version": 1'), /^scenario:invalid scenario JSON at line 1/);
  const list = await names();
  const good = await (await fetch(new URL(`scenarios/${list[0]}`, demoUrl))).json();
  const missingPair = structuredClone(good);
  missingPair.interactive_pair[1] = 999;
  assert.equal(await outcome(JSON.stringify(missingPair)), 'scenario:interactive_pair: track 999 does not exist');
  const nan = structuredClone(good);
  nan.tracks[0].x[40] = null;
  assert.equal(await outcome(JSON.stringify(nan)), `scenario:track ${good.tracks[0].id}: \`x\` at step 40 is not a finite number`);

  // Through the UI: a bad upload shows the error and keeps the last picture; a good
  // one is predicted at once.
  const shown = await page.getAttribute('#view', 'data-scenario-id');
  await page.setInputFiles('#file-input', { name: 'broken.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify(missingPair)) });
  await page.waitForSelector('#error:not([hidden])');
  assert.equal(await page.textContent('#error'), 'broken.json: interactive_pair: track 999 does not exist');
  assert.equal(await page.getAttribute('#view', 'data-scenario-id'), shown);
  const last = await (await fetch(new URL(`scenarios/${list.at(-1)}`, demoUrl))).text();
  await page.setInputFiles('#file-input', { name: 'mine.json', mimeType: 'application/json', buffer: Buffer.from(last) });
  await page.waitForFunction((id) => document.getElementById('view').dataset.scenarioId === id, JSON.parse(last).scenario_id);
  assert.equal(await page.isHidden('#error'), true);
  assert.match(await page.locator('#view svg').first().evaluate((e) => e.outerHTML), /Joint \(6 pairs\)/);
  await page.close();
});

test('the predictor API rejects with error kinds', { skip }, async () => {
  const { page } = await openDemo(browser);
  const kinds = await page.evaluate(async () => {
    const { Predictor, loadScenarioUrl } = window.prospect;
    const kind = (p) => p.then(() => 'resolved', (e) => `${e.kind}: ${e.message}`);
    const names = await (await fetch('scenarios/index.json')).json();
    const scenario = await loadScenarioUrl(`scenarios/${names[0]}`);
    const marginal = await Predictor.create({ weights: 'weights/marginal.safetensors', backend: 'cpu' });
    return {
      notWeights: await kind(Predictor.create({ weights: new Uint8Array([1, 2, 3]) })),
      missing: await kind(Predictor.create({ weights: 'weights/none.safetensors' })),
      backend: await kind(Predictor.create({ weights: 'weights/marginal.safetensors', backend: 'quantum' })),
      joint: await kind(marginal.predict(scenario, { mode: 'joint' })),
      step: await kind(marginal.predict(scenario.atStep ? scenario : scenario, { mode: 'marginal', current: 999 })),
    };
  });
  assert.match(kinds.notWeights, /^weights: not a safetensors file/);
  assert.match(kinds.missing, /^network: .*HTTP 404/);
  assert.match(kinds.backend, /^argument: unknown backend "quantum"/);
  assert.match(kinds.joint, /^mode: mode joint needs a joint model/);
  assert.match(kinds.step, /^scenario: step 999 is outside/);
  await page.close();
});
