//! How `predict` and `eval` run a weights file: the backend (`cpu` by default, in
//! every build; `burn` and `burn-wgpu` with the `model` feature), the mode, threads.

use std::path::Path;

use clap::{Args, ValueEnum};
use prospect_core::metrics::eval::PredictionRecord;
use prospect_core::model::config::ModelConfig;
use prospect_core::model::selection::Confidence;
use prospect_core::model::{Mode, Model};
use prospect_core::scenario::Scenario;

use crate::CliError;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// The pure-Rust CPU backend of prospect-core.
    Cpu,
    /// The WGSL kernels of prospect-wgsl-kernels on the system's GPU adapter (any
    /// Vulkan, Metal, DX12 or GL device; Mesa's lavapipe works).
    Gpu,
    /// burn's pure-Rust CPU backend (flex); needs the `model` feature.
    Burn,
    /// burn's WGPU backend (Vulkan, Metal, DX12 or GL; lavapipe works); needs the `wgpu` feature.
    BurnWgpu,
}

impl Backend {
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
            Backend::Burn => "burn",
            Backend::BurnWgpu => "burn-wgpu",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModeArg {
    /// The joint stage and pair scoring (needs a joint model).
    Joint,
    /// The Cartesian product of both agents' marginal top K.
    Marginal,
    /// The marginal product over all N × N candidate pairs, the joint mode's pool.
    MarginalPool,
}

/// How a weights file runs: `predict`, `eval` and `targets` flatten these in.
#[derive(Args, Clone, Copy, Debug)]
pub struct RunArgs {
    /// With a weights file: `joint`, `marginal` or `marginal-pool` (default: the file's
    /// stage; `FILE:MODE` in a `--model` sets one file's mode).
    #[arg(long, value_enum)]
    pub mode: Option<ModeArg>,
    /// With a weights file: the backend it runs on.
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    pub backend: Backend,
    /// Threads for the cpu backend (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// With a weights file: the final selection takes pairs whose boxes overlap by more
    /// than this many metres only after all others, or `off` (default: the file's
    /// `selection.avoid_overlap_m`).
    #[arg(long, value_name = "METRES|off", value_parser = parse_overlap)]
    pub avoid_overlap: Option<OverlapRule>,
    /// With a weights file: each kept pair's score (default: the file's
    /// `selection.confidence`).
    #[arg(long, value_enum)]
    pub confidence: Option<ConfidenceArg>,
    /// With a weights file: whether the final selection takes pairs that break the
    /// junction's rule (the candidate that gives way first where the two paths meet)
    /// only after all others (default: the file's `selection.respect_right_of_way`;
    /// a `FILE:right-of-way` suffix sets it for one file).
    #[arg(long, value_name = "on|off", value_parser = parse_on_off)]
    pub right_of_way: Option<bool>,
}

fn parse_on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err(format!("`{s}`: `on` or `off`")),
    }
}

/// The `FILE:…` suffix that turns [`RunArgs::right_of_way`] on for one file.
const RIGHT_OF_WAY_SUFFIX: &str = "right-of-way";

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ConfidenceArg {
    /// The pair's probability among the pairs it was chosen from.
    Probability,
    /// The chance that a future drawn from the pairs' probabilities is a hit for the
    /// pair by the WOMD miss rule (mean over 3, 5 and 8 s).
    Hit,
    /// The chance that the pair is the first of the K, in the selection's order, that
    /// such a future is a hit for.
    FirstHit,
}

/// `--avoid-overlap`: a depth in metres, or `off`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlapRule(pub Option<f32>);

fn parse_overlap(s: &str) -> Result<OverlapRule, String> {
    if s == "off" {
        return Ok(OverlapRule(None));
    }
    match s.parse::<f32>() {
        Ok(d) if d.is_finite() && d >= 0.0 => Ok(OverlapRule(Some(d))),
        _ => Err(format!("`{s}`: a depth in metres (0 or more) or `off`")),
    }
}

impl RunArgs {
    /// The mode asked for, or the one the model's stage implies.
    pub fn mode_for(&self, config: &ModelConfig) -> Mode {
        match self.mode {
            Some(ModeArg::Joint) => Mode::Joint,
            Some(ModeArg::Marginal) => Mode::Marginal,
            Some(ModeArg::MarginalPool) => Mode::MarginalPool,
            None => Mode::of_stage(config.stage),
        }
    }

    /// The file's config with this run's overrides.
    pub fn configure(&self, config: &mut ModelConfig) {
        if let Some(OverlapRule(rule)) = self.avoid_overlap {
            config.selection.avoid_overlap_m = rule;
        }
        if let Some(confidence) = self.confidence {
            config.selection.confidence = match confidence {
                ConfidenceArg::Probability => Confidence::Probability,
                ConfidenceArg::Hit => Confidence::Hit,
                ConfidenceArg::FirstHit => Confidence::FirstHit,
            };
        }
        if let Some(on) = self.right_of_way {
            config.selection.respect_right_of_way = on;
        }
    }

    pub fn threads(&self) -> usize {
        self.threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    }
}

/// Reads a weights file.
pub fn read_weights(path: &Path) -> Result<Vec<u8>, CliError> {
    std::fs::read(path).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// A weights file through core's loader, with the file named in any error.
pub fn load_weights(path: &Path) -> Result<prospect_core::model::Weights, CliError> {
    prospect_core::model::Weights::from_safetensors(&read_weights(path)?).map_err(|source| CliError::Weights {
        path: path.to_path_buf(),
        source,
    })
}

/// A weights file on the CPU backend.
pub fn load_model(path: &Path) -> Result<Model, CliError> {
    Ok(Model::on_cpu(&load_weights(path)?))
}

/// The predictors built into the CLI, by the name `--model` takes.
pub const BUILT_IN: [&str; 2] = ["constant-velocity", "kinematic"];

/// Predictions of `--model`: a built-in predictor (`BUILT_IN`) or a weights file on
/// the chosen backend, in the mode and with the confidence its `FILE:MODE`,
/// `FILE:CONFIDENCE` or `FILE:MODE:CONFIDENCE` suffixes name (else `run`'s).
pub fn predict_model(spec: &str, run: RunArgs, scenarios: &[Scenario]) -> Result<Vec<PredictionRecord>, CliError> {
    use prospect_core::metrics::{eval::constant_velocity, kinematic};
    let built_in: fn(&Scenario) -> Result<PredictionRecord, _> = match spec {
        "constant-velocity" => constant_velocity,
        "kinematic" => kinematic::predict,
        _ => {
            let (file, mode, confidence, right_of_way) = split_spec(spec);
            let run = RunArgs {
                mode: mode.or(run.mode),
                confidence: confidence.or(run.confidence),
                right_of_way: right_of_way.or(run.right_of_way),
                ..run
            };
            return predict_file(file.as_ref(), run, scenarios);
        }
    };
    Ok(scenarios.iter().map(built_in).collect::<Result<_, _>>()?)
}

/// `FILE[:MODE][:CONFIDENCE][:right-of-way]` → FILE and what its suffixes name (a
/// mode's name, a confidence's, the selection that respects the junction's rule, in
/// any order); a suffix that names none of them is part of the file.
fn split_spec(spec: &str) -> (&str, Option<ModeArg>, Option<ConfidenceArg>, Option<bool>) {
    let (mut file, mut mode, mut confidence, mut right_of_way) = (spec, None, None, None);
    while let Some((rest, suffix)) = file.rsplit_once(':') {
        if let (None, Ok(m)) = (mode, ModeArg::from_str(suffix, false)) {
            mode = Some(m);
        } else if let (None, Ok(c)) = (confidence, ConfidenceArg::from_str(suffix, false)) {
            confidence = Some(c);
        } else if right_of_way.is_none() && suffix == RIGHT_OF_WAY_SUFFIX {
            right_of_way = Some(true);
        } else {
            break;
        }
        file = rest;
    }
    (file, mode, confidence, right_of_way)
}

/// Predictions of a weights file on the chosen backend.
pub fn predict_file(path: &Path, run: RunArgs, scenarios: &[Scenario]) -> Result<Vec<PredictionRecord>, CliError> {
    match run.backend {
        Backend::Cpu => {
            let mut weights = load_weights(path)?;
            run.configure(&mut weights.config);
            let model = Model::on_cpu(&weights);
            let mode = run.mode_for(model.config());
            let spinner = crate::table::spinner(format!(
                "{} ({} mode, cpu, {} thread(s)): {} scenario(s)",
                path.display(),
                mode.name(),
                run.threads(),
                scenarios.len()
            ));
            let records = model
                .predict_many(scenarios, mode, run.threads())
                .map_err(|source| CliError::Predict {
                    path: path.to_path_buf(),
                    source,
                })?;
            spinner.finish_and_clear();
            Ok(records)
        }
        Backend::Gpu => {
            let mut weights = load_weights(path)?;
            run.configure(&mut weights.config);
            let model = gpu_model_of(&weights)?;
            let mode = run.mode_for(model.config());
            let spinner = crate::table::spinner(format!(
                "{} ({} mode, gpu: {}): {} scenario(s)",
                path.display(),
                mode.name(),
                model.backend().context().describe(),
                scenarios.len()
            ));
            let refs: Vec<&Scenario> = scenarios.iter().collect();
            let records = prospect_core::model::block_on(model.predict_batch(&refs, mode)).map_err(|source| CliError::Predict {
                path: path.to_path_buf(),
                source,
            })?;
            spinner.finish_and_clear();
            Ok(records)
        }
        Backend::Burn | Backend::BurnWgpu => burn_predictions(path, run, scenarios),
    }
}

/// A weights file on the GPU backend (the system's default adapter).
pub fn gpu_model(path: &Path) -> Result<Model<prospect_wgsl_kernels::GpuBackend>, CliError> {
    gpu_model_of(&load_weights(path)?)
}

fn gpu_model_of(weights: &prospect_core::model::Weights) -> Result<Model<prospect_wgsl_kernels::GpuBackend>, CliError> {
    let backend = prospect_core::model::block_on(prospect_wgsl_kernels::GpuBackend::create())?;
    Ok(Model::new(backend, weights)?)
}

#[cfg(feature = "model")]
fn burn_predictions(path: &Path, run: RunArgs, scenarios: &[Scenario]) -> Result<Vec<PredictionRecord>, CliError> {
    crate::model::predict_file(path, run, scenarios)
}

#[cfg(not(feature = "model"))]
fn burn_predictions(_: &Path, run: RunArgs, _: &[Scenario]) -> Result<Vec<PredictionRecord>, CliError> {
    Err(CliError::Usage(format!(
        "--backend {}: this build has no burn backend (built without the `model` feature); --backend cpu works",
        run.backend.name()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suffixes_are_split_off_only_when_they_name_a_mode_a_confidence_or_the_rule() {
        use ConfidenceArg::Hit;
        use ModeArg::{Joint, MarginalPool};
        let w = "w/joint.safetensors";
        assert_eq!(split_spec("w/joint.safetensors:marginal-pool"), (w, Some(MarginalPool), None, None));
        assert_eq!(split_spec("w/joint.safetensors:joint"), (w, Some(Joint), None, None));
        assert_eq!(split_spec("w/joint.safetensors:hit"), (w, None, Some(Hit), None));
        assert_eq!(split_spec("w/joint.safetensors:marginal-pool:hit"), (w, Some(MarginalPool), Some(Hit), None));
        assert_eq!(split_spec("w/joint.safetensors:hit:joint"), (w, Some(Joint), Some(Hit), None));
        assert_eq!(split_spec("w/joint.safetensors:first-hit"), (w, None, Some(ConfidenceArg::FirstHit), None));
        assert_eq!(split_spec("w/joint.safetensors:right-of-way:joint"), (w, Some(Joint), None, Some(true)));
        assert_eq!(split_spec("w/joint.safetensors:hit:right-of-way"), (w, None, Some(Hit), Some(true)));
        assert_eq!(split_spec("w/joint.safetensors"), (w, None, None, None));
        assert_eq!(split_spec("C:weights.safetensors"), ("C:weights.safetensors", None, None, None));
        // A second mode, or a second rule suffix, is part of the file's name.
        assert_eq!(split_spec("w:joint:joint"), ("w:joint", Some(Joint), None, None));
        assert_eq!(split_spec("w:right-of-way:right-of-way"), ("w:right-of-way", None, None, Some(true)));
    }
}
