//! Finding interactive pairs in simulated traffic, window by window.
//!
//! A window is 91 steps (9.1 s); step 10 of it is "now". Two vehicles that are present
//! for the whole window form a pair when
//!
//! 1. the paper's rule holds: their closest same-time distance over the future is
//!    below 5 m, and
//! 2. their future *paths* (ignoring time) come within 1 m of each other, starting in
//!    different lanes — the raw rule alone is mostly side-by-side and oncoming
//!    pass-bys on simulated traffic.
//!
//! Same-lane pairs that pass rule 1 and in which the follower brakes are kept as
//! `following` (capped at a share of all pairs). Each pair is recorded once, in the
//! window that puts its closest approach nearest to a target time into the future (a
//! pair that interacts again later, in a window not overlapping that one, is kept again).

use super::tracks::{DT, Sample, SimTrack};
use prospect_core::geometry::{distance, path_gap, wrap_angle};
use prospect_core::scenario::{CURRENT_STEP, InteractionKind, NUM_STEPS, ObjectType, Point};
use std::collections::HashMap;

#[derive(Debug, Clone)]
pub struct MiningConfig {
    /// Rule 1: closest same-time distance over the future, metres.
    pub closest_m: f64,
    /// Rule 2: closest distance between the two future paths, metres.
    pub path_conflict_m: f64,
    /// Pairs farther apart than this at the current step are not considered.
    pub prefilter_m: f64,
    /// Agents must move: top speed in the window at least this, m/s.
    pub min_top_speed: f64,
    /// Windows start every this many steps, from `first_step` on.
    pub stride: u32,
    pub first_step: u32,
    /// Preferred window step of the closest approach (40 = 3 s after the current step) when a pair qualifies in several
    /// windows.
    pub target_closest_step: usize,
    /// At most this share of all pairs is `following`.
    pub max_following_share: f64,
    /// "Yields" means dropping below this speed before the conflict point, m/s.
    pub yield_speed: f64,
    /// A follower "brakes" when it decelerates harder than this, m/s².
    pub brake_decel: f64,
}

impl Default for MiningConfig {
    fn default() -> Self {
        MiningConfig {
            closest_m: 5.0,
            path_conflict_m: 1.0,
            prefilter_m: 60.0,
            min_top_speed: 2.0,
            stride: 10,
            first_step: 0,
            target_closest_step: 40,
            max_following_share: 0.2,
            yield_speed: 0.5,
            brake_decel: 1.0,
        }
    }
}

/// One mined pair.
#[derive(Debug, Clone, PartialEq)]
pub struct MinedPair {
    /// Simulation step of the window's first step.
    pub window_start: u32,
    /// Track ids, `[A, B]`.
    pub agents: [i64; 2],
    pub kind: InteractionKind,
    /// Closest same-time distance over the future, and the window step where it occurs.
    pub closest_m: f64,
    pub closest_step: usize,
    /// Closest distance between the future paths.
    pub path_gap_m: f64,
    /// One agent drops below the yield speed before reaching the conflict point.
    pub yielded: bool,
}

/// The harshest deceleration over the future, m/s² (positive number), on a 0.5 s base
/// so that single-step speed noise does not count.
fn max_decel(v: &[Sample]) -> f64 {
    (CURRENT_STEP..NUM_STEPS - 5)
        .map(|k| (v[k].speed - v[k + 5].speed) / (5.0 * DT))
        .fold(0.0, f64::max)
}

/// Where two future paths (from the current step on, ignoring time) come closest.
struct Conflict {
    gap_m: f64,
    /// Window steps of each agent at that place.
    steps: [usize; 2],
}

impl Conflict {
    fn of(a: &[Sample], b: &[Sample]) -> Conflict {
        let path = |v: &[Sample]| {
            v[CURRENT_STEP..]
                .iter()
                .map(|s| s.center)
                .collect::<Vec<Point>>()
        };
        let (gap_m, ia, ib) = path_gap(&path(a), &path(b));
        Conflict {
            gap_m,
            steps: [CURRENT_STEP + ia, CURRENT_STEP + ib],
        }
    }

    /// Whether either agent drops below `yield_speed` before reaching this place.
    fn yielded(&self, a: &[Sample], b: &[Sample], yield_speed: f64) -> bool {
        let slows = |v: &[Sample], until: usize| {
            v[CURRENT_STEP..=until]
                .iter()
                .any(|s| s.speed < yield_speed)
        };
        slows(a, self.steps[0]) || slows(b, self.steps[1])
    }
}

/// Whether either agent drops below `yield_speed` before reaching the point where the
/// two future paths meet; `None` when the paths do not come within `within_m`.
pub fn yields_before_conflict(
    a: &[Sample],
    b: &[Sample],
    within_m: f64,
    yield_speed: f64,
) -> Option<bool> {
    let conflict = Conflict::of(a, b);
    (conflict.gap_m < within_m).then(|| conflict.yielded(a, b, yield_speed))
}

/// Tests one pair in one window (`a`, `b`: the window's 91 samples of each); `None`
/// when it is not an interaction.
fn judge(
    window_start: u32,
    agents: [i64; 2],
    a: &[Sample],
    b: &[Sample],
    config: &MiningConfig,
) -> Option<MinedPair> {
    let now = CURRENT_STEP;
    if distance(a[now].center, b[now].center) > config.prefilter_m {
        return None;
    }
    let (closest_m, closest_step) = (now + 1..NUM_STEPS)
        .map(|k| (distance(a[k].center, b[k].center), k))
        .fold(
            (f64::INFINITY, 0),
            |best, x| if x.0 < best.0 { x } else { best },
        );
    if closest_m >= config.closest_m {
        return None;
    }
    let same_lane = a[now].lane.is_some() && a[now].lane == b[now].lane;
    if same_lane {
        // Following: the one behind (along `a`'s heading; they share a lane) must brake.
        let ahead = b[now].center;
        let (h, p) = (a[now].heading, a[now].center);
        let b_ahead = (ahead[0] - p[0]) * h.cos() + (ahead[1] - p[1]) * h.sin() > 0.0;
        let follower = if b_ahead { a } else { b };
        if max_decel(follower) < config.brake_decel {
            return None;
        }
        return Some(MinedPair {
            window_start,
            agents,
            kind: InteractionKind::Following,
            closest_m,
            closest_step,
            path_gap_m: 0.0,
            yielded: follower[now..].iter().any(|s| s.speed < config.yield_speed),
        });
    }
    let conflict = Conflict::of(a, b);
    if conflict.gap_m >= config.path_conflict_m {
        return None;
    }
    let [ka, kb] = conflict.steps;
    let start_diff = wrap_angle(a[now].heading - b[now].heading).abs();
    let conflict_diff = wrap_angle(a[ka].heading - b[kb].heading).abs();
    let kind = if conflict_diff < 35f64.to_radians() {
        InteractionKind::Merge
    } else if start_diff > 135f64.to_radians() {
        InteractionKind::TurnVsOncoming
    } else {
        InteractionKind::Crossing
    };
    Some(MinedPair {
        window_start,
        agents,
        kind,
        closest_m,
        closest_step,
        path_gap_m: conflict.gap_m,
        yielded: conflict.yielded(a, b, config.yield_speed),
    })
}

/// Mines every window of the simulation. Deterministic: the same tracks give the same
/// pairs in the same order.
pub fn mine(tracks: &[SimTrack], config: &MiningConfig) -> Vec<MinedPair> {
    let window = NUM_STEPS as u32;
    let last_step = tracks.iter().map(SimTrack::last_step).max().unwrap_or(0);
    let mut by_pair: HashMap<[i64; 2], Vec<MinedPair>> = HashMap::new();
    let mut start = config.first_step;
    while start + window <= last_step + 1 {
        let present: Vec<(i64, &[Sample])> = tracks
            .iter()
            .filter(|t| t.class.object_type == ObjectType::Vehicle && t.covers(start, window))
            .map(|t| (t.id, t.window(start)))
            .filter(|(_, v)| v.iter().any(|s| s.speed >= config.min_top_speed))
            .collect();
        for i in 0..present.len() {
            for j in i + 1..present.len() {
                let ((ida, a), (idb, b)) = (present[i], present[j]);
                if let Some(pair) = judge(start, [ida, idb], a, b, config) {
                    by_pair.entry(pair.agents).or_default().push(pair);
                }
            }
        }
        start += config.stride;
    }
    let mut chosen = Vec::new();
    let mut keys: Vec<[i64; 2]> = by_pair.keys().copied().collect();
    keys.sort();
    for key in keys {
        chosen.extend(pick_windows(by_pair.remove(&key).unwrap(), config));
    }
    chosen.sort_by_key(|p| (p.window_start, p.agents));
    cap_following(chosen, config.max_following_share)
}

/// The windows kept of one pair's candidates: conflicts (crossing, merge, oncoming)
/// before following — after a merge the two share a lane, and a following window of
/// theirs, which the cap may then drop, must not push the merge out — then the one whose
/// closest approach is nearest the target step; windows overlapping a kept one are
/// dropped.
fn pick_windows(mut candidates: Vec<MinedPair>, config: &MiningConfig) -> Vec<MinedPair> {
    let window = NUM_STEPS as u32;
    let mut kept = Vec::new();
    while let Some(best) = candidates
        .iter()
        .enumerate()
        .min_by_key(|(_, c)| {
            (
                c.kind == InteractionKind::Following,
                c.closest_step.abs_diff(config.target_closest_step),
                c.window_start,
            )
        })
        .map(|(i, _)| i)
    {
        let pick = candidates.swap_remove(best);
        candidates.retain(|c| c.window_start.abs_diff(pick.window_start) >= window);
        kept.push(pick);
    }
    kept
}

/// Keeps every non-following pair and the earliest following ones up to `share` of the
/// total.
fn cap_following(pairs: Vec<MinedPair>, share: f64) -> Vec<MinedPair> {
    if share >= 1.0 {
        return pairs;
    }
    let others = pairs
        .iter()
        .filter(|p| p.kind != InteractionKind::Following)
        .count();
    // following / (others + following) ≤ share  ⇔  following ≤ share/(1−share) · others
    let allowed = ((share / (1.0 - share)) * others as f64).floor() as usize;
    let mut kept_following = 0;
    pairs
        .into_iter()
        .filter(|p| {
            if p.kind != InteractionKind::Following {
                return true;
            }
            kept_following += 1;
            kept_following <= allowed
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::tracks::VehicleClass;
    use super::*;

    fn car() -> VehicleClass {
        VehicleClass {
            object_type: ObjectType::Vehicle,
            length: 4.5,
            width: 1.8,
        }
    }

    /// A track from a position function of time (s) and a lane.
    fn track(id: i64, steps: u32, lane: u32, pos: impl Fn(f64) -> Point) -> SimTrack {
        let samples = (0..steps)
            .map(|k| {
                let t = k as f64 * DT;
                let (p, q) = (pos(t), pos(t + DT));
                let heading = (q[1] - p[1]).atan2(q[0] - p[0]);
                let speed = distance(p, q) / DT;
                Sample {
                    step: k,
                    center: p,
                    heading,
                    speed,
                    lane: Some(lane),
                }
            })
            .collect();
        SimTrack {
            id,
            vehicle: format!("v{id}"),
            class: car(),
            first_step: 0,
            samples,
        }
    }

    /// Speed profile integrated along a straight line.
    fn along(origin: Point, heading: f64, speed: impl Fn(f64) -> f64) -> impl Fn(f64) -> Point {
        move |t| {
            let n = (t / 0.01).round() as usize;
            let s: f64 = (0..n).map(|i| speed(i as f64 * 0.01) * 0.01).sum();
            [origin[0] + s * heading.cos(), origin[1] + s * heading.sin()]
        }
    }

    #[test]
    fn crossing_with_a_yield_is_found_once() {
        // A drives east through (0, 0) at 8 m/s, there at t = 4 s; B drives north and
        // waits below the crossing until A has passed.
        let a = track(0, 300, 1, along([-32.0, 0.0], 0.0, |_| 8.0));
        let b = track(
            1,
            300,
            2,
            along([0.0, -16.0], std::f64::consts::FRAC_PI_2, |t| {
                if t < 1.5 {
                    8.0
                } else if t < 5.0 {
                    0.2
                } else {
                    6.0
                }
            }),
        );
        let pairs = mine(&[a, b], &MiningConfig::default());
        assert_eq!(pairs.len(), 1, "{pairs:?}");
        let p = &pairs[0];
        assert_eq!((p.agents, p.kind), ([0, 1], InteractionKind::Crossing));
        assert!(p.closest_m < 5.0 && p.path_gap_m < 1.0);
        assert!(
            p.yielded,
            "B dropped below 0.5 m/s before the crossing point"
        );
    }

    #[test]
    fn side_by_side_pass_is_not_an_interaction() {
        // Parallel lanes 3.2 m apart: closest distance < 5 m, but the paths never meet.
        let a = track(0, 200, 1, along([0.0, 0.0], 0.0, |_| 10.0));
        let b = track(1, 200, 2, along([-5.0, 3.2], 0.0, |_| 12.0));
        assert!(mine(&[a, b], &MiningConfig::default()).is_empty());
    }

    #[test]
    fn oncoming_left_turn() {
        // A heads east and turns left (north) at the origin; B comes from the east, straight.
        let a = track(0, 200, 1, |t: f64| {
            let s = 7.0 * t - 21.0;
            if s < 0.0 {
                [s, -1.6]
            } else {
                let r = 8.0;
                let phi = (s / r).min(std::f64::consts::FRAC_PI_2);
                let extra = (s - r * std::f64::consts::FRAC_PI_2).max(0.0);
                [r * phi.sin(), -1.6 + r * (1.0 - phi.cos()) + extra]
            }
        });
        // B reaches A's arc (x ≈ 7.5, y = 1.6) at t ≈ 4 s, when A does.
        let b = track(1, 200, 2, along([40.0, 1.6], std::f64::consts::PI, |_| 8.0));
        let pairs = mine(&[a, b], &MiningConfig::default());
        assert!(
            pairs
                .iter()
                .any(|p| p.kind == InteractionKind::TurnVsOncoming),
            "{pairs:?}"
        );
    }

    #[test]
    fn a_following_window_does_not_push_out_the_merge_before_it() {
        let config = MiningConfig::default();
        let window = |start: u32, kind, closest_step| MinedPair {
            window_start: start,
            agents: [3, 4],
            kind,
            closest_m: 2.0,
            closest_step,
            path_gap_m: 0.0,
            yielded: false,
        };
        // The merge's closest approach is far from the target step, the following
        // window's (the two in one lane after it) on it; they overlap.
        let merge = window(100, InteractionKind::Merge, config.target_closest_step + 40);
        let following = window(110, InteractionKind::Following, config.target_closest_step);
        let kept = pick_windows(vec![following.clone(), merge.clone()], &config);
        assert_eq!(kept.len(), 1, "{kept:?}");
        assert_eq!(kept[0].kind, InteractionKind::Merge);
        // A following window that overlaps no conflict is still kept beside it.
        let later = window(100 + NUM_STEPS as u32, InteractionKind::Following, config.target_closest_step);
        let kept = pick_windows(vec![following, merge, later], &config);
        assert_eq!(kept.iter().map(|p| p.kind).collect::<Vec<_>>(), [InteractionKind::Merge, InteractionKind::Following]);
        // Of two overlapping conflicts the nearer the target step wins, as before.
        let near = window(105, InteractionKind::Crossing, config.target_closest_step + 1);
        let kept = pick_windows(vec![window(100, InteractionKind::Merge, config.target_closest_step + 40), near], &config);
        assert_eq!((kept.len(), kept[0].kind), (1, InteractionKind::Crossing));
    }

    #[test]
    fn following_needs_a_braking_follower_and_is_capped() {
        // Same lane, leader brakes hard to a stop at t = 3 s, follower 7 m behind brakes too.
        let leader = track(
            0,
            200,
            1,
            along([7.0, 0.0], 0.0, |t| {
                if t < 2.0 {
                    8.0
                } else {
                    (8.0 - 4.0 * (t - 2.0)).max(0.0)
                }
            }),
        );
        let follower = track(
            1,
            200,
            1,
            along([0.0, 0.0], 0.0, |t| {
                if t < 2.3 {
                    8.0
                } else {
                    (8.0 - 4.0 * (t - 2.3)).max(0.0)
                }
            }),
        );
        let config = MiningConfig {
            max_following_share: 1.0,
            ..MiningConfig::default()
        };
        let pairs = mine(&[leader.clone(), follower.clone()], &config);
        assert_eq!(pairs.len(), 1);
        assert_eq!(pairs[0].kind, InteractionKind::Following);
        // With the default cap and no other pair, following is capped to zero.
        assert!(mine(&[leader, follower], &MiningConfig::default()).is_empty());
    }
}
