// The demo page: the bundled scenarios, each predicted at once by the shipped marginal
// and joint models, drawn side by side by core's renderer (the pictures of
// `prospect render --predictions`); a scrubber replays the scene, re-predicting at
// every 0.1 s step; the metrics of what is shown against the ground truth known at
// that step. For automation: body[data-state] is "loading", then "ready" once the
// first prediction is drawn (or "error"); body[data-backend] is the backend used.

import { initProspect, loadScenarioText, loadScenarioUrl, gpuInfo, Predictor } from './prospect.js';

const $ = (id) => document.getElementById(id);
const MODELS = [
  { title: 'Marginal', weights: 'weights/marginal.safetensors', mode: 'marginal' },
  { title: 'Joint', weights: 'weights/joint.safetensors', mode: 'joint' },
];
const state = { scenario: null, step: 10, predictors: null, shown: null, request: 0 };
window.prospectTimings = { start: performance.timeOrigin, firstPrediction: null, predictions: [] };

function showError(message) {
  const box = $('error');
  box.textContent = message;
  box.hidden = !message;
}

function rows(table, entries) {
  table.replaceChildren(...entries.map((cells, i) => {
    const tr = document.createElement('tr');
    cells.forEach((c) => {
      const cell = document.createElement(i === 0 && table.id === 'metrics' ? 'th' : 'td');
      cell.textContent = c;
      tr.append(cell);
    });
    return tr;
  }));
}

function drawSummary() {
  const s = state.scenario.summary;
  const table = $('summary');
  table.replaceChildren(...[
    ['id', s.scenario_id],
    ['source', `${s.source} · ${s.network}`],
    ['pair', `A = ${s.interactive_pair[0]}, B = ${s.interactive_pair[1]}`],
    ['interaction', s.interaction ?? '—'],
    ['future', s.has_future ? `yes (${s.steps} steps)` : `no (${s.steps} history steps)`],
    ['objects', `${s.tracks} (${s.tracks_valid_now} at the current step)`],
    ['lanes', String(s.lanes)],
  ].map(([k, v]) => {
    const tr = document.createElement('tr');
    const th = document.createElement('th');
    const td = document.createElement('td');
    th.textContent = k;
    td.textContent = v;
    tr.append(th, td);
    return tr;
  }));
}

const fmt = (v, unit = '') => (v === null || v === undefined ? '—' : `${v.toFixed(2)}${unit}`);

function drawPrediction() {
  const shown = state.shown;
  if (!shown) return;
  const frame = $('frame-select').value;
  $('view').innerHTML = shown.scene.predictionsSvg(shown.panels, { frame, width: 640, height: 520 });
  $('view').dataset.scenarioId = state.scenario.id;
  $('view').dataset.step = String(shown.step);
  const header = ['', ...[3, 5, 8].map((s) => `${s} s`)];
  const table = [header];
  for (const panel of shown.panels) {
    let metrics = null;
    try {
      metrics = shown.scene.summary.has_future ? shown.scene.metrics(panel.prediction) : null;
    } catch {
      metrics = null;
    }
    const at = (key, unit) => [3, 5, 8].map((sec) => {
      const m = metrics?.find((x) => x.seconds === sec);
      if (key === 'miss') return m && m.miss !== null ? (m.miss ? 'miss' : 'hit') : '—';
      return fmt(m?.[key] ?? null, unit);
    });
    table.push([`${panel.title} minADE`, ...at('minADE', ' m')]);
    table.push([`${panel.title} minFDE`, ...at('minFDE', ' m')]);
    table.push([`${panel.title} miss`, ...at('miss')]);
  }
  rows($('metrics'), table);
  const latency = shown.panels.map((p) => `${p.title} ${p.prediction.latencyMs.toFixed(0)} ms on ${p.prediction.backend}`).join(' · ');
  $('latency').textContent = `t = ${((shown.step - 10) / 10).toFixed(1)} s · ${latency}`;
}

/** Predicts the current scenario at the scrubber's step with both models, then draws. */
async function predict() {
  const request = ++state.request;
  const step = state.step;
  const scene = step === 10 ? state.scenario : state.scenario.atStep(step);
  const panels = [];
  for (const [i, model] of MODELS.entries()) {
    const prediction = await state.predictors[i].predict(state.scenario, { mode: model.mode, current: step });
    panels.push({ title: model.title, prediction });
    window.prospectTimings.predictions.push(prediction.latencyMs);
  }
  if (request !== state.request) return; // a newer step or scenario won
  state.shown = { scene, step, panels };
  document.body.dataset.backend = state.predictors[1].backend;
  $('backend').textContent = `models on ${state.predictors.map((p) => p.backend).join(' / ')}`;
  drawPrediction();
  document.dispatchEvent(new CustomEvent('prospect-predicted', { detail: { step, panels } }));
}

async function show(loading, item) {
  try {
    const scenario = await loading;
    const steps = scenario.replaySteps.filter((t) => t >= 10);
    if (!steps.length) throw new Error(`${scenario.id}: agent A or B is not valid at the current step`);
    state.scenario = scenario;
    state.step = 10;
    const scrubber = $('scrubber');
    scrubber.min = '10';
    scrubber.max = String(Math.max(...steps));
    scrubber.value = '10';
    $('step-label').textContent = 't = 0.0 s';
    showError('');
    document.querySelectorAll('#scenario-list li').forEach((li) => li.classList.toggle('selected', li === item));
    drawSummary();
    await predict();
  } catch (e) {
    showError(e.message);
  }
}

async function openFile(file) {
  const text = await file.text();
  await show(loadScenarioText(text).catch((e) => { throw new Error(`${file.name}: ${e.message}`); }), null);
}

async function scrubTo(step) {
  if (!state.scenario) return;
  if (!state.scenario.replaySteps.includes(step)) {
    showError(`step ${step}: agent A or B is not valid there`);
    return;
  }
  state.step = step;
  $('scrubber').value = String(step);
  $('step-label').textContent = `t = ${((step - 10) / 10).toFixed(1)} s`;
  try {
    showError('');
    await predict();
  } catch (e) {
    showError(e.message);
  }
}

let playing = null;
function togglePlay() {
  if (playing) {
    playing.stop = true;
    playing = null;
    $('play').textContent = '▶ replay';
    return;
  }
  const run = { stop: false };
  playing = run;
  $('play').textContent = '❚❚ pause';
  (async () => {
    const max = Number($('scrubber').max);
    for (let t = Number($('scrubber').value); t <= max && !run.stop; t++) {
      await scrubTo(t);
      await new Promise((r) => setTimeout(r, 100));
    }
    if (playing === run) togglePlay();
  })();
}

async function main() {
  const version = await initProspect();
  $('wasm-version').textContent = version;
  $('wasm-version').classList.add('ok');
  gpuInfo().then((gpu) => {
    const badge = $('gpu-status');
    badge.textContent = gpu.available ? `WebGPU: ${gpu.description}${gpu.fallback ? ' (software)' : ''}` : `WebGPU unavailable: ${gpu.description}`;
    badge.classList.add(gpu.available ? 'ok' : 'warn');
  });
  const backend = new URLSearchParams(location.search).get('backend') ?? 'auto';
  const [names, ...predictors] = await Promise.all([
    fetch('scenarios/index.json').then((r) => r.json()),
    ...MODELS.map((m) => Predictor.create({ weights: m.weights, backend })),
  ]);
  state.predictors = predictors;
  $('backend').classList.add('ok');
  const list = $('scenario-list');
  const items = names.map((name) => {
    const li = document.createElement('li');
    li.textContent = name.replace(/\.json$/, '');
    li.dataset.file = name;
    li.addEventListener('click', () => show(loadScenarioUrl(`scenarios/${name}`), li));
    list.append(li);
    return li;
  });
  items.forEach(async (li) => {
    try {
      const s = await loadScenarioUrl(`scenarios/${li.dataset.file}`);
      const kind = document.createElement('span');
      kind.className = 'kind';
      kind.textContent = `${(s.summary.interaction ?? 'unlabelled').replaceAll('_', ' ')} · ${s.summary.tracks} objects`;
      li.append(kind);
    } catch (e) {
      li.title = e.message;
    }
  });
  $('frame-select').addEventListener('change', drawPrediction);
  $('scrubber').addEventListener('input', (e) => scrubTo(Number(e.target.value)));
  $('play').addEventListener('click', togglePlay);
  $('file-input').addEventListener('change', (e) => e.target.files[0] && openFile(e.target.files[0]));
  const view = $('view');
  view.addEventListener('dragover', (e) => { e.preventDefault(); view.classList.add('dragging'); });
  view.addEventListener('dragleave', () => view.classList.remove('dragging'));
  view.addEventListener('drop', (e) => {
    e.preventDefault();
    view.classList.remove('dragging');
    if (e.dataTransfer.files[0]) openFile(e.dataTransfer.files[0]);
  });
  if (!items.length) throw new Error('no bundled scenarios');
  await show(loadScenarioUrl(`scenarios/${items[0].dataset.file}`), items[0]);
  if (!state.shown) throw new Error($('error').textContent || 'the first scenario could not be predicted');
  window.prospectTimings.firstPrediction = performance.now();
  document.body.dataset.ready = 'true';
  document.body.dataset.state = 'ready';
}

// The page's API, for scripts and tests: the same promises the UI uses.
window.prospect = { initProspect, loadScenarioText, loadScenarioUrl, gpuInfo, Predictor, state, scrubTo };

main().catch((e) => {
  showError(`the demo failed to start: ${e.message}`);
  document.body.dataset.ready = 'error';
  document.body.dataset.state = 'error';
});
