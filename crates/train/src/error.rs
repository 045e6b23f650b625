use prospect_core::model::config::{ConfigError, Stage};
use prospect_core::scenario::ScenarioError;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("scenario {scenario_id}: agent {track_id} has no valid future step")]
    NoValidFuture { scenario_id: String, track_id: i64 },
    #[error("{path}: {message}")]
    Weights { path: String, message: String },
    #[error(
        "{path}: weights format version {found}, this build reads version {expected} (docs/weights.md)"
    )]
    WeightsVersion {
        path: String,
        found: String,
        expected: u32,
    },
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
