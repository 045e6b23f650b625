//! The weights contract (docs/weights.md): one safetensors file, tensors named by their
//! module path (`encoder.subgraph.0.linear.weight`, …), the model config as JSON and the
//! format version in the metadata. Loading goes through core's checks
//! (`prospect_core::model::weights`): the version, the config, and every tensor the
//! config implies — present, `F32`, the right shape, finite — and nothing else.

use std::path::Path;

use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::Device;
use prospect_core::model::config::{ModelConfig, WEIGHTS_FORMAT_VERSION};
pub use prospect_core::model::weights::{CONFIG_KEY, VERSION_KEY};
use prospect_core::model::weights::Weights;

use crate::error::ModelError;
use crate::model::ProspectNet;

pub fn save(model: &ProspectNet, config: &ModelConfig, path: &Path) -> Result<(), ModelError> {
    let store_error = |message: String| ModelError::Store {
        path: path.display().to_string(),
        message,
    };
    let json = serde_json::to_string(config).map_err(|e| store_error(e.to_string()))?;
    let mut store = SafetensorsStore::from_file(path)
        .overwrite(true)
        .metadata(VERSION_KEY, WEIGHTS_FORMAT_VERSION.to_string())
        .metadata(CONFIG_KEY, json);
    model.save_into(&mut store).map_err(|e| store_error(e.to_string()))?;
    sort_header(path).map_err(store_error)
}

/// burn writes the metadata in a hash map's order, so two saves of one model differed in
/// their bytes. The header is written again with its keys sorted (serde_json's maps are
/// ordered), padded with spaces to its old length; the tensors' offsets are relative to
/// the data and do not move.
fn sort_header(path: &Path) -> Result<(), String> {
    let mut bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let size = bytes
        .get(..8)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as usize)
        .filter(|&n| n <= bytes.len() - 8)
        .ok_or("the written file has no safetensors header")?;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + size]).map_err(|e| e.to_string())?;
    let mut sorted = serde_json::to_vec(&header).map_err(|e| e.to_string())?;
    if sorted.len() > size {
        return Err(format!("the sorted header ({} bytes) outgrew the written one ({size})", sorted.len()));
    }
    sorted.resize(size, b' ');
    bytes[8..8 + size].copy_from_slice(&sorted);
    std::fs::write(path, bytes).map_err(|e| e.to_string())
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

pub fn load_bytes(bytes: Vec<u8>, name: &str, device: &Device) -> Result<(ProspectNet, ModelConfig), ModelError> {
    let config = Weights::from_safetensors(&bytes)
        .map_err(|source| ModelError::Weights {
            path: name.to_string(),
            source,
        })?
        .config;
    let store_error = |message: String| ModelError::Store {
        path: name.to_string(),
        message,
    };
    let mut model = ProspectNet::new(&config, device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes)).validate(true);
    let result = model.load_from(&mut store).map_err(|e| store_error(e.to_string()))?;
    // Core checked names and shapes; burn agreeing is the contract between the two.
    if !result.errors.is_empty() || !result.missing.is_empty() || !result.unused.is_empty() {
        return Err(store_error(format!(
            "errors {:?}, missing {:?}, unused {:?}",
            result.errors, result.missing, result.unused
        )));
    }
    Ok((model, config))
}
