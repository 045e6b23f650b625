// The demo's latency in headless Chromium on the wasm CPU path (docs/perf.md):
// the time from the start of page load to the first drawn prediction, and the median
// of 40 predictions of the joint model while the scrubber replays the first scene.
//
//   cargo xtask bench-web        (builds the wasm, serves the demo, runs this)

import { launch, demoUrl, newPage } from '../tests/browser.mjs';

const runs = Number(process.env.RUNS ?? 3);
const results = [];
const browser = await launch({ webgpu: false });
for (let run = 0; run < runs; run++) {
  const { page } = await newPage(browser);
  await page.goto(new URL('?backend=cpu', demoUrl).href);
  await page.waitForFunction(() => document.body.dataset.state === 'ready', null, { timeout: 60_000 });
  const first = await page.evaluate(() => window.prospectTimings.firstPrediction);
  const latencies = await page.evaluate(async () => {
    const { Predictor, loadScenarioUrl } = window.prospect;
    const predictor = window.prospect.state.predictors[1];
    const scene = window.prospect.state.scenario;
    const out = [];
    const steps = scene.replaySteps.filter((t) => t >= 10).slice(0, 40);
    for (const t of steps) out.push((await predictor.predict(scene, { mode: 'joint', current: t })).latencyMs);
    return out;
  });
  latencies.sort((a, b) => a - b);
  results.push({ firstPredictionMs: first, medianPredictionMs: latencies[Math.floor(latencies.length / 2)], predictions: latencies.length, backend: await page.evaluate(() => document.body.dataset.backend) });
  await page.close();
}
await browser.close();
const median = (xs) => xs.slice().sort((a, b) => a - b)[Math.floor(xs.length / 2)];
const summary = {
  browser: 'headless Chromium, no WebGPU (the wasm CPU backend, simd128)',
  runs: results,
  firstPredictionMs: median(results.map((r) => r.firstPredictionMs)),
  medianPredictionMs: median(results.map((r) => r.medianPredictionMs)),
};
console.log(JSON.stringify(summary, null, 2));
