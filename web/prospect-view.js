// <prospect-view>: a ProspectNet prediction of one scenario, for dashboards
// (docs/embedding.md). Views on one page share one predictor per weights file.
//
//   <script type="module" src="prospect-view.js"></script>
//   <prospect-view src="scenarios/a.json" model="weights/joint.safetensors"
//                  mode="joint" current="10"></prospect-view>
//
// Attributes: src (scenario JSON URL, required), model (weights URL; default the
// shipped joint model), mode ("joint" | "marginal" | "marginal-pool"; default the weights' stage),
// current (the replay step; default 10), frame ("agent-a" | "world"), width, height,
// backend ("auto" | "webgpu" | "cpu", for the view's predictor). Events: `prediction`
// (detail: the Prediction) and `error` (detail: the Error, with its `kind`); both
// bubble. data-state is "loading", "ready" or "error"; data-backend the backend used.

import { Predictor, loadScenarioUrl, prospectError } from './prospect.js';

const predictors = new Map();

/** One predictor per (weights URL, backend) for the whole page. */
export function sharedPredictor(model, backend = 'auto') {
  const key = `${new URL(model, document.baseURI)}|${backend}`;
  if (!predictors.has(key)) {
    const created = Predictor.create({ weights: model, backend });
    created.catch(() => predictors.delete(key)); // a failed load may be retried
    predictors.set(key, created);
  }
  return predictors.get(key);
}

function integer(value, name, fallback) {
  if (value === null) return fallback;
  if (!/^\d+$/.test(value.trim())) throw prospectError('argument', `<prospect-view> ${name}="${value}": expected a whole number`);
  return Number(value);
}

export class ProspectView extends HTMLElement {
  static observedAttributes = ['src', 'model', 'mode', 'current', 'frame', 'width', 'height', 'backend'];

  constructor() {
    super();
    this.token = 0;
    this.scheduled = false;
  }

  connectedCallback() { this.schedule(); }

  attributeChangedCallback() { if (this.isConnected) this.schedule(); }

  /** Several attribute changes in one task make one prediction. */
  schedule() {
    if (this.scheduled) return;
    this.scheduled = true;
    queueMicrotask(() => {
      this.scheduled = false;
      this.render();
    });
  }

  async render() {
    const token = ++this.token;
    this.dataset.state = 'loading';
    try {
      const src = this.getAttribute('src');
      if (!src) throw prospectError('argument', '<prospect-view> needs a src attribute (the URL of a scenario JSON file)');
      const model = this.getAttribute('model') ?? 'weights/joint.safetensors';
      const frame = this.getAttribute('frame') ?? 'agent-a';
      if (!['agent-a', 'world'].includes(frame)) throw prospectError('argument', `<prospect-view> frame="${frame}": use "agent-a" or "world"`);
      const current = integer(this.getAttribute('current'), 'current', 10);
      const width = integer(this.getAttribute('width'), 'width', 480);
      const height = integer(this.getAttribute('height'), 'height', 400);
      const [scenario, predictor] = await Promise.all([loadScenarioUrl(src), sharedPredictor(model, this.getAttribute('backend') ?? 'auto')]);
      const mode = this.getAttribute('mode') ?? predictor.stage;
      if (!['joint', 'marginal', 'marginal-pool'].includes(mode)) throw prospectError('argument', `<prospect-view> mode="${mode}": use "joint", "marginal" or "marginal-pool"`);
      const scene = current === 10 ? scenario : scenario.atStep(current);
      const prediction = await predictor.predict(scenario, { mode, current });
      if (token !== this.token) return; // newer attributes won
      this.innerHTML = scene.predictionsSvg([{ title: `${mode} · t = ${((current - 10) / 10).toFixed(1)} s`, prediction }], { frame, width, height });
      this.dataset.state = 'ready';
      this.dataset.backend = prediction.backend;
      this.dataset.scenarioId = prediction.scenarioId;
      this.dispatchEvent(new CustomEvent('prediction', { detail: prediction, bubbles: true }));
    } catch (error) {
      if (token !== this.token) return;
      this.dataset.state = 'error';
      const box = document.createElement('div');
      box.className = 'prospect-view-error';
      box.setAttribute('role', 'alert');
      box.textContent = error.message;
      this.replaceChildren(box);
      this.dispatchEvent(new CustomEvent('error', { detail: error, bubbles: true }));
    }
  }
}

customElements.define('prospect-view', ProspectView);
