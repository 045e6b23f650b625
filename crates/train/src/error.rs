use prospect_core::model::config::{ConfigError, Stage};
use prospect_core::model::input::InputError;
use prospect_core::model::weights::WeightsError;
use prospect_core::scenario::ScenarioError;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("{path}: {source}")]
    Weights { path: String, source: WeightsError },
    #[error("{path}: burn could not load the weights: {message}")]
    Store { path: String, message: String },
    #[error("--mode joint needs a joint model; {path} holds the {stage} stage only")]
    NotJoint { path: String, stage: &'static str },
    #[error("training data: {0}")]
    Data(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
}

impl ModelError {
    pub fn not_joint(path: &str, stage: Stage) -> ModelError {
        ModelError::NotJoint {
            path: path.to_string(),
            stage: stage.name(),
        }
    }
}
