//! The shipped weights load, predict every pair of the shipped test shard, and give the
//! metrics recorded beside them (`weights/shipped-metrics.json`, written by
//! `prospect eval --data data/test/sumo-berlin-test-200.shard --model … --json`).

use std::path::PathBuf;

use burn::tensor::Device;
use prospect_core::metrics::MetricsConfig;
use prospect_core::metrics::eval::{MethodScores, group_of};
use prospect_train::predict::{Mode, Predictor};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn metrics_at_8s(file: &str, mode: Mode) -> (usize, prospect_core::metrics::eval::MetricValues) {
    let scenarios =
        prospect_data::shard::read_shard(&root().join("data/test/sumo-berlin-test-200.shard")).unwrap();
    let predictor = Predictor::load(&root().join("weights").join(file), &Device::flex()).unwrap();
    let records = predictor.predict(&scenarios, mode).unwrap();
    assert_eq!(records.len(), scenarios.len());
    for r in &records {
        assert_eq!(r.pairs.len(), predictor.config.selection.k, "K pairs for every scenario");
        assert!(r.pairs.iter().all(|p| p.score.is_finite() && p.score >= 0.0));
    }
    let groups: Vec<_> = scenarios
        .iter()
        .zip(&records)
        .map(|(s, r)| group_of(file, s, r).unwrap())
        .collect();
    let config = MetricsConfig::default();
    let report = MethodScores::score(&groups, &config).report(&config);
    (scenarios.len(), report.steps["8"])
}

#[test]
fn shipped_weights_reproduce_their_recorded_metrics() {
    let recorded: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("weights/shipped-metrics.json")).unwrap(),
    )
    .unwrap();
    for (name, file, mode) in [
        ("marginal", "marginal.safetensors", Mode::Marginal),
        ("joint", "joint.safetensors", Mode::Joint),
    ] {
        let (count, got) = metrics_at_8s(file, mode);
        assert_eq!(count, 200);
        let want = &recorded[name]["8"];
        for (key, value) in [
            ("minADE", got.min_ade),
            ("minFDE", got.min_fde),
            ("miss_rate", got.miss_rate),
            ("overlap_rate", got.overlap_rate),
            ("mAP", got.map),
        ] {
            let expected = want[key].as_f64().unwrap();
            // Same weights, same inputs: only float summation order may differ by CPU.
            assert!(
                (value - expected).abs() <= 1e-3 * (1.0 + expected.abs()),
                "{name} {key} at 8 s: {value} vs recorded {expected}"
            );
        }
        let baseline = recorded["constant_velocity"]["8"]["minFDE"].as_f64().unwrap();
        assert!(got.min_fde < baseline, "{name} minFDE {} vs constant velocity {baseline}", got.min_fde);
    }
}
