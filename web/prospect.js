// ProspectNet in the browser: a small promise-based API over the wasm binding.
// Every failure is a rejected promise carrying a readable Error message, the same
// text the `prospect` CLI prints.

import init, { Scenario, version as wasmVersion } from './pkg/prospect_wasm.js';

let ready = null;

/** Loads the wasm module once; resolves to its version string. */
export function initProspect() {
  ready ??= init().then(() => wasmVersion());
  return ready;
}

function asError(e) {
  return e instanceof Error ? e : new Error(typeof e === 'string' ? e : (e?.message ?? String(e)));
}

/** Parses and validates scenario JSON text. */
export async function loadScenarioText(text) {
  await initProspect();
  if (typeof text !== 'string') throw new Error('scenario must be JSON text');
  try {
    return new LoadedScenario(new Scenario(text));
  } catch (e) {
    throw asError(e);
  }
}

/** Fetches, parses and validates a scenario JSON file. */
export async function loadScenarioUrl(url) {
  const response = await fetch(url);
  if (!response.ok) throw new Error(`${url}: HTTP ${response.status}`);
  return loadScenarioText(await response.text());
}

export class LoadedScenario {
  constructor(inner) {
    this.inner = inner;
    this.summary = JSON.parse(inner.summaryJson());
  }
  get id() { return this.summary.scenario_id; }
  /** SVG markup; frame is "agent-a" or "world". */
  svg({ frame = 'agent-a', width, height } = {}) {
    try {
      return this.inner.renderSvg(frame, width, height);
    } catch (e) {
      throw asError(e);
    }
  }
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
