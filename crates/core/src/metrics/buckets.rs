//! Trajectory types of ground-truth tracks, for the mAP buckets.

use super::TruthTrack;
use crate::geometry::wrap_angle;
use crate::scenario::CURRENT_STEP;
use std::f64::consts::PI;

/// WOMD's trajectory types, in bucket (priority) order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TrajectoryType {
    Stationary = 0,
    Straight = 1,
    StraightRight = 2,
    StraightLeft = 3,
    RightTurn = 4,
    LeftTurn = 5,
    LeftUTurn = 6,
    RightUTurn = 7,
}

/// Buckets mAP is averaged over (right U-turns share the right-turn bucket).
pub const NUM_BUCKETS: usize = 8;

/// Which release's thresholds classify tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Bucketing {
    /// waymo-open-dataset 1.6.7 (the current challenge).
    #[default]
    Official,
    /// The 2022 release the paper used: looser thresholds, Δheading not normalised.
    Release2022,
}

/// Classifies a track from the current step to its last valid step; `None` when the
/// current step is invalid or nothing valid follows it.
pub fn classify_track(track: &TruthTrack, bucketing: Bucketing) -> Option<TrajectoryType> {
    let start = CURRENT_STEP;
    if !track.valid.get(start).copied().unwrap_or(false) {
        return None;
    }
    let end = (start + 1..track.valid.len())
        .rev()
        .find(|&k| track.valid[k])?;
    let (h0, h1) = (track.heading[start], track.heading[end]);
    let (dx_w, dy_w) = (track.x[end] - track.x[start], track.y[end] - track.y[start]);
    let (c, s) = (h0.cos(), h0.sin());
    let (dx, dy) = (c * dx_w + s * dy_w, -s * dx_w + c * dy_w);
    let distance = dx.hypot(dy);
    let max_speed = track.speed(start).max(track.speed(end));
    let (stationary_m, straight_m, u_turn_dx) = match bucketing {
        Bucketing::Official => (3.0, 2.5, 0.0),
        Bucketing::Release2022 => (5.0, 5.0, -5.0),
    };
    let dh = match bucketing {
        Bucketing::Official => wrap_angle(h1 - h0),
        Bucketing::Release2022 => h1 - h0,
    };
    use TrajectoryType::*;
    if max_speed < 2.0 && distance < stationary_m {
        return Some(Stationary);
    }
    if dh.abs() < PI / 6.0 {
        return Some(if dy.abs() < straight_m {
            Straight
        } else if dy < 0.0 {
            StraightRight
        } else {
            StraightLeft
        });
    }
    let right = match bucketing {
        Bucketing::Official => dy < 0.0,
        Bucketing::Release2022 => dh < -PI / 6.0 && dy < 0.0,
    };
    Some(match (right, dx < u_turn_dx) {
        (true, true) => RightUTurn,
        (true, false) => RightTurn,
        (false, true) => LeftUTurn,
        (false, false) => LeftTurn,
    })
}

/// The group's bucket: the highest-priority type of its agents, right U-turns binned
/// with right turns; `None` when no agent can be classified.
pub fn group_bucket(agents: &[TruthTrack], bucketing: Bucketing) -> Option<usize> {
    let top = agents
        .iter()
        .filter_map(|a| classify_track(a, bucketing))
        .max()?;
    Some(if top == TrajectoryType::RightUTurn {
        TrajectoryType::RightTurn as usize
    } else {
        top as usize
    })
}
