//! The weights file (docs/weights.md): one safetensors file, every tensor `F32` and
//! named by its module path, the format version and the model config (JSON) in the
//! metadata. [`Weights::from_safetensors`] is the one gate every backend loads through:
//! it checks the version, the config, and every tensor the config implies (present,
//! `F32`, the right shape, finite), and refuses tensors the config does not use.

use std::collections::BTreeMap;

use crate::model::config::{ConfigError, ModelConfig, WEIGHTS_FORMAT_VERSION};
use crate::model::params::{self, ModelParams, TensorSource};

/// Metadata key of the format version.
pub const VERSION_KEY: &str = "prospectnet_format_version";
/// Metadata key of the model config (JSON).
pub const CONFIG_KEY: &str = "prospectnet_config";

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    #[error("not a safetensors file ({0})")]
    NotSafetensors(String),
    #[error("no `{key}` in the metadata: not a ProspectNet weights file")]
    MissingMetadata { key: &'static str },
    #[error("weights format version {found}, this build reads version {expected} (docs/weights.md)")]
    Version { found: String, expected: u32 },
    #[error("model config in the metadata: {0}")]
    ConfigJson(String),
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("missing tensors: {}", names.join(", "))]
    Missing { names: Vec<String> },
    #[error("tensor `{name}` is {found}, expected F32")]
    Dtype { name: String, found: String },
    #[error("tensor `{name}` has shape {found:?}, the config implies {expected:?}")]
    Shape {
        name: String,
        found: Vec<usize>,
        expected: Vec<usize>,
    },
    #[error("tensor `{name}` holds a non-finite value ({value}) at index {index}")]
    NonFinite { name: String, index: usize, value: f32 },
    #[error("tensors the config does not use: {}", names.join(", "))]
    Unused { names: Vec<String> },
}

/// One `F32` tensor, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A checked weights file: its config and its tensors by name.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    pub config: ModelConfig,
    pub tensors: BTreeMap<String, Tensor>,
}

/// Every tensor `config` implies, with its shape, in a fixed order.
pub fn expected_tensors(config: &ModelConfig) -> Vec<(String, Vec<usize>)> {
    struct Names(Vec<(String, Vec<usize>)>);
    impl TensorSource for Names {
        fn take(&mut self, name: &str, shape: &[usize]) -> Vec<f32> {
            // Names and shapes only: nothing is allocated for the values.
            self.0.push((name.to_string(), shape.to_vec()));
            Vec::new()
        }
    }
    let mut names = Names(Vec::new());
    params::build(config, &mut names);
    names.0
}

/// Reads the format version and the config from a file's metadata.
pub fn read_config(bytes: &[u8]) -> Result<ModelConfig, WeightsError> {
    let (_, metadata) = safetensors::SafeTensors::read_metadata(bytes)
        .map_err(|e| WeightsError::NotSafetensors(e.to_string()))?;
    let meta = metadata.metadata().as_ref();
    let get = |key: &'static str| {
        meta.and_then(|m| m.get(key))
            .ok_or(WeightsError::MissingMetadata { key })
    };
    let version = get(VERSION_KEY)?;
    if version != &WEIGHTS_FORMAT_VERSION.to_string() {
        return Err(WeightsError::Version {
            found: version.clone(),
            expected: WEIGHTS_FORMAT_VERSION,
        });
    }
    let config: ModelConfig =
        serde_json::from_str(get(CONFIG_KEY)?).map_err(|e| WeightsError::ConfigJson(e.to_string()))?;
    config.validate()?;
    Ok(config)
}

impl Weights {
    /// Parses and checks a weights file (see the module docs).
    pub fn from_safetensors(bytes: &[u8]) -> Result<Weights, WeightsError> {
        let config = read_config(bytes)?;
        let file = safetensors::SafeTensors::deserialize(bytes)
            .map_err(|e| WeightsError::NotSafetensors(e.to_string()))?;
        let expected = expected_tensors(&config);
        let missing: Vec<String> = expected
            .iter()
            .filter(|(name, _)| file.tensor(name).is_err())
            .map(|(name, _)| name.clone())
            .collect();
        if !missing.is_empty() {
            return Err(WeightsError::Missing { names: missing });
        }
        let mut unused: Vec<String> = file
            .names()
            .into_iter()
            .filter(|n| !expected.iter().any(|(e, _)| e == n))
            .map(str::to_string)
            .collect();
        if !unused.is_empty() {
            unused.sort();
            return Err(WeightsError::Unused { names: unused });
        }
        let mut tensors = BTreeMap::new();
        for (name, shape) in expected {
            let view = file
                .tensor(&name)
                .map_err(|_| WeightsError::Missing { names: vec![name.clone()] })?;
            if view.dtype() != safetensors::Dtype::F32 {
                return Err(WeightsError::Dtype {
                    name,
                    found: format!("{:?}", view.dtype()),
                });
            }
            if view.shape() != shape.as_slice() {
                return Err(WeightsError::Shape {
                    name,
                    found: view.shape().to_vec(),
                    expected: shape,
                });
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            if let Some((index, &value)) = data.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(WeightsError::NonFinite { name, index, value });
            }
            tensors.insert(name, Tensor { shape, data });
        }
        Ok(Weights { config, tensors })
    }

    /// The file bytes: tensors in little-endian `F32`, version and config in the metadata.
    pub fn to_safetensors(&self) -> Vec<u8> {
        struct View<'a>(&'a Tensor, Vec<u8>);
        impl safetensors::View for &View<'_> {
            fn dtype(&self) -> safetensors::Dtype {
                safetensors::Dtype::F32
            }
            fn shape(&self) -> &[usize] {
                &self.0.shape
            }
            fn data(&self) -> std::borrow::Cow<'_, [u8]> {
                std::borrow::Cow::Borrowed(&self.1)
            }
            fn data_len(&self) -> usize {
                self.1.len()
            }
        }
        let views: Vec<(String, View)> = self
            .tensors
            .iter()
            .map(|(name, t)| {
                let bytes = t.data.iter().flat_map(|v| v.to_le_bytes()).collect();
                (name.clone(), View(t, bytes))
            })
            .collect();
        let metadata = [
            (VERSION_KEY.to_string(), WEIGHTS_FORMAT_VERSION.to_string()),
            (
                CONFIG_KEY.to_string(),
                serde_json::to_string(&self.config).expect("a config always serialises"),
            ),
        ];
        safetensors::serialize(
            views.iter().map(|(n, v)| (n.as_str(), v)),
            Some(metadata.into_iter().collect()),
        )
        .expect("tensors built from a config serialise")
    }

    /// Weights of `config` drawn deterministically from `seed` (uniform in ±1/√fan-in,
    /// layer-norm scales 1): for tests and benchmarks that need a model of any shape
    /// without a training run.
    pub fn random(config: &ModelConfig, seed: u64) -> Weights {
        struct Random(u64, BTreeMap<String, Tensor>);
        impl TensorSource for Random {
            fn take(&mut self, name: &str, shape: &[usize]) -> Vec<f32> {
                let n: usize = shape.iter().product();
                let data: Vec<f32> = if name.ends_with("gamma") {
                    vec![1.0; n]
                } else if name.ends_with("beta") {
                    vec![0.0; n]
                } else {
                    let fan_in = if shape.len() == 2 { shape[0] } else { shape[0].max(1) };
                    let bound = 1.0 / (fan_in as f32).sqrt();
                    (0..n).map(|_| (2.0 * unit(&mut self.0) - 1.0) * bound).collect()
                };
                self.1.insert(
                    name.to_string(),
                    Tensor {
                        shape: shape.to_vec(),
                        data: data.clone(),
                    },
                );
                data
            }
        }
        let mut source = Random(seed ^ 0x9e37_79b9_7f4a_7c15, BTreeMap::new());
        params::build(config, &mut source);
        Weights {
            config: config.clone(),
            tensors: source.1,
        }
    }

    /// The typed parameters every backend prepares from.
    pub fn params(&self) -> ModelParams {
        struct Take<'a>(&'a BTreeMap<String, Tensor>);
        impl TensorSource for Take<'_> {
            fn take(&mut self, name: &str, _: &[usize]) -> Vec<f32> {
                // `from_safetensors` checked every expected tensor exists.
                self.0[name].data.clone()
            }
        }
        params::build(&self.config, &mut Take(&self.tensors))
    }

    /// Number of scalar parameters.
    pub fn parameter_count(&self) -> usize {
        self.tensors.values().map(|t| t.data.len()).sum()
    }
}

/// splitmix64 → a float in [0, 1).
fn unit(state: &mut u64) -> f32 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 24) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::config::Stage;

    fn small() -> ModelConfig {
        let mut config = ModelConfig {
            hidden: 8,
            m: 6,
            n: 3,
            ..ModelConfig::default()
        };
        config.features.max_polylines = 5;
        config.features.targets.count = 20;
        config
    }

    #[test]
    fn round_trip_and_typed_errors() {
        let weights = Weights::random(&small(), 1);
        let bytes = weights.to_safetensors();
        assert_eq!(Weights::from_safetensors(&bytes).unwrap(), weights);

        assert!(matches!(Weights::from_safetensors(b"hello"), Err(WeightsError::NotSafetensors(_))));
        // A tensor of the wrong shape, a missing one, an unused one, a non-finite value.
        let mut bad = weights.clone();
        bad.tensors.get_mut("pair.mlp.output.bias").unwrap().shape = vec![1, 1];
        let e = Weights::from_safetensors(&bad.to_safetensors()).unwrap_err();
        assert!(matches!(e, WeightsError::Shape { ref name, .. } if name == "pair.mlp.output.bias"), "{e}");
        let mut bad = weights.clone();
        bad.tensors.remove("joint.gru.reset_gate.input_transform.weight");
        let e = Weights::from_safetensors(&bad.to_safetensors()).unwrap_err();
        assert!(e.to_string().contains("joint.gru.reset_gate.input_transform.weight"), "{e}");
        let mut bad = weights.clone();
        bad.tensors.insert("extra".into(), Tensor { shape: vec![1], data: vec![0.0] });
        assert!(matches!(Weights::from_safetensors(&bad.to_safetensors()), Err(WeightsError::Unused { .. })));
        let mut bad = weights.clone();
        bad.tensors.get_mut("heads.score.input.weight").unwrap().data[7] = f32::NAN;
        let e = Weights::from_safetensors(&bad.to_safetensors()).unwrap_err();
        assert!(matches!(e, WeightsError::NonFinite { index: 7, .. }), "{e}");
        // A joint config over a marginal file's tensors misses the joint block.
        let mut marginal = Weights::random(&ModelConfig { stage: Stage::Marginal, ..small() }, 2);
        marginal.config.stage = Stage::Joint;
        let e = Weights::from_safetensors(&marginal.to_safetensors()).unwrap_err();
        assert!(matches!(e, WeightsError::Missing { .. }), "{e}");
    }

    #[test]
    fn expected_tensors_follow_the_config() {
        let joint = expected_tensors(&small());
        let marginal = expected_tensors(&ModelConfig { stage: Stage::Marginal, ..small() });
        assert!(marginal.iter().all(|t| joint.contains(t)));
        assert!(joint.iter().any(|(n, _)| n == "joint.layers.0.query.weight"));
        assert!(!marginal.iter().any(|(n, _)| n.starts_with("joint") || n.starts_with("pair")));
        let q2 = expected_tensors(&ModelConfig { joint_layers: 2, ..small() });
        assert!(q2.iter().any(|(n, s)| n == "joint.layers.1.norm.gamma" && s == &[8]));
        let shallow = expected_tensors(&ModelConfig { subgraph_layers: 1, ..small() });
        assert!(!shallow.iter().any(|(n, _)| n.starts_with("encoder.subgraph.1")));
    }
}
