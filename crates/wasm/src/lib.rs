//! The browser binding: parse and validate scenarios, summarise and draw them.
//!
//! Errors cross into JavaScript as `Error` objects with the same readable messages the
//! CLI prints (the JS wrapper in `web/prospect.js` turns them into rejected promises).

use prospect_core::render::{RenderOptions, ViewFrame, render_svg};
use prospect_core::scenario::{CURRENT_STEP, Scenario as CoreScenario};
use serde::Serialize;
use wasm_bindgen::prelude::*;

/// The version of this package (and of the scenario format it reads).
#[wasm_bindgen(js_name = version)]
pub fn version() -> String {
    format!(
        "prospect-wasm {} (scenario format {})",
        env!("CARGO_PKG_VERSION"),
        prospect_core::scenario::FORMAT_VERSION
    )
}

/// A parsed, validated scenario.
#[wasm_bindgen(js_name = Scenario)]
pub struct WasmScenario {
    inner: CoreScenario,
}

#[derive(Serialize)]
struct Summary<'a> {
    scenario_id: &'a str,
    network: &'a str,
    source: &'a str,
    has_future: bool,
    steps: usize,
    tracks: usize,
    tracks_valid_now: usize,
    lanes: usize,
    interactive_pair: [i64; 2],
    interaction: Option<String>,
}

#[wasm_bindgen(js_class = Scenario)]
impl WasmScenario {
    /// Parses scenario JSON; throws an `Error` naming the field and track/lane id when
    /// the scenario is invalid.
    #[wasm_bindgen(constructor)]
    pub fn new(json: &str) -> Result<WasmScenario, JsError> {
        CoreScenario::from_json_str(json)
            .map(|inner| WasmScenario { inner })
            .map_err(|e| JsError::new(&e.to_string()))
    }

    #[wasm_bindgen(getter, js_name = scenarioId)]
    pub fn scenario_id(&self) -> String {
        self.inner.scenario_id.clone()
    }

    /// A JSON summary (id, source, counts, the pair).
    #[wasm_bindgen(js_name = summaryJson)]
    pub fn summary_json(&self) -> String {
        let s = &self.inner;
        let summary = Summary {
            scenario_id: &s.scenario_id,
            network: &s.source.network,
            source: s.source.kind.name(),
            has_future: s.has_future,
            steps: s.num_steps(),
            tracks: s.tracks.len(),
            tracks_valid_now: s
                .tracks
                .iter()
                .filter(|t| t.is_valid_at(CURRENT_STEP))
                .count(),
            lanes: s.map.lanes.len(),
            interactive_pair: s.interactive_pair,
            interaction: s.interaction.map(|k| k.name().to_string()),
        };
        serde_json::to_string(&summary).expect("a summary always serialises")
    }

    /// The scenario as an SVG document. `frame` is `"agent-a"` (default) or `"world"`.
    #[wasm_bindgen(js_name = renderSvg)]
    pub fn render_svg(
        &self,
        frame: Option<String>,
        width: Option<u32>,
        height: Option<u32>,
    ) -> Result<String, JsError> {
        let frame = match frame.as_deref() {
            None | Some("agent-a") => ViewFrame::AgentA,
            Some("world") => ViewFrame::World,
            Some(other) => {
                return Err(JsError::new(&format!(
                    "unknown frame {other:?}: use \"agent-a\" or \"world\""
                )));
            }
        };
        let defaults = RenderOptions::default();
        let options = RenderOptions {
            frame,
            width: width.unwrap_or(defaults.width).clamp(64, 8192),
            height: height.unwrap_or(defaults.height).clamp(64, 8192),
            ..defaults
        };
        render_svg(&self.inner, &options).map_err(|e| JsError::new(&e.to_string()))
    }
}
