// The predictor in real Chromium on both paths — WebGPU (SwiftShader) and, in a
// browser launched without WebGPU, the wasm CPU backend — against the native CPU
// backend's predictions of the same scenes (made by `prospect predict` here), by the
// parity rules (`prospect compare`). And the fallback when the GPU device is lost.

import { test, after } from 'node:test';
import assert from 'node:assert/strict';
import { compareWithNative, gate, launch, newPage, demoUrl } from './browser.mjs';

const skip = gate(test, assert);
const browsers = [];
after(async () => { await Promise.all(browsers.map((b) => b.close())); });

/** Every demo scene predicted in the page with `weights` on `backend`. */
async function predictAll(page, backend, weights, mode) {
  await page.goto(new URL('embed-test.html', demoUrl).href);
  return page.evaluate(async ({ backend, weights, mode }) => {
    const { Predictor, loadScenarioUrl } = await import('./prospect.js');
    const predictor = await Predictor.create({ weights, backend });
    const names = await (await fetch('scenarios/index.json')).json();
    const out = [];
    for (const name of names) {
      const p = await predictor.predict(await loadScenarioUrl(`scenarios/${name}`), { mode });
      out.push({ json: p.json, backend: p.backend, latencyMs: p.latencyMs });
    }
    return { used: predictor.backend, out };
  }, { backend, weights, mode });
}

for (const webgpu of [true, false]) {
  const path = webgpu ? 'WebGPU' : 'the wasm CPU backend';
  test(`predictions on ${path} equal the native CPU backend's`, { skip }, async () => {
    const browser = await launch({ webgpu });
    browsers.push(browser);
    const { page, problems, warnings } = await newPage(browser);
    for (const [weights, mode] of [['weights/joint.safetensors', 'joint'], ['weights/joint.safetensors', 'marginal'], ['weights/marginal.safetensors', 'marginal']]) {
      const { used, out } = await predictAll(page, 'auto', weights, mode);
      assert.equal(used, webgpu ? 'webgpu' : 'cpu', `auto picks ${webgpu ? 'WebGPU' : 'the CPU backend'}`);
      assert.ok(out.every((p) => p.backend === used));
      const summary = compareWithNative(mode, weights, out);
      console.log(`${path}, ${weights} ${mode}: ${summary.trim()}`);
      assert.match(summary, / 0 disagree;/);
    }
    if (!webgpu) {
      assert.ok(warnings.some((w) => /WebGPU unavailable/.test(w)), `the reason for the CPU path is in the console: ${warnings.join(' | ')}`);
    }
    assert.deepEqual(problems.filter((p) => !/adapter/i.test(p)), []);
    await page.close();
  });
}

test('a lost GPU device falls back to the CPU backend with the reason in the console', { skip }, async () => {
  const browser = await launch({ webgpu: true });
  browsers.push(browser);
  const { page, warnings } = await newPage(browser);
  await page.goto(new URL('embed-test.html', demoUrl).href);
  const result = await page.evaluate(async () => {
    const { Predictor, loadScenarioUrl } = await import('./prospect.js');
    const predictor = await Predictor.create({ weights: 'weights/joint.safetensors', backend: 'auto' });
    const names = await (await fetch('scenarios/index.json')).json();
    const scene = await loadScenarioUrl(`scenarios/${names[0]}`);
    const before = await predictor.predict(scene);
    predictor.destroyGpuDevice();
    const after = await predictor.predict(scene);
    return { first: before.backend, second: after.backend, now: predictor.backend, same: before.json === after.json, pairs: after.pairs.length };
  });
  assert.equal(result.first, 'webgpu');
  assert.equal(result.second, 'cpu');
  assert.equal(result.now, 'cpu');
  assert.equal(result.pairs, 6);
  assert.ok(warnings.some((w) => /WebGPU backend failed/.test(w)), warnings.join(' | '));
  await page.close();
});
