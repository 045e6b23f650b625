//! Synthetic interactive scenes: a four-way junction where one agent yields to another.
//!
//! These scenes are deterministic functions of a seed. They give tests, benchmarks and
//! the demo realistic-looking, valid scenarios (kilometre-scale UTM-like coordinates,
//! junction lanes, topology, yielding motion, background traffic) without a simulator.
//! They are labelled `source.kind = synthetic`; simulator data is produced by
//! `prospect dataset sumo`.

use crate::scenario::{
    FORMAT_VERSION, InteractionKind, Lane, LaneType, Map, NUM_STEPS, ObjectType, Point, RoadEdge,
    RoadEdgeKind, Scenario, Source, SourceKind, StopLine, Track,
};
use std::f64::consts::{FRAC_PI_2, TAU};

/// Distance from the junction centre to where the arms' lanes start.
const JUNCTION_RADIUS: f64 = 12.0;
/// Length of each arm from the junction centre.
const ARM_LENGTH: f64 = 110.0;
/// Lateral offset of a lane centreline from the arm's axis.
const LANE_OFFSET: f64 = 1.75;
const DT: f64 = 0.1;

/// Knobs of the generator.
#[derive(Debug, Clone)]
pub struct SyntheticConfig {
    /// Background vehicles per scene, inclusive range.
    pub background: (usize, usize),
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        SyntheticConfig {
            background: (4, 12),
        }
    }
}

/// SplitMix64: a tiny, stable generator, so a seed means the same scene forever.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// A polyline with cumulative arc length, sampled by distance.
struct Path {
    points: Vec<Point>,
    cumulative: Vec<f64>,
}

impl Path {
    fn new(points: Vec<Point>) -> Path {
        let mut cumulative = vec![0.0];
        for w in points.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt();
            cumulative.push(cumulative.last().unwrap() + d);
        }
        Path { points, cumulative }
    }

    /// Position and tangent heading at arc length `s` (extrapolated past the ends).
    fn sample(&self, s: f64) -> (Point, f64) {
        let n = self.points.len();
        let i = match self.cumulative.iter().position(|&c| c > s) {
            Some(0) => 0,
            Some(i) => i - 1,
            None => n - 2,
        }
        .min(n - 2);
        let (a, b) = (self.points[i], self.points[i + 1]);
        let seg = self.cumulative[i + 1] - self.cumulative[i];
        let t = (s - self.cumulative[i]) / seg;
        let heading = (b[1] - a[1]).atan2(b[0] - a[0]);
        (
            [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t],
            heading,
        )
    }
}

/// The junction's lanes in world coordinates, indexed by arm (0..4, counter-clockwise).
struct Junction {
    center: Point,
    rotation: f64,
    inbound: Vec<Vec<Point>>,
    outbound: Vec<Vec<Point>>,
}

impl Junction {
    fn new(center: Point, rotation: f64) -> Junction {
        let mut inbound = Vec::new();
        let mut outbound = Vec::new();
        for arm in 0..4 {
            let (u, n) = Self::axes(rotation, arm);
            let at = |r: f64, off: f64| {
                [
                    center[0] + u[0] * r + n[0] * off,
                    center[1] + u[1] * r + n[1] * off,
                ]
            };
            let steps = ((ARM_LENGTH - JUNCTION_RADIUS) / 2.0) as usize;
            let radii = (0..=steps).map(|k| {
                JUNCTION_RADIUS + (ARM_LENGTH - JUNCTION_RADIUS) * k as f64 / steps as f64
            });
            // Right-hand traffic: inbound lanes on the +n side, travelling towards the centre.
            inbound.push(radii.clone().rev().map(|r| at(r, LANE_OFFSET)).collect());
            outbound.push(radii.map(|r| at(r, -LANE_OFFSET)).collect());
        }
        Junction {
            center,
            rotation,
            inbound,
            outbound,
        }
    }

    /// Outward unit vector of `arm` and its left normal.
    fn axes(rotation: f64, arm: usize) -> ([f64; 2], [f64; 2]) {
        let a = rotation + arm as f64 * FRAC_PI_2;
        ([a.cos(), a.sin()], [-a.sin(), a.cos()])
    }

    /// The junction lane from arm `from`'s inbound lane to arm `to`'s outbound lane: a
    /// quadratic Bézier whose control point is where the two lanes' lines meet.
    fn connector(&self, from: usize, to: usize) -> Vec<Point> {
        let p0 = *self.inbound[from].last().unwrap();
        let p2 = self.outbound[to][0];
        let d0 = direction(self.inbound[from][self.inbound[from].len() - 2], p0);
        let d2 = direction(p2, self.outbound[to][1]);
        let cross = d0[0] * d2[1] - d0[1] * d2[0];
        let control = if cross.abs() < 1e-9 {
            [(p0[0] + p2[0]) / 2.0, (p0[1] + p2[1]) / 2.0]
        } else {
            let t = ((p2[0] - p0[0]) * d2[1] - (p2[1] - p0[1]) * d2[0]) / cross;
            [p0[0] + d0[0] * t, p0[1] + d0[1] * t]
        };
        (0..=12)
            .map(|k| {
                let t = k as f64 / 12.0;
                let (a, b, c) = ((1.0 - t) * (1.0 - t), 2.0 * (1.0 - t) * t, t * t);
                [
                    a * p0[0] + b * control[0] + c * p2[0],
                    a * p0[1] + b * control[1] + c * p2[1],
                ]
            })
            .collect()
    }

    /// The whole route inbound(from) → connector → outbound(to).
    fn route(&self, from: usize, to: usize) -> Path {
        let mut points = self.inbound[from].clone();
        points.extend(self.connector(from, to).into_iter().skip(1));
        points.extend(self.outbound[to].iter().skip(1).copied());
        Path::new(points)
    }

    /// Arc length along a route where the junction (the inbound lane's end) begins.
    fn entry_s(&self) -> f64 {
        ARM_LENGTH - JUNCTION_RADIUS
    }

    fn map(&self) -> Map {
        let inbound_id = |arm: usize| 100 + arm as i64;
        let outbound_id = |arm: usize| 200 + arm as i64;
        let connector_id = |from: usize, to: usize| 1000 + 10 * from as i64 + to as i64;
        let lane = |id, points, predecessors, successors, is_junction| Lane {
            id,
            lane_type: LaneType::SurfaceStreet,
            points,
            predecessors,
            successors,
            left_neighbors: vec![],
            right_neighbors: vec![],
            is_junction,
            speed_limit_mps: Some(13.89),
            yields_to: None,
        };
        let mut lanes = Vec::new();
        let mut road_edges = Vec::new();
        let mut stop_lines = Vec::new();
        for arm in 0..4 {
            let exits: Vec<i64> = (0..4)
                .filter(|&to| to != arm)
                .map(|to| connector_id(arm, to))
                .collect();
            let entries: Vec<i64> = (0..4)
                .filter(|&from| from != arm)
                .map(|from| connector_id(from, arm))
                .collect();
            lanes.push(lane(
                inbound_id(arm),
                self.inbound[arm].clone(),
                vec![],
                exits,
                false,
            ));
            lanes.push(lane(
                outbound_id(arm),
                self.outbound[arm].clone(),
                entries,
                vec![],
                false,
            ));
            for to in (0..4).filter(|&to| to != arm) {
                lanes.push(lane(
                    connector_id(arm, to),
                    self.connector(arm, to),
                    vec![inbound_id(arm)],
                    vec![outbound_id(to)],
                    true,
                ));
            }
            let (u, n) = Self::axes(self.rotation, arm);
            let c = self.center;
            for (side, offset) in [
                (0, 2.0 * LANE_OFFSET + 0.25),
                (1, -(2.0 * LANE_OFFSET + 0.25)),
            ] {
                let at = |r: f64| {
                    [
                        c[0] + u[0] * r + n[0] * offset,
                        c[1] + u[1] * r + n[1] * offset,
                    ]
                };
                road_edges.push(RoadEdge {
                    id: 10 * arm as i64 + side,
                    kind: RoadEdgeKind::Boundary,
                    points: vec![at(JUNCTION_RADIUS + 1.0), at(ARM_LENGTH)],
                });
            }
            let at = |off: f64| {
                let r = JUNCTION_RADIUS + 0.5;
                [c[0] + u[0] * r + n[0] * off, c[1] + u[1] * r + n[1] * off]
            };
            stop_lines.push(StopLine {
                id: 300 + arm as i64,
                lane_ids: vec![inbound_id(arm)],
                points: vec![at(0.0), at(2.0 * LANE_OFFSET)],
            });
        }
        Map {
            lanes,
            road_edges,
            road_lines: vec![],
            stop_lines,
            traffic_lights: vec![],
        }
    }
}

fn direction(a: Point, b: Point) -> [f64; 2] {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let n = (dx * dx + dy * dy).sqrt();
    [dx / n, dy / n]
}

/// A longitudinal plan: arc length per step.
fn cruise(s0: f64, speed: f64) -> Vec<f64> {
    (0..NUM_STEPS).map(|k| s0 + speed * k as f64 * DT).collect()
}

/// Cruise, brake to a stop at `stop_s`, wait until `go_time`, then accelerate back.
fn yield_plan(s0: f64, speed: f64, stop_s: f64, go_time: f64, brake: f64, accel: f64) -> Vec<f64> {
    let mut s = s0;
    let mut v = speed;
    let mut out = Vec::with_capacity(NUM_STEPS);
    for k in 0..NUM_STEPS {
        out.push(s);
        let t = k as f64 * DT;
        let to_stop = (stop_s - s).max(0.0);
        let a = if t >= go_time {
            accel.min((speed - v) / DT)
        } else if v * v / (2.0 * brake) >= to_stop - 0.5 {
            // Brake just hard enough to stop at the line (never beyond `brake` · 1.5).
            -(v * v / (2.0 * to_stop.max(0.05))).min(brake * 1.5)
        } else {
            0.0
        };
        v = (v + a * DT).max(0.0);
        s += v * DT;
    }
    out
}

fn vehicle_size(rng: &mut Rng) -> (ObjectType, f32, f32) {
    match rng.below(10) {
        0 => (ObjectType::Vehicle, 12.0, 2.55), // bus
        1 => (ObjectType::Vehicle, 7.5, 2.4),   // truck
        2 => (ObjectType::Cyclist, 1.8, 0.65),
        3 | 4 => (ObjectType::Vehicle, 5.1, 2.0), // van
        _ => (ObjectType::Vehicle, 4.6, 1.85),    // car
    }
}

/// Samples a plan along a path into a track (valid from `first_valid` on).
fn track_on(
    id: i64,
    kind: (ObjectType, f32, f32),
    path: &Path,
    plan: &[f64],
    first_valid: usize,
) -> Track {
    let mut track = Track {
        id,
        object_type: kind.0,
        x: Vec::with_capacity(NUM_STEPS),
        y: Vec::with_capacity(NUM_STEPS),
        heading: Vec::with_capacity(NUM_STEPS),
        vx: Vec::with_capacity(NUM_STEPS),
        vy: Vec::with_capacity(NUM_STEPS),
        length: vec![kind.1; NUM_STEPS],
        width: vec![kind.2; NUM_STEPS],
        valid: (0..NUM_STEPS).map(|k| k >= first_valid).collect(),
    };
    for k in 0..NUM_STEPS {
        let (p, h) = path.sample(plan[k]);
        let ds = if k + 1 < NUM_STEPS {
            plan[k + 1] - plan[k]
        } else {
            plan[k] - plan[k - 1]
        };
        let speed = ds / DT;
        // Round positions to the centimetre, as simulator output is.
        track.x.push((p[0] * 100.0).round() / 100.0);
        track.y.push((p[1] * 100.0).round() / 100.0);
        track.heading.push(h as f32);
        track.vx.push((speed * h.cos()) as f32);
        track.vy.push((speed * h.sin()) as f32);
    }
    track
}

/// One synthetic scene; the same seed always gives the same scene.
pub fn junction_scenario(seed: u64, config: &SyntheticConfig) -> Scenario {
    let mut rng = Rng(seed ^ 0x5EED_0F_F00D);
    let center = [
        386_000.0 + rng.uniform(-800.0, 800.0),
        5_818_000.0 + rng.uniform(-800.0, 800.0),
    ];
    let junction = Junction::new(center, rng.uniform(0.0, TAU));
    let entry = junction.entry_s();

    // Agent A turns left from arm 0; agent B comes straight from the opposite arm or
    // crosses from the right. The one that yields stops at the line and waits.
    // Arms are counter-clockwise, so from arm 0 a left turn exits at arm 3.
    let a_from = 0;
    let a_to = 3;
    let (b_from, b_to, kind) = if rng.below(2) == 0 {
        (2, 0, InteractionKind::TurnVsOncoming)
    } else {
        (3, 1, InteractionKind::Crossing)
    };
    let a_path = junction.route(a_from, a_to);
    let b_path = junction.route(b_from, b_to);
    let a_yields = rng.below(3) != 0;
    let speed_a = rng.uniform(8.0, 12.0);
    let speed_b = rng.uniform(8.0, 12.0);
    let pass_time = rng.uniform(3.0, 5.0); // when the priority agent enters the junction
    let go_time = pass_time + rng.uniform(1.2, 2.2);
    let (yielder_path_speed, priority_speed) = if a_yields {
        (speed_a, speed_b)
    } else {
        (speed_b, speed_a)
    };
    let priority_plan = cruise(entry - priority_speed * pass_time, priority_speed);
    let stop_s = entry - rng.uniform(0.5, 2.0);
    let yielder_start = stop_s - rng.uniform(28.0, 40.0);
    let yielder_plan = yield_plan(yielder_start, yielder_path_speed, stop_s, go_time, 2.5, 1.8);
    let (plan_a, plan_b) = if a_yields {
        (yielder_plan, priority_plan)
    } else {
        (priority_plan, yielder_plan)
    };

    let mut tracks = vec![
        track_on(1, (ObjectType::Vehicle, 4.6, 1.85), &a_path, &plan_a, 0),
        track_on(2, (ObjectType::Vehicle, 4.8, 1.9), &b_path, &plan_b, 0),
    ];

    // Background traffic, placed so that nobody overlaps: followers queue behind the
    // yielding agent, others leave on an outbound lane or approach on an arm no agent uses, each
    // lane's vehicles stacked at one shared speed.
    let background = config.background.0 + rng.below(config.background.1 - config.background.0 + 1);
    let mut queue_back = [
        f64::from(tracks[0].length[0]) / 2.0,
        f64::from(tracks[1].length[0]) / 2.0,
    ];
    let mut outbound_next = [0.0f64; 4];
    let mut upstream_next = [0.0f64; 4];
    let upstream_arms: Vec<usize> = [1, 2, 3].into_iter().filter(|&arm| arm != b_from).collect();
    for i in 0..background {
        let id = 10 + i as i64;
        let size = vehicle_size(&mut rng);
        let half = f64::from(size.1) / 2.0;
        let track = match rng.below(3) {
            // Queued behind the yielding agent (its plan, shifted back): a queue behind
            // the priority agent would cross the yielder's path after it goes.
            0 => {
                let leader = if a_yields { 0 } else { 1 };
                let (path, plan) = if leader == 0 {
                    (&a_path, &plan_a)
                } else {
                    (&b_path, &plan_b)
                };
                let back = queue_back[leader] + rng.uniform(2.5, 9.0) + half;
                queue_back[leader] = back + half;
                let shifted: Vec<f64> = plan.iter().map(|s| s - back).collect();
                track_on(id, size, path, &shifted, 0)
            }
            // Leaving the junction straight on, ahead of everyone.
            1 => {
                let to = rng.below(4);
                let path = junction.route((to + 2) % 4, to);
                let s0 = entry + 2.0 * JUNCTION_RADIUS + 25.0 + outbound_next[to] + half;
                outbound_next[to] += f64::from(size.1) + rng.uniform(8.0, 16.0);
                track_on(id, size, &path, &cruise(s0, 12.5), 0)
            }
            // Approaching slowly far upstream on an arm no agent uses.
            _ => {
                let from = upstream_arms[rng.below(upstream_arms.len())];
                let path = junction.route(from, (from + 2) % 4);
                let s0 = 25.0 - upstream_next[from] - half;
                upstream_next[from] += f64::from(size.1) + rng.uniform(6.0, 12.0);
                track_on(id, size, &path, &cruise(s0, 3.0 + from as f64), 0)
            }
        };
        tracks.push(track);
    }

    Scenario {
        format_version: FORMAT_VERSION,
        scenario_id: format!("synthetic-junction-{seed:06}"),
        source: Source {
            kind: SourceKind::Synthetic,
            network: "synthetic-four-way-junction".into(),
            seed: Some(seed),
            window_s: [0.0, (NUM_STEPS - 1) as f64 * DT],
            generator: format!("prospect-core {} synthetic", env!("CARGO_PKG_VERSION")),
        },
        has_future: true,
        tracks,
        map: junction.map(),
        interactive_pair: [1, 2],
        tracks_to_predict: vec![1, 2],
        interaction: Some(kind),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_valid_and_deterministic() {
        let config = SyntheticConfig::default();
        for seed in 0..50 {
            let s = junction_scenario(seed, &config);
            s.validate().unwrap_or_else(|e| panic!("seed {seed}: {e}"));
            assert_eq!(s, junction_scenario(seed, &config));
        }
        assert_ne!(junction_scenario(1, &config), junction_scenario(2, &config));
    }

    #[test]
    fn motion_is_smooth_and_heading_follows_it() {
        let s = junction_scenario(7, &SyntheticConfig::default());
        for t in &s.tracks {
            for k in 1..NUM_STEPS {
                let d = ((t.x[k] - t.x[k - 1]).powi(2) + (t.y[k] - t.y[k - 1]).powi(2)).sqrt();
                assert!(d < 2.0, "track {} jumps {d} m at step {k}", t.id);
                if d > 0.3 {
                    let motion = (t.y[k] - t.y[k - 1]).atan2(t.x[k] - t.x[k - 1]);
                    let err =
                        crate::geometry::wrap_angle(motion - f64::from(t.heading[k - 1])).abs();
                    assert!(
                        err < 0.35,
                        "track {} heading off by {err} rad at step {k}",
                        t.id
                    );
                }
            }
        }
    }

    #[test]
    fn no_two_objects_overlap() {
        let config = SyntheticConfig {
            background: (20, 40),
        };
        for seed in 0..30 {
            let s = junction_scenario(seed, &config);
            for k in (0..NUM_STEPS).step_by(5) {
                for (i, a) in s.tracks.iter().enumerate() {
                    for b in &s.tracks[i + 1..] {
                        let d = ((a.x[k] - b.x[k]).powi(2) + (a.y[k] - b.y[k]).powi(2)).sqrt();
                        let reach = f64::from(a.width[k] + b.width[k]) / 2.0;
                        assert!(
                            d > reach,
                            "seed {seed}: tracks {} and {} overlap at step {k} ({d:.2} m)",
                            a.id,
                            b.id
                        );
                    }
                }
            }
        }
    }
}
