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

#[cfg(test)]
mod tests {
    use super::*;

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
