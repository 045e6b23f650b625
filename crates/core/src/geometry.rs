//! Rigid 2-D transforms between the world frame and an agent's frame.
//!
//! The agent frame has its origin at the agent's position at the current step and its
//! +x axis along the agent's heading. Positions stay `f64` through the subtraction, so
//! kilometre-scale world coordinates lose nothing before they are narrowed.

use crate::scenario::{Point, Track};

/// A rigid frame: origin and heading (radians, counter-clockwise from world +x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub origin: Point,
    pub heading: f64,
    cos: f64,
    sin: f64,
}

impl Frame {
    pub fn new(origin: Point, heading: f64) -> Frame {
        let (sin, cos) = heading.sin_cos();
        Frame {
            origin,
            heading,
            cos,
            sin,
        }
    }

    /// The world frame itself.
    pub fn world() -> Frame {
        Frame::new([0.0, 0.0], 0.0)
    }

    /// The frame of `track` at `step` (its box centre and heading).
    pub fn of_track(track: &Track, step: usize) -> Frame {
        Frame::new(track.position(step), f64::from(track.heading[step]))
    }

    /// World point → this frame.
    pub fn to_local(&self, p: Point) -> Point {
        let dx = p[0] - self.origin[0];
        let dy = p[1] - self.origin[1];
        [
            self.cos * dx + self.sin * dy,
            -self.sin * dx + self.cos * dy,
        ]
    }

    /// This frame → world point.
    pub fn to_world(&self, p: Point) -> Point {
        [
            self.origin[0] + self.cos * p[0] - self.sin * p[1],
            self.origin[1] + self.sin * p[0] + self.cos * p[1],
        ]
    }

    /// A world heading expressed in this frame, wrapped to (−π, π].
    pub fn local_heading(&self, world_heading: f64) -> f64 {
        wrap_angle(world_heading - self.heading)
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r <= -PI { r + TAU } else { r }
}

/// The four corners of an oriented box, counter-clockwise from front-left.
pub fn box_corners(center: Point, heading: f64, length: f64, width: f64) -> [Point; 4] {
    let (s, c) = heading.sin_cos();
    let (hl, hw) = (length / 2.0, width / 2.0);
    let corner = |l: f64, w: f64| [center[0] + c * l - s * w, center[1] + s * l + c * w];
    [
        corner(hl, hw),
        corner(-hl, hw),
        corner(-hl, -hw),
        corner(hl, -hw),
    ]
}

/// Per edge normal of either convex polygon (corner lists, as [`box_corners`]): the gap
/// between the two polygons' projections on it (positive: apart on that axis, zero or
/// below: they touch or overlap there), in units of the normal's length, and that length.
fn projection_gaps<'a>(a: &'a [Point], b: &'a [Point]) -> impl Iterator<Item = (f64, f64)> + 'a {
    [a, b].into_iter().flat_map(move |poly| {
        (0..poly.len()).map(move |i| {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let axis = [-(q[1] - p[1]), q[0] - p[0]];
            let project = |corners: &[Point]| {
                corners
                    .iter()
                    .map(|c| c[0] * axis[0] + c[1] * axis[1])
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
            };
            let ((a0, a1), (b0, b1)) = (project(a), project(b));
            ((b0 - a1).max(a0 - b1), axis[0].hypot(axis[1]))
        })
    })
}

/// Whether two convex polygons overlap with positive area (separating-axis test on
/// their edge normals; touching does not count).
pub fn polygons_overlap(a: &[Point], b: &[Point]) -> bool {
    !projection_gaps(a, b).any(|(gap, _)| gap >= 0.0)
}

/// The signed clearance between two convex polygons: the widest gap between their
/// projections on any edge normal of either, metres. Positive: separated by at least
/// that much; zero or below: they touch or overlap (then by how much the shallowest
/// axis would have to move them apart).
pub fn polygon_clearance(a: &[Point], b: &[Point]) -> f64 {
    projection_gaps(a, b)
        .filter(|&(_, length)| length > 0.0)
        .map(|(gap, length)| gap / length)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Euclidean distance.
pub fn distance(a: Point, b: Point) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Distance from `p` to segment `a–b`.
pub fn point_segment(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    distance(p, [a[0] + t * dx, a[1] + t * dy])
}

fn cross(o: Point, a: Point, b: Point) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Distance between segments `a0–a1` and `b0–b1` (zero when they cross).
fn segment_segment(a0: Point, a1: Point, b0: Point, b1: Point) -> f64 {
    let (d1, d2) = (cross(b0, b1, a0), cross(b0, b1, a1));
    let (d3, d4) = (cross(a0, a1, b0), cross(a0, a1, b1));
    if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
        return 0.0;
    }
    point_segment(a0, b0, b1)
        .min(point_segment(a1, b0, b1))
        .min(point_segment(b0, a0, a1))
        .min(point_segment(b1, a0, a1))
}

/// Closest approach of two polylines ignoring time: (gap, segment index on `a`,
/// segment index on `b`).
pub fn path_gap(a: &[Point], b: &[Point]) -> (f64, usize, usize) {
    let mut best = (f64::INFINITY, 0, 0);
    for i in 0..a.len().saturating_sub(1) {
        for j in 0..b.len().saturating_sub(1) {
            let d = segment_segment(a[i], a[i + 1], b[j], b[j + 1]);
            if d < best.0 {
                best = (d, i, j);
            }
        }
    }
    best
}

/// Two paths whose nearest approach is within this many metres meet (who of two agents
/// goes first is who gets there at the earlier step).
pub const PATHS_MEET_M: f64 = 2.0;

/// Where two timed paths meet: the nearest approach of any point of `a` to any point of
/// `b`, each point a (step, position); `None` when either is empty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Meeting {
    /// Metres between the two nearest points.
    pub distance: f64,
    /// The steps at which `a` and `b` are there.
    pub steps: [usize; 2],
    /// How far the call of who gets there first was from going the other way: the
    /// nearest approach among the point pairs of the other order less `distance`.
    pub order_margin: f64,
}

impl Meeting {
    /// Whether `a` is there no later than `b`.
    pub fn a_first(&self) -> bool {
        self.steps[0] <= self.steps[1]
    }
}

/// The [`Meeting`] of two timed paths (the first nearest pair in `a`'s then `b`'s
/// order, so that ties fall the same way on every run).
pub fn meeting(a: &[(usize, Point)], b: &[(usize, Point)]) -> Option<Meeting> {
    let mut nearest: Option<(f64, usize, usize)> = None;
    // The nearest approach of each order, squared: `a` there first (or together), `b` first.
    let mut of_order = [f64::INFINITY; 2];
    for &(i, p) in a {
        for &(j, q) in b {
            let d2 = (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            let order = usize::from(i > j);
            of_order[order] = of_order[order].min(d2);
            if nearest.is_none_or(|n| d2 < n.0) {
                nearest = Some((d2, i, j));
            }
        }
    }
    let (d2, i, j) = nearest?;
    let [first, second] = of_order.map(f64::sqrt);
    Some(Meeting {
        distance: d2.sqrt(),
        steps: [i, j],
        order_margin: (first - second).abs(),
    })
}

/// The polyline with extra points so that no segment is longer than `spacing`.
pub fn resample(points: &[Point], spacing: f64) -> Vec<Point> {
    let Some(&first) = points.first() else {
        return Vec::new();
    };
    let mut out = vec![first];
    for w in points.windows(2) {
        let n = (distance(w[0], w[1]) / spacing).ceil().max(1.0) as usize;
        for k in 1..=n {
            let t = k as f64 / n as f64;
            out.push([
                w[0][0] + (w[1][0] - w[0][0]) * t,
                w[0][1] + (w[1][1] - w[0][1]) * t,
            ]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn two_paths_meet_at_their_nearest_approach_and_the_earlier_is_first() {
        let timed = |points: &[[f64; 2]], from: usize| -> Vec<(usize, Point)> { points.iter().copied().enumerate().map(|(k, p)| (from + k, p)).collect() };
        // A east along y = 0, B north along x = 2: nearest at (2, 0), A there at step 2.
        let a = timed(&[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]], 0);
        let b = timed(&[[2.0, -3.0], [2.0, -1.5], [2.0, 0.5], [2.0, 2.0]], 1);
        let m = meeting(&a, &b).unwrap();
        assert_eq!(m.steps, [2, 3]);
        assert!((m.distance - 0.5).abs() < 1e-12 && m.a_first());
        // With B there earlier, the nearest is A at (3, 0), step 3, and B at (2, −1.5), step 2.
        assert!((m.order_margin - (3.25f64.sqrt() - 0.5)).abs() < 1e-12, "{m:?}");
        let swapped = meeting(&b, &a).unwrap();
        assert_eq!(swapped.steps, [3, 2]);
        assert!(!swapped.a_first() && (swapped.distance - m.distance).abs() < 1e-12);
        assert!(meeting(&a, &[]).is_none() && meeting(&[], &b).is_none());
        // Same place, same step: together counts as `a` first.
        let at = timed(&[[5.0, 5.0]], 7);
        assert!(meeting(&at, &at).unwrap().a_first());
        assert_eq!(meeting(&at, &at).unwrap().order_margin, f64::INFINITY);
    }

    use super::*;

    #[test]
    fn polygon_clearance_is_the_gap_or_minus_the_overlap() {
        // 4 × 2 m boxes along x.
        let at = |x: f64, y: f64, heading: f64| box_corners([x, y], heading, 4.0, 2.0);
        assert!((polygon_clearance(&at(0.0, 0.0, 0.0), &at(7.0, 0.0, 0.0)) - 3.0).abs() < 1e-12);
        assert!((polygon_clearance(&at(0.0, 0.0, 0.0), &at(3.5, 0.0, 0.0)) + 0.5).abs() < 1e-12);
        assert!((polygon_clearance(&at(0.0, 0.0, 0.0), &at(0.0, 2.5, 0.0)) - 0.5).abs() < 1e-12);
        // Touching is zero; the order of the two does not matter.
        assert_eq!(polygon_clearance(&at(0.0, 0.0, 0.0), &at(4.0, 0.0, 0.0)), 0.0);
        let (a, b) = (at(1.0, -2.0, 0.3), at(2.5, 1.0, 2.0));
        assert_eq!(polygon_clearance(&a, &b), polygon_clearance(&b, &a));
        // A box turned 90° beside another: the gap between the long side and the end.
        assert!((polygon_clearance(&at(0.0, 0.0, 0.0), &at(4.0, 0.0, std::f64::consts::FRAC_PI_2)) - 1.0).abs() < 1e-9);
    }

    /// The overlap test and the clearance decide alike wherever the clearance is not a
    /// touch.
    #[test]
    fn polygons_overlap_exactly_when_their_clearance_is_negative() {
        let mut state = 7u64;
        let mut unit = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut overlapping, mut separated) = (0, 0);
        for _ in 0..20_000 {
            let mut one = || box_corners([8.0 * unit(), 8.0 * unit()], 7.0 * unit(), 1.0 + 5.0 * unit(), 0.5 + 2.0 * unit());
            let (a, b) = (one(), one());
            let clearance = polygon_clearance(&a, &b);
            if clearance.abs() > 1e-9 {
                assert_eq!(polygons_overlap(&a, &b), clearance < 0.0, "{a:?} {b:?}: clearance {clearance}");
                if clearance < 0.0 { overlapping += 1 } else { separated += 1 }
            }
        }
        assert!(overlapping > 1000 && separated > 1000, "{overlapping} / {separated}");
    }

    #[test]
    fn local_and_world_are_inverse_far_from_origin() {
        let f = Frame::new([386_012.25, 5_818_004.5], 2.1);
        let p = [386_020.125, 5_817_990.0];
        let back = f.to_world(f.to_local(p));
        assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9);
    }

    #[test]
    fn heading_direction_is_local_plus_x() {
        let f = Frame::new([10.0, -3.0], std::f64::consts::FRAC_PI_2);
        let ahead = f.to_local([10.0, 2.0]);
        assert!((ahead[0] - 5.0).abs() < 1e-12 && ahead[1].abs() < 1e-12);
        assert!(
            (f.local_heading(std::f64::consts::PI) - std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
    }

    #[test]
    fn path_gap_of_crossing_and_parallel_paths() {
        let a = [[-1.0, 0.0], [1.0, 0.0]];
        let b = [[0.0, -1.0], [0.0, 1.0]];
        assert!(path_gap(&a, &b).0 < 1e-12);
        let c = [[-1.0, 2.0], [1.0, 2.0]];
        assert!((path_gap(&a, &c).0 - 2.0).abs() < 1e-12);
        let d = [[5.0, 0.5], [6.0, 0.5], [7.0, -3.0]];
        let (gap, i, j) = path_gap(&a, &d);
        assert!((gap - (16.0f64 + 0.25).sqrt()).abs() < 1e-12 && (i, j) == (0, 0));
    }

    #[test]
    fn wrap_angle_range() {
        for a in [
            -10.0,
            -std::f64::consts::PI,
            0.0,
            3.0,
            std::f64::consts::PI,
            7.5,
        ] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!(
                ((w - a) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((w - a) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }
}
