//! The weights contract (docs/weights.md): one safetensors file, tensors named by their
//! module path (`encoder.subgraph.0.linear.weight`, …), the model config as JSON and the
//! format version in the metadata. Loading checks the version, the config, and that
//! every tensor the config implies is present with its shape, and nothing else is.

use std::collections::HashMap;
use std::path::Path;

use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::Device;
use prospect_core::model::config::{ModelConfig, WEIGHTS_FORMAT_VERSION};

use crate::error::ModelError;
use crate::model::ProspectNet;

/// Metadata key of the format version.
pub const VERSION_KEY: &str = "prospectnet_format_version";
/// Metadata key of the model config (JSON).
pub const CONFIG_KEY: &str = "prospectnet_config";

pub fn save(model: &ProspectNet, config: &ModelConfig, path: &Path) -> Result<(), ModelError> {
    let weights_error = |message: String| ModelError::Weights {
        path: path.display().to_string(),
        message,
    };
    let json = serde_json::to_string(config).map_err(|e| weights_error(e.to_string()))?;
    let mut store = SafetensorsStore::from_file(path)
        .overwrite(true)
        .metadata(VERSION_KEY, WEIGHTS_FORMAT_VERSION.to_string())
        .metadata(CONFIG_KEY, json);
    model
        .save_into(&mut store)
        .map_err(|e| weights_error(e.to_string()))
}

/// The metadata of a weights file: its config, after the version check.
pub fn read_config(bytes: &[u8], path: &str) -> Result<ModelConfig, ModelError> {
    let weights_error = |message: String| ModelError::Weights {
        path: path.to_string(),
        message,
    };
    let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| weights_error(format!("not a safetensors file ({e})")))?;
    let empty = HashMap::new();
    let meta = metadata.metadata().as_ref().unwrap_or(&empty);
    let version = meta
        .get(VERSION_KEY)
        .ok_or_else(|| weights_error(format!("no `{VERSION_KEY}` in the metadata: not a ProspectNet weights file")))?;
    if version != &WEIGHTS_FORMAT_VERSION.to_string() {
        return Err(ModelError::WeightsVersion {
            path: path.to_string(),
            found: version.clone(),
            expected: WEIGHTS_FORMAT_VERSION,
        });
    }
    let json = meta
        .get(CONFIG_KEY)
        .ok_or_else(|| weights_error(format!("no `{CONFIG_KEY}` in the metadata")))?;
    let config: ModelConfig =
        serde_json::from_str(json).map_err(|e| weights_error(format!("model config: {e}")))?;
    config.validate()?;
    Ok(config)
}

/// Loads a model and its config from a weights file.
pub fn load(path: &Path, device: &Device) -> Result<(ProspectNet, ModelConfig), ModelError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| ModelError::Io {
        path: name.clone(),
        source,
    })?;
    load_bytes(bytes, &name, device)
}

pub fn load_bytes(
    bytes: Vec<u8>,
    name: &str,
    device: &Device,
) -> Result<(ProspectNet, ModelConfig), ModelError> {
    let config = read_config(&bytes, name)?;
    let weights_error = |message: String| ModelError::Weights {
        path: name.to_string(),
        message,
    };
    let mut model = ProspectNet::new(&config, device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes)).validate(true);
    let result = model
        .load_from(&mut store)
        .map_err(|e| weights_error(e.to_string()))?;
    if !result.errors.is_empty() {
        let list: Vec<String> = result.errors.iter().map(|e| format!("{e:?}")).collect();
        return Err(weights_error(format!("tensors do not match the config: {}", list.join("; "))));
    }
    if !result.missing.is_empty() {
        let list: Vec<&str> = result.missing.iter().map(|(n, _)| n.as_str()).collect();
        return Err(weights_error(format!("missing tensors: {}", list.join(", "))));
    }
    if !result.unused.is_empty() {
        return Err(weights_error(format!(
            "tensors the config does not use: {}",
            result.unused.join(", ")
        )));
    }
    Ok((model, config))
}
