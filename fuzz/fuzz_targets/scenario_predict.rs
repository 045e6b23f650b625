//! Scenario JSON → validation → a prediction with a tiny model: any input either is
//! refused with a typed error or predicts K pairs; nothing panics or hangs.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use prospect_core::model::config::ModelConfig;
use prospect_core::model::{Mode, Model, Weights, block_on};
use prospect_core::scenario::Scenario;

fn model() -> &'static Model {
    static MODEL: OnceLock<Model> = OnceLock::new();
    MODEL.get_or_init(|| {
        // Every input the scene feeds: the lane features at both heads, the route time
        // (speed limits of any value) and the right of way among them, and the rule
        // between the pair's links at ψ.
        let mut config = ModelConfig {
            hidden: 4,
            m: 6,
            n: 3,
            score_lanes: true,
            route_time: true,
            right_of_way: true,
            pair_rule: true,
            ..ModelConfig::default()
        };
        config.features.max_polylines = 6;
        config.features.max_vectors = 4;
        config.features.targets.count = 24;
        Model::on_cpu(&Weights::random(&config, 1))
    })
}

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(scenario) = Scenario::from_json_str(text) else { return };
    let model = model();
    for mode in [Mode::Joint, Mode::Marginal] {
        if let Ok(p) = block_on(model.predict(&scenario, mode)) {
            assert_eq!(p.pairs.len(), model.config().selection.k.min(model.config().n * model.config().n));
            assert!(p.pairs.iter().all(|pair| pair.score.is_finite()));
        }
    }
    // A replay of any step that exists is a scenario too, or a typed error.
    for step in [0, 45, 90] {
        if let Ok(s) = scenario.at_step(step) {
            s.validate().expect("a replay of a valid scenario is valid");
        }
    }
});
