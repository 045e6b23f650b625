// The embeddable <prospect-view>: three views on one dashboard each predict, sharing
// one predictor per model; attributes re-predict; bad attributes give an error event.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { demoUrl, gate, launch, newPage, screenshot } from './browser.mjs';

const skip = gate(test, assert);

let browser;
before(async () => { if (!skip) browser = await launch(); });
after(async () => { await browser?.close(); });

test('three views on the dashboard each predict', { skip }, async () => {
  const { page, problems } = await newPage(browser);
  await page.goto(new URL('embed.html', demoUrl).href);
  await page.waitForFunction(() => [...document.querySelectorAll('prospect-view')].every((v) => v.dataset.state === 'ready' || v.dataset.state === 'error'), null, { timeout: 60_000 });
  const states = await page.$$eval('prospect-view', (views) => views.map((v) => [v.id, v.dataset.state, v.dataset.backend, v.querySelector('svg') !== null]));
  assert.deepEqual(states, [
    ['view-1', 'ready', 'webgpu', true],
    ['view-2', 'ready', 'webgpu', true],
    ['view-3', 'ready', 'webgpu', true],
  ]);
  const log = await page.textContent('#log');
  assert.equal(log.trim().split('\n').length, 3, log);
  assert.match(log, /view-3: 6 pairs of .* on webgpu/);
  await screenshot(page, 'embed-dashboard');
  assert.deepEqual(problems, []);

  // Changing an attribute re-predicts; a bad one is an error event with a kind.
  const again = await page.evaluate(() => new Promise((resolve) => {
    const view = document.getElementById('view-1');
    view.addEventListener('prediction', (e) => resolve(`${e.detail.current}:${e.detail.pairs.length}`), { once: true });
    view.setAttribute('current', '25');
  }));
  assert.equal(again, '25:6');
  const failure = await page.evaluate(() => new Promise((resolve) => {
    const view = document.getElementById('view-2');
    view.addEventListener('error', (e) => resolve(`${e.detail.kind}: ${e.detail.message}`), { once: true });
    view.setAttribute('current', 'soon');
  }));
  assert.equal(failure, 'argument: <prospect-view> current="soon": expected a whole number');
  assert.equal(await page.getAttribute('#view-2', 'data-state'), 'error');
  // Every attribute is checked, and a view recovers when its attributes are fixed.
  const outcomes = await page.evaluate(async () => {
    const one = (attrs) => new Promise((resolve) => {
      const view = document.createElement('prospect-view');
      view.addEventListener('error', (e) => { resolve(`${e.detail.kind}: ${e.detail.message}`); view.remove(); }, { once: true });
      view.addEventListener('prediction', () => { resolve('predicted'); view.remove(); }, { once: true });
      for (const [k, v] of Object.entries(attrs)) view.setAttribute(k, v);
      document.body.append(view);
    });
    const src = document.getElementById('view-1').getAttribute('src');
    return [
      await one({}),
      await one({ src, mode: 'sideways' }),
      await one({ src, frame: 'up' }),
      await one({ src: 'scenarios/none.json' }),
      await one({ src, model: 'weights/none.safetensors' }),
      await one({ src, current: '999' }),
      await one({ src, model: 'weights/marginal.safetensors', mode: 'joint' }),
    ];
  });
  assert.match(outcomes[0], /^argument: <prospect-view> needs a src attribute/);
  assert.match(outcomes[1], /^argument: <prospect-view> mode="sideways"/);
  assert.match(outcomes[2], /^argument: <prospect-view> frame="up"/);
  assert.match(outcomes[3], /^network: .*HTTP 404/);
  assert.match(outcomes[4], /^network: .*HTTP 404/);
  assert.match(outcomes[5], /^scenario: step 999 is outside/);
  assert.match(outcomes[6], /^mode: mode joint needs a joint model/);
  const fixed = await page.evaluate(() => new Promise((resolve) => {
    const view = document.getElementById('view-2');
    view.addEventListener('prediction', () => resolve(view.dataset.state), { once: true });
    view.setAttribute('current', '12');
  }));
  assert.equal(fixed, 'ready');
  await page.close();
});
