//! The browser binding: scenarios (parse, validate, replay, draw, score) and the
//! ProspectNet predictor on WebGPU or on the CPU backend.
//!
//! Every error reaches JavaScript as an `Error` whose `name` is `"ProspectError"`,
//! whose `kind` says what failed (`scenario`, `weights`, `gpu`, `mode`, `argument`)
//! and whose message is the text the CLI prints. The JS wrapper in `web/prospect.js`
//! turns calls into promises.

use std::cell::RefCell;
use std::rc::Rc;

use js_sys::{Array, Float64Array, Object, Promise, Reflect};
use prospect_core::cpu::CpuBackend;
use prospect_core::metrics::MetricsConfig;
use prospect_core::metrics::eval::{PredictionRecord, group_of};
use prospect_core::model::{Mode, Model, PredictError, Weights};
use prospect_core::render::{RenderOptions, ViewFrame, render_predictions_svg, render_svg};
use prospect_core::scenario::{CURRENT_STEP, Scenario as CoreScenario};
use prospect_wgsl_kernels::GpuBackend;
use serde::Serialize;
use wasm_bindgen::prelude::*;
use wasm_bindgen_futures::future_to_promise;

#[wasm_bindgen(typescript_custom_section)]
const TYPES: &'static str = r#"
/** One predicted pair: its score and both agents' 80 points (x0, y0, x1, y1, …, world metres). */
export interface PredictedPair { score: number; trajectories: [Float64Array, Float64Array]; }
/** One agent's N candidates: probabilities and N × 80 points (x, y interleaved). */
export interface AgentCandidates { trackId: number; probs: Float64Array; trajectories: Float64Array; }
export interface Prediction {
  scenarioId: string;
  agentIds: [number, number];
  mode: "joint" | "marginal";
  /** The step that was the current step (10 unless replayed). */
  current: number;
  /** The backend that computed it. */
  backend: "webgpu" | "cpu";
  pairs: PredictedPair[];
  candidates: [AgentCandidates, AgentCandidates];
  /** The narrowest margins of the greedy decisions (null: none of that kind). */
  decisions: { score: number | null; distance: number | null };
  /** The prediction as a predictions-file record (docs/metrics.md). */
  json: string;
}
export interface HorizonMetrics { seconds: number; minADE: number | null; minFDE: number | null; miss: boolean | null; }
"#;

/// A JavaScript `Error` with a `kind`.
fn error(kind: &str, message: impl std::fmt::Display) -> JsValue {
    let e = js_sys::Error::new(&message.to_string());
    e.set_name("ProspectError");
    let _ = Reflect::set(&e, &"kind".into(), &kind.into());
    e.into()
}

fn predict_error(e: PredictError) -> JsValue {
    let kind = match &e {
        PredictError::Input { .. } => "scenario",
        PredictError::NotJoint { .. } => "mode",
        PredictError::Backend { backend: "gpu", .. } => "gpu",
        PredictError::Backend { .. } => "backend",
    };
    error(kind, e)
}

/// The version of this package (and of the scenario format it reads).
#[wasm_bindgen(js_name = version)]
pub fn version() -> String {
    format!(
        "prospect-wasm {} (scenario format {}, weights format {})",
        env!("CARGO_PKG_VERSION"),
        prospect_core::scenario::FORMAT_VERSION,
        prospect_core::model::config::WEIGHTS_FORMAT_VERSION,
    )
}

/// A parsed, validated scenario.
#[wasm_bindgen(js_name = Scenario)]
pub struct WasmScenario {
    inner: CoreScenario,
}

#[derive(Serialize)]
struct Summary<'a> {
    scenario_id: &'a str,
    network: &'a str,
    source: &'a str,
    has_future: bool,
    steps: usize,
    tracks: usize,
    tracks_valid_now: usize,
    lanes: usize,
    interactive_pair: [i64; 2],
    interaction: Option<String>,
    /// The steps a replay can make current: both agents of the pair valid there.
    replay_steps: Vec<usize>,
}

fn frame_of(frame: Option<String>) -> Result<ViewFrame, JsValue> {
    match frame.as_deref() {
        None | Some("agent-a") => Ok(ViewFrame::AgentA),
        Some("world") => Ok(ViewFrame::World),
        Some(other) => Err(error("argument", format!("unknown frame {other:?}: use \"agent-a\" or \"world\""))),
    }
}

fn options(frame: Option<String>, width: Option<u32>, height: Option<u32>) -> Result<RenderOptions, JsValue> {
    let defaults = RenderOptions::default();
    Ok(RenderOptions {
        frame: frame_of(frame)?,
        width: width.unwrap_or(defaults.width).clamp(64, 8192),
        height: height.unwrap_or(defaults.height).clamp(64, 8192),
        ..defaults
    })
}

fn record_of(json: &str) -> Result<PredictionRecord, JsValue> {
    serde_json::from_str(json).map_err(|e| error("argument", format!("not a prediction record: {e}")))
}

#[wasm_bindgen(js_class = Scenario)]
impl WasmScenario {
    /// Parses scenario JSON; throws an error of kind `scenario` naming the field and
    /// track or lane id when the scenario is invalid.
    #[wasm_bindgen(constructor)]
    pub fn new(json: &str) -> Result<WasmScenario, JsValue> {
        CoreScenario::from_json_str(json)
            .map(|inner| WasmScenario { inner })
            .map_err(|e| error("scenario", e))
    }

    #[wasm_bindgen(getter, js_name = scenarioId)]
    pub fn scenario_id(&self) -> String {
        self.inner.scenario_id.clone()
    }

    /// A JSON summary (id, source, counts, the pair, the steps a replay can use).
    #[wasm_bindgen(js_name = summaryJson)]
    pub fn summary_json(&self) -> String {
        let s = &self.inner;
        let replay_steps = match s.pair_tracks() {
            Ok([a, b]) => (0..s.num_steps()).filter(|&t| a.is_valid_at(t) && b.is_valid_at(t)).collect(),
            Err(_) => Vec::new(),
        };
        let summary = Summary {
            scenario_id: &s.scenario_id,
            network: &s.source.network,
            source: s.source.kind.name(),
            has_future: s.has_future,
            steps: s.num_steps(),
            tracks: s.tracks.len(),
            tracks_valid_now: s.tracks.iter().filter(|t| t.is_valid_at(CURRENT_STEP)).count(),
            lanes: s.map.lanes.len(),
            interactive_pair: s.interactive_pair,
            interaction: s.interaction.map(|k| k.name().to_string()),
            replay_steps,
        };
        serde_json::to_string(&summary).expect("a summary always serialises")
    }

    /// The scenario re-indexed so that `step` is the current step (a replay).
    #[wasm_bindgen(js_name = atStep)]
    pub fn at_step(&self, step: usize) -> Result<WasmScenario, JsValue> {
        self.inner
            .at_step(step)
            .map(|inner| WasmScenario { inner })
            .map_err(|e| error("scenario", e))
    }

    /// The scenario as an SVG document. `frame` is `"agent-a"` (default) or `"world"`.
    #[wasm_bindgen(js_name = renderSvg)]
    pub fn render_svg(&self, frame: Option<String>, width: Option<u32>, height: Option<u32>) -> Result<String, JsValue> {
        render_svg(&self.inner, &options(frame, width, height)?).map_err(|e| error("scenario", e))
    }

    /// Panels side by side, one per prediction record (JSON), each titled: core's
    /// renderer, the pictures of `prospect render --predictions`.
    #[wasm_bindgen(js_name = renderPredictionsSvg)]
    pub fn render_predictions_svg(
        &self,
        titles: Vec<String>,
        records: Vec<String>,
        frame: Option<String>,
        width: Option<u32>,
        height: Option<u32>,
    ) -> Result<String, JsValue> {
        if titles.len() != records.len() {
            return Err(error("argument", format!("{} titles for {} predictions", titles.len(), records.len())));
        }
        let records: Vec<PredictionRecord> = records.iter().map(|r| record_of(r)).collect::<Result<_, _>>()?;
        let panels: Vec<(&str, &PredictionRecord)> = titles.iter().map(String::as_str).zip(&records).collect();
        render_predictions_svg(&self.inner, &options(frame, width, height)?, &panels).map_err(|e| error("scenario", e))
    }

    /// The WOMD metrics of a prediction (record JSON) against this scenario's ground
    /// truth at 3, 5 and 8 s: `null` where the truth does not reach that far.
    #[wasm_bindgen(js_name = metrics, unchecked_return_type = "HorizonMetrics[]")]
    pub fn metrics(&self, record: &str) -> Result<JsValue, JsValue> {
        let record = record_of(record)?;
        let config = MetricsConfig::default();
        let group = group_of("prediction", &self.inner, &record).map_err(|e| error("scenario", e))?;
        let score = prospect_core::metrics::score_group(&group, &config);
        let out = Array::new();
        for (step, s) in config.steps.iter().zip(&score.steps) {
            let o = Object::new();
            set(&o, "seconds", step.seconds().into());
            set(&o, "minADE", s.min_ade.map_or(JsValue::NULL, JsValue::from));
            set(&o, "minFDE", s.min_fde.map_or(JsValue::NULL, JsValue::from));
            set(&o, "miss", s.miss.map_or(JsValue::NULL, JsValue::from));
            out.push(&o);
        }
        Ok(out.into())
    }
}

fn set(o: &Object, key: &str, value: JsValue) {
    let _ = Reflect::set(o, &key.into(), &value);
}

fn points(t: &[[f64; 2]]) -> Float64Array {
    let flat: Vec<f64> = t.iter().flatten().copied().collect();
    Float64Array::from(flat.as_slice())
}

/// A prediction as the JS object of the `Prediction` type.
fn prediction_object(record: &PredictionRecord, mode: Mode, current: usize, backend: &str) -> JsValue {
    let o = Object::new();
    set(&o, "scenarioId", record.scenario_id.clone().into());
    let ids = Array::of2(&(record.agent_ids[0] as f64).into(), &(record.agent_ids[1] as f64).into());
    set(&o, "agentIds", ids.into());
    set(&o, "mode", mode.name().into());
    set(&o, "current", (current as f64).into());
    set(&o, "backend", backend.into());
    let pairs = Array::new();
    for p in &record.pairs {
        let pair = Object::new();
        set(&pair, "score", p.score.into());
        set(&pair, "trajectories", Array::of2(&points(&p.trajectories[0]), &points(&p.trajectories[1])).into());
        pairs.push(&pair);
    }
    set(&o, "pairs", pairs.into());
    let candidates = Array::new();
    if let Some(agents) = &record.candidates {
        for (c, id) in agents.iter().zip(record.agent_ids) {
            let a = Object::new();
            set(&a, "trackId", (id as f64).into());
            set(&a, "probs", Float64Array::from(c.probs.as_slice()).into());
            let flat: Vec<[f64; 2]> = c.trajectories.iter().flatten().copied().collect();
            set(&a, "trajectories", points(&flat).into());
            candidates.push(&a);
        }
    }
    set(&o, "candidates", candidates.into());
    let decisions = Object::new();
    let margin = |v: Option<f32>| v.filter(|x| x.is_finite()).map_or(JsValue::NULL, |x| f64::from(x).into());
    set(&decisions, "score", margin(record.decisions.map(|d| d.score)));
    set(&decisions, "distance", margin(record.decisions.map(|d| d.distance)));
    set(&o, "decisions", decisions.into());
    set(&o, "json", serde_json::to_string(record).expect("a record serialises").into());
    o.into()
}

struct Inner {
    cpu: Model<CpuBackend>,
    /// The WebGPU model while it works; dropped for good after a failure in `auto`.
    gpu: RefCell<Option<Model<GpuBackend>>>,
    /// A WebGPU prediction is under way (its model is out of `gpu` meanwhile).
    busy: std::cell::Cell<bool>,
    /// `auto`: a GPU failure falls back to the CPU backend instead of rejecting.
    fallback: bool,
}

/// ProspectNet on WebGPU or on the CPU backend (wasm, `simd128`).
#[wasm_bindgen]
pub struct Predictor {
    inner: Rc<Inner>,
}

#[wasm_bindgen]
impl Predictor {
    /// A predictor from a weights file's bytes. `backend`: `"auto"` (WebGPU when an
    /// adapter and device come up, else the CPU backend, the reason in the console),
    /// `"webgpu"` (rejects without one) or `"cpu"`.
    #[wasm_bindgen(unchecked_return_type = "Promise<Predictor>")]
    pub fn create(weights: Vec<u8>, backend: String) -> Promise {
        future_to_promise(async move {
            let weights = Weights::from_safetensors(&weights).map_err(|e| error("weights", e))?;
            let cpu = Model::on_cpu(&weights);
            let gpu = match backend.as_str() {
                "cpu" => None,
                "webgpu" | "auto" => match GpuBackend::create().await.and_then(|b| Model::new(b, &weights)) {
                    Ok(model) => Some(model),
                    Err(e) if backend == "auto" => {
                        web_sys::console::warn_1(&format!("ProspectNet: WebGPU unavailable ({e}); predicting on the CPU backend").into());
                        None
                    }
                    Err(e) => return Err(error("gpu", e)),
                },
                other => return Err(error("argument", format!("unknown backend {other:?}: use \"auto\", \"webgpu\" or \"cpu\""))),
            };
            Ok(Predictor {
                inner: Rc::new(Inner {
                    cpu,
                    gpu: RefCell::new(gpu),
                    busy: std::cell::Cell::new(false),
                    fallback: backend == "auto",
                }),
            }
            .into())
        })
    }

    /// `"webgpu"` or `"cpu"`: where the next prediction runs.
    #[wasm_bindgen(getter)]
    pub fn backend(&self) -> String {
        if self.inner.gpu.borrow().is_some() { "webgpu" } else { "cpu" }.into()
    }

    /// The model's stage: `"joint"` or `"marginal"`.
    #[wasm_bindgen(getter)]
    pub fn stage(&self) -> String {
        self.inner.cpu.config().stage.name().into()
    }

    /// Predicts `scenario` (`mode`: `"joint"`, `"marginal"` or `"marginal-pool"`), replayed at step
    /// `current` when given (`Scenario.atStep`).
    #[wasm_bindgen(unchecked_return_type = "Promise<Prediction>")]
    pub fn predict(&self, scenario: &WasmScenario, mode: String, current: Option<usize>) -> Promise {
        let inner = self.inner.clone();
        let scenario = scenario.inner.clone();
        future_to_promise(async move {
            let mode = Mode::parse(&mode).ok_or_else(|| {
                error("argument", format!("unknown mode {mode:?}: use \"joint\", \"marginal\" or \"marginal-pool\""))
            })?;
            let current = current.unwrap_or(CURRENT_STEP);
            let scenario = if current == CURRENT_STEP {
                scenario
            } else {
                scenario.at_step(current).map_err(|e| error("scenario", e))?
            };
            inner.cpu.check_mode(mode).map_err(predict_error)?;
            if inner.busy.get() {
                return Err(error("busy", "a prediction is under way on this predictor: await it first (prospect.js queues calls)"));
            }
            // Take the GPU model out while it runs (no borrow across the await).
            let gpu = inner.gpu.borrow_mut().take();
            if let Some(model) = gpu {
                inner.busy.set(true);
                let outcome = model.predict(&scenario, mode).await;
                inner.busy.set(false);
                match outcome {
                    Ok(record) => {
                        *inner.gpu.borrow_mut() = Some(model);
                        return Ok(prediction_object(&record, mode, current, "webgpu"));
                    }
                    Err(e @ PredictError::Backend { .. }) if inner.fallback => {
                        web_sys::console::warn_1(
                            &format!("ProspectNet: the WebGPU backend failed ({e}); predicting on the CPU backend from now on").into(),
                        );
                    }
                    Err(e) => {
                        *inner.gpu.borrow_mut() = Some(model);
                        return Err(predict_error(e));
                    }
                }
            }
            let record = inner.cpu.predict(&scenario, mode).await.map_err(predict_error)?;
            Ok(prediction_object(&record, mode, current, "cpu"))
        })
    }

    /// Destroys the WebGPU device (`GPUDevice.destroy()`), as a lost device would be:
    /// for tests of the fallback. Nothing happens on the CPU backend.
    #[wasm_bindgen(js_name = destroyGpuDevice)]
    pub fn destroy_gpu_device(&self) {
        if let Some(model) = self.inner.gpu.borrow().as_ref() {
            model.backend().context().device.destroy();
        }
    }
}
