// The demo page: bundled scenarios in a list, the selected one drawn as in the paper.

import { initProspect, loadScenarioText, loadScenarioUrl, gpuInfo } from './prospect.js';

const $ = (id) => document.getElementById(id);
const state = { current: null };

function showError(message) {
  const box = $('error');
  box.textContent = message;
  box.hidden = !message;
}

function draw() {
  if (!state.current) return;
  $('view').innerHTML = state.current.svg({ frame: $('frame-select').value });
  $('view').dataset.scenarioId = state.current.id;
  const s = state.current.summary;
  const rows = [
    ['id', s.scenario_id],
    ['source', `${s.source} · ${s.network}`],
    ['pair', `A = ${s.interactive_pair[0]}, B = ${s.interactive_pair[1]}`],
    ['interaction', s.interaction ?? '—'],
    ['future', s.has_future ? `yes (${s.steps} steps)` : `no (${s.steps} history steps)`],
    ['objects', `${s.tracks} (${s.tracks_valid_now} at the current step)`],
    ['lanes', String(s.lanes)],
  ];
  const table = $('summary');
  table.replaceChildren(...rows.map(([k, v]) => {
    const tr = document.createElement('tr');
    const th = document.createElement('th');
    const td = document.createElement('td');
    th.textContent = k;
    td.textContent = v;
    tr.append(th, td);
    return tr;
  }));
}

async function show(loading, item) {
  try {
    state.current = await loading;
    showError('');
    document.querySelectorAll('#scenario-list li').forEach((li) => li.classList.toggle('selected', li === item));
    draw();
  } catch (e) {
    showError(e.message);
  }
}

async function openFile(file) {
  const text = await file.text();
  await show(loadScenarioText(text).catch((e) => { throw new Error(`${file.name}: ${e.message}`); }), null);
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

  const names = await (await fetch('scenarios/index.json')).json();
  const list = $('scenario-list');
  const items = names.map((name) => {
    const li = document.createElement('li');
    li.textContent = name.replace(/\.json$/, '');
    li.dataset.file = name;
    li.addEventListener('click', () => show(loadScenarioUrl(`scenarios/${name}`), li));
    list.append(li);
    return li;
  });
  // Label each entry with its interaction kind once loaded (cheap: the files are small).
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

  $('frame-select').addEventListener('change', draw);
  $('file-input').addEventListener('change', (e) => e.target.files[0] && openFile(e.target.files[0]));
  const view = $('view');
  view.addEventListener('dragover', (e) => { e.preventDefault(); view.classList.add('dragging'); });
  view.addEventListener('dragleave', () => view.classList.remove('dragging'));
  view.addEventListener('drop', (e) => {
    e.preventDefault();
    view.classList.remove('dragging');
    if (e.dataTransfer.files[0]) openFile(e.dataTransfer.files[0]);
  });

  if (items.length) await show(loadScenarioUrl(`scenarios/${items[0].dataset.file}`), items[0]);
  document.body.dataset.ready = 'true';
}

// The page's API, for scripts and tests: same promises the UI uses.
window.prospect = { initProspect, loadScenarioText, loadScenarioUrl, gpuInfo };

main().catch((e) => {
  showError(`the demo failed to start: ${e.message}`);
  document.body.dataset.ready = 'error';
});
