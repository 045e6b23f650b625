//! From a mined pair to a [`Scenario`]: the window's tracks around the pair and the map
//! cropped to a radius around it.

use super::mining::MinedPair;
use super::net::Net;
use super::signals::{SignalPlan, womd_state};
use super::tracks::{DT, SimTrack};
use prospect_core::geometry::{distance, resample};
use prospect_core::scenario::{
    CURRENT_STEP, FORMAT_VERSION, Lane, LaneSignal, Map, NUM_STEPS, Point, Scenario, Source,
    SourceKind, StopLine, Track,
};
use std::collections::{BTreeSet, HashMap, HashSet};

/// How much of the map and the traffic a scenario keeps. The map radius depends only on
/// the present (the agents' current speeds), never on where they end up: a crop around
/// the future endpoints would tell a model where the agents go.
#[derive(Debug, Clone)]
pub struct CropConfig {
    /// Lanes within `map_base_m + map_horizon_s · v` of either agent's current
    /// position are kept (v: the faster agent's current speed), bounded below and above.
    pub map_base_m: f64,
    pub map_horizon_s: f64,
    pub map_min_m: f64,
    pub map_max_m: f64,
    /// Objects seen during the history this close to either agent's current position are kept.
    pub track_radius_m: f64,
    /// Lane centerlines are resampled to at most this spacing before cropping.
    pub lane_spacing_m: f64,
}

impl Default for CropConfig {
    fn default() -> Self {
        CropConfig {
            map_base_m: 25.0,
            map_horizon_s: 8.5,
            map_min_m: 60.0,
            map_max_m: 150.0,
            track_radius_m: 60.0,
            lane_spacing_m: 4.0,
        }
    }
}

/// The network's lanes, resampled once for cropping, and the simulation's signals.
pub struct CropMap<'a> {
    net: &'a Net,
    dense: Vec<Vec<Point>>,
    config: CropConfig,
    signals: Option<&'a SignalPlan>,
}

impl<'a> CropMap<'a> {
    pub fn new(net: &'a Net, config: CropConfig) -> CropMap<'a> {
        let dense = net
            .lanes
            .iter()
            .map(|l| resample(&l.shape, config.lane_spacing_m))
            .collect();
        CropMap {
            net,
            dense,
            config,
            signals: None,
        }
    }

    /// Signal states for the scenarios' `map.traffic_lights`.
    pub fn with_signals(mut self, plan: &'a SignalPlan) -> CropMap<'a> {
        self.signals = Some(plan);
        self
    }

    /// The stop signs and, for a window starting at simulation step `start`, the state
    /// of every signalised link whose via lane `map` keeps, at each of its 91 steps.
    pub fn add_controls(&self, map: &mut Map, start: u32) {
        // The kept lanes' first and last points: a control is kept when the point it
        // stands at is (a via lane's start, an approach lane's end).
        let ends: HashMap<i64, (Point, Point)> = map
            .lanes
            .iter()
            .filter_map(|l| Some((l.id, (*l.points.first()?, *l.points.last()?))))
            .collect();
        let kept_at = |lane: usize, point: Option<&Point>, last: bool| -> Option<Point> {
            let &p = point?;
            let (first, end) = ends.get(&(lane as i64))?;
            (distance(if last { *end } else { *first }, p) < 1e-6).then_some(p)
        };
        let links = &self.net.links;
        // One stop sign per approach lane, where the lane ends.
        let stop_lanes: BTreeSet<usize> = links
            .iter()
            .filter(|l| l.is_stop())
            .map(|l| l.from)
            .collect();
        map.stop_lines = stop_lanes
            .into_iter()
            .filter_map(|lane| {
                let end = kept_at(lane, self.net.lanes[lane].shape.last(), true)?;
                Some(StopLine {
                    id: lane as i64,
                    lane_ids: vec![lane as i64],
                    points: vec![end],
                })
            })
            .collect();
        let Some(plan) = self.signals else { return };
        let mut seen = HashSet::new();
        let controlled: Vec<(usize, Point, &str, usize)> = links
            .iter()
            .filter_map(|l| {
                let (tl, index) = l.signal.as_ref()?;
                let stop = kept_at(l.via, self.net.lanes[l.via].shape.first(), false)?;
                seen.insert(l.via)
                    .then_some((l.via, stop, tl.as_str(), *index))
            })
            .collect();
        if controlled.is_empty() {
            return;
        }
        map.traffic_lights = (0..NUM_STEPS as u32)
            .map(|k| {
                let time = f64::from(start + k) * DT;
                controlled
                    .iter()
                    .filter_map(|&(via, stop, tl, index)| {
                        let state = womd_state(plan.link_state(tl, index, time)?)?;
                        Some(LaneSignal {
                            lane_id: via as i64,
                            state,
                            stop_point: Some(stop),
                        })
                    })
                    .collect()
            })
            .collect();
    }

    /// The map radius for agents currently moving at up to `speed` m/s.
    pub fn radius(&self, speed: f64) -> f64 {
        let c = &self.config;
        (c.map_base_m + c.map_horizon_s * speed).clamp(c.map_min_m, c.map_max_m)
    }

    /// Lanes within `r` of `centers`, each clipped to its part inside (one point of
    /// margin each side), with topology restricted to the kept lanes.
    pub fn crop(&self, centers: &[Point], r: f64) -> Map {
        let mut kept: Vec<(usize, Vec<Point>)> = Vec::new();
        for (i, points) in self.dense.iter().enumerate() {
            let inside: Vec<usize> = (0..points.len())
                .filter(|&k| centers.iter().any(|&c| distance(points[k], c) <= r))
                .collect();
            if let (Some(&first), Some(&last)) = (inside.first(), inside.last()) {
                let from = first.saturating_sub(1);
                let to = (last + 1).min(points.len() - 1);
                if to > from {
                    kept.push((i, points[from..=to].to_vec()));
                }
            }
        }
        let ids: HashMap<usize, i64> = kept.iter().map(|(i, _)| (*i, *i as i64)).collect();
        let keep = |list: &[usize]| {
            list.iter()
                .filter_map(|j| ids.get(j).copied())
                .collect::<Vec<i64>>()
        };
        let lanes = kept
            .into_iter()
            .map(|(i, points)| {
                let l = &self.net.lanes[i];
                Lane {
                    id: i as i64,
                    lane_type: l.lane_type,
                    points,
                    predecessors: keep(&l.predecessors),
                    successors: keep(&l.successors),
                    left_neighbors: keep(l.left.as_slice()),
                    right_neighbors: keep(l.right.as_slice()),
                    is_junction: l.internal,
                    speed_limit_mps: Some(l.speed),
                    yields_to: l.yields_to.as_deref().map(keep),
                }
            })
            .collect();
        Map {
            lanes,
            ..Map::default()
        }
    }
}

/// What a scenario covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Extent {
    /// For learning and evaluating a predictor: objects seen near the pair during the
    /// history, a map around the pair's current positions — the future decides nothing.
    #[default]
    Prediction,
    /// For replays (`Scenario::at_step`, the demo): objects near the pair at any step
    /// of the window, a map around the pair's positions over the whole window, so any
    /// step can be the current one.
    Replay,
}

/// Where the scenarios of one simulation come from.
#[derive(Debug, Clone)]
pub struct Provenance {
    pub network: String,
    pub seed: u64,
    pub generator: String,
}

/// One track's columns over the window `start..start + 91` (invalid outside its span).
fn track_columns(t: &SimTrack, start: u32) -> Track {
    let mut track = Track {
        id: t.id,
        object_type: t.class.object_type,
        x: vec![0.0; NUM_STEPS],
        y: vec![0.0; NUM_STEPS],
        heading: vec![0.0; NUM_STEPS],
        vx: vec![0.0; NUM_STEPS],
        vy: vec![0.0; NUM_STEPS],
        length: vec![t.class.length; NUM_STEPS],
        width: vec![t.class.width; NUM_STEPS],
        valid: vec![false; NUM_STEPS],
    };
    for k in 0..NUM_STEPS {
        if let Some(s) = t.at(start + k as u32) {
            track.x[k] = s.center[0];
            track.y[k] = s.center[1];
            track.heading[k] = s.heading as f32;
            track.vx[k] = (s.speed * s.heading.cos()) as f32;
            track.vy[k] = (s.speed * s.heading.sin()) as f32;
            track.valid[k] = true;
        }
    }
    track
}

/// Builds the scenario of `pair`. `tracks` must be indexed by id (as `split_tracks` makes them).
/// Besides the pair, every kept vehicle present for the whole window whose top speed in
/// it reaches `moving_speed` is a track to predict.
pub fn assemble(
    crop: &CropMap,
    tracks: &[SimTrack],
    pair: &MinedPair,
    provenance: &Provenance,
    extent: Extent,
    moving_speed: f64,
) -> Scenario {
    let start = pair.window_start;
    let end = start + NUM_STEPS as u32 - 1;
    let [a, b] = pair.agents.map(|id| &tracks[id as usize]);
    let now = start + CURRENT_STEP as u32;
    let (a_now, b_now) = (
        a.at(now).expect("agent").center,
        b.at(now).expect("agent").center,
    );
    let speed = a
        .at(now)
        .expect("agent")
        .speed
        .max(b.at(now).expect("agent").speed);
    let radius = crop.config.track_radius_m;
    let mut scenario_tracks = vec![track_columns(a, start), track_columns(b, start)];
    let mut tracks_to_predict = vec![a.id, b.id];
    for t in tracks {
        if t.id == a.id || t.id == b.id || t.last_step() < start || t.first_step > end {
            continue;
        }
        let near = match extent {
            // Seen near the pair during the history: whether an object comes close later
            // is the future, and must not decide what the scenario shows.
            Extent::Prediction => (start..=now).filter_map(|step| t.at(step)).any(|s| {
                distance(s.center, a_now) <= radius || distance(s.center, b_now) <= radius
            }),
            // Near either agent where that agent is, at any step of the window.
            Extent::Replay => (start..=end).any(|step| {
                t.at(step).is_some_and(|s| {
                    [a, b]
                        .iter()
                        .filter_map(|agent| agent.at(step))
                        .any(|agent| distance(s.center, agent.center) <= radius)
                })
            }),
        };
        if near {
            if t.covers(start, NUM_STEPS as u32)
                && t.window(start).iter().any(|s| s.speed >= moving_speed)
            {
                tracks_to_predict.push(t.id);
            }
            scenario_tracks.push(track_columns(t, start));
        }
    }
    let mut map = match extent {
        Extent::Prediction => crop.crop(&[a_now, b_now], crop.radius(speed)),
        // The pair's positions every second of the window, each with the map radius.
        Extent::Replay => {
            let centers: Vec<Point> = (start..=end)
                .step_by(10)
                .chain([end])
                .flat_map(|step| [a.at(step), b.at(step)])
                .flatten()
                .map(|s| s.center)
                .collect();
            crop.crop(&centers, crop.radius(speed))
        }
    };
    crop.add_controls(&mut map, start);
    let window_s = [f64::from(start) * DT, f64::from(end) * DT];
    Scenario {
        format_version: FORMAT_VERSION,
        scenario_id: format!(
            "sumo-{}-s{}-{start:07}-{}-{}",
            provenance.network, provenance.seed, a.id, b.id
        ),
        source: Source {
            kind: SourceKind::Sumo,
            network: provenance.network.clone(),
            seed: Some(provenance.seed),
            window_s,
            generator: provenance.generator.clone(),
        },
        has_future: true,
        tracks: scenario_tracks,
        map,
        interactive_pair: [a.id, b.id],
        tracks_to_predict,
        interaction: Some(pair.kind),
    }
}
