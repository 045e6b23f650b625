//! Weights bytes → a checked model (which then predicts a shipped scene) or a typed
//! `WeightsError`.
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use prospect_core::model::{Mode, Model, block_on};
use prospect_core::scenario::Scenario;

fn scene() -> &'static Scenario {
    static SCENE: OnceLock<Scenario> = OnceLock::new();
    SCENE.get_or_init(|| prospect_core::synthetic::junction_scenario(3, &Default::default()))
}

fuzz_target!(|data: &[u8]| {
    let Ok(model) = Model::from_safetensors(data) else { return };
    // Only small models: a valid file of a large config is slow, not wrong.
    let c = model.config();
    if c.hidden * c.features.max_polylines * c.features.max_vectors > 1 << 16 || c.features.targets.count > 2000 {
        return;
    }
    let _ = block_on(model.predict(scene(), Mode::Marginal));
});
