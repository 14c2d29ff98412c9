//! Scenarios: what the aircraft is asked to do and what happens to it. The
//! `paper` scenario is Section 6 of the paper made concrete (20 s):
//!
//! ```text
//! step(t)   = (1 + erf((t - 1) / 0.5)) / 2
//! x1_d      = (20 deg, theta_trim + 5 deg, 10 deg) * step(t)   (pitch starts at trim)
//! d(t)      = [3, 2, 1] rad/s^2 * gust(t) + [0.5 sin 2t, 0.5 cos 2t, 0.3 sin t] rad/s^2
//! gust(t)   = 1-cos rise over 0.5 s from t = 1 s, 1, 1-cos decay over 0.5 s from t = 5 s
//! s(t)      = [3, -2, 4] deg * (1 + erf((t - 8) / 1.5)) / 2         attitude-sensor drift
//! noise     = 0.05 deg (attitude), 0.002 rad/s (gyro), Gaussian standard deviations
//! range     = roll +/-22 deg, pitch +/-20 deg, yaw unclipped (wrapped)
//! ```
//!
//! The surfaces and their limits are the airframe's (the Aerosonde's:
//! aileron and elevator +/-25 deg, rudder +/-30 deg). In the `coordinated`
//! yaw mode the flight path turns with the bank (`chi' = g tan(phi) / V`)
//! and the yaw reference follows the turn of the commanded bank instead of
//! stepping: the yaw step (a sideslip while the path is held) is dropped.
//!
//! Every part can be switched off for ablations (`fault`, `clipping`, `gust`,
//! `harmonic`, `noise`, `gyro`). Angles are stored in rad, the `paper`
//! constructor converts from the degrees above.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use skyhold_control::{Error, FieldViolation, Result, Violations};
use skyhold_control::{Range, SensorRange, YawMode};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    /// s.
    pub duration: f64,
    /// Integration rate of the plant (RK4), Hz.
    pub plant_rate_hz: f64,
    /// Rate at which the controller is stepped, Hz; the plant rate must be a
    /// whole multiple of it (the command is held in between).
    pub control_rate_hz: f64,
    /// Time from the sensors' sample to the surfaces' taking the command
    /// computed from it, s (the transport and the RPC, the servo's dead
    /// time), rounded to the plant's step; the surfaces hold the command
    /// before it meanwhile. 0 in `paper`.
    pub latency: f64,
    /// Airspeed of the flight, m/s; `None` takes the airframe's trim airspeed.
    pub airspeed: Option<f64>,
    /// Whether the controller is told the airspeed.
    pub airspeed_to_controller: bool,
    /// Course of the trim flight path, rad (sideslip is yaw relative to it).
    pub course: f64,
    pub reference: Reference,
    /// Whether the controller is given the analytic reference rates (else it
    /// differentiates the reference itself).
    pub reference_rates_to_controller: bool,
    pub gust: Gust,
    pub harmonic: Harmonic,
    pub noise: Noise,
    /// Whether a rate gyro is fitted (its rates are passed to the controller).
    pub gyro: bool,
    /// Constant bias of the rate gyro, rad/s (body p, q, r): what an
    /// uncalibrated MEMS gyro adds to every sample. Zero in `paper`.
    pub gyro_bias: Vector3<f64>,
    pub fault: Fault,
    /// Range of the attitude sensor; applied only when `clipping` is on.
    pub sensor_range: SensorRange,
    pub clipping: bool,
    /// `track`: the path is held and the yaw reference steps; `coordinated`:
    /// the path turns with the bank and the yaw reference follows the turn
    /// of the commanded bank (the controllers fly the same mode).
    pub yaw_mode: YawMode,
    pub envelope: Envelope,
}

/// Smooth steps to a target attitude: `x1_d = target * step(t)` with pitch
/// measured from the trim pitch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Reference {
    /// (roll, pitch above trim, yaw relative to the course), rad.
    pub target: Vector3<f64>,
    /// Centre and width of `step(t) = (1 + erf((t - start) / width)) / 2`, s.
    pub start: f64,
    pub width: f64,
}

/// A 1-cos gust on the angular accelerations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gust {
    pub enabled: bool,
    /// rad/s^2 on (p', q', r').
    pub amplitude: Vector3<f64>,
    pub start: f64,
    pub rise: f64,
    pub end: f64,
    pub decay: f64,
}

/// `amplitude_i sin(frequency_i t + phase_i)` on the angular accelerations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Harmonic {
    pub enabled: bool,
    pub amplitude: Vector3<f64>,
    pub frequency: Vector3<f64>,
    pub phase: Vector3<f64>,
}

/// Gaussian measurement noise, standard deviations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Noise {
    pub enabled: bool,
    /// rad.
    pub attitude: f64,
    /// rad/s.
    pub gyro: f64,
}

/// Attitude-sensor drift `amplitude * (1 + erf((t - start) / width)) / 2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Fault {
    pub enabled: bool,
    pub amplitude: Vector3<f64>,
    pub start: f64,
    pub width: f64,
}

/// The run stops with `lost_control` when the aircraft leaves this envelope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Envelope {
    /// |roll|, rad.
    pub max_roll: f64,
    /// |pitch|, rad.
    pub max_pitch: f64,
    /// |wrap(yaw - yaw reference)|, rad.
    pub max_yaw_error: f64,
    /// Every |body rate|, rad/s.
    pub max_rate: f64,
}

// A scenario file gives only what differs from the paper's scenario: every
// part it leaves out, and every field of a part, is the paper's.
macro_rules! paper_default {
    ($($part:ident => $field:ident),* $(,)?) => {
        impl Default for Scenario {
            fn default() -> Self {
                Self::paper()
            }
        }
        $(impl Default for $part {
            fn default() -> Self {
                Scenario::paper().$field
            }
        })*
    };
}

paper_default!(
    Reference => reference,
    Gust => gust,
    Harmonic => harmonic,
    Noise => noise,
    Fault => fault,
    Envelope => envelope,
);

/// `(1 + erf((t - start) / width)) / 2` and its time derivative.
pub fn smooth_step(t: f64, start: f64, width: f64) -> (f64, f64) {
    let x = (t - start) / width;
    (
        0.5 * (1.0 + libm::erf(x)),
        (-x * x).exp() / (width * std::f64::consts::PI.sqrt()),
    )
}

fn sym(deg: f64) -> Range {
    Range {
        min: -deg.to_radians(),
        max: deg.to_radians(),
    }
}

fn deg(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x.to_radians(), y.to_radians(), z.to_radians())
}

/// The longest latency a scenario may state, s.
pub const MAX_LATENCY: f64 = 1.0;

impl Scenario {
    /// The paper's Section 6 scenario (see the module docs).
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            duration: 20.0,
            plant_rate_hz: 1000.0,
            control_rate_hz: 100.0,
            latency: 0.0,
            airspeed: None,
            airspeed_to_controller: true,
            course: 0.0,
            reference: Reference {
                target: deg(20.0, 5.0, 10.0),
                start: 1.0,
                width: 0.5,
            },
            reference_rates_to_controller: true,
            gust: Gust {
                enabled: true,
                amplitude: Vector3::new(3.0, 2.0, 1.0),
                start: 1.0,
                rise: 0.5,
                end: 5.0,
                decay: 0.5,
            },
            harmonic: Harmonic {
                enabled: true,
                amplitude: Vector3::new(0.5, 0.5, 0.3),
                frequency: Vector3::new(2.0, 2.0, 1.0),
                phase: Vector3::new(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            },
            noise: Noise {
                enabled: true,
                attitude: 0.05f64.to_radians(),
                gyro: 0.002,
            },
            gyro: true,
            gyro_bias: Vector3::zeros(),
            fault: Fault {
                enabled: true,
                amplitude: deg(3.0, -2.0, 4.0),
                start: 8.0,
                width: 1.5,
            },
            sensor_range: SensorRange {
                roll: Some(sym(22.0)),
                pitch: Some(sym(20.0)),
                yaw: None,
            },
            clipping: true,
            yaw_mode: YawMode::Track,
            envelope: Envelope {
                max_roll: 80f64.to_radians(),
                max_pitch: 60f64.to_radians(),
                max_yaw_error: 90f64.to_radians(),
                max_rate: 10.0,
            },
        }
    }

    /// A scenario by name (`paper` is the only one so far).
    pub fn by_name(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Self::paper()),
            other => Err(Error::invalid(
                "scenario",
                format!("unknown scenario {other:?} (known: paper)"),
            )),
        }
    }

    /// The reference attitude and its rates at `t` given to the controller;
    /// pitch is offset by the trim pitch. In the `coordinated` yaw mode the
    /// yaw step is dropped (the controller adds the turn of the bank, and
    /// `runner` grades against the same turn).
    pub fn reference_at(&self, t: f64, theta_trim: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (s, ds) = smooth_step(t, self.reference.start, self.reference.width);
        let mut r = self.reference.target;
        if self.yaw_mode == YawMode::Coordinated {
            r.z = 0.0;
        }
        (
            Vector3::new(r.x * s, theta_trim + r.y * s, self.course + r.z * s),
            r * ds,
        )
    }

    /// Shape of the gust in [0, 1] (0 when the gust is off).
    pub fn gust_shape(&self, t: f64) -> f64 {
        let g = &self.gust;
        if !g.enabled || t < g.start {
            0.0
        } else if t < g.start + g.rise {
            0.5 * (1.0 - (std::f64::consts::PI * (t - g.start) / g.rise).cos())
        } else if t < g.end {
            1.0
        } else if t < g.end + g.decay {
            0.5 * (1.0 + (std::f64::consts::PI * (t - g.end) / g.decay).cos())
        } else {
            0.0
        }
    }

    /// The gust part of the disturbance, rad/s^2.
    pub fn gust_at(&self, t: f64) -> Vector3<f64> {
        self.gust.amplitude * self.gust_shape(t)
    }

    /// The whole disturbance on the angular accelerations, rad/s^2.
    pub fn disturbance_at(&self, t: f64) -> Vector3<f64> {
        let mut d = self.gust_at(t);
        let h = &self.harmonic;
        if h.enabled {
            for i in 0..3 {
                d[i] += h.amplitude[i] * (h.frequency[i] * t + h.phase[i]).sin();
            }
        }
        d
    }

    /// The true sensor drift, rad.
    pub fn fault_at(&self, t: f64) -> Vector3<f64> {
        if !self.fault.enabled {
            return Vector3::zeros();
        }
        self.fault.amplitude * smooth_step(t, self.fault.start, self.fault.width).0
    }

    /// Times at which the gust starts changing (its rising and decaying edges).
    pub fn gust_edges(&self) -> Vec<f64> {
        if self.gust.enabled {
            vec![self.gust.start, self.gust.end]
        } else {
            Vec::new()
        }
    }

    /// Plant steps per controller step.
    pub fn substeps(&self) -> usize {
        (self.plant_rate_hz / self.control_rate_hz).round() as usize
    }

    /// The latency in plant steps.
    pub fn latency_steps(&self) -> usize {
        (self.latency * self.plant_rate_hz).round() as usize
    }

    pub fn validate(&self) -> Vec<FieldViolation> {
        let mut v = Violations::new();
        v.positive("duration", self.duration);
        for (field, t) in [
            ("course", self.course),
            ("reference.start", self.reference.start),
            ("gust.start", self.gust.start),
            ("gust.end", self.gust.end),
            ("fault.start", self.fault.start),
        ] {
            v.finite(field, t);
        }
        v.positive("plant_rate_hz", self.plant_rate_hz);
        v.positive("control_rate_hz", self.control_rate_hz);
        v.positive("reference.width", self.reference.width);
        v.positive("fault.width", self.fault.width);
        v.positive("gust.rise", self.gust.rise);
        v.positive("gust.decay", self.gust.decay);
        v.positive("envelope.max_roll", self.envelope.max_roll);
        v.positive("envelope.max_pitch", self.envelope.max_pitch);
        v.positive("envelope.max_yaw_error", self.envelope.max_yaw_error);
        v.positive("envelope.max_rate", self.envelope.max_rate);
        if let Some(a) = self.airspeed {
            v.positive("airspeed", a);
        }
        let ratio = self.plant_rate_hz / self.control_rate_hz;
        if ratio.is_finite() && (ratio < 1.0 || (ratio - ratio.round()).abs() > 1e-9) {
            v.fail(
                "control_rate_hz",
                "the plant rate must be a whole multiple of the control rate",
            );
        }
        if self.gust.end < self.gust.start + self.gust.rise {
            v.fail("gust.end", "must be at or after gust.start + gust.rise");
        }
        v.between("latency", self.latency, 0.0, MAX_LATENCY);
        v.non_negative("noise.attitude", self.noise.attitude);
        v.non_negative("noise.gyro", self.noise.gyro);
        let vectors = [
            ("gyro_bias", self.gyro_bias),
            ("reference.target", self.reference.target),
            ("gust.amplitude", self.gust.amplitude),
            ("harmonic.amplitude", self.harmonic.amplitude),
            ("harmonic.frequency", self.harmonic.frequency),
            ("harmonic.phase", self.harmonic.phase),
            ("fault.amplitude", self.fault.amplitude),
        ];
        for (field, x) in vectors {
            v.finite_components(field, x.iter().copied());
        }
        let ranges = [
            ("sensor_range.roll", self.sensor_range.roll),
            ("sensor_range.pitch", self.sensor_range.pitch),
            ("sensor_range.yaw", self.sensor_range.yaw),
        ];
        for (field, r) in ranges {
            if let Some(r) = r {
                v.range(field, &r);
            }
        }
        v.into_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_scenario_matches_its_definition() {
        let s = Scenario::paper();
        assert!(s.validate().is_empty());
        assert_eq!(s.substeps(), 10);
        let (r, _) = s.reference_at(1.0, 0.05);
        assert!((r.x - 10f64.to_radians()).abs() < 1e-12);
        assert!((r.y - (0.05 + 2.5f64.to_radians())).abs() < 1e-12);
        let (r, dr) = s.reference_at(20.0, 0.05);
        assert!((r.z - 10f64.to_radians()).abs() < 1e-12 && dr.norm() < 1e-12);
        assert_eq!(s.gust_shape(0.99), 0.0);
        assert!((s.gust_shape(1.25) - 0.5).abs() < 1e-12);
        assert_eq!(s.gust_shape(3.0), 1.0);
        assert!((s.gust_shape(5.25) - 0.5).abs() < 1e-12);
        assert_eq!(s.gust_shape(5.5), 0.0);
        let d = s.disturbance_at(3.0);
        assert!(
            (d - Vector3::new(
                3.0 + 0.5 * 6f64.sin(),
                2.0 + 0.5 * 6f64.cos(),
                1.0 + 0.3 * 3f64.sin()
            ))
            .norm()
                < 1e-12
        );
        assert!((s.fault_at(8.0) - deg(1.5, -1.0, 2.0)).norm() < 1e-12);
        assert!((s.fault_at(30.0) - deg(3.0, -2.0, 4.0)).norm() < 1e-9);
    }

    #[test]
    fn reference_rate_is_the_derivative_of_the_reference() {
        let s = Scenario::paper();
        for &t in &[0.5, 1.0, 1.3, 2.0] {
            let h = 1e-6;
            let numeric = (s.reference_at(t + h, 0.0).0 - s.reference_at(t - h, 0.0).0) / (2.0 * h);
            assert!((numeric - s.reference_at(t, 0.0).1).norm() < 1e-7);
        }
    }

    #[test]
    fn invalid_scenario_names_every_field() {
        let mut s = Scenario::paper();
        s.duration = -1.0;
        s.control_rate_hz = 300.0;
        s.sensor_range.pitch = Some(Range {
            min: 0.1,
            max: -0.1,
        });
        let fields: Vec<_> = s.validate().into_iter().map(|v| v.field).collect();
        assert_eq!(
            fields,
            ["duration", "control_rate_hz", "sensor_range.pitch.max"]
        );
        assert!(Scenario::by_name("nope").is_err());
    }
}
