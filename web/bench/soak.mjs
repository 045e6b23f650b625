// Many predictions in one page, memory watched (docs/reliability.md): the wasm
// module's linear memory and the JS heap after a warm-up and at the end; growth beyond
// 5% fails (exit 1). CALLS (default 1000) predictions per path; PATHS "cpu,webgpu".
//
//   cargo xtask soak      (with the native soak)

import { launch, demoUrl, newPage } from '../tests/browser.mjs';

const calls = Number(process.env.CALLS ?? 1000);
const paths = (process.env.PATHS ?? 'cpu,webgpu').split(',');
// A headless browser that stops answering (every process idle, the page's promise
// never settling; docs/reliability.md) is a stall of the harness, not of the predictor: the run is
// abandoned after this long and started again in a fresh browser (up to three times),
// saying how far the page had come and which requests were still open.
const STALL_MS = Number(process.env.STALL_MS ?? Math.max(120_000, calls * 200));
const ATTEMPTS = 3;
let failed = false;
for (const backend of paths) {
  let run = null;
  for (let attempt = 1; attempt <= ATTEMPTS && !run; attempt++) {
    const trace = { stage: 'launching the browser', open: new Set() };
    run = await soak(backend, trace);
    if (!run) {
      const open = [...trace.open].join(', ') || 'none';
      console.error(`${backend}: the browser stalled for ${STALL_MS / 1000} s (attempt ${attempt} of ${ATTEMPTS}) while ${trace.stage}; open requests: ${open}`);
    }
  }
  if (!run) {
    console.error(`${backend}: the browser stalled ${ATTEMPTS} times`);
    failed = true;
    continue;
  }
  const { r, problems } = run;
  const growth = (a, b) => (100 * (b - a)) / Math.max(a, 1);
  const wasm = growth(r.base.wasm, Math.max(r.peakWasm, r.end.wasm));
  const heap = growth(r.base.heap, r.end.heap);
  console.log(`${calls} calls on ${r.backend} in ${r.seconds.toFixed(1)} s: wasm memory ${(r.base.wasm / 1e6).toFixed(1)} MB after warm-up, peak ${(r.peakWasm / 1e6).toFixed(1)} MB (${wasm.toFixed(1)}%); JS heap ${(r.base.heap / 1e6).toFixed(1)} → ${(r.end.heap / 1e6).toFixed(1)} MB (${heap.toFixed(1)}%)`);
  if (wasm > 5 || heap > 5 || problems.length) {
    console.error(`memory grew or the page erred: ${problems.join('; ')}`);
    failed = true;
  }
}
process.exit(failed ? 1 : 0);

/** One soak in a fresh browser: its measurements, or null if the browser stalled
 * (`trace` then says how far it came). */
async function soak(backend, trace) {
  const browser = await launch({ webgpu: backend === 'webgpu', gc: true });
  let timer;
  const stalled = new Promise((resolve) => { timer = setTimeout(() => resolve(null), STALL_MS); });
  try {
    return await Promise.race([measure(browser, backend, trace), stalled]);
  } finally {
    clearTimeout(timer);
    await browser.close().catch(() => {});
  }
}

async function measure(browser, backend, trace) {
  const { page, problems } = await newPage(browser);
  const path = (r) => new URL(r.url()).pathname;
  page.on('request', (r) => trace.open.add(path(r)));
  page.on('requestfinished', (r) => trace.open.delete(path(r)));
  page.on('requestfailed', (r) => trace.open.delete(path(r)));
  page.on('console', (m) => {
    if (m.text().startsWith('soak: ')) trace.stage = m.text().slice(6);
  });
  trace.stage = 'loading the page';
  await page.goto(new URL('embed-test.html', demoUrl).href);
  trace.stage = 'importing the module';
  const r = await page.evaluate(async ({ backend, calls }) => {
    const { Predictor, loadScenarioUrl, wasmMemoryBytes } = await import('./prospect.js');
    console.log('soak: loading the weights');
    const predictor = await Predictor.create({ weights: 'weights/joint.safetensors', backend });
    console.log('soak: loading the scenarios');
    const names = await (await fetch('scenarios/index.json')).json();
    // All at once, as a dashboard would: twenty parallel requests are where the
    // server of xtask once left one unanswered (docs/reliability.md).
    const scenes = await Promise.all(names.map((n) => loadScenarioUrl(`scenarios/${n}`)));
    console.log('soak: predicting');
    // The JS heap after a full collection: what is still held, not what awaits the GC.
    const heap = () => {
      globalThis.gc?.();
      return performance.memory?.usedJSHeapSize ?? 0;
    };
    const warmup = Math.min(100, calls);
    let base = null;
    let peakWasm = 0;
    // JS heap samples after a collection, every 10 calls past the warm-up: the floor of
    // the first five against the floor of the last five (a leak raises the floor; a
    // collection's timing only moves single samples).
    const samples = [];
    const started = performance.now();
    for (let i = 0; i < calls; i++) {
      const p = await predictor.predict(scenes[i % scenes.length]);
      if (p.pairs.length !== 6) throw new Error(`call ${i}: ${p.pairs.length} pairs`);
      if (i + 1 === warmup) base = { wasm: wasmMemoryBytes() };
      if (i >= warmup) peakWasm = Math.max(peakWasm, wasmMemoryBytes());
      if (i + 1 >= warmup && (i + 1 - warmup) % 10 === 0) samples.push(heap());
    }
    const floor = (xs) => Math.min(...xs);
    base.heap = floor(samples.slice(0, 5));
    return { backend: predictor.backend, seconds: (performance.now() - started) / 1000, base, end: { wasm: wasmMemoryBytes(), heap: floor(samples.slice(-5)) }, peakWasm };
  }, { backend, calls });
  return { r, problems };
}
