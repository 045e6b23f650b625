//! Waymo Open Motion Dataset: reading `Scenario` protos from TFRecord files into our
//! format, writing them back, and writing challenge submissions.
//!
//! Carried: tracks (x, y as f64; heading, velocity, size as f32; validity — WOMD's
//! invalid states hold −1 in every field and stay as they are, marked invalid), lanes
//! with entry/exit lanes and neighbours, road lines, road edges, stop signs (as stop
//! lines of one point), traffic-signal states per step, the interactive pair
//! (`objects_of_interest`) and `tracks_to_predict`. Not carried (docs/womd.md): z and
//! height, crosswalk / speed-bump / driveway polygons, lane boundary segments, the SDC
//! index, difficulty levels, lidar and camera data. Polylines with fewer than two
//! points and references to features the file does not hold are dropped and counted.

pub mod proto;
pub mod tfrecord;

use crate::womd::tfrecord::{RecordError, RecordReader, write_record};
use prospect_core::metrics::eval::PredictionRecord;
use prospect_core::scenario::{
    FORMAT_VERSION, HISTORY_STEPS, Lane, LaneSignal, LaneType, Map, NUM_STEPS, ObjectType, Point,
    RoadEdge, RoadEdgeKind, RoadLine, RoadLineKind, Scenario, ScenarioError, SignalState, Source,
    SourceKind, StopLine, Track,
};
use prost::Message;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

const MPH_TO_MPS: f64 = 0.44704;

#[derive(Debug, thiserror::Error)]
pub enum WomdError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Record { path: PathBuf, source: RecordError },
    #[error("{path}: record {record}: not a Scenario proto: {message}")]
    Decode {
        path: PathBuf,
        record: u64,
        message: String,
    },
    #[error("{path}: scenario {scenario_id}: {message}")]
    Unsupported {
        path: PathBuf,
        scenario_id: String,
        message: String,
    },
    #[error("{path}: scenario {scenario_id}: {source}")]
    Invalid {
        path: PathBuf,
        scenario_id: String,
        source: ScenarioError,
    },
    #[error("scenario {scenario_id}: track id {id} does not fit WOMD's int32 track and object ids")]
    IdRange { scenario_id: String, id: i64 },
}

/// What an import dropped (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Dropped {
    pub short_polylines: usize,
    pub dangling_references: usize,
    pub polygons: usize,
}

impl std::ops::AddAssign for Dropped {
    fn add_assign(&mut self, o: Dropped) {
        self.short_polylines += o.short_polylines;
        self.dangling_references += o.dangling_references;
        self.polygons += o.polygons;
    }
}

fn object_type(code: i32) -> ObjectType {
    match code {
        1 => ObjectType::Vehicle,
        2 => ObjectType::Pedestrian,
        3 => ObjectType::Cyclist,
        _ => ObjectType::Other,
    }
}

fn object_code(t: ObjectType) -> i32 {
    match t {
        ObjectType::Vehicle => 1,
        ObjectType::Pedestrian => 2,
        ObjectType::Cyclist => 3,
        ObjectType::Other => 4,
    }
}

const LANE_TYPES: [LaneType; 4] = [
    LaneType::Undefined,
    LaneType::Freeway,
    LaneType::SurfaceStreet,
    LaneType::BikeLane,
];
const ROAD_LINE_KINDS: [RoadLineKind; 9] = [
    RoadLineKind::Unknown,
    RoadLineKind::BrokenSingleWhite,
    RoadLineKind::SolidSingleWhite,
    RoadLineKind::SolidDoubleWhite,
    RoadLineKind::BrokenSingleYellow,
    RoadLineKind::BrokenDoubleYellow,
    RoadLineKind::SolidSingleYellow,
    RoadLineKind::SolidDoubleYellow,
    RoadLineKind::PassingDoubleYellow,
];
const ROAD_EDGE_KINDS: [RoadEdgeKind; 3] = [
    RoadEdgeKind::Unknown,
    RoadEdgeKind::Boundary,
    RoadEdgeKind::Median,
];
const SIGNAL_STATES: [SignalState; 9] = [
    SignalState::Unknown,
    SignalState::ArrowStop,
    SignalState::ArrowCaution,
    SignalState::ArrowGo,
    SignalState::Stop,
    SignalState::Caution,
    SignalState::Go,
    SignalState::FlashingStop,
    SignalState::FlashingCaution,
];

fn pick<T: Copy + PartialEq>(table: &[T], code: Option<i32>) -> T {
    table
        .get(code.unwrap_or(0) as usize)
        .copied()
        .unwrap_or(table[0])
}

fn code<T: PartialEq>(table: &[T], value: &T) -> i32 {
    table.iter().position(|v| v == value).unwrap_or(0) as i32
}

fn points(polyline: &[proto::MapPoint]) -> Vec<Point> {
    polyline
        .iter()
        .map(|p| [p.x.unwrap_or(0.0), p.y.unwrap_or(0.0)])
        .collect()
}

/// A polyline's points, or `None` (counted as dropped) under the two our format needs.
fn polyline_of(polyline: &[proto::MapPoint], dropped: &mut Dropped) -> Option<Vec<Point>> {
    let pts = points(polyline);
    if pts.len() < 2 {
        dropped.short_polylines += 1;
        return None;
    }
    Some(pts)
}

fn map_points(points: &[Point]) -> Vec<proto::MapPoint> {
    points
        .iter()
        .map(|p| proto::MapPoint {
            x: Some(p[0]),
            y: Some(p[1]),
            z: None,
        })
        .collect()
}

/// One WOMD scenario in our format. `network` names the source file.
pub fn from_proto(
    p: &proto::Scenario,
    network: &str,
    path: &Path,
) -> Result<(Scenario, Dropped), WomdError> {
    let scenario_id = p.scenario_id.clone().unwrap_or_default();
    let unsupported = |message: String| WomdError::Unsupported {
        path: path.to_path_buf(),
        scenario_id: scenario_id.clone(),
        message,
    };
    let steps = p
        .tracks
        .first()
        .map(|t| t.states.len())
        .unwrap_or(p.timestamps_seconds.len());
    if steps != NUM_STEPS && steps != HISTORY_STEPS {
        return Err(unsupported(format!(
            "{steps} states per track; WOMD scenarios have 91 (or 11 in test files)"
        )));
    }
    if let Some(t) = p.tracks.iter().find(|t| t.states.len() != steps) {
        return Err(unsupported(format!(
            "track {} has {} states, the others {steps}",
            t.id.unwrap_or(0),
            t.states.len()
        )));
    }
    let tracks: Vec<Track> = p
        .tracks
        .iter()
        .map(|t| {
            let f = |get: fn(&proto::ObjectState) -> Option<f32>| {
                t.states.iter().map(|s| get(s).unwrap_or(0.0)).collect()
            };
            Track {
                id: i64::from(t.id.unwrap_or(0)),
                object_type: object_type(t.object_type.unwrap_or(0)),
                x: t.states.iter().map(|s| s.center_x.unwrap_or(0.0)).collect(),
                y: t.states.iter().map(|s| s.center_y.unwrap_or(0.0)).collect(),
                heading: f(|s| s.heading),
                vx: f(|s| s.velocity_x),
                vy: f(|s| s.velocity_y),
                length: f(|s| s.length),
                width: f(|s| s.width),
                valid: t.states.iter().map(|s| s.valid.unwrap_or(false)).collect(),
            }
        })
        .collect();

    let mut dropped = Dropped::default();
    let mut map = Map::default();
    for feature in &p.map_features {
        let id = feature.id.unwrap_or(0);
        match &feature.feature_data {
            Some(proto::FeatureData::Lane(l)) => {
                let Some(pts) = polyline_of(&l.polyline, &mut dropped) else {
                    continue;
                };
                map.lanes.push(Lane {
                    id,
                    lane_type: pick(&LANE_TYPES, l.r#type),
                    points: pts,
                    predecessors: l.entry_lanes.clone(),
                    successors: l.exit_lanes.clone(),
                    left_neighbors: l
                        .left_neighbors
                        .iter()
                        .filter_map(|n| n.feature_id)
                        .collect(),
                    right_neighbors: l
                        .right_neighbors
                        .iter()
                        .filter_map(|n| n.feature_id)
                        .collect(),
                    is_junction: l.interpolating.unwrap_or(false),
                    speed_limit_mps: l.speed_limit_mph.map(|mph| (mph * MPH_TO_MPS) as f32),
                    yields_to: None,
                });
            }
            Some(proto::FeatureData::RoadLine(l)) => {
                let Some(pts) = polyline_of(&l.polyline, &mut dropped) else {
                    continue;
                };
                map.road_lines.push(RoadLine {
                    id,
                    kind: pick(&ROAD_LINE_KINDS, l.r#type),
                    points: pts,
                });
            }
            Some(proto::FeatureData::RoadEdge(e)) => {
                let Some(pts) = polyline_of(&e.polyline, &mut dropped) else {
                    continue;
                };
                map.road_edges.push(RoadEdge {
                    id,
                    kind: pick(&ROAD_EDGE_KINDS, e.r#type),
                    points: pts,
                });
            }
            Some(proto::FeatureData::StopSign(s)) => match &s.position {
                Some(pos) => map.stop_lines.push(StopLine {
                    id,
                    lane_ids: s.lane.clone(),
                    points: points(std::slice::from_ref(pos)),
                }),
                None => dropped.short_polylines += 1,
            },
            Some(
                proto::FeatureData::Crosswalk(_)
                | proto::FeatureData::SpeedBump(_)
                | proto::FeatureData::Driveway(_),
            ) => dropped.polygons += 1,
            None => {}
        }
    }
    // References to lanes the file does not hold (cropped maps) are dropped.
    let lane_ids: HashSet<i64> = map.lanes.iter().map(|l| l.id).collect();
    let mut prune = |ids: &mut Vec<i64>| {
        let before = ids.len();
        ids.retain(|id| lane_ids.contains(id));
        dropped.dangling_references += before - ids.len();
    };
    for lane in &mut map.lanes {
        prune(&mut lane.predecessors);
        prune(&mut lane.successors);
        prune(&mut lane.left_neighbors);
        prune(&mut lane.right_neighbors);
    }
    for stop in &mut map.stop_lines {
        prune(&mut stop.lane_ids);
    }
    if !p.dynamic_map_states.is_empty() {
        let signal = |s: &proto::TrafficSignalLaneState| LaneSignal {
            lane_id: s.lane.unwrap_or(0),
            state: pick(&SIGNAL_STATES, s.state),
            stop_point: s
                .stop_point
                .as_ref()
                .map(|q| [q.x.unwrap_or(0.0), q.y.unwrap_or(0.0)]),
        };
        for step in &p.dynamic_map_states {
            let (known, absent): (Vec<_>, Vec<_>) = step
                .lane_states
                .iter()
                .partition(|s| s.lane.is_some_and(|id| lane_ids.contains(&id)));
            dropped.dangling_references += absent.len();
            map.traffic_lights
                .push(known.into_iter().map(signal).collect());
        }
    }

    if p.objects_of_interest.len() != 2 {
        return Err(unsupported(format!(
            "objects_of_interest holds {} tracks; an interactive scenario names exactly 2",
            p.objects_of_interest.len()
        )));
    }
    let tracks_to_predict = p
        .tracks_to_predict
        .iter()
        .map(|r| {
            let i = r.track_index.unwrap_or(-1);
            tracks
                .get(usize::try_from(i).unwrap_or(usize::MAX))
                .map(|t| t.id)
                .ok_or_else(|| {
                    unsupported(format!(
                        "tracks_to_predict names track index {i}, which does not exist"
                    ))
                })
        })
        .collect::<Result<Vec<i64>, _>>()?;
    let window_s = match (p.timestamps_seconds.first(), p.timestamps_seconds.last()) {
        (Some(&a), Some(&b)) => [a, b],
        _ => [0.0, (steps - 1) as f64 * 0.1],
    };
    let scenario = Scenario {
        format_version: FORMAT_VERSION,
        scenario_id: scenario_id.clone(),
        source: Source {
            kind: SourceKind::Womd,
            network: network.to_string(),
            seed: None,
            window_s,
            generator: format!("prospect-data {} import-womd", env!("CARGO_PKG_VERSION")),
        },
        has_future: steps == NUM_STEPS,
        tracks,
        map,
        interactive_pair: [
            i64::from(p.objects_of_interest[0]),
            i64::from(p.objects_of_interest[1]),
        ],
        tracks_to_predict,
        interaction: None,
    };
    scenario.validate().map_err(|source| WomdError::Invalid {
        path: path.to_path_buf(),
        scenario_id,
        source,
    })?;
    Ok((scenario, dropped))
}

/// Our scenario as a WOMD `Scenario` proto (fields we carry only; track ids must fit
/// int32). Timestamps are 0.1 s apart from `source.window_s[0]`.
pub fn to_proto(s: &Scenario) -> Result<proto::Scenario, WomdError> {
    if let Some(t) = s.tracks.iter().find(|t| i32::try_from(t.id).is_err()) {
        return Err(WomdError::IdRange {
            scenario_id: s.scenario_id.clone(),
            id: t.id,
        });
    }
    let steps = s.num_steps();
    let track = |t: &Track| proto::Track {
        id: Some(t.id as i32),
        object_type: Some(object_code(t.object_type)),
        states: (0..steps)
            .map(|k| proto::ObjectState {
                center_x: Some(t.x[k]),
                center_y: Some(t.y[k]),
                center_z: None,
                length: Some(t.length[k]),
                width: Some(t.width[k]),
                height: None,
                heading: Some(t.heading[k]),
                velocity_x: Some(t.vx[k]),
                velocity_y: Some(t.vy[k]),
                valid: Some(t.valid[k]),
            })
            .collect(),
    };
    let feature = |id: i64, data| proto::MapFeature {
        id: Some(id),
        feature_data: Some(data),
    };
    let mut features = Vec::new();
    for l in &s.map.lanes {
        let neighbours = |ids: &[i64]| {
            ids.iter()
                .map(|&id| proto::LaneNeighbor {
                    feature_id: Some(id),
                })
                .collect()
        };
        features.push(feature(
            l.id,
            proto::FeatureData::Lane(proto::LaneCenter {
                speed_limit_mph: l.speed_limit_mps.map(|v| f64::from(v) / MPH_TO_MPS),
                r#type: Some(code(&LANE_TYPES, &l.lane_type)),
                interpolating: Some(l.is_junction),
                polyline: map_points(&l.points),
                entry_lanes: l.predecessors.clone(),
                exit_lanes: l.successors.clone(),
                left_neighbors: neighbours(&l.left_neighbors),
                right_neighbors: neighbours(&l.right_neighbors),
            }),
        ));
    }
    for l in &s.map.road_lines {
        features.push(feature(
            l.id,
            proto::FeatureData::RoadLine(proto::RoadLine {
                r#type: Some(code(&ROAD_LINE_KINDS, &l.kind)),
                polyline: map_points(&l.points),
            }),
        ));
    }
    for e in &s.map.road_edges {
        features.push(feature(
            e.id,
            proto::FeatureData::RoadEdge(proto::RoadEdge {
                r#type: Some(code(&ROAD_EDGE_KINDS, &e.kind)),
                polyline: map_points(&e.points),
            }),
        ));
    }
    for st in &s.map.stop_lines {
        features.push(feature(
            st.id,
            proto::FeatureData::StopSign(proto::StopSign {
                lane: st.lane_ids.clone(),
                position: map_points(&st.points[..1]).pop(),
            }),
        ));
    }
    let index_of = |id: i64| s.tracks.iter().position(|t| t.id == id).unwrap_or(0) as i32;
    Ok(proto::Scenario {
        scenario_id: Some(s.scenario_id.clone()),
        timestamps_seconds: (0..steps)
            .map(|k| s.source.window_s[0] + k as f64 * 0.1)
            .collect(),
        current_time_index: Some(10),
        tracks: s.tracks.iter().map(track).collect(),
        dynamic_map_states: s
            .map
            .traffic_lights
            .iter()
            .map(|step| proto::DynamicMapState {
                lane_states: step
                    .iter()
                    .map(|sig| proto::TrafficSignalLaneState {
                        lane: Some(sig.lane_id),
                        state: Some(code(&SIGNAL_STATES, &sig.state)),
                        stop_point: sig.stop_point.map(|p| proto::MapPoint {
                            x: Some(p[0]),
                            y: Some(p[1]),
                            z: None,
                        }),
                    })
                    .collect(),
            })
            .collect(),
        map_features: features,
        sdc_track_index: None,
        objects_of_interest: s.interactive_pair.iter().map(|&id| id as i32).collect(),
        tracks_to_predict: s
            .tracks_to_predict
            .iter()
            .map(|&id| proto::RequiredPrediction {
                track_index: Some(index_of(id)),
                difficulty: None,
            })
            .collect(),
    })
}

/// Streams the scenarios of a TFRecord file of WOMD `Scenario` protos.
pub struct TfRecordScenarios {
    path: PathBuf,
    network: String,
    records: RecordReader<std::io::BufReader<std::fs::File>>,
    record: u64,
    pub dropped: Dropped,
}

impl TfRecordScenarios {
    pub fn open(path: &Path) -> Result<TfRecordScenarios, WomdError> {
        let file = std::fs::File::open(path).map_err(|source| WomdError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let network = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(TfRecordScenarios {
            path: path.to_path_buf(),
            network,
            records: RecordReader::new(std::io::BufReader::with_capacity(1 << 20, file)),
            record: 0,
            dropped: Dropped::default(),
        })
    }
}

impl Iterator for TfRecordScenarios {
    type Item = Result<Scenario, WomdError>;

    fn next(&mut self) -> Option<Self::Item> {
        let bytes = match self.records.next()? {
            Ok(b) => b,
            Err(source) => {
                return Some(Err(WomdError::Record {
                    path: self.path.clone(),
                    source,
                }));
            }
        };
        let record = self.record;
        self.record += 1;
        let decoded = proto::Scenario::decode(bytes.as_slice()).map_err(|e| WomdError::Decode {
            path: self.path.clone(),
            record,
            message: e.to_string(),
        });
        Some(decoded.and_then(|p| {
            let (s, dropped) = from_proto(&p, &self.network, &self.path)?;
            self.dropped += dropped;
            Ok(s)
        }))
    }
}

/// Every scenario of a TFRecord file.
pub fn read_tfrecord(path: &Path) -> Result<Vec<Scenario>, WomdError> {
    TfRecordScenarios::open(path)?.collect()
}

/// Writes scenarios as a TFRecord file of WOMD `Scenario` protos.
pub fn write_tfrecord(path: &Path, scenarios: &[Scenario]) -> Result<(), WomdError> {
    let io = |source| WomdError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    for s in scenarios {
        write_record(&mut out, &to_proto(s)?.encode_to_vec()).map_err(io)?;
    }
    std::io::Write::flush(&mut out).map_err(io)
}

/// The submission's own fields.
#[derive(Debug, Clone, Default)]
pub struct SubmissionInfo {
    pub account_name: String,
    pub method_name: String,
    pub authors: Vec<String>,
    pub affiliation: String,
    pub description: String,
    pub method_link: String,
    pub uses_lidar_data: bool,
    pub uses_camera_data: bool,
    pub uses_public_model_pretraining: bool,
    pub public_model_names: Vec<String>,
    pub num_model_parameters: String,
}

/// An INTERACTION_PREDICTION submission: per scenario up to 6 joint trajectories, the
/// two agents at 2 Hz (16 points: steps 15, 20, …, 90).
pub fn submission(
    records: &[PredictionRecord],
    info: &SubmissionInfo,
) -> Result<proto::MotionChallengeSubmission, WomdError> {
    let mut scenario_predictions = Vec::with_capacity(records.len());
    for r in records {
        let mut joint = Vec::new();
        for pair in r.pairs.iter().take(6) {
            let mut trajectories = Vec::with_capacity(2);
            for (agent, t) in r.agent_ids.iter().zip(&pair.trajectories) {
                let object_id = i32::try_from(*agent).map_err(|_| WomdError::IdRange {
                    scenario_id: r.scenario_id.clone(),
                    id: *agent,
                })?;
                let at = prospect_core::metrics::at_2hz(t);
                trajectories.push(proto::ObjectTrajectory {
                    object_id: Some(object_id),
                    trajectory: Some(proto::Trajectory {
                        center_x: at.iter().map(|p| p[0] as f32).collect(),
                        center_y: at.iter().map(|p| p[1] as f32).collect(),
                    }),
                });
            }
            joint.push(proto::ScoredJointTrajectory {
                trajectories,
                confidence: Some(pair.score as f32),
            });
        }
        scenario_predictions.push(proto::ChallengeScenarioPredictions {
            scenario_id: Some(r.scenario_id.clone()),
            joint_prediction: Some(proto::JointPrediction {
                joint_trajectories: joint,
            }),
        });
    }
    let opt = |s: &str| (!s.is_empty()).then(|| s.to_string());
    Ok(proto::MotionChallengeSubmission {
        account_name: opt(&info.account_name),
        unique_method_name: opt(&info.method_name),
        authors: info.authors.clone(),
        affiliation: opt(&info.affiliation),
        description: opt(&info.description),
        method_link: opt(&info.method_link),
        submission_type: Some(proto::INTERACTION_PREDICTION),
        uses_lidar_data: Some(info.uses_lidar_data),
        uses_camera_data: Some(info.uses_camera_data),
        uses_public_model_pretraining: Some(info.uses_public_model_pretraining),
        public_model_names: info.public_model_names.clone(),
        num_model_parameters: opt(&info.num_model_parameters),
        scenario_predictions,
    })
}
