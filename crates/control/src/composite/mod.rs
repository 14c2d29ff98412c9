//! The paper's composite controller: RBFNN state observer, gyro-referenced
//! fault observer, disturbance observers, auxiliary anti-windup system,
//! command-filtered backstepping and an adaptive full-matrix G_hat.
//!
//! Each step first propagates every estimate over the past `dt` with the
//! command that acted over it (sat(u_f) of the previous step, zero-order
//! hold; `propagate`), then computes the new command (certainty
//! equivalence; `command`):
//!
//!     e1     = wrap(x1_hat - x1_d) - zeta1
//!     alpha0 = g1^-1 [ -Ke1 e1 - A1 W1^T phi - d1_hat - c C1 ytil + x1_d' - tau1 zeta1 ]
//!     theta_a alpha' + alpha = alpha0
//!     e2     = x2_hat - alpha - zeta2
//!     u      = G_hat^-1 [ -Ke2 e2 - kappa g1^T e1 - A2 W2^T phi - d2_hat
//!                         - c (C2 ytil + L (w - x2_hat)) + alpha' - tau2 zeta2 ]
//!     u_f    = the critically damped output filter of u (bandwidth w_f per axis)
//!
//! with c = 1 in the paper's form (`tracking.cancel_injections`, the
//! `paper` preset) and c = 0 in the derived presets: the observer's
//! injections then act on the estimate only and do not reach the surfaces
//! as high-gain noise. kappa (`tracking.cross_coupling`) is 1 in the
//! paper's form. The applied command is sat(u_f); the auxiliary system
//! absorbs sat(u_f) - u, so the filter's lag is anti-windup like a
//! saturation. On the observer model this gives `e1' = -Ke1 e1 + g1 e2 +
//! g1 (alpha - alpha0)` and `e2' = -Ke2 e2 - kappa g1^T e1`. Which gains make
//! the discrete loop stable for a G error of 3 either way is the business
//! of `tuning/` (docs/controller.md, "Gains from bandwidths").
//!
//! The parts, one per file: `state_observer` (x1_hat, x2_hat and the gated
//! injection error ytil), `rbf` (W1, W2), `fault_observer` (s_hat),
//! `gyro_bias_fit` (the gyro's bias, fitted over the first healthy period),
//! `disturbance_observer` (d1_hat, d2_hat), `auxiliary` (zeta1, zeta2),
//! `effectiveness` (G_hat, adapted by recursive least squares inside a set
//! that keeps it invertible).

mod auxiliary;
mod disturbance_observer;
mod effectiveness;
mod fault_observer;
mod gyro_bias_fit;
mod rbf;
mod state_observer;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use self::auxiliary::Auxiliary;
use self::disturbance_observer::DisturbanceObserver;
use self::effectiveness::Effectiveness;
use self::fault_observer::{FaultObserver, SensorNoise};
use self::rbf::{Adaptation, Layout, RbfNetworks, SavedWeights};
use self::state_observer::{Clipped, ObserverDrive, StateObserver, innovation};
use crate::angles::{euler_kinematics_and_inverse, wrap_angle, wrap_vector};
use crate::command_filter::{Differentiator, FirstOrderFilter, OutputFilter};
use crate::config::{CompositeConfig, KinematicsConfig, KinematicsMode};
use crate::controller::Law;
use crate::model::airspeed_scale;
use crate::saturation::{in_range, saturate};
use crate::step::{Estimates, StepInput, StepOutput};
use crate::yaw_reference::YawReference;

pub use self::effectiveness::admissible as effectiveness_admissible;
pub(crate) use self::rbf::MAX_GRID;

/// g1 and its inverse at the attitude estimate.
fn kinematics(cfg: &KinematicsConfig, x1: &Vector3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    match cfg.mode {
        KinematicsMode::Euler => euler_kinematics_and_inverse(x1[0], x1[1]),
        KinematicsMode::Constant => {
            let b = cfg.b1.vector();
            (
                Matrix3::from_diagonal(&b),
                Matrix3::from_diagonal(&b.map(|v| 1.0 / v)),
            )
        }
    }
}

/// Everything the composite controller remembers between steps, with the
/// RBF weights as `N`: the session's `RbfNetworks`, or the copy a step
/// keeps to roll back to (`Saved`). Every other part is `Copy`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompositeStateOf<N> {
    initialised: bool,
    initialised_command: bool,
    observer: StateObserver,
    networks: N,
    fault: FaultObserver,
    kinematic_do: DisturbanceObserver,
    dynamic_do: DisturbanceObserver,
    auxiliary: Auxiliary,
    alpha: FirstOrderFilter,
    reference: Differentiator,
    effectiveness: Effectiveness,
    output: OutputFilter,
    yaw: YawReference,
    /// The reference rates at the last command and the norm of the
    /// reference's angular acceleration then (the adaptation's excitation).
    reference_rates: Vector3<f64>,
    reference_acceleration: f64,
    /// The previous step's command, its filtered and saturated value and
    /// NN outputs (A-weighted): what acted over the interval now being propagated.
    u: Vector3<f64>,
    sat_u: Vector3<f64>,
    nn1: Vector3<f64>,
    nn2: Vector3<f64>,
}

pub type CompositeState = CompositeStateOf<RbfNetworks>;

/// A step's copy to roll back to: the estimates and the weights in use.
#[derive(Default)]
pub struct Saved {
    estimates: Option<CompositeStateOf<()>>,
    weights: SavedWeights,
}

/// The layers the configuration uses: a layer whose output weights A are
/// all zero has no effect, so it is neither stored nor adapted.
fn layout(cfg: &CompositeConfig) -> Layout {
    let used = |a: &crate::config::Axes| a.vector() != Vector3::zeros();
    Layout::new(&cfg.rbf, [used(&cfg.observer.a1), used(&cfg.observer.a2)])
}

impl CompositeState {
    /// The RBF weights the session stores (its memory, for tests).
    #[cfg(test)]
    pub(crate) fn networks_weights(&self) -> &[f64] {
        self.networks.weights()
    }
}

impl<N> CompositeStateOf<N> {
    /// The same state with the weights `networks`.
    fn with_networks<M>(&self, networks: M) -> CompositeStateOf<M> {
        CompositeStateOf {
            initialised: self.initialised,
            initialised_command: self.initialised_command,
            observer: self.observer,
            networks,
            fault: self.fault,
            kinematic_do: self.kinematic_do,
            dynamic_do: self.dynamic_do,
            auxiliary: self.auxiliary,
            alpha: self.alpha,
            reference: self.reference,
            effectiveness: self.effectiveness,
            output: self.output,
            yaw: self.yaw,
            reference_rates: self.reference_rates,
            reference_acceleration: self.reference_acceleration,
            u: self.u,
            sat_u: self.sat_u,
            nn1: self.nn1,
            nn2: self.nn2,
        }
    }
}

/// The estimates at the end of the propagation, as the command needs them.
struct Propagated {
    fault_observable: bool,
    ytil: Vector3<f64>,
    scale: f64,
    /// The step's gyro rates less the bias the fault observer has fitted.
    gyro: Option<Vector3<f64>>,
}

impl Law for CompositeState {
    type Config = CompositeConfig;
    type Saved = Saved;

    fn initial(cfg: &CompositeConfig) -> Self {
        Self {
            initialised: false,
            initialised_command: false,
            observer: StateObserver::default(),
            networks: RbfNetworks::new(layout(cfg)),
            fault: FaultObserver::default(),
            kinematic_do: DisturbanceObserver::default(),
            dynamic_do: DisturbanceObserver::default(),
            auxiliary: Auxiliary::default(),
            alpha: FirstOrderFilter::default(),
            reference: Differentiator::default(),
            effectiveness: Effectiveness::new(&cfg.effectiveness, cfg.control_period),
            output: OutputFilter::default(),
            yaw: YawReference::default(),
            reference_rates: Vector3::zeros(),
            reference_acceleration: 0.0,
            u: Vector3::zeros(),
            sat_u: Vector3::zeros(),
            nn1: Vector3::zeros(),
            nn2: Vector3::zeros(),
        }
    }

    fn save(&self, saved: &mut Saved) {
        saved.estimates = Some(self.with_networks(()));
        self.networks.save(&mut saved.weights);
    }

    fn restore(&mut self, saved: &Saved) {
        if let Some(estimates) = &saved.estimates {
            let mut networks = std::mem::take(&mut self.networks);
            networks.restore(&saved.weights);
            *self = estimates.with_networks(networks);
        }
    }

    fn conform(mut self, cfg: &CompositeConfig) -> Self {
        self.networks = self.networks.conform(layout(cfg));
        self
    }

    fn advance(&mut self, cfg: &CompositeConfig, input: &StepInput) -> StepOutput {
        // Without gyro rates the observer is the only rate source: its own
        // gains; with them, below the trim airspeed, loops slowed for the noise.
        let scale = airspeed_scale(input.airspeed, cfg.effectiveness.trim_airspeed);
        let cfg = &cfg.effective(input.gyro.is_some(), scale);
        let propagated = self.propagate(cfg, input, scale);
        self.command(cfg, input, &propagated)
    }
}

impl CompositeState {
    /// Propagates every estimate over the past interval with the command
    /// that acted over it, then adapts the NN terms at the new estimates.
    /// `scale` is the airspeed's share of the dynamic pressure at trim.
    fn propagate(&mut self, cfg: &CompositeConfig, input: &StepInput, scale: f64) -> Propagated {
        let dt = input.dt;
        let y = input.attitude;
        let gate = in_range(&cfg.sensor_range, &y);

        if !self.initialised {
            self.observer.x1_hat = wrap_vector(y);
            self.observer.x2_hat = input.gyro.unwrap_or_else(Vector3::zeros);
            self.initialised = true;
        }

        let noise = SensorNoise {
            attitude: cfg.bandwidths.attitude_noise,
            gyro: cfg.bandwidths.gyro_noise,
        };
        let fault_observable =
            self.fault
                .update(&cfg.fault, &y, input.gyro.as_ref(), &gate, &noise, dt);
        // Everything else reads the gyro with its fitted bias taken off.
        let corrected = input.gyro.map(|w| w - self.fault.gyro_bias);
        let gyro = corrected.as_ref();
        let s_hat = self.fault.estimate;
        let x1_prev = self.observer.x1_hat;
        let x2_prev = self.observer.x2_hat;
        let clipped = Clipped::for_step(gyro.is_some());
        let since = &mut self.observer.clipped_for;
        *since = Vector3::from_fn(|i, _| if gate[i] { 0.0 } else { since[i] + dt });
        let ytil = innovation(&cfg.sensor_range, &y, &s_hat, &x1_prev, clipped, since);
        let (g1_prev, _) = kinematics(&cfg.kinematics, &x1_prev);
        let g_prev = self.effectiveness.current(scale);
        let control = g_prev * self.sat_u;
        let d1_prev = self.kinematic_do.estimate;
        let d2_prev = self.dynamic_do.estimate;
        let drive = ObserverDrive {
            g1: &g1_prev,
            nn1: &self.nn1,
            nn2: &self.nn2,
            d1_hat: &d1_prev,
            d2_hat: &d2_prev,
            control: &control,
            ytil: &ytil,
            gyro,
        };
        self.observer.update(&cfg.observer, &drive, dt);
        let x1_hat = self.observer.x1_hat;
        let x2_hat = self.observer.x2_hat;

        if cfg.disturbance.kinematic_enabled {
            // The measured attitude where the sensor is in range, the estimate where it clips.
            let x1_meas = Vector3::from_fn(|i, _| {
                if gate[i] {
                    wrap_angle(y[i] - s_hat[i])
                } else {
                    x1_hat[i]
                }
            });
            let m1 = g1_prev * x2_prev + self.nn1;
            self.kinematic_do
                .update(&cfg.disturbance.k1.vector(), &x1_meas, &m1, dt, true);
        }
        let m2 = control + self.nn2;
        let k2 = cfg.disturbance.k2.vector();
        self.dynamic_do.update(&k2, &x2_hat, &m2, dt, false);

        self.effectiveness.adapt(
            &cfg.effectiveness,
            &self.sat_u,
            gyro,
            &x1_hat,
            self.reference_acceleration,
            scale,
            dt,
        );
        self.auxiliary
            .update(&cfg.auxiliary, &g1_prev, &g_prev, &self.u, &self.sat_u, dt);

        // The NN terms at the new estimates, adapted on this step's errors.
        let rate_err = gyro.map_or(ytil, |w| w - x2_prev);
        let a1 = cfg.observer.a1.vector();
        let a2 = cfg.observer.a2.vector();
        let adaptation = Adaptation {
            err1: &ytil,
            err2: &rate_err,
        };
        let (w1_phi, w2_phi) =
            self.networks
                .adapt_and_evaluate(&cfg.rbf, &x1_hat, &x2_hat, &adaptation, dt);
        self.nn1 = a1.component_mul(&w1_phi);
        self.nn2 = a2.component_mul(&w2_phi);

        Propagated {
            fault_observable,
            ytil,
            scale,
            gyro: corrected,
        }
    }

    /// The command-filtered backstepping law on the propagated estimates.
    fn command(&mut self, cfg: &CompositeConfig, input: &StepInput, p: &Propagated) -> StepOutput {
        let dt = input.dt;
        let gyro = p.gyro.as_ref();
        let (x1_hat, x2_hat) = (self.observer.x1_hat, self.observer.x2_hat);
        let (nn1, nn2, ytil) = (self.nn1, self.nn2, p.ytil);

        // The reference of the session's yaw mode; its rates given, or from the differentiator.
        let (reference, reference_rates) =
            self.yaw
                .apply(cfg.yaw_mode, input, cfg.effectiveness.trim_airspeed);
        let ref_rate = self.reference.rates_of(
            &reference,
            reference_rates,
            cfg.tracking.reference_filter_bandwidth,
            dt,
        );

        self.reference_acceleration = if self.initialised_command {
            ((ref_rate - self.reference_rates) / dt).norm()
        } else {
            0.0
        };
        self.reference_rates = ref_rate;
        self.initialised_command = true;
        let zeta1 = self.auxiliary.zeta1;
        let zeta2 = self.auxiliary.zeta2;
        let d1_hat = self.kinematic_do.estimate;
        let d2_hat = self.dynamic_do.estimate;
        // The observer's injections, cancelled in the command only in the
        // paper's certainty-equivalence form (`tracking.cancel_injections`).
        let cancel = if cfg.tracking.cancel_injections {
            1.0
        } else {
            0.0
        };
        let c1 = cfg.observer.c1.vector() * cancel;
        let c2 = cfg.observer.c2.vector() * cancel;
        let tracking_error = wrap_vector(x1_hat - reference);
        let e1 = tracking_error - zeta1;
        let (g1, g1_inv) = kinematics(&cfg.kinematics, &x1_hat);
        let alpha0 = g1_inv
            * (-cfg.tracking.ke1.vector().component_mul(&e1)
                - nn1
                - d1_hat
                - c1.component_mul(&ytil)
                + ref_rate
                - cfg.auxiliary.tau1.vector().component_mul(&zeta1));
        let (alpha, alpha_dot) = self
            .alpha
            .update(&alpha0, cfg.tracking.filter_time_constant, dt);
        let e2 = x2_hat - alpha - zeta2;
        let gyro_term = gyro.map_or(Vector3::zeros(), |w| {
            cfg.observer.gyro_gain.vector().component_mul(&(w - x2_hat)) * cancel
        });
        let v = -cfg.tracking.ke2.vector().component_mul(&e2)
            - cfg
                .tracking
                .cross_coupling
                .vector()
                .component_mul(&(g1.transpose() * e1))
            - nn2
            - d2_hat
            - c2.component_mul(&ytil)
            - gyro_term
            + alpha_dot
            - cfg.auxiliary.tau2.vector().component_mul(&zeta2);
        let g_hat = self.effectiveness.current(p.scale);
        // Projection keeps G_hat invertible; a NaN here is caught by the caller's finiteness check.
        let u = g_hat
            .try_inverse()
            .map_or(Vector3::repeat(f64::NAN), |inv| inv * v);
        let applied = self
            .output
            .update(&u, &cfg.tracking.output_bandwidth.vector(), dt);
        let (sat_u, saturated) = saturate(&cfg.surfaces, &applied);

        self.u = u;
        self.sat_u = sat_u;

        StepOutput {
            command: sat_u,
            unsaturated: u,
            saturated,
            estimates: Estimates {
                attitude: x1_hat,
                rates: x2_hat,
                sensor_fault: self.fault.estimate,
                // The lumped residuals: NN term plus observer (they cannot be told apart).
                kinematic_disturbance: d1_hat + nn1,
                dynamic_disturbance: d2_hat + nn2,
                zeta1,
                zeta2,
                effectiveness: g_hat,
            },
            fault_observable: p.fault_observable,
            tracking_error,
            reference,
        }
    }
}
