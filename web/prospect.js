// ProspectNet in the browser: a small promise-based API over the wasm binding
// (docs/embedding.md). Every failure is a rejected promise carrying an Error whose
// `kind` says what failed ("scenario", "weights", "gpu", "mode", "argument",
// "network") and whose message is the text the `prospect` CLI prints.

import init, { Predictor as WasmPredictor, Scenario, version as wasmVersion } from './pkg/prospect_wasm.js';

let ready = null;
let exports = null;

/** Loads the wasm module once; resolves to its version string. */
export function initProspect() {
  ready ??= init().then((e) => {
    exports = e;
    return wasmVersion();
  });
  return ready;
}

/** Bytes of the wasm module's linear memory (for soak tests; 0 before it loads). */
export function wasmMemoryBytes() {
  return exports?.memory?.buffer?.byteLength ?? 0;
}

/** An Error with a kind, as the wasm binding throws them. */
export function prospectError(kind, message) {
  const e = new Error(message);
  e.name = 'ProspectError';
  e.kind = kind;
  return e;
}

function asError(e, kind = 'internal') {
  if (e instanceof Error) {
    e.kind ??= kind;
    return e;
  }
  return prospectError(kind, typeof e === 'string' ? e : (e?.message ?? String(e)));
}

/** Parses and validates scenario JSON text. */
export async function loadScenarioText(text) {
  await initProspect();
  if (typeof text !== 'string') throw prospectError('argument', 'scenario must be JSON text');
  try {
    return new LoadedScenario(new Scenario(text));
  } catch (e) {
    throw asError(e, 'scenario');
  }
}

/** `fetch(url)`, its failures as errors of kind `network`. */
async function fetchOk(url) {
  let response;
  try {
    response = await fetch(url);
  } catch (e) {
    throw prospectError('network', `${url}: ${asError(e).message}`);
  }
  if (!response.ok) throw prospectError('network', `${url}: HTTP ${response.status}`);
  return response;
}

/** Fetches, parses and validates a scenario JSON file. */
export async function loadScenarioUrl(url) {
  return loadScenarioText(await (await fetchOk(url)).text());
}

export class LoadedScenario {
  constructor(inner) {
    this.inner = inner;
    this.summary = JSON.parse(inner.summaryJson());
  }
  get id() { return this.summary.scenario_id; }
  /** The steps a replay can make current (both agents of the pair valid). */
  get replaySteps() { return this.summary.replay_steps; }
  /** SVG markup; frame is "agent-a" or "world". */
  svg({ frame = 'agent-a', width, height } = {}) {
    try {
      return this.inner.renderSvg(frame, width, height);
    } catch (e) {
      throw asError(e, 'scenario');
    }
  }
  /** The scene replayed so that `step` is the current step. */
  atStep(step) {
    try {
      return new LoadedScenario(this.inner.atStep(step));
    } catch (e) {
      throw asError(e, 'scenario');
    }
  }
  /** Predictions side by side, one titled panel each (core's renderer). */
  predictionsSvg(panels, { frame = 'agent-a', width, height } = {}) {
    try {
      return this.inner.renderPredictionsSvg(panels.map((p) => p.title), panels.map((p) => p.prediction.json), frame, width, height);
    } catch (e) {
      throw asError(e, 'scenario');
    }
  }
  /** minADE / minFDE / miss at 3, 5 and 8 s against this scene's truth (null: unknown). */
  metrics(prediction) {
    try {
      return this.inner.metrics(prediction.json);
    } catch (e) {
      throw asError(e, 'scenario');
    }
  }
}

async function weightBytes(weights) {
  if (weights instanceof ArrayBuffer) return new Uint8Array(weights);
  if (ArrayBuffer.isView(weights)) return new Uint8Array(weights.buffer, weights.byteOffset, weights.byteLength);
  if (typeof weights === 'string' || weights instanceof URL) {
    return new Uint8Array(await (await fetchOk(weights)).arrayBuffer());
  }
  throw prospectError('argument', 'weights must be an ArrayBuffer, a typed array or a URL');
}

/** A ProspectNet model in the page. */
export class Predictor {
  /**
   * `await Predictor.create({ weights, backend })`: `weights` an ArrayBuffer, a typed
   * array or a URL of a `.safetensors` file; `backend` "auto" (WebGPU when available,
   * else the CPU backend), "webgpu" or "cpu".
   */
  static async create({ weights, backend = 'auto' } = {}) {
    await initProspect();
    const bytes = await weightBytes(weights);
    try {
      return new Predictor(await WasmPredictor.create(bytes, backend));
    } catch (e) {
      throw asError(e, 'weights');
    }
  }

  constructor(inner) {
    this.inner = inner;
    // One prediction at a time: callers (several views sharing one predictor) queue.
    this.queue = Promise.resolve();
  }

  /** "webgpu" or "cpu": where the next prediction runs. */
  get backend() { return this.inner.backend; }

  /** "joint" or "marginal": what the weights hold. */
  get stage() { return this.inner.stage; }

  /**
   * K joint pairs (typed arrays of world coordinates, scores) and each agent's N
   * candidates; `mode` "joint", "marginal" or "marginal-pool", `current` a replay step
   * (Scenario.atStep). The result also carries `latencyMs`.
   */
  async predict(scenario, { mode = 'joint', current } = {}) {
    const loaded = scenario instanceof LoadedScenario ? scenario : await loadScenarioText(typeof scenario === 'string' ? scenario : JSON.stringify(scenario));
    const run = this.queue.then(async () => {
      const started = performance.now();
      const prediction = await this.inner.predict(loaded.inner, mode, current);
      prediction.latencyMs = performance.now() - started;
      return prediction;
    });
    this.queue = run.catch(() => {});
    try {
      return await run;
    } catch (e) {
      throw asError(e, 'scenario');
    }
  }

  /** Destroys the WebGPU device, as a lost device would be (tests of the fallback). */
  destroyGpuDevice() { this.inner.destroyGpuDevice(); }

  free() { this.inner.free(); }
}

/** What WebGPU offers here: { available, description, fallback } (never rejects). */
export async function gpuInfo() {
  if (!('gpu' in navigator)) return { available: false, description: 'navigator.gpu is missing' };
  try {
    const adapter = await navigator.gpu.requestAdapter();
    if (!adapter) return { available: false, description: 'no WebGPU adapter' };
    const info = adapter.info ?? {};
    const description = [info.vendor, info.architecture, info.description].filter(Boolean).join(' ') || 'adapter';
    return { available: true, description, fallback: Boolean(info.isFallbackAdapter ?? adapter.isFallbackAdapter) };
  } catch (e) {
    return { available: false, description: asError(e).message };
  }
}
