//! Chatter: how often a surface command turns back, and how fast it moves.
//!
//! A reversal is a sign change of the command's step `du = u(k) - u(k-1)`,
//! counting only steps larger than `REVERSAL_THRESHOLD` (0.1%) of the
//! surface's travel (max - min): a step of more than the threshold one way
//! after the last such step went the other way. Steps below the threshold
//! (noise, a held command) neither count nor break a sequence. A run whose
//! command reverses more than `CHATTER_REVERSALS_PER_S` times a second on any
//! surface is chattering, whatever its tracking error. The Python client's
//! `closed_loop.chatter` counts by the same rule.

use skyhold_control::{REVERSAL_THRESHOLD, SurfaceLimits};

use crate::metrics::SurfaceValues;

/// More reversals per second than this on any surface is chattering.
pub const CHATTER_REVERSALS_PER_S: f64 = 5.0;

/// The number of reversals of `commands` for a surface of `travel` (rad).
pub fn reversals(commands: impl IntoIterator<Item = f64>, travel: f64) -> usize {
    let threshold = REVERSAL_THRESHOLD * travel;
    let mut count = 0;
    let mut last: Option<f64> = None;
    let mut sign = 0.0;
    for u in commands {
        if let Some(previous) = last {
            let du: f64 = u - previous;
            if du.abs() > threshold {
                if sign != 0.0 && du.signum() != sign {
                    count += 1;
                }
                sign = du.signum();
            }
        }
        last = Some(u);
    }
    count
}

/// Per surface: mean |du/dt| (deg/s) and reversals per second of the
/// commands sampled every `dt` over `duration` seconds, and whether any
/// surface chatters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chatter {
    pub surface_rate_deg_s: SurfaceValues,
    pub command_reversals_per_s: SurfaceValues,
    pub chattering: bool,
}

pub fn chatter(
    commands: &[nalgebra::Vector3<f64>],
    limits: &SurfaceLimits,
    dt: f64,
    duration: f64,
) -> Chatter {
    let travel = [
        limits.aileron.max - limits.aileron.min,
        limits.elevator.max - limits.elevator.min,
        limits.rudder.max - limits.rudder.min,
    ];
    let per_surface = |j: usize| {
        let steps = commands.len().saturating_sub(1);
        let rate = if steps == 0 {
            0.0
        } else {
            commands
                .windows(2)
                .map(|w| (w[1][j] - w[0][j]).abs())
                .sum::<f64>()
                / (steps as f64 * dt)
        };
        let count = reversals(commands.iter().map(|c| c[j]), travel[j]);
        let per_s = if duration > 0.0 {
            count as f64 / duration
        } else {
            0.0
        };
        (rate.to_degrees(), per_s)
    };
    let [(ra, na), (re, ne), (rr, nr)] = [per_surface(0), per_surface(1), per_surface(2)];
    Chatter {
        surface_rate_deg_s: SurfaceValues {
            aileron: ra,
            elevator: re,
            rudder: rr,
        },
        command_reversals_per_s: SurfaceValues {
            aileron: na,
            elevator: ne,
            rudder: nr,
        },
        chattering: [na, ne, nr].iter().any(|&n| n > CHATTER_REVERSALS_PER_S),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_turns_beyond_the_threshold_only() {
        // travel 1 rad: threshold 0.001 rad.
        let square: Vec<f64> = (0..100)
            .map(|k| if (k / 5) % 2 == 0 { 0.0 } else { 0.01 })
            .collect();
        assert_eq!(
            reversals(square, 1.0),
            18,
            "held steps do not break a sequence"
        );
        let noise: Vec<f64> = (0..100)
            .map(|k| if k % 2 == 0 { 0.0 } else { 0.0009 })
            .collect();
        assert_eq!(
            reversals(noise, 1.0),
            0,
            "steps below the threshold never count"
        );
        let ramp: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
        assert_eq!(reversals(ramp, 1.0), 0);
        let every_step: Vec<f64> = (0..101)
            .map(|k| if k % 2 == 0 { 0.0 } else { 0.002 })
            .collect();
        assert_eq!(reversals(every_step, 1.0), 99);
    }
}
