//! The closed loop: sensors sampled and the controller stepped at the control
//! rate (100 Hz by default), its command held (zero-order hold) while the
//! plant integrates at the plant rate (RK4, 1 kHz), every signal recorded.

use std::collections::VecDeque;
use std::time::Instant;

use nalgebra::Vector3;

use crate::airframe::Airframe;
use crate::feasibility::required_surface_share;
use crate::metrics::{Summary, Truth, summarize};
use crate::plant::{Plant, State};
use crate::scenario::Scenario;
use crate::sensors::Sensors;
use crate::stop::Stop;
use crate::trace::{Sample, Trace};
use skyhold_control::wrap_angle;
use skyhold_control::{Controller, ControllerConfig, StepInput, StepOutput, YawMode, YawReference};
use skyhold_control::{Error, Result};

/// Anything that can be flown in the loop: `control::Controller` or a
/// controller of your own.
pub trait AttitudeController {
    fn step(&mut self, input: &StepInput) -> Result<StepOutput>;
}

impl AttitudeController for Controller {
    fn step(&mut self, input: &StepInput) -> Result<StepOutput> {
        Controller::step(self, input)
    }
}

/// |pitch| beyond which the run ends (Euler kinematics singular at 90 deg).
const MAX_PITCH: f64 = 85.0 * std::f64::consts::PI / 180.0;

/// A finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub trace: Trace,
    pub summary: Summary,
}

/// Builds the controller from `config` and flies `scenario` with noise `seed`.
/// Fails only when the configuration, airframe or scenario is invalid; a run
/// that loses the aircraft still returns, with `summary.lost_control` set.
pub fn run(
    scenario: &Scenario,
    config: &ControllerConfig,
    airframe: &Airframe,
    seed: u64,
) -> Result<RunResult> {
    let mut controller = Controller::new(config)?;
    run_with(
        scenario,
        airframe,
        seed,
        &mut controller,
        config.kind().name(),
    )
}

/// Tells a controller configuration what an integrator would: the vehicle's
/// model `model` (its surface limits, trim airspeed and nominal
/// effectiveness, and the gains derived for them, `for_airframe`), the
/// scenario's control period and yaw mode and, for `composite`, the attitude
/// sensor's range (when the scenario clips) and the sensors' noise (when
/// they have any: the paper's equals the preset's). `model` is the plant's airframe
/// unless a mismatch is wanted.
pub fn configure_for(
    scenario: &Scenario,
    model: &Airframe,
    config: &mut ControllerConfig,
) -> Result<()> {
    let period = 1.0 / scenario.control_rate_hz;
    match config {
        ControllerConfig::Composite(c) => {
            c.control_period = period;
            c.yaw_mode = scenario.yaw_mode;
            if scenario.clipping {
                c.sensor_range = scenario.sensor_range;
            }
            // Told its sensors as a user states theirs: the noise rule and
            // the fault observer's tests are the vehicle's, not the preset's.
            if scenario.noise.enabled {
                c.bandwidths.attitude_noise = scenario.noise.attitude;
                c.bandwidths.gyro_noise = scenario.noise.gyro;
            }
        }
        ControllerConfig::Backstepping(c) => {
            c.control_period = period;
            c.yaw_mode = scenario.yaw_mode;
        }
        ControllerConfig::Cascade(c) => {
            c.control_period = period;
            c.yaw_mode = scenario.yaw_mode;
            // The heading loop is PX4's navigation controller's: flown when
            // the run commands a heading, left out when it commands none.
            if scenario.reference.target.z == 0.0 {
                c.heading_time_constant = 0.0;
            }
        }
        ControllerConfig::Indi(c) => {
            c.control_period = period;
            c.yaw_mode = scenario.yaw_mode;
            c.gyro = scenario.gyro;
        }
    }
    config.for_airframe(model)
}

/// Flies `scenario` with any controller.
pub fn run_with(
    scenario: &Scenario,
    airframe: &Airframe,
    seed: u64,
    controller: &mut impl AttitudeController,
    label: &str,
) -> Result<RunResult> {
    let mut violations = scenario.validate();
    violations.extend(
        airframe
            .validate()
            .into_iter()
            .map(|v| v.prefixed("airframe")),
    );
    if !violations.is_empty() {
        return Err(Error::InvalidArgument(violations));
    }
    let mut flight = Flight::new(scenario, airframe, seed);
    for k in 0..flight.steps {
        let t = k as f64 * flight.dt;
        if flight.control(t, controller).is_none() {
            break;
        }
        if !flight.integrate(t) {
            break;
        }
    }
    let truth = Truth {
        effectiveness: airframe.effectiveness_at(flight.airspeed),
        limits: airframe.surfaces,
        required_surface_share: required_surface_share(scenario, airframe),
    };
    let trace = Trace {
        controller: label.to_string(),
        seed,
        limits: airframe.surfaces,
        samples: flight.samples,
    };
    let summary = summarize(scenario, &trace, flight.stop.as_ref(), &truth);
    Ok(RunResult { trace, summary })
}

/// One run in progress: the plant, its sensors and the record so far.
struct Flight<'a> {
    scenario: &'a Scenario,
    plant: Plant,
    sensors: Sensors,
    airspeed: f64,
    theta_trim: f64,
    /// The reference graded against, by the scenario's yaw mode.
    yaw: YawReference,
    reference: Vector3<f64>,
    trim_airspeed: f64,
    /// Control period, plant substeps per control step and their length.
    dt: f64,
    substeps: usize,
    h: f64,
    steps: usize,
    samples: Vec<Sample>,
    stop: Option<Stop>,
    /// The surfaces' command now (at trim until the first arrives), and the
    /// commands computed but not yet taken (by the plant step they take
    /// effect at): the latency.
    surfaces: Vector3<f64>,
    pending: VecDeque<(usize, Vector3<f64>)>,
    /// Plant steps flown so far.
    plant_steps: usize,
}

impl<'a> Flight<'a> {
    fn new(scenario: &'a Scenario, airframe: &Airframe, seed: u64) -> Self {
        let airspeed = scenario.airspeed.unwrap_or(airframe.trim.airspeed);
        let theta_trim = airframe.trim.theta;
        let start = State {
            attitude: Vector3::new(0.0, theta_trim, scenario.course),
            rates: Vector3::zeros(),
        };
        let turning = scenario.yaw_mode == YawMode::Coordinated;
        let plant = Plant::new(airframe, airspeed, scenario.course, turning, start);
        let substeps = scenario.substeps();
        let dt = 1.0 / scenario.control_rate_hz;
        let steps = (scenario.duration * scenario.control_rate_hz).round() as usize;
        Self {
            scenario,
            plant,
            sensors: Sensors::new(scenario, seed),
            airspeed,
            theta_trim,
            yaw: YawReference::default(),
            reference: start.attitude,
            trim_airspeed: airframe.trim.airspeed,
            dt,
            substeps,
            h: dt / substeps as f64,
            steps,
            samples: Vec::with_capacity(steps),
            stop: None,
            surfaces: airframe.trim_deflections(),
            pending: VecDeque::new(),
            plant_steps: 0,
        }
    }

    /// Samples the sensors at `t`, steps the controller and records
    /// everything; `None` when the controller rejected the step.
    fn control(&mut self, t: f64, controller: &mut impl AttitudeController) -> Option<()> {
        let scenario = self.scenario;
        let state = self.plant.state();
        let fault = scenario.fault_at(t);
        let m = self.sensors.measure(&state.attitude, &state.rates, &fault);
        let (given, given_rates) = scenario.reference_at(t, self.theta_trim);
        let input = StepInput {
            dt: self.dt,
            attitude: m.attitude,
            gyro: m.gyro,
            airspeed: scenario.airspeed_to_controller.then_some(self.airspeed),
            reference: given,
            reference_rates: scenario
                .reference_rates_to_controller
                .then_some(given_rates),
        };
        // What the run is graded against: the given reference in the
        // scenario's yaw mode at the true airspeed, as the controllers form it.
        let (reference, reference_rates) = self.yaw.apply(
            scenario.yaw_mode,
            &StepInput {
                airspeed: Some(self.airspeed),
                reference_rates: Some(given_rates),
                ..input
            },
            self.trim_airspeed,
        );
        let reference_rates = reference_rates.unwrap_or(given_rates);
        self.reference = reference;
        let clock = Instant::now();
        let output = match controller.step(&input) {
            Ok(output) => output,
            Err(error) => {
                self.stop = Some(Stop::ControllerError { t, error });
                return None;
            }
        };
        let step_time_ns = clock.elapsed().as_nanos() as u64;
        self.pending
            .push_back((self.plant_steps + scenario.latency_steps(), output.command));
        self.take_due_commands();
        let applied = self.plant.saturate(&self.surfaces);
        let disturbance = scenario.disturbance_at(t);
        let acceleration = self.plant.angular_acceleration(&state, &applied) + disturbance;
        let tracking_error = (state.attitude - reference).map(wrap_angle);
        self.samples.push(Sample {
            t,
            attitude: state.attitude,
            rates: state.rates,
            reference,
            reference_rates,
            measurement: m.attitude,
            clipped: m.clipped,
            gyro: m.gyro,
            fault,
            disturbance,
            gust: scenario.gust_at(t),
            lumped_disturbance: acceleration - output.estimates.effectiveness * output.command,
            applied,
            tracking_error,
            sideslip: self.plant.sideslip(&state),
            output,
            step_time_ns,
        });
        Some(())
    }

    /// The surfaces take every pending command due by now.
    fn take_due_commands(&mut self) {
        while let Some(&(due, command)) = self.pending.front()
            && due <= self.plant_steps
        {
            self.surfaces = command;
            self.pending.pop_front();
        }
    }

    /// Integrates the plant over one control period, each plant step with
    /// the surfaces' command then; false when the run cannot go on.
    fn integrate(&mut self, t: f64) -> bool {
        let scenario = self.scenario;
        for j in 0..self.substeps {
            self.take_due_commands();
            self.plant
                .step(t + j as f64 * self.h, self.h, &self.surfaces, |tau| {
                    scenario.disturbance_at(tau)
                });
            self.plant_steps += 1;
        }
        let next = self.plant.state();
        let dt = self.dt;
        if !next
            .attitude
            .iter()
            .chain(next.rates.iter())
            .all(|x| x.is_finite())
            || next.attitude.y.abs() > MAX_PITCH
        {
            // Past this the Euler angles are singular: the run cannot go on.
            let reason = format!(
                "the state became non-finite or |pitch| passed {:.0} deg",
                MAX_PITCH.to_degrees()
            );
            self.stop
                .get_or_insert(Stop::LostControl { t: t + dt, reason });
            return false;
        }
        if self.stop.is_none()
            && let Some(reason) = outside_envelope(scenario, &next, &self.reference)
        {
            // Keep flying: the errors after a loss of control are part of the record.
            self.stop = Some(Stop::LostControl { t: t + dt, reason });
        }
        true
    }
}

fn outside_envelope(scenario: &Scenario, s: &State, reference: &Vector3<f64>) -> Option<String> {
    let e = &scenario.envelope;
    let yaw_error = wrap_angle(s.attitude.z - reference.z);
    if s.attitude.x.abs() > e.max_roll {
        Some(format!(
            "|roll| {:.1} deg exceeds {:.1} deg",
            s.attitude.x.abs().to_degrees(),
            e.max_roll.to_degrees()
        ))
    } else if s.attitude.y.abs() > e.max_pitch {
        Some(format!(
            "|pitch| {:.1} deg exceeds {:.1} deg",
            s.attitude.y.abs().to_degrees(),
            e.max_pitch.to_degrees()
        ))
    } else if yaw_error.abs() > e.max_yaw_error {
        Some(format!(
            "|yaw error| {:.1} deg exceeds {:.1} deg",
            yaw_error.abs().to_degrees(),
            e.max_yaw_error.to_degrees()
        ))
    } else if s.rates.amax() > e.max_rate {
        Some(format!(
            "a body rate of {:.2} rad/s exceeds {:.2} rad/s",
            s.rates.amax(),
            e.max_rate
        ))
    } else {
        None
    }
}
