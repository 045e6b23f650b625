//! The inference API (docs/inference.md): a loaded model on a backend, scenarios in,
//! K scored joint predictions out — plus each agent's N marginal candidates and the
//! margins of every greedy decision.
//!
//! ```no_run
//! # async fn example(bytes: &[u8], scenario: &prospect_core::Scenario) -> Result<(), Box<dyn std::error::Error>> {
//! use prospect_core::model::{Mode, Model};
//! let model = Model::from_safetensors(bytes)?;
//! let prediction = model.predict(scenario, Mode::Joint).await?;
//! println!("{} pairs, best score {}", prediction.pairs.len(), prediction.pairs[0].score);
//! # Ok(()) }
//! ```

use std::future::Future;
use std::pin::pin;
use std::sync::Arc;
use std::task::{Context, Poll, Wake, Waker};

use crate::cpu::{CpuBackend, CpuParams};
use crate::metrics::eval::PredictionRecord;
use crate::model::backend::Backend;
use crate::model::config::{ModelConfig, Stage};
use crate::model::forward::{Forward, Mode};
use crate::model::input::{InputError, PairInput};
use crate::model::weights::{Weights, WeightsError};
use crate::scenario::Scenario;

/// A model's prediction of one scenario: its K pairs (world coordinates, best first)
/// with `candidates` (each agent's N marginal candidates and their probabilities) and
/// `decisions` (the narrowest margins of the greedy steps) filled in.
pub type Prediction = PredictionRecord;

/// Pairs per forward batch when predicting many scenarios.
pub const BATCH: usize = 16;

#[derive(Debug, thiserror::Error)]
pub enum PredictError {
    #[error("scenario {scenario_id}: {source}")]
    Input { scenario_id: String, source: InputError },
    #[error("mode joint needs a joint model; this one holds the {stage} stage only")]
    NotJoint { stage: &'static str },
    #[error("{backend} backend: {source}")]
    Backend {
        backend: &'static str,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

/// A model loaded onto a backend.
pub struct Model<B: Backend = CpuBackend> {
    config: ModelConfig,
    backend: B,
    params: B::Params,
    parameters: usize,
}

impl Model<CpuBackend> {
    /// A weights file (its bytes) on the CPU backend.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Model<CpuBackend>, WeightsError> {
        let weights = Weights::from_safetensors(bytes)?;
        Ok(Model::on_cpu(&weights))
    }

    /// Checked weights on the CPU backend.
    pub fn on_cpu(weights: &Weights) -> Model<CpuBackend> {
        let config = weights.config.clone();
        Model {
            params: CpuParams {
                params: weights.params(),
                config: config.clone(),
            },
            parameters: weights.parameter_count(),
            config,
            backend: CpuBackend::new(),
        }
    }
}

impl<B: Backend> Model<B> {
    /// Checked weights prepared on `backend` (uploaded once).
    pub fn new(backend: B, weights: &Weights) -> Result<Model<B>, B::Error> {
        let params = backend.prepare(&weights.params(), &weights.config)?;
        Ok(Model {
            config: weights.config.clone(),
            backend,
            params,
            parameters: weights.parameter_count(),
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    pub fn backend(&self) -> &B {
        &self.backend
    }

    pub fn params(&self) -> &B::Params {
        &self.params
    }

    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.parameters
    }

    /// The forward of this model, for running single stages.
    pub fn forward(&self) -> Forward<'_, B> {
        Forward {
            backend: &self.backend,
            params: &self.params,
            config: &self.config,
        }
    }

    /// `Mode::Joint` needs a joint model.
    pub fn check_mode(&self, mode: Mode) -> Result<(), PredictError> {
        if mode == Mode::Joint && self.config.stage != Stage::Joint {
            return Err(PredictError::NotJoint {
                stage: self.config.stage.name(),
            });
        }
        Ok(())
    }

    /// The inputs of a scenario's pair.
    pub fn inputs(&self, scenario: &Scenario) -> Result<PairInput, PredictError> {
        PairInput::new(scenario, &self.config).map_err(|source| PredictError::Input {
            scenario_id: scenario.scenario_id.clone(),
            source,
        })
    }

    /// One scenario's prediction.
    pub async fn predict(&self, scenario: &Scenario, mode: Mode) -> Result<Prediction, PredictError> {
        let mut out = self.predict_batch(&[scenario], mode).await?;
        Ok(out.remove(0))
    }

    /// Several scenarios in one forward (one batch on the backend).
    pub async fn predict_batch(&self, scenarios: &[&Scenario], mode: Mode) -> Result<Vec<Prediction>, PredictError> {
        self.check_mode(mode)?;
        let inputs = scenarios.iter().map(|s| self.inputs(s)).collect::<Result<Vec<_>, _>>()?;
        let refs: Vec<&PairInput> = inputs.iter().collect();
        self.forward()
            .run(&refs, mode)
            .await
            .map_err(|e| PredictError::Backend {
                backend: self.backend.name(),
                source: Box::new(e),
            })
    }
}

impl<B: Backend + Sync> Model<B>
where
    B::Params: Sync,
{
    /// Every scenario's prediction, in order: batches of [`BATCH`], spread over the
    /// machine's threads natively (one thread in a browser).
    pub fn predict_many(&self, scenarios: &[Scenario], mode: Mode, threads: usize) -> Result<Vec<Prediction>, PredictError> {
        let chunks: Vec<Vec<&Scenario>> = scenarios.chunks(BATCH).map(|c| c.iter().collect()).collect();
        let run = |chunk: &Vec<&Scenario>| block_on(self.predict_batch(chunk, mode));
        let threads = threads.clamp(1, chunks.len().max(1));
        if threads == 1 || cfg!(target_arch = "wasm32") {
            return Ok(chunks.iter().map(run).collect::<Result<Vec<_>, _>>()?.concat());
        }
        let next = std::sync::atomic::AtomicUsize::new(0);
        let mut results: Vec<Option<Result<Vec<Prediction>, PredictError>>> = (0..chunks.len()).map(|_| None).collect();
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut done = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(chunk) = chunks.get(i) else { break done };
                            done.push((i, run(chunk)));
                        }
                    })
                })
                .collect();
            for worker in workers {
                // A worker only panics if a forward did: carry the panic on.
                for (i, r) in worker.join().unwrap_or_else(|p| std::panic::resume_unwind(p)) {
                    results[i] = Some(r);
                }
            }
        });
        let mut out = Vec::with_capacity(scenarios.len());
        for r in results.into_iter().flatten() {
            out.extend(r?);
        }
        Ok(out)
    }
}

/// Runs a future to completion on this thread: for native callers of the async API.
/// The CPU backend's futures are ready at once; a GPU backend's readback completes
/// when its device is polled (natively, its own futures poll the device).
pub fn block_on<F: Future>(future: F) -> F::Output {
    struct Unpark(std::thread::Thread);
    impl Wake for Unpark {
        fn wake(self: Arc<Self>) {
            self.0.unpark();
        }
    }
    let waker = Waker::from(Arc::new(Unpark(std::thread::current())));
    let mut context = Context::from_waker(&waker);
    let mut future = pin!(future);
    loop {
        match future.as_mut().poll(&mut context) {
            Poll::Ready(v) => return v,
            Poll::Pending => std::thread::park(),
        }
    }
}
