//! The motion head's decoding (docs/model.md): a trajectory to end point e is the
//! uniform ramp to e plus a sum of K sine functions,
//!
//! `x(t) = e · τ + Σ_k c_k · sin(k π τ)`, with `τ = (t + 1) / F` for step t of F,
//!
//! each coordinate with its own coefficients. Every sine is 0 now (τ = 0) and at the
//! end (τ = 1), so the trajectory starts at the agent and ends on its target whatever
//! the coefficients; and its fastest wiggle is K half-waves over the horizon, so it
//! cannot zig-zag from one step to the next as a free per-step residual can.
//!
//! With `ModelConfig::motion_relative` the sum is multiplied by the distance to the end
//! point, `x(t) = e · τ + |e| Σ_k c_k sin(k π τ)`: the coefficients describe the shape
//! of the path relative to its length, and an agent whose end point is at its start
//! stays there instead of curling a loop around it.

use crate::scenario::FUTURE_STEPS;

/// The basis `[F, K]`, row-major: `sin(k π (t + 1) / F)` for k = 1 … K.
pub fn basis(functions: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(FUTURE_STEPS * functions);
    for t in 0..FUTURE_STEPS {
        let tau = (t + 1) as f64 / FUTURE_STEPS as f64;
        for k in 1..=functions {
            out.push((k as f64 * std::f64::consts::PI * tau).sin() as f32);
        }
    }
    out
}

/// The ramp fraction of step t: `(t + 1) / F`.
pub fn ramp(t: usize) -> f32 {
    (t + 1) as f32 / FUTURE_STEPS as f32
}

/// The factor of the sine terms of a trajectory to `end`: its distance `|e|` when
/// `relative`, else 1.
pub fn amplitude(end: [f32; 2], relative: bool) -> f32 {
    if relative { end[0].hypot(end[1]) } else { 1.0 }
}

/// One trajectory `[F, 2]` from its end point and coefficients `[K, 2]` (k-major), the
/// sine terms multiplied by `amplitude`.
pub fn decode(end: [f32; 2], coefficients: &[f32], basis: &[f32], amplitude: f32, out: &mut [f32]) {
    let k = coefficients.len() / 2;
    for t in 0..FUTURE_STEPS {
        let row = &basis[t * k..(t + 1) * k];
        for c in 0..2 {
            let wiggle: f32 = row.iter().enumerate().map(|(j, b)| b * coefficients[2 * j + c]).sum();
            out[2 * t + c] = end[c] * ramp(t) + amplitude * wiggle;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_trajectory_starts_at_the_agent_and_ends_on_its_target() {
        let b = basis(8);
        let coefficients: Vec<f32> = (0..16).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut out = vec![0.0; 2 * FUTURE_STEPS];
        decode([3.0, -1.5], &coefficients, &b, 1.0, &mut out);
        let last = &out[2 * (FUTURE_STEPS - 1)..];
        assert!((last[0] - 3.0).abs() < 1e-5 && (last[1] + 1.5).abs() < 1e-5, "{last:?}");
        // The first step is within one ramp step and the wiggles' first slopes of the start.
        assert!(out[0].abs() < 1.0 && out[1].abs() < 1.0);
        // No coefficients: the uniform ramp.
        decode([8.0, 0.0], &[0.0; 16], &b, 1.0, &mut out);
        assert!((out[2 * 39] - 4.0).abs() < 1e-5);
    }

    #[test]
    fn the_fastest_wiggle_is_k_half_waves() {
        // With K = 2 the second differences of a decoded trajectory change sign at most
        // a few times over the horizon (a per-step residual could every step).
        let b = basis(2);
        let mut out = vec![0.0; 2 * FUTURE_STEPS];
        decode([0.0, 0.0], &[0.3, -0.2, -0.5, 0.4], &b, 1.0, &mut out);
        let x: Vec<f32> = out.chunks_exact(2).map(|p| p[0]).collect();
        let second: Vec<f32> = x.windows(3).map(|w| w[2] - 2.0 * w[1] + w[0]).collect();
        let flips = second.windows(2).filter(|w| w[0].signum() != w[1].signum()).count();
        assert!(flips <= 3, "{flips}");
    }

    #[test]
    fn relative_sine_terms_scale_with_the_distance() {
        let b = basis(8);
        let coefficients: Vec<f32> = (0..16).map(|i| (i as f32 * 0.61).cos()).collect();
        let (mut near, mut far, mut absolute) = ([0.0; 2 * FUTURE_STEPS], [0.0; 2 * FUTURE_STEPS], [0.0; 2 * FUTURE_STEPS]);
        // An end point at the start: no motion at all, whatever the coefficients.
        decode([0.0, 0.0], &coefficients, &b, amplitude([0.0, 0.0], true), &mut near);
        assert!(near.iter().all(|&x| x == 0.0), "{near:?}");
        // |e| = 5: the sine terms are 5 × the absolute ones (the ramp is the same).
        decode([3.0, 4.0], &coefficients, &b, amplitude([3.0, 4.0], true), &mut far);
        decode([3.0, 4.0], &coefficients, &b, amplitude([3.0, 4.0], false), &mut absolute);
        for t in 0..FUTURE_STEPS {
            for c in 0..2 {
                let ramp = [3.0, 4.0][c] * ramp(t);
                let (rel, abs) = (far[2 * t + c] - ramp, absolute[2 * t + c] - ramp);
                assert!((rel - 5.0 * abs).abs() < 1e-4, "step {t}: {rel} vs 5 × {abs}");
            }
        }
    }
}
