//! The sensors: an attitude sensor with Gaussian noise, an additive drift
//! fault and a limited range (it reports the bound when the true value plus
//! fault and noise lies beyond it; yaw wraps instead), and an optional rate
//! gyro with Gaussian noise and a constant bias.
//!
//! Seeded and deterministic: the attitude and gyro noise come from two
//! separate `SmallRng` streams derived from one seed, and three samples are
//! drawn from each at every measurement whatever the switches say, so turning
//! the gyro or the noise off leaves the other stream exactly as it was.

use nalgebra::Vector3;
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::scenario::Scenario;
use skyhold_control::wrap_angle;
use skyhold_control::{Range, SensorRange};

/// Offset of the gyro stream's seed, so the two streams never coincide.
const GYRO_STREAM: u64 = 0x9E37_79B9_7F4A_7C15;

/// One sample of the sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// y = sat_Y(x1 + s + n), rad.
    pub attitude: Vector3<f64>,
    /// Which channels sat at their range bound.
    pub clipped: [bool; 3],
    /// Rate-gyro rates, when fitted.
    pub gyro: Option<Vector3<f64>>,
}

#[derive(Debug, Clone)]
pub struct Sensors {
    attitude_sd: f64,
    gyro_sd: f64,
    gyro_bias: Vector3<f64>,
    gyro: bool,
    range: Option<SensorRange>,
    attitude_rng: SmallRng,
    gyro_rng: SmallRng,
}

impl Sensors {
    pub fn new(scenario: &Scenario, seed: u64) -> Self {
        let noise = scenario.noise.enabled;
        Self {
            attitude_sd: if noise { scenario.noise.attitude } else { 0.0 },
            gyro_sd: if noise { scenario.noise.gyro } else { 0.0 },
            gyro_bias: scenario.gyro_bias,
            gyro: scenario.gyro,
            range: scenario.clipping.then_some(scenario.sensor_range),
            attitude_rng: SmallRng::seed_from_u64(seed),
            gyro_rng: SmallRng::seed_from_u64(seed ^ GYRO_STREAM),
        }
    }

    /// Measures the true attitude `x1` and rates `x2` with the sensor fault `fault`.
    pub fn measure(
        &mut self,
        x1: &Vector3<f64>,
        x2: &Vector3<f64>,
        fault: &Vector3<f64>,
    ) -> Measurement {
        let n = normal3(&mut self.attitude_rng) * self.attitude_sd;
        let w = normal3(&mut self.gyro_rng) * self.gyro_sd;
        let mut raw = x1 + fault + n;
        raw.z = wrap_angle(raw.z);
        let mut attitude = raw;
        let mut clipped = [false; 3];
        if let Some(range) = &self.range {
            let bounds: [Option<Range>; 3] = [range.roll, range.pitch, range.yaw];
            for i in 0..3 {
                if let Some(r) = bounds[i] {
                    attitude[i] = raw[i].clamp(r.min, r.max);
                    clipped[i] = raw[i] <= r.min || raw[i] >= r.max;
                }
            }
        }
        Measurement {
            attitude,
            clipped,
            gyro: self.gyro.then(|| x2 + self.gyro_bias + w),
        }
    }
}

fn normal3(rng: &mut SmallRng) -> Vector3<f64> {
    Vector3::new(
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
        rng.sample(StandardNormal),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_noise_and_streams_are_independent() {
        let s = Scenario::paper();
        let (x1, x2, f) = (
            Vector3::new(0.1, 0.05, 0.2),
            Vector3::new(0.01, 0.0, -0.02),
            Vector3::zeros(),
        );
        let mut a = Sensors::new(&s, 7);
        let mut b = Sensors::new(&s, 7);
        let mut no_gyro = s.clone();
        no_gyro.gyro = false;
        let mut c = Sensors::new(&no_gyro, 7);
        for _ in 0..100 {
            let (ma, mb, mc) = (
                a.measure(&x1, &x2, &f),
                b.measure(&x1, &x2, &f),
                c.measure(&x1, &x2, &f),
            );
            assert_eq!(ma, mb);
            assert_eq!(ma.attitude, mc.attitude);
            assert!(mc.gyro.is_none());
        }
        let mut d = Sensors::new(&s, 8);
        assert_ne!(a.measure(&x1, &x2, &f), d.measure(&x1, &x2, &f));
    }

    #[test]
    fn noise_has_the_configured_spread() {
        let s = Scenario::paper();
        let mut sensors = Sensors::new(&s, 1);
        let n = 20_000;
        let (mut sum2, mut gsum2) = (0.0, 0.0);
        for _ in 0..n {
            let m = sensors.measure(&Vector3::zeros(), &Vector3::zeros(), &Vector3::zeros());
            sum2 += m.attitude.x * m.attitude.x;
            gsum2 += m.gyro.unwrap().y.powi(2);
        }
        let (sd, gsd) = ((sum2 / n as f64).sqrt(), (gsum2 / n as f64).sqrt());
        assert!((sd / s.noise.attitude - 1.0).abs() < 0.03, "{sd}");
        assert!((gsd / s.noise.gyro - 1.0).abs() < 0.03, "{gsd}");
    }

    #[test]
    fn range_clips_roll_and_pitch_and_yaw_wraps() {
        let mut s = Scenario::paper();
        s.noise.enabled = false;
        let mut sensors = Sensors::new(&s, 1);
        let x1 = Vector3::new(20f64.to_radians(), -25f64.to_radians(), 3.1);
        let fault = Vector3::new(3f64.to_radians(), 0.0, 0.1);
        let m = sensors.measure(&x1, &Vector3::zeros(), &fault);
        assert_eq!(m.clipped, [true, true, false]);
        assert!((m.attitude.x - 22f64.to_radians()).abs() < 1e-12);
        assert!((m.attitude.y + 20f64.to_radians()).abs() < 1e-12);
        assert!((m.attitude.z - wrap_angle(3.2)).abs() < 1e-12 && m.attitude.z < 0.0);
        s.clipping = false;
        let m = Sensors::new(&s, 1).measure(&x1, &Vector3::zeros(), &fault);
        assert_eq!(m.clipped, [false; 3]);
        assert!((m.attitude.x - 23f64.to_radians()).abs() < 1e-12);
    }
}
