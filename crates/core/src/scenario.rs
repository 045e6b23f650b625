//! The scenario format: one interactive scene of 9.1 s at 10 Hz, as in WOMD.
//!
//! A scenario holds 91 steps (index [`CURRENT_STEP`] = 10 is "now", 80 future steps) or,
//! when the future is unknown (`has_future: false`, as in WOMD test files), only the 11
//! history steps. Per-step track values are stored column-wise (`x: [..91]`, `y: [..91]`,
//! …): compact in JSON, cheap to slice, and the layout the features read.
//!
//! World coordinates (`x`, `y`, map points) are `f64` because real maps sit kilometres
//! from their origin (UTM); everything relative (heading, velocity, size) is `f32` as in
//! WOMD. JSON is written with shortest round-trip float formatting and read with exact
//! parsing, so JSON ↔ binary conversion is bit-exact.
//!
//! Optional fields are always written (`null` / `[]` in JSON), never skipped: the binary
//! shard encoding is positional, so every field must be present in both directions.
//!
//! [`Scenario::from_json_str`] parses *and* validates; every rule broken yields a
//! [`ScenarioError`] naming the field and the track or lane id.

use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// The version of this format written by this build. It also reads the one before
/// ([`OLDEST_FORMAT_VERSION`]), whose scenarios read as ones whose map does not give the
/// right of way ([`Lane::yields_to`] `None`).
pub const FORMAT_VERSION: u32 = 2;
/// The oldest version this build reads: 1, before [`Lane::yields_to`].
pub const OLDEST_FORMAT_VERSION: u32 = 1;
/// Steps in a scenario with a future: 1.1 s of history + 8 s of future at 10 Hz.
pub const NUM_STEPS: usize = 91;
/// Index of the current step ("now").
pub const CURRENT_STEP: usize = 10;
/// Steps up to and including the current one.
pub const HISTORY_STEPS: usize = CURRENT_STEP + 1;
/// Future steps (11..=90).
pub const FUTURE_STEPS: usize = NUM_STEPS - HISTORY_STEPS;
/// Sampling rate of every per-step array.
pub const STEP_HZ: f64 = 10.0;

/// A 2-D point in world coordinates (metres).
pub type Point = [f64; 2];

/// One interactive scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub format_version: u32,
    pub scenario_id: String,
    pub source: Source,
    /// `false` when only the 11 history steps exist (nothing to evaluate against).
    pub has_future: bool,
    pub tracks: Vec<Track>,
    pub map: Map,
    /// The two agents predicted jointly: `[agent A, agent B]`.
    pub interactive_pair: [i64; 2],
    /// Track ids the scene asks predictions for (WOMD's `tracks_to_predict`).
    pub tracks_to_predict: Vec<i64>,
    /// How the pair interacts, when the generator knows it.
    #[serde(default)]
    pub interaction: Option<InteractionKind>,
}

/// Where a scenario came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    pub kind: SourceKind,
    /// Road network (SUMO net name, WOMD file, synthetic layout).
    pub network: String,
    /// Simulation or generator seed, when there is one.
    #[serde(default)]
    pub seed: Option<u64>,
    /// Simulated (or log) time of step 0 and of the last step, seconds.
    pub window_s: [f64; 2],
    /// Tool and version that wrote the scenario.
    pub generator: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    Sumo,
    Womd,
    Synthetic,
}

impl SourceKind {
    /// The name as the format writes it.
    pub fn name(self) -> &'static str {
        match self {
            SourceKind::Sumo => "sumo",
            SourceKind::Womd => "womd",
            SourceKind::Synthetic => "synthetic",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InteractionKind {
    Crossing,
    TurnVsOncoming,
    Merge,
    Following,
}

impl InteractionKind {
    /// The name as the format writes it.
    pub fn name(self) -> &'static str {
        match self {
            InteractionKind::Crossing => "crossing",
            InteractionKind::TurnVsOncoming => "turn_vs_oncoming",
            InteractionKind::Merge => "merge",
            InteractionKind::Following => "following",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectType {
    Vehicle,
    Pedestrian,
    Cyclist,
    Other,
}

impl ObjectType {
    pub const ALL: [ObjectType; 4] = [
        ObjectType::Vehicle,
        ObjectType::Pedestrian,
        ObjectType::Cyclist,
        ObjectType::Other,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ObjectType::Vehicle => "vehicle",
            ObjectType::Pedestrian => "pedestrian",
            ObjectType::Cyclist => "cyclist",
            ObjectType::Other => "other",
        }
    }
}

/// One object's states, column-wise: every array has one entry per step.
///
/// Values at invalid steps carry no meaning but must still be finite numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Track {
    pub id: i64,
    pub object_type: ObjectType,
    /// Centre of the bounding box, world metres.
    #[serde(with = "nullable")]
    pub x: Vec<f64>,
    #[serde(with = "nullable")]
    pub y: Vec<f64>,
    /// Radians, counter-clockwise from +x.
    #[serde(with = "nullable")]
    pub heading: Vec<f32>,
    /// Velocity in the world frame, m/s.
    #[serde(with = "nullable")]
    pub vx: Vec<f32>,
    #[serde(with = "nullable")]
    pub vy: Vec<f32>,
    /// Box size, metres.
    #[serde(with = "nullable")]
    pub length: Vec<f32>,
    #[serde(with = "nullable")]
    pub width: Vec<f32>,
    pub valid: Vec<bool>,
}

impl Track {
    pub fn position(&self, step: usize) -> Point {
        [self.x[step], self.y[step]]
    }

    /// Speed at `step`, m/s.
    pub fn speed(&self, step: usize) -> f64 {
        f64::from(self.vx[step]).hypot(f64::from(self.vy[step]))
    }

    pub fn is_valid_at(&self, step: usize) -> bool {
        self.valid.get(step).copied().unwrap_or(false)
    }

    /// Last valid step, if any.
    pub fn last_valid_step(&self) -> Option<usize> {
        self.valid.iter().rposition(|&v| v)
    }

    /// The `f64` per-step columns, by field name.
    pub fn f64_columns(&self) -> [(&'static str, &[f64]); 2] {
        [("x", &self.x), ("y", &self.y)]
    }

    /// The `f32` per-step columns, by field name.
    pub fn f32_columns(&self) -> [(&'static str, &[f32]); 5] {
        [
            ("heading", &self.heading),
            ("vx", &self.vx),
            ("vy", &self.vy),
            ("length", &self.length),
            ("width", &self.width),
        ]
    }

    /// Keeps only the first `steps` steps (e.g. the 11 history steps of a test split).
    pub fn truncate(&mut self, steps: usize) {
        self.x.truncate(steps);
        self.y.truncate(steps);
        for column in [
            &mut self.heading,
            &mut self.vx,
            &mut self.vy,
            &mut self.length,
            &mut self.width,
        ] {
            column.truncate(steps);
        }
        self.valid.truncate(steps);
    }
}

/// The road map around the scene.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Map {
    pub lanes: Vec<Lane>,
    #[serde(default)]
    pub road_edges: Vec<RoadEdge>,
    #[serde(default)]
    pub road_lines: Vec<RoadLine>,
    #[serde(default)]
    pub stop_lines: Vec<StopLine>,
    /// Signal states per step (empty, or one entry per step of the scenario).
    #[serde(default)]
    pub traffic_lights: Vec<Vec<LaneSignal>>,
}

impl Map {
    /// Where `signal`'s lane may not be entered: its stop point, else the lane's first
    /// point (`None` for a lane the map lacks).
    pub fn stop_point(&self, signal: &LaneSignal) -> Option<Point> {
        signal.stop_point.or_else(|| self.lanes.iter().find(|l| l.id == signal.lane_id)?.points.first().copied())
    }
}

/// A lane centerline and its topology.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lane {
    pub id: i64,
    pub lane_type: LaneType,
    /// Centerline points in driving order, world metres.
    #[serde(with = "nullable_points")]
    pub points: Vec<Point>,
    #[serde(default)]
    pub predecessors: Vec<i64>,
    #[serde(default)]
    pub successors: Vec<i64>,
    #[serde(default)]
    pub left_neighbors: Vec<i64>,
    #[serde(default)]
    pub right_neighbors: Vec<i64>,
    /// Inside a junction (SUMO internal lanes, WOMD `interpolating` lanes).
    #[serde(default)]
    pub is_junction: bool,
    #[serde(default)]
    pub speed_limit_mps: Option<f32>,
    /// The junction's right of way, for a lane inside one: the lanes it must give way
    /// to where both are driven (at a light, while both are green). `None` where the
    /// map does not say (WOMD's maps, lanes outside junctions, scenarios of format
    /// version 1); `Some(vec![])` for a junction lane that gives way to none.
    #[serde(default)]
    pub yields_to: Option<Vec<i64>>,
}

impl Lane {
    /// Whether the junction's rule has this lane give way to `other` (false where the
    /// map does not say).
    pub fn gives_way_to(&self, other: &Lane) -> bool {
        self.yields_to.as_ref().is_some_and(|ids| ids.contains(&other.id))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaneType {
    Undefined,
    Freeway,
    SurfaceStreet,
    BikeLane,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadEdge {
    pub id: i64,
    pub kind: RoadEdgeKind,
    #[serde(with = "nullable_points")]
    pub points: Vec<Point>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoadEdgeKind {
    Unknown,
    Boundary,
    Median,
}

/// A painted line (lane divider), as WOMD's `RoadLine`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoadLine {
    pub id: i64,
    pub kind: RoadLineKind,
    #[serde(with = "nullable_points")]
    pub points: Vec<Point>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoadLineKind {
    Unknown,
    BrokenSingleWhite,
    SolidSingleWhite,
    SolidDoubleWhite,
    BrokenSingleYellow,
    BrokenDoubleYellow,
    SolidSingleYellow,
    SolidDoubleYellow,
    PassingDoubleYellow,
}

/// A stop line (or stop sign position) and the lanes it controls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopLine {
    pub id: i64,
    #[serde(default)]
    pub lane_ids: Vec<i64>,
    #[serde(with = "nullable_points")]
    pub points: Vec<Point>,
}

/// The state of the signal controlling one lane at one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaneSignal {
    pub lane_id: i64,
    pub state: SignalState,
    #[serde(default)]
    pub stop_point: Option<Point>,
}

/// WOMD's `TrafficSignalLaneState.State`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SignalState {
    Unknown,
    ArrowStop,
    ArrowCaution,
    ArrowGo,
    Stop,
    Caution,
    Go,
    FlashingStop,
    FlashingCaution,
}

/// Bounds on what a scenario may hold (docs/reliability.md). Beyond one, a scenario is
/// refused with [`ScenarioError::Limit`] naming it, so no input can make parsing,
/// features or the forward take unbounded time or memory.
pub mod limits {
    /// Bytes of scenario JSON text.
    pub const MAX_JSON_BYTES: usize = 64 * 1024 * 1024;
    /// Bytes of an id or name (scenario id, network, generator).
    pub const MAX_TEXT_BYTES: usize = 1024;
    pub const MAX_TRACKS: usize = 10_000;
    /// Lanes, road edges, road lines and stop lines together.
    pub const MAX_MAP_FEATURES: usize = 50_000;
    /// Points of all map features together.
    pub const MAX_MAP_POINTS: usize = 2_000_000;
    /// Length of one map feature's polyline, metres.
    pub const MAX_FEATURE_LENGTH_M: f64 = 50_000.0;
    /// |x| and |y| of any position, metres (UTM northings stay below 1e7).
    pub const MAX_COORDINATE_M: f64 = 2.0e7;
    /// |vx| and |vy|, metres per second.
    pub const MAX_SPEED_MPS: f32 = 300.0;
    /// A box's length or width, metres.
    pub const MAX_SIZE_M: f32 = 200.0;
    /// Signal states at one step.
    pub const MAX_SIGNALS_PER_STEP: usize = 10_000;
}

/// Every way a scenario can be rejected. Each variant names the offending field and the
/// track or lane id, so a user can find the value in the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("invalid scenario JSON at line {line}, column {column}: {message}")]
    Json {
        line: usize,
        column: usize,
        message: String,
    },
    #[error("format_version {found} is not supported (this build reads versions 1 to {supported})")]
    UnsupportedVersion { found: u32, supported: u32 },
    #[error("format_version 1 has no `{field}`: a scenario that holds it is version {version}")]
    NewerField { field: &'static str, version: u32 },
    #[error("scenario_id is empty")]
    EmptyScenarioId,
    #[error("source.{field} is not a finite number")]
    NonFiniteSource { field: &'static str },
    #[error(
        "track {track_id}: `{field}` has {found} steps, expected {expected} \
         (91 with a future, 11 when has_future is false)"
    )]
    StepCount {
        track_id: i64,
        field: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("track {track_id}: `{field}` at step {step} is not a finite number")]
    NonFiniteTrack {
        track_id: i64,
        field: &'static str,
        step: usize,
    },
    #[error("track {track_id}: `{field}` at step {step} must be positive where the track is valid")]
    NonPositiveSize {
        track_id: i64,
        field: &'static str,
        step: usize,
    },
    #[error("track id {track_id} appears more than once")]
    DuplicateTrack { track_id: i64 },
    #[error("map.lanes is empty: a scenario needs at least one lane")]
    EmptyMap,
    #[error("{feature} {id}: `{field}` entry {index} is not a finite number")]
    NonFiniteMap {
        feature: &'static str,
        id: i64,
        field: &'static str,
        index: usize,
    },
    #[error("{feature} {id}: has {found} points, needs at least {needed}")]
    TooFewPoints {
        feature: &'static str,
        id: i64,
        found: usize,
        needed: usize,
    },
    #[error("{feature} id {id} appears more than once")]
    DuplicateMapId { feature: &'static str, id: i64 },
    #[error("{feature} {id}: `{field}` refers to lane {target}, which is not in the map")]
    UnknownLane {
        feature: &'static str,
        id: i64,
        field: &'static str,
        target: i64,
    },
    #[error("map.traffic_lights has {found} steps, expected {expected}")]
    SignalStepCount { found: usize, expected: usize },
    #[error("interactive_pair: track {track_id} does not exist")]
    PairTrackMissing { track_id: i64 },
    #[error("interactive_pair: both entries are track {track_id}")]
    PairSameTrack { track_id: i64 },
    #[error("interactive_pair: track {track_id} is not valid at the current step ({CURRENT_STEP})")]
    PairInvalidAtCurrent { track_id: i64 },
    #[error("tracks_to_predict: track {track_id} does not exist")]
    PredictTrackMissing { track_id: i64 },
    #[error("{what}: {found} is beyond the limit of {limit} (docs/reliability.md)")]
    Limit { what: String, found: String, limit: String },
    #[error("step {step} is outside the scenario's {steps} steps")]
    StepOutOfRange { step: usize, steps: usize },
    #[error("interactive_pair: track {track_id} is not valid at step {step}, which cannot become the current step")]
    PairInvalidAtStep { track_id: i64, step: usize },
}

impl Scenario {
    /// Parses a JSON scenario and validates it.
    pub fn from_json_str(text: &str) -> Result<Scenario, ScenarioError> {
        if text.len() > limits::MAX_JSON_BYTES {
            return Err(limit("scenario JSON", format!("{} bytes", text.len()), format!("{} bytes", limits::MAX_JSON_BYTES)));
        }
        let mut scenario: Scenario = serde_json::from_str(text).map_err(|e| ScenarioError::Json {
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        scenario.upgrade()?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Brings a scenario of an older format version this build reads to
    /// [`FORMAT_VERSION`]: version 1 has no right of way, which reads as `None`.
    pub fn upgrade(&mut self) -> Result<(), ScenarioError> {
        if !(OLDEST_FORMAT_VERSION..=FORMAT_VERSION).contains(&self.format_version) {
            return Err(ScenarioError::UnsupportedVersion {
                found: self.format_version,
                supported: FORMAT_VERSION,
            });
        }
        if self.format_version == 1 && self.map.lanes.iter().any(|l| l.yields_to.is_some()) {
            return Err(ScenarioError::NewerField { field: "yields_to", version: 2 });
        }
        self.format_version = FORMAT_VERSION;
        Ok(())
    }

    /// Compact JSON (shortest round-trip floats).
    pub fn to_json_string(&self) -> String {
        serde_json::to_string(self).expect("a scenario always serialises")
    }

    /// Indented JSON, for files people read.
    pub fn to_json_string_pretty(&self) -> String {
        serde_json::to_string_pretty(self).expect("a scenario always serialises")
    }

    /// Steps every per-step array must have: 91, or 11 without a future.
    pub fn num_steps(&self) -> usize {
        if self.has_future {
            NUM_STEPS
        } else {
            HISTORY_STEPS
        }
    }

    pub fn track(&self, id: i64) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    /// The scenario re-indexed so that `step` is the current step (for replays): the
    /// history is the 11 steps up to `step` (steps before 0 invalid), the future what
    /// follows (padded with invalid steps to the same length), `traffic_lights` shifted
    /// alike, the source window moved with it. Both agents of the pair must be valid at
    /// `step`. The scene keeps what it holds: objects seen in its original history and
    /// a map cropped around the original current positions, so late steps of a scene
    /// made for step 10 miss later arrivals.
    pub fn at_step(&self, step: usize) -> Result<Scenario, ScenarioError> {
        let steps = self.num_steps();
        if step >= steps {
            return Err(ScenarioError::StepOutOfRange { step, steps });
        }
        for track in self.pair_tracks()? {
            if !track.is_valid_at(step) {
                return Err(ScenarioError::PairInvalidAtStep { track_id: track.id, step });
            }
        }
        // New index k holds old step k + step − CURRENT_STEP, when that exists.
        let old = |k: usize| (k + step).checked_sub(CURRENT_STEP).filter(|&o| o < steps);
        fn shift<T: Copy + Default>(column: &[T], old: &dyn Fn(usize) -> Option<usize>) -> Vec<T> {
            (0..column.len()).map(|k| old(k).map_or_else(T::default, |o| column[o])).collect()
        }
        let mut out = self.clone();
        for track in &mut out.tracks {
            let valid: Vec<bool> = (0..steps).map(|k| old(k).is_some_and(|o| track.valid[o])).collect();
            track.x = shift(&track.x, &old);
            track.y = shift(&track.y, &old);
            for column in [&mut track.heading, &mut track.vx, &mut track.vy, &mut track.length, &mut track.width] {
                *column = shift(column, &old);
            }
            track.valid = valid;
        }
        if !self.map.traffic_lights.is_empty() {
            out.map.traffic_lights = (0..steps)
                .map(|k| old(k).map(|o| self.map.traffic_lights[o].clone()).unwrap_or_default())
                .collect();
        }
        let moved = (step as f64 - CURRENT_STEP as f64) / STEP_HZ;
        out.source.window_s = [self.source.window_s[0] + moved, self.source.window_s[1] + moved];
        Ok(out)
    }

    /// The two tracks of the interactive pair, `[A, B]`.
    pub fn pair_tracks(&self) -> Result<[&Track; 2], ScenarioError> {
        let get = |id| {
            self.track(id)
                .ok_or(ScenarioError::PairTrackMissing { track_id: id })
        };
        Ok([
            get(self.interactive_pair[0])?,
            get(self.interactive_pair[1])?,
        ])
    }

    /// Checks every rule of the format; the first broken one is returned.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.format_version != FORMAT_VERSION {
            return Err(ScenarioError::UnsupportedVersion {
                found: self.format_version,
                supported: FORMAT_VERSION,
            });
        }
        if self.scenario_id.is_empty() {
            return Err(ScenarioError::EmptyScenarioId);
        }
        self.validate_limits()?;
        if !self.source.window_s.iter().all(|v| v.is_finite()) {
            return Err(ScenarioError::NonFiniteSource { field: "window_s" });
        }
        let steps = self.num_steps();
        let mut track_ids = HashSet::with_capacity(self.tracks.len());
        for track in &self.tracks {
            if !track_ids.insert(track.id) {
                return Err(ScenarioError::DuplicateTrack { track_id: track.id });
            }
            validate_track(track, steps)?;
        }
        self.validate_map(steps)?;
        self.validate_agents()
    }

    /// The bounds of [`limits`], checked before anything costs time in proportion to them.
    fn validate_limits(&self) -> Result<(), ScenarioError> {
        use limits::*;
        for (what, text) in [
            ("scenario_id", &self.scenario_id),
            ("source.network", &self.source.network),
            ("source.generator", &self.source.generator),
        ] {
            if text.len() > MAX_TEXT_BYTES {
                return Err(limit(what, format!("{} bytes", text.len()), format!("{MAX_TEXT_BYTES} bytes")));
            }
        }
        if self.tracks.len() > MAX_TRACKS {
            return Err(limit("tracks", format!("{} tracks", self.tracks.len()), format!("{MAX_TRACKS} tracks")));
        }
        if self.tracks_to_predict.len() > MAX_TRACKS {
            return Err(limit("tracks_to_predict", format!("{} ids", self.tracks_to_predict.len()), format!("{MAX_TRACKS} ids")));
        }
        for t in &self.tracks {
            let beyond = |field: &str, step: usize, v: f64, max: f64| {
                limit(&format!("track {}: `{field}` at step {step}", t.id), format!("{v:e}"), format!("±{max:e}"))
            };
            for (field, column) in t.f64_columns() {
                if let Some((step, &v)) = column.iter().enumerate().find(|(_, v)| v.is_finite() && v.abs() > MAX_COORDINATE_M) {
                    return Err(beyond(field, step, v, MAX_COORDINATE_M));
                }
            }
            for (field, column, max) in [("vx", &t.vx, MAX_SPEED_MPS), ("vy", &t.vy, MAX_SPEED_MPS), ("length", &t.length, MAX_SIZE_M), ("width", &t.width, MAX_SIZE_M)] {
                if let Some((step, &v)) = column.iter().enumerate().find(|(_, v)| v.is_finite() && v.abs() > max) {
                    return Err(beyond(field, step, f64::from(v), f64::from(max)));
                }
            }
        }
        let map = &self.map;
        let features: Vec<(&str, i64, &[Point])> = map
            .lanes
            .iter()
            .map(|l| ("lane", l.id, l.points.as_slice()))
            .chain(map.road_edges.iter().map(|e| ("road_edge", e.id, e.points.as_slice())))
            .chain(map.road_lines.iter().map(|l| ("road_line", l.id, l.points.as_slice())))
            .chain(map.stop_lines.iter().map(|s| ("stop_line", s.id, s.points.as_slice())))
            .collect();
        if features.len() > MAX_MAP_FEATURES {
            return Err(limit("map", format!("{} features", features.len()), format!("{MAX_MAP_FEATURES} features")));
        }
        let points: usize = features.iter().map(|(_, _, p)| p.len()).sum();
        if points > MAX_MAP_POINTS {
            return Err(limit("map", format!("{points} points"), format!("{MAX_MAP_POINTS} points")));
        }
        for (feature, id, pts) in features {
            if let Some((index, p)) = pts.iter().enumerate().find(|(_, p)| (p[0].is_finite() && p[0].abs() > MAX_COORDINATE_M) || (p[1].is_finite() && p[1].abs() > MAX_COORDINATE_M)) {
                return Err(limit(
                    &format!("{feature} {id}: point {index}"),
                    format!("({:e}, {:e})", p[0], p[1]),
                    format!("±{MAX_COORDINATE_M:e} per coordinate"),
                ));
            }
            let length: f64 = pts.windows(2).map(|w| crate::geometry::distance(w[0], w[1])).sum();
            if length.is_finite() && length > MAX_FEATURE_LENGTH_M {
                return Err(limit(&format!("{feature} {id}"), format!("{length:.0} m long"), format!("{MAX_FEATURE_LENGTH_M} m")));
            }
        }
        if let Some((step, signals)) = map.traffic_lights.iter().enumerate().find(|(_, s)| s.len() > MAX_SIGNALS_PER_STEP) {
            return Err(limit(
                &format!("map.traffic_lights step {step}"),
                format!("{} states", signals.len()),
                format!("{MAX_SIGNALS_PER_STEP} states"),
            ));
        }
        Ok(())
    }

    fn validate_map(&self, steps: usize) -> Result<(), ScenarioError> {
        let map = &self.map;
        if map.lanes.is_empty() {
            return Err(ScenarioError::EmptyMap);
        }
        let mut lane_ids = HashSet::with_capacity(map.lanes.len());
        for lane in &map.lanes {
            if !lane_ids.insert(lane.id) {
                return Err(ScenarioError::DuplicateMapId {
                    feature: "lane",
                    id: lane.id,
                });
            }
            check_points("lane", lane.id, &lane.points, 2)?;
            if let Some(limit) = lane.speed_limit_mps {
                if !limit.is_finite() {
                    return Err(ScenarioError::NonFiniteMap {
                        feature: "lane",
                        id: lane.id,
                        field: "speed_limit_mps",
                        index: 0,
                    });
                }
            }
        }
        let known = |feature, id, field, targets: &[i64]| match targets
            .iter()
            .find(|t| !lane_ids.contains(t))
        {
            Some(&target) => Err(ScenarioError::UnknownLane {
                feature,
                id,
                field,
                target,
            }),
            None => Ok(()),
        };
        for lane in &map.lanes {
            known("lane", lane.id, "predecessors", &lane.predecessors)?;
            known("lane", lane.id, "successors", &lane.successors)?;
            known("lane", lane.id, "left_neighbors", &lane.left_neighbors)?;
            known("lane", lane.id, "right_neighbors", &lane.right_neighbors)?;
            if let Some(yields_to) = &lane.yields_to {
                known("lane", lane.id, "yields_to", yields_to)?;
            }
        }
        unique_ids("road_edge", map.road_edges.iter().map(|e| e.id))?;
        for edge in &map.road_edges {
            check_points("road_edge", edge.id, &edge.points, 2)?;
        }
        unique_ids("road_line", map.road_lines.iter().map(|l| l.id))?;
        for line in &map.road_lines {
            check_points("road_line", line.id, &line.points, 2)?;
        }
        unique_ids("stop_line", map.stop_lines.iter().map(|s| s.id))?;
        for stop in &map.stop_lines {
            check_points("stop_line", stop.id, &stop.points, 1)?;
            known("stop_line", stop.id, "lane_ids", &stop.lane_ids)?;
        }
        if !map.traffic_lights.is_empty() {
            if map.traffic_lights.len() != steps {
                return Err(ScenarioError::SignalStepCount {
                    found: map.traffic_lights.len(),
                    expected: steps,
                });
            }
            for (step, signals) in map.traffic_lights.iter().enumerate() {
                for signal in signals {
                    let step_id = step as i64;
                    known("traffic_lights step", step_id, "lane_id", &[signal.lane_id])?;
                    if let Some(p) = signal.stop_point {
                        if !p.iter().all(|v| v.is_finite()) {
                            return Err(ScenarioError::NonFiniteMap {
                                feature: "traffic_lights step",
                                id: step_id,
                                field: "stop_point",
                                index: 0,
                            });
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn validate_agents(&self) -> Result<(), ScenarioError> {
        let [a, b] = self.interactive_pair;
        if a == b {
            return Err(ScenarioError::PairSameTrack { track_id: a });
        }
        for track in self.pair_tracks()? {
            if !track.is_valid_at(CURRENT_STEP) {
                return Err(ScenarioError::PairInvalidAtCurrent { track_id: track.id });
            }
        }
        if let Some(&missing) = self
            .tracks_to_predict
            .iter()
            .find(|&&id| self.track(id).is_none())
        {
            return Err(ScenarioError::PredictTrackMissing { track_id: missing });
        }
        Ok(())
    }
}

fn validate_track(track: &Track, steps: usize) -> Result<(), ScenarioError> {
    let id = track.id;
    let count = |field, found: usize| {
        if found == steps {
            Ok(())
        } else {
            Err(ScenarioError::StepCount {
                track_id: id,
                field,
                found,
                expected: steps,
            })
        }
    };
    let non_finite = |field, step| ScenarioError::NonFiniteTrack {
        track_id: id,
        field,
        step,
    };
    for (field, column) in track.f64_columns() {
        count(field, column.len())?;
    }
    for (field, column) in track.f32_columns() {
        count(field, column.len())?;
    }
    count("valid", track.valid.len())?;
    for (field, column) in track.f64_columns() {
        if let Some(step) = column.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(field, step));
        }
    }
    for (field, column) in track.f32_columns() {
        if let Some(step) = column.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(field, step));
        }
    }
    for (field, sizes) in [("length", &track.length), ("width", &track.width)] {
        if let Some(step) = (0..steps).find(|&s| track.valid[s] && sizes[s] <= 0.0) {
            return Err(ScenarioError::NonPositiveSize {
                track_id: id,
                field,
                step,
            });
        }
    }
    Ok(())
}

fn limit(what: &str, found: String, limit: String) -> ScenarioError {
    ScenarioError::Limit {
        what: what.to_string(),
        found,
        limit,
    }
}

fn check_points(
    feature: &'static str,
    id: i64,
    points: &[Point],
    needed: usize,
) -> Result<(), ScenarioError> {
    if points.len() < needed {
        return Err(ScenarioError::TooFewPoints {
            feature,
            id,
            found: points.len(),
            needed,
        });
    }
    match points
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        Some(index) => Err(ScenarioError::NonFiniteMap {
            feature,
            id,
            field: "points",
            index,
        }),
        None => Ok(()),
    }
}

fn unique_ids(feature: &'static str, ids: impl Iterator<Item = i64>) -> Result<(), ScenarioError> {
    let mut seen = HashSet::new();
    for id in ids {
        if !seen.insert(id) {
            return Err(ScenarioError::DuplicateMapId { feature, id });
        }
    }
    Ok(())
}

/// JSON cannot hold NaN or ±inf; serde_json writes them as `null`. Reading `null` back as
/// NaN (in human-readable formats only) lets validation report *which* value is not
/// finite instead of a bare type error. Binary formats store floats as raw bits.
mod nullable {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub trait Float: Copy + Serialize + for<'de> Deserialize<'de> {
        const NAN: Self;
    }
    impl Float for f32 {
        const NAN: Self = f32::NAN;
    }
    impl Float for f64 {
        const NAN: Self = f64::NAN;
    }

    pub fn serialize<F: Float, S: Serializer>(values: &[F], s: S) -> Result<S::Ok, S::Error> {
        values.serialize(s)
    }

    pub fn deserialize<'de, F: Float, D: Deserializer<'de>>(d: D) -> Result<Vec<F>, D::Error> {
        if d.is_human_readable() {
            let raw = Vec::<Option<F>>::deserialize(d)?;
            Ok(raw.into_iter().map(|v| v.unwrap_or(F::NAN)).collect())
        } else {
            Vec::<F>::deserialize(d)
        }
    }
}

/// Format version 1, for decoders that are not self-describing (the binary shards'
/// postcard): a version-1 record lacks [`Lane::yields_to`], so it decodes into these,
/// field for field in the order version 1 wrote them, and becomes a [`Scenario`] with
/// the right of way unknown. JSON needs none of this: a missing field reads `None`.
pub mod version1 {
    use super::{InteractionKind, LaneSignal, LaneType, Point, RoadEdge, RoadLine, Source, StopLine, Track};
    use serde::Deserialize;

    #[derive(Deserialize)]
    pub struct Scenario {
        format_version: u32,
        scenario_id: String,
        source: Source,
        has_future: bool,
        tracks: Vec<Track>,
        map: Map,
        interactive_pair: [i64; 2],
        tracks_to_predict: Vec<i64>,
        interaction: Option<InteractionKind>,
    }

    #[derive(Deserialize)]
    struct Map {
        lanes: Vec<Lane>,
        road_edges: Vec<RoadEdge>,
        road_lines: Vec<RoadLine>,
        stop_lines: Vec<StopLine>,
        traffic_lights: Vec<Vec<LaneSignal>>,
    }

    #[derive(Deserialize)]
    struct Lane {
        id: i64,
        lane_type: LaneType,
        #[serde(with = "super::nullable_points")]
        points: Vec<Point>,
        predecessors: Vec<i64>,
        successors: Vec<i64>,
        left_neighbors: Vec<i64>,
        right_neighbors: Vec<i64>,
        is_junction: bool,
        speed_limit_mps: Option<f32>,
    }

    impl From<Scenario> for super::Scenario {
        fn from(v: Scenario) -> super::Scenario {
            let lanes = v
                .map
                .lanes
                .into_iter()
                .map(|l| super::Lane {
                    id: l.id,
                    lane_type: l.lane_type,
                    points: l.points,
                    predecessors: l.predecessors,
                    successors: l.successors,
                    left_neighbors: l.left_neighbors,
                    right_neighbors: l.right_neighbors,
                    is_junction: l.is_junction,
                    speed_limit_mps: l.speed_limit_mps,
                    yields_to: None,
                })
                .collect();
            super::Scenario {
                format_version: v.format_version,
                scenario_id: v.scenario_id,
                source: v.source,
                has_future: v.has_future,
                tracks: v.tracks,
                map: super::Map {
                    lanes,
                    road_edges: v.map.road_edges,
                    road_lines: v.map.road_lines,
                    stop_lines: v.map.stop_lines,
                    traffic_lights: v.map.traffic_lights,
                },
                interactive_pair: v.interactive_pair,
                tracks_to_predict: v.tracks_to_predict,
                interaction: v.interaction,
            }
        }
    }
}

/// [`nullable`] for point lists.
mod nullable_points {
    use super::Point;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(points: &[Point], s: S) -> Result<S::Ok, S::Error> {
        points.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Point>, D::Error> {
        if d.is_human_readable() {
            let raw = Vec::<[Option<f64>; 2]>::deserialize(d)?;
            Ok(raw
                .into_iter()
                .map(|[x, y]| [x.unwrap_or(f64::NAN), y.unwrap_or(f64::NAN)])
                .collect())
        } else {
            Vec::<Point>::deserialize(d)
        }
    }
}
