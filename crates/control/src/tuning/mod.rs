//! Gains from bandwidths: what each loop of a controller should do, in rad/s,
//! turned into its gains for the vehicle's nominal model and the control rate,
//! within the limits that discrete time, model error and sensor noise set.
//!
//! The rules, the same for every controller kind that uses this module (the
//! composite in `composite.rs`, INDI in `indi.rs` with its increment loop in
//! place of the rate loop's G):
//!
//! - **Per-step loop gains.** A loop that closes through the plant with a
//!   per-step gain g (`x+ = (1 - g) x`) is stable for 0 < g < 2. With the true
//!   effectiveness up to `model_error` times the nominal, the rate loop and the
//!   gyro injection must keep `model_error * k * T <= MAX_STEP_GAIN` (1.5: the
//!   worst mode still halves every step).
//! - **Loop separation.** The rate loop must stay faster than the attitude loop
//!   by `RATE_OVER_ATTITUDE` (2) at the weakest authority the model error
//!   allows: `rate / model_error >= 2 attitude`.
//! - **Robust damping.** The per-axis closed loop (`AxisLoop`, discrete, with
//!   the output filter and the auxiliary states) keeps every mode decaying for
//!   any effectiveness within `[1 / model_error, model_error]` of the nominal,
//!   with the airframe's own damping and stiffness and without them.
//! - **No chatter from noise.** The applied command's per-step increment due to
//!   the stated sensor noise stays below `NOISE_SHARE` of the reversal threshold
//!   (0.1% of each surface's travel, `chatter.rs` of the simulator and the
//!   clients count reversals by it) at 100 Hz, and at other control rates
//!   below the share that passes the threshold as often per second
//!   (`noise_share.rs`).
//!
//! - **The same at any airspeed.** G falls with the dynamic pressure, as
//!   `s = (V / V_trim)^2`, and the same noise then reaches the surfaces `1 /
//!   s` times larger. Below the trim airspeed every loop of an axis is slowed
//!   by `s^k`, with `k` from the speeds the noise rule allows at
//!   `MIN_AIRSPEED_SCALE` (`tracking.airspeed_exponent`), where the slowed
//!   loop is checked robust again; above it the gains are those of trim.
//!
//! A configuration whose requested bandwidths break the first two rules is
//! rejected with the loop named (`bandwidths.rate.pitch: ...`); the limits of
//! the last two (and of the first, for the derived speed) are met by slowing
//! an axis down: every loop of that axis by the same factor, so the ratios the
//! preset chose are kept. Explicit gains override the derived ones and must
//! then meet the first two rules themselves.

mod axis_loop;
mod bandwidths;
mod composite;
mod estimators;
mod indi;
mod noise_share;

pub use axis_loop::AxisLoop;
pub(crate) use axis_loop::output_filter_step;
pub use bandwidths::{CompositeBandwidths, ObserverBandwidth};
pub(crate) use composite::check_composite;
pub use composite::derive_composite;
pub(crate) use indi::check_indi;
pub use indi::derive_indi;
pub use noise_share::{NOISE_SHARE_PERIOD, noise_share};

/// Largest per-step loop gain allowed at the largest G error.
pub const MAX_STEP_GAIN: f64 = 1.5;
/// The rate loop's bandwidth at the weakest authority over the attitude loop's.
pub const RATE_OVER_ATTITUDE: f64 = 2.0;
/// The noise-driven command step (one standard deviation) as a share of the
/// reversal threshold at 100 Hz (`noise_share` gives it at other rates).
/// Measured on the simulator (paper scenario, 8 seeds, worst surface): at
/// the nominal G 0.5 gave 2.5 reversals/s and 0.6 gave
/// 5.9 (the flag is at 5); but G_hat adapts, and a true authority a third
/// of the nominal triples the surfaces' share of the same noise once it is
/// learnt (0.45 then gave 8.7 on the heavy Aerosonde told the Aerosonde).
/// At 0.35 the worst case measured is 4.3 (the first-edition Aerosonde told
/// the second edition's G), the nominal case 0.7 (docs/controller.md).
pub const NOISE_SHARE: f64 = 0.35;
/// The lowest airspeed scale `(V / V_trim)^2` the loops are slowed for
/// (half the trim airspeed: below the stall of most airframes); slower
/// flight keeps its gains.
pub const MIN_AIRSPEED_SCALE: f64 = 0.25;
/// A reversal counts when a command turns back by more than this share of its travel.
pub const REVERSAL_THRESHOLD: f64 = 0.001;
/// The slowest mode of the per-axis loop must decay at least at this share of
/// its attitude bandwidth, and no mode may have less damping than `MIN_DAMPING`,
/// for any effectiveness within the model error.
pub const MIN_DECAY_SHARE: f64 = 0.01;
pub const MIN_DAMPING: f64 = 0.03;
