//! The WOMD protocol buffers we read and write, derived by hand with prost from the
//! public field numbers (`scenario.proto`, `map.proto`, `motion_submission.proto` of
//! waymo-open-dataset 1.6.7). proto2: optional scalars are `Option`; repeated scalars
//! are written unpacked unless the .proto declares `[packed = true]` (lane entry/exit
//! lanes, trajectory coordinates). Reading accepts either encoding. Fields we do not carry (lidar, camera tokens, lane boundaries)
//! are left out; prost skips them when reading.

#[derive(Clone, PartialEq, prost::Message)]
pub struct Scenario {
    #[prost(string, optional, tag = "5")]
    pub scenario_id: Option<String>,
    #[prost(double, repeated, packed = "false", tag = "1")]
    pub timestamps_seconds: Vec<f64>,
    #[prost(int32, optional, tag = "10")]
    pub current_time_index: Option<i32>,
    #[prost(message, repeated, tag = "2")]
    pub tracks: Vec<Track>,
    #[prost(message, repeated, tag = "7")]
    pub dynamic_map_states: Vec<DynamicMapState>,
    #[prost(message, repeated, tag = "8")]
    pub map_features: Vec<MapFeature>,
    #[prost(int32, optional, tag = "6")]
    pub sdc_track_index: Option<i32>,
    #[prost(int32, repeated, packed = "false", tag = "4")]
    pub objects_of_interest: Vec<i32>,
    #[prost(message, repeated, tag = "11")]
    pub tracks_to_predict: Vec<RequiredPrediction>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Track {
    #[prost(int32, optional, tag = "1")]
    pub id: Option<i32>,
    /// 0 unset, 1 vehicle, 2 pedestrian, 3 cyclist, 4 other.
    #[prost(int32, optional, tag = "2")]
    pub object_type: Option<i32>,
    #[prost(message, repeated, tag = "3")]
    pub states: Vec<ObjectState>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectState {
    #[prost(double, optional, tag = "2")]
    pub center_x: Option<f64>,
    #[prost(double, optional, tag = "3")]
    pub center_y: Option<f64>,
    #[prost(double, optional, tag = "4")]
    pub center_z: Option<f64>,
    #[prost(float, optional, tag = "5")]
    pub length: Option<f32>,
    #[prost(float, optional, tag = "6")]
    pub width: Option<f32>,
    #[prost(float, optional, tag = "7")]
    pub height: Option<f32>,
    #[prost(float, optional, tag = "8")]
    pub heading: Option<f32>,
    #[prost(float, optional, tag = "9")]
    pub velocity_x: Option<f32>,
    #[prost(float, optional, tag = "10")]
    pub velocity_y: Option<f32>,
    #[prost(bool, optional, tag = "11")]
    pub valid: Option<bool>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct DynamicMapState {
    #[prost(message, repeated, tag = "1")]
    pub lane_states: Vec<TrafficSignalLaneState>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct TrafficSignalLaneState {
    #[prost(int64, optional, tag = "1")]
    pub lane: Option<i64>,
    /// 0 unknown … 8 flashing caution, as `SignalState`.
    #[prost(int32, optional, tag = "2")]
    pub state: Option<i32>,
    #[prost(message, optional, tag = "3")]
    pub stop_point: Option<MapPoint>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct MapPoint {
    #[prost(double, optional, tag = "1")]
    pub x: Option<f64>,
    #[prost(double, optional, tag = "2")]
    pub y: Option<f64>,
    #[prost(double, optional, tag = "3")]
    pub z: Option<f64>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct MapFeature {
    #[prost(int64, optional, tag = "1")]
    pub id: Option<i64>,
    #[prost(oneof = "FeatureData", tags = "3, 4, 5, 7, 8, 9, 10")]
    pub feature_data: Option<FeatureData>,
}

#[derive(Clone, PartialEq, prost::Oneof)]
pub enum FeatureData {
    #[prost(message, tag = "3")]
    Lane(LaneCenter),
    #[prost(message, tag = "4")]
    RoadLine(RoadLine),
    #[prost(message, tag = "5")]
    RoadEdge(RoadEdge),
    #[prost(message, tag = "7")]
    StopSign(StopSign),
    #[prost(message, tag = "8")]
    Crosswalk(Polygon),
    #[prost(message, tag = "9")]
    SpeedBump(Polygon),
    #[prost(message, tag = "10")]
    Driveway(Polygon),
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct LaneCenter {
    #[prost(double, optional, tag = "1")]
    pub speed_limit_mph: Option<f64>,
    /// 0 undefined, 1 freeway, 2 surface street, 3 bike lane.
    #[prost(int32, optional, tag = "2")]
    pub r#type: Option<i32>,
    #[prost(bool, optional, tag = "3")]
    pub interpolating: Option<bool>,
    #[prost(message, repeated, tag = "8")]
    pub polyline: Vec<MapPoint>,
    #[prost(int64, repeated, packed = "true", tag = "9")]
    pub entry_lanes: Vec<i64>,
    #[prost(int64, repeated, packed = "true", tag = "10")]
    pub exit_lanes: Vec<i64>,
    #[prost(message, repeated, tag = "11")]
    pub left_neighbors: Vec<LaneNeighbor>,
    #[prost(message, repeated, tag = "12")]
    pub right_neighbors: Vec<LaneNeighbor>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct LaneNeighbor {
    #[prost(int64, optional, tag = "1")]
    pub feature_id: Option<i64>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct RoadLine {
    #[prost(int32, optional, tag = "1")]
    pub r#type: Option<i32>,
    #[prost(message, repeated, tag = "2")]
    pub polyline: Vec<MapPoint>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct RoadEdge {
    #[prost(int32, optional, tag = "1")]
    pub r#type: Option<i32>,
    #[prost(message, repeated, tag = "2")]
    pub polyline: Vec<MapPoint>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct StopSign {
    #[prost(int64, repeated, packed = "false", tag = "1")]
    pub lane: Vec<i64>,
    #[prost(message, optional, tag = "2")]
    pub position: Option<MapPoint>,
}

/// Crosswalk, speed bump and driveway: a polygon (not carried into our format).
#[derive(Clone, PartialEq, prost::Message)]
pub struct Polygon {
    #[prost(message, repeated, tag = "1")]
    pub polygon: Vec<MapPoint>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct RequiredPrediction {
    #[prost(int32, optional, tag = "1")]
    pub track_index: Option<i32>,
    #[prost(int32, optional, tag = "2")]
    pub difficulty: Option<i32>,
}

// motion_submission.proto

#[derive(Clone, PartialEq, prost::Message)]
pub struct MotionChallengeSubmission {
    #[prost(string, optional, tag = "3")]
    pub account_name: Option<String>,
    #[prost(string, optional, tag = "4")]
    pub unique_method_name: Option<String>,
    #[prost(string, repeated, tag = "5")]
    pub authors: Vec<String>,
    #[prost(string, optional, tag = "6")]
    pub affiliation: Option<String>,
    #[prost(string, optional, tag = "7")]
    pub description: Option<String>,
    #[prost(string, optional, tag = "8")]
    pub method_link: Option<String>,
    /// 2 = INTERACTION_PREDICTION.
    #[prost(int32, optional, tag = "2")]
    pub submission_type: Option<i32>,
    #[prost(bool, optional, tag = "9")]
    pub uses_lidar_data: Option<bool>,
    #[prost(bool, optional, tag = "10")]
    pub uses_camera_data: Option<bool>,
    #[prost(bool, optional, tag = "11")]
    pub uses_public_model_pretraining: Option<bool>,
    #[prost(string, repeated, tag = "13")]
    pub public_model_names: Vec<String>,
    #[prost(string, optional, tag = "12")]
    pub num_model_parameters: Option<String>,
    #[prost(message, repeated, tag = "1")]
    pub scenario_predictions: Vec<ChallengeScenarioPredictions>,
}

pub const INTERACTION_PREDICTION: i32 = 2;

#[derive(Clone, PartialEq, prost::Message)]
pub struct ChallengeScenarioPredictions {
    #[prost(string, optional, tag = "1")]
    pub scenario_id: Option<String>,
    #[prost(message, optional, tag = "3")]
    pub joint_prediction: Option<JointPrediction>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct JointPrediction {
    #[prost(message, repeated, tag = "1")]
    pub joint_trajectories: Vec<ScoredJointTrajectory>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ScoredJointTrajectory {
    #[prost(message, repeated, tag = "2")]
    pub trajectories: Vec<ObjectTrajectory>,
    #[prost(float, optional, tag = "3")]
    pub confidence: Option<f32>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct ObjectTrajectory {
    #[prost(int32, optional, tag = "1")]
    pub object_id: Option<i32>,
    #[prost(message, optional, tag = "2")]
    pub trajectory: Option<Trajectory>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Trajectory {
    #[prost(float, repeated, packed = "true", tag = "2")]
    pub center_x: Vec<f32>,
    #[prost(float, repeated, packed = "true", tag = "3")]
    pub center_y: Vec<f32>,
}
