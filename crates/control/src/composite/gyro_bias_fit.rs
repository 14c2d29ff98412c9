//! The gyro-bias fit of the first healthy period (`fault_observer.rs` runs
//! the period; this is its least-squares problem). A second attitude `a` is
//! propagated with the raw gyro, the kinematics taken at the measured
//! attitude `y - s_hat` (trapezoidal, both ends measured), and every
//! in-range sample gives one row per channel of
//!
//!     r(t) = y - s_hat - a = c - Phi(t) b - Psi(t) delta
//!     Phi  = int R dt,   Psi = int dR/d(phi, theta) w dt
//!
//! with `c` the reference's starting error and `b` the gyro's bias. `delta`
//! is an offset the sensor already carries when the period starts (a
//! mounting misalignment, a fault older than the session): it cannot be
//! told from the attitude, but it puts the kinematics at the wrong
//! attitude, and over a manoeuvre in the period that error grows with the
//! rotation as a bias would (3 deg of roll offset through a 20 deg bank and
//! a 10 deg heading change fitted as a bias of 0.2-0.3 deg/s, read from then
//! on as a drift growing without bound). So `delta`'s effect on roll and
//! pitch (the kinematics do not depend on yaw) is fitted beside `b`, with a
//! weak prior (`OFFSET_PRIOR`) that keeps it defined when nothing rotates;
//! it is used only to keep it out of `b`, and of the reference the fit
//! leaves.

use nalgebra::{Cholesky, Const, SMatrix, SVector, Vector3};

use super::fault_observer::{FIT_SIGMAS, FaultObserver, SensorNoise, outlier};
use crate::angles::{euler_kinematics, kinematics_slope, wrap_angle};
use crate::symmetric::Symmetric;

/// The prior standard deviation of the offset, rad: wide (11 deg), so the
/// data decide wherever a manoeuvre excites it.
const OFFSET_PRIOR: f64 = 0.2;

/// The least resolution of an offset component worth fitting: its standard
/// deviation at the stated noise, rad (1 deg).
const OFFSET_RESOLUTION: f64 = 0.0175;

/// The residuals must show this many times the stated attitude noise for
/// the significance tests to take theirs instead.
const RESIDUAL_EXCESS: f64 = 1.5;

/// An offset past this many of its standard deviations, though short of
/// `FIT_SIGMAS`, vetoes a bias that stands out only when fitted alone.
const SUGGESTIVE_SIGMAS: f64 = 3.0;

/// Unknowns: c (3), b (3), delta (roll, pitch).
type Row = SVector<f64, 8>;
type Normal = SMatrix<f64, 8, 8>;

impl FaultObserver {
    /// One step of the fit's own attitude `a` (raw gyro), `Phi` and `Psi`.
    pub(super) fn advance_fit(
        &mut self,
        y: &Vector3<f64>,
        w: &Vector3<f64>,
        in_range: &[bool; 3],
        dt: f64,
    ) {
        let at = self.measured(y, in_range);
        let last = self.last_attitude;
        let before = euler_kinematics(last[0], last[1]);
        let after = euler_kinematics(at[0], at[1]);
        self.fit_reference += (before * self.last_gyro + after * w) * (0.5 * dt);
        self.fit_reference[2] = wrap_angle(self.fit_reference[2]);
        self.integral += (before + after) * (0.5 * dt);
        self.offset_integral += (kinematics_slope(last[0], last[1], &self.last_gyro)
            + kinematics_slope(at[0], at[1], w))
            * (0.5 * dt);
        self.last_attitude = at;
    }

    /// Channel i's row of the fit and its residual: `r_i = h^T (c, b, delta)`.
    fn row(&self, y: &Vector3<f64>, i: usize) -> (Row, f64) {
        let r = wrap_angle(y[i] - self.estimate[i] - self.fit_reference[i]);
        let mut h = Row::zeros();
        h[i] = 1.0;
        for j in 0..3 {
            h[3 + j] = -self.integral[(i, j)];
        }
        for k in 0..2 {
            h[6 + k] = -self.offset_integral[(i, k)];
        }
        (h, r)
    }

    /// The normal equations in (c, b, delta), the offset's prior added for
    /// attitude noise `sigma_y`.
    fn equations(&self, sigma_y: f64) -> (Normal, Row) {
        let mut n = Normal::zeros();
        n.fixed_view_mut::<6, 6>(0, 0)
            .copy_from(&self.normal.matrix());
        n.fixed_view_mut::<6, 2>(0, 6).copy_from(&self.offset_cross);
        n.fixed_view_mut::<2, 6>(6, 0)
            .copy_from(&self.offset_cross.transpose());
        n.fixed_view_mut::<2, 2>(6, 6)
            .copy_from(&self.offset_normal.matrix());
        let prior = (sigma_y / OFFSET_PRIOR).powi(2).max(1e-12);
        n[(6, 6)] += prior;
        n[(7, 7)] += prior;
        let mut m = Row::zeros();
        m.fixed_rows_mut::<6>(0).copy_from(&self.moment);
        m.fixed_rows_mut::<2>(6).copy_from(&self.offset_moment);
        (n, m)
    }

    /// One row per usable channel, added channel by channel (the order
    /// of the sums is that of the fit without the offset, bit for bit).
    pub(super) fn accumulate(&mut self, y: &Vector3<f64>, usable: &[bool; 3]) {
        let mut normal = self.normal.matrix();
        let mut offset = self.offset_normal.matrix();
        for i in (0..3).filter(|&i| usable[i]) {
            let (h, r) = self.row(y, i);
            let (hb, hd) = (h.fixed_rows::<6>(0), h.fixed_rows::<2>(6));
            normal += hb * hb.transpose();
            self.moment += hb * r;
            self.offset_cross += hb * hd.transpose();
            offset += hd * hd.transpose();
            self.offset_moment += hd * r;
            self.residual_sum += r * r;
        }
        self.normal = Symmetric::from_matrix(&normal);
        self.offset_normal = Symmetric::from_matrix(&offset);
    }

    /// The attitude noise the fit's own residuals show at its solution
    /// `x` of moment `m` in `P` unknowns, `sqrt(RSS / (rows - P))` (0 with
    /// too few rows); `judged_noise` takes it where it clearly exceeds the
    /// stated noise, so a sensor noisier than stated neither trips the
    /// change check nor makes a bias of its noise.
    fn residual_sigma<const P: usize>(&self, x: &SVector<f64, P>, m: &SVector<f64, P>) -> f64 {
        let rows = self.normal.matrix().fixed_view::<3, 3>(0, 0).trace();
        let spare = rows - P as f64;
        if spare < 1.0 {
            return 0.0;
        }
        ((self.residual_sum - x.dot(m)).max(0.0) / spare).sqrt()
    }

    /// The attitude noise the significance tests judge by: the stated one
    /// (`SensorNoise::judged`), unless the residuals show clearly more
    /// (`RESIDUAL_EXCESS` times it: their own spread over a period's
    /// hundreds of rows is a few percent, and the gyro's walk in them is
    /// counted apart).
    fn judged_noise<const P: usize>(
        &self,
        stated: f64,
        x: &SVector<f64, P>,
        m: &SVector<f64, P>,
    ) -> f64 {
        let shown = self.residual_sigma(x, m);
        if shown > RESIDUAL_EXCESS * stated {
            shown
        } else {
            stated
        }
    }

    /// While fitting: which channels of this sample lie past
    /// `OUTLIER_SIGMAS` from the fit so far, `h^T x` with variance
    /// `sigma_y^2 (1 + h^T N^-1 h) + walk`, the row taken at this step's
    /// `Phi` and `Psi` (as `accumulate` will take it). A channel without
    /// rows yet has nothing to predict with.
    pub(super) fn fit_outliers(
        &self,
        y: &Vector3<f64>,
        w: &Vector3<f64>,
        in_range: &[bool; 3],
        noise: &SensorNoise,
        walk: f64,
        dt: f64,
    ) -> Option<[bool; 3]> {
        let rows = self.normal.matrix();
        let with_rows: [bool; 3] = std::array::from_fn(|i| rows[(i, i)] > 0.0);
        let (n, m) = self.equations(noise.attitude);
        let (cholesky, x) = pinned(n, m, &with_rows)?;
        let mut ahead = *self;
        ahead.advance_fit(y, w, in_range, dt);
        let var_y = self.judged_noise(noise.attitude, &x, &m).powi(2);
        Some(std::array::from_fn(|i| {
            if !in_range[i] || !with_rows[i] {
                return false;
            }
            let (h, r) = ahead.row(y, i);
            let spread = h.dot(&cholesky.solve(&h));
            outlier(wrap_angle(r - h.dot(&x)), var_y * (1.0 + spread) + walk)
        }))
    }

    /// Solves the fit at the end of a period of `window` s at control
    /// period `dt`. A channel in range for less than half the period fits no
    /// bias (too few rows to tell it from the starting point). An estimate
    /// is used only if it stands out of the noise (module docs of
    /// `fault_observer.rs`); its standard deviation per component is the
    /// attitude noise's through the normal equations plus the gyro noise's,
    /// integrated over the period (the slope fitted to a random walk:
    /// `sigma_w^2 1.2 dt / window`). The offset is fitted with the bias and
    /// kept when it stands out; otherwise the bias is fitted alone, since an
    /// offset that is not there only blurs it (with the paper scenario's
    /// sensors its correlation with the bias through the manoeuvre would
    /// quadruple the bias's error).
    pub(super) fn fit(&mut self, window: f64, noise: &SensorNoise, dt: f64) {
        self.bias_fitted = true;
        let rows = self.normal.matrix();
        let fitted: [bool; 3] = std::array::from_fn(|i| rows[(i, i)] >= 0.5 * self.window_samples);
        let walk = noise.gyro.powi(2) * 1.2 * dt / window;
        let (n, m) = self.equations(noise.attitude);
        // With the offset: kept when it stands out. Its bias also judges
        // the bias fitted alone, which an offset's kinematics can make
        // stand out where there is none.
        let mut bias_with_offset = [true; 3];
        if let Some((x, inverse, resolved)) = self.offset_fit(n, m, &fitted, noise) {
            let var_y = self.judged_noise(noise.attitude, &x, &m).powi(2);
            let past =
                |k: usize, sigmas: f64| x[k].abs() > sigmas * deviation(&inverse, var_y, walk, k);
            let with_offset: [bool; 3] =
                std::array::from_fn(|i| fitted[i] && past(3 + i, FIT_SIGMAS));
            let offsets = (0..2).filter(|&j| resolved[j]).map(|j| 6 + j);
            if offsets.clone().any(|k| past(k, FIT_SIGMAS)) {
                self.conclude(&x, &fitted, with_offset.contains(&true), &resolved);
                return;
            }
            // An offset short of standing out but past `SUGGESTIVE_SIGMAS`
            // may be what made a bias fitted alone stand out: only a bias
            // that also stands out beside it is believed then.
            if offsets.clone().any(|k| past(k, SUGGESTIVE_SIGMAS)) {
                bias_with_offset = with_offset;
            }
        }
        let (n, m) = (
            n.fixed_view::<6, 6>(0, 0).into_owned(),
            m.fixed_rows::<6>(0).into_owned(),
        );
        let Some((cholesky, x)) = pinned(n, m, &fitted) else {
            return;
        };
        let var_y = self.judged_noise(noise.attitude, &x, &m).powi(2);
        let inverse = cholesky.inverse();
        let stands_out = (0..3).any(|i| {
            let sigma = deviation(&inverse, var_y, walk, 3 + i);
            fitted[i] && bias_with_offset[i] && x[3 + i].abs() > FIT_SIGMAS * sigma
        });
        if !stands_out || !x.iter().all(|v| v.is_finite()) {
            return;
        }
        let mut with_offset = Row::zeros();
        with_offset.fixed_rows_mut::<6>(0).copy_from(&x);
        self.conclude(&with_offset, &fitted, true, &[false; 2]);
    }

    /// The fit with the offset, when the period shows one: the solution,
    /// the inverse normal matrix, and which offset components it resolves
    /// (their standard deviation at the judged noise within
    /// `OFFSET_RESOLUTION`). Only those are judged and used: one the period
    /// hardly excites stays in the fit, so the bias is not left to explain
    /// it, but its estimate is whatever model error its weak regressor meets
    /// (a plant integrated by explicit Euler, fitted with the trapezoid, read
    /// 23 deg of pitch offset from a roll manoeuvre). A resolved offset past
    /// `OFFSET_PRIOR` is not an offset, and the fit is not used.
    fn offset_fit(
        &self,
        n: Normal,
        m: Row,
        fitted: &[bool; 3],
        noise: &SensorNoise,
    ) -> Option<(Row, Normal, [bool; 2])> {
        if !(fitted[0] && fitted[1]) {
            return None;
        }
        let (cholesky, x) = pinned(n, m, fitted)?;
        let inverse = cholesky.inverse();
        let resolved: [bool; 2] = std::array::from_fn(|j| {
            noise.attitude * inverse[(6 + j, 6 + j)].sqrt() <= OFFSET_RESOLUTION
        });
        let plausible = (0..2).all(|j| !resolved[j] || x[6 + j].abs() <= OFFSET_PRIOR);
        (resolved.contains(&true) && plausible && x.iter().all(|v| v.is_finite()))
            .then_some((x, inverse, resolved))
    }

    /// Leaves the period at its fit `x` in (c, b, delta): the reference
    /// where the fit says the sensor reads now, `a + c - Phi b - Psi delta`,
    /// less the offset components in `apply` (which start the fault
    /// estimate); `b` comes off every later gyro sample when `use_bias`.
    fn conclude(&mut self, x: &Row, fitted: &[bool; 3], use_bias: bool, apply: &[bool; 2]) {
        let bias = Vector3::new(x[3], x[4], x[5]);
        let applied = |j: usize| if apply[j] { x[6 + j] } else { 0.0 };
        let offset = Vector3::new(applied(0), applied(1), 0.0);
        let read = self.fit_reference + x.fixed_rows::<3>(0)
            - self.integral * bias
            - self.offset_integral * x.fixed_rows::<2>(6);
        // A channel without enough rows keeps the averaged reference
        // (propagated with the raw gyro, so the bias is taken off it too).
        let averaged = self.reference - self.integral * bias;
        let start = Vector3::from_fn(|i, _| if fitted[i] { read[i] } else { averaged[i] });
        self.estimate += offset;
        self.reference = start - offset;
        self.reference[2] = wrap_angle(self.reference[2]);
        if use_bias {
            self.gyro_bias = bias;
        }
    }
}

/// The standard deviation of unknown `k` of a fit with inverse normal
/// matrix `inverse` at attitude noise variance `var_y`; the gyro's random
/// walk, `walk`, is a slope's error, so only the bias's (k in 3..6) carry it.
fn deviation<const P: usize>(inverse: &SMatrix<f64, P, P>, var_y: f64, walk: f64, k: usize) -> f64 {
    let slope = if (3..6).contains(&k) { walk } else { 0.0 };
    (var_y * inverse[(k, k)] + slope).sqrt()
}

/// Solves normal equations `n x = m` in `P` unknowns (c, b and perhaps
/// delta) with the (c, b) unknowns of every channel not in `fitted` pinned
/// to zero; the factor is kept for the variances.
fn pinned<const P: usize>(
    mut n: SMatrix<f64, P, P>,
    mut m: SVector<f64, P>,
    fitted: &[bool; 3],
) -> Option<(Cholesky<f64, Const<P>>, SVector<f64, P>)> {
    for k in (0..3).filter(|&i| !fitted[i]).flat_map(|i| [i, 3 + i]) {
        n.row_mut(k).fill(0.0);
        n.column_mut(k).fill(0.0);
        n[(k, k)] = 1.0;
        m[k] = 0.0;
    }
    let cholesky = n.cholesky()?;
    let x = cholesky.solve(&m);
    Some((cholesky, x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::composite::fault_observer::tests::{DT, Gauss, NOISE, fly, truth};

    #[test]
    fn the_kinematics_slope_is_the_derivative_of_the_kinematics() {
        let w = Vector3::new(0.3, -0.2, 0.4);
        for (phi, theta) in [(0.0, 0.0), (0.35, 0.1), (-0.6, -0.3)] {
            let slope = kinematics_slope(phi, theta, &w);
            let h = 1e-6;
            let d_phi = (euler_kinematics(phi + h, theta) - euler_kinematics(phi - h, theta)) * w
                / (2.0 * h);
            let d_theta = (euler_kinematics(phi, theta + h) - euler_kinematics(phi, theta - h)) * w
                / (2.0 * h);
            assert!(
                (slope.column(0) - d_phi).amax() < 1e-8,
                "{slope} vs {d_phi}"
            );
            assert!(
                (slope.column(1) - d_theta).amax() < 1e-8,
                "{slope} vs {d_theta}"
            );
        }
    }

    #[test]
    fn a_gyro_bias_is_fitted_through_a_manoeuvre_and_reads_as_no_drift() {
        let bias = Vector3::new(0.02, -0.01, 0.005);
        let f = fly(true, bias, 20.0);
        assert!(f.bias_fitted);
        assert!(
            (f.gyro_bias - bias).amax() < 1e-5,
            "fitted {:?}, true {bias:?}",
            f.gyro_bias
        );
        // 18 s after the fit the healthy sensor still reads as healthy.
        assert!(f.estimate.amax() < 1e-4, "fault estimate {:?}", f.estimate);
    }

    #[test]
    fn a_gyro_without_a_bias_leaves_everything_as_without_the_fit() {
        let (with, without) = (
            fly(true, Vector3::zeros(), 20.0),
            fly(false, Vector3::zeros(), 20.0),
        );
        assert!(with.bias_fitted);
        assert_eq!(with.gyro_bias, Vector3::zeros());
        assert_eq!(with.reference, without.reference);
        assert_eq!(with.estimate, without.estimate);
    }

    #[test]
    fn without_the_fit_a_gyro_bias_reads_as_a_growing_drift() {
        let bias = Vector3::new(0.02, -0.01, 0.005);
        let early = fly(false, bias, 5.0).estimate;
        let late = fly(false, bias, 20.0).estimate;
        assert!(late.amax() > 0.2, "fault estimate {late:?}");
        assert!(late.amax() > 3.0 * early.amax(), "{early:?} -> {late:?}");
    }

    #[test]
    fn the_fit_is_made_once_and_kept_through_a_gyro_outage() {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = true;
        let bias = Vector3::new(0.01, 0.0, -0.01);
        let mut f = FaultObserver::default();
        let (x, _) = truth(0.0);
        for _ in 0..300 {
            f.update(&cfg, &x, Some(&bias), &[true; 3], &NOISE, DT);
        }
        let fitted = f.gyro_bias;
        assert!((fitted - bias).amax() < 1e-6);
        assert!(!f.update(&cfg, &x, None, &[true; 3], &NOISE, DT));
        // Back with a gyro: a new healthy period averages the starting point
        // again, but a drift now could pass for a bias, so the fit stays.
        let drift = Vector3::new(0.001, 0.0, 0.0);
        for k in 0..300 {
            let y = x + drift * (k as f64 * DT);
            f.update(&cfg, &y, Some(&bias), &[true; 3], &NOISE, DT);
        }
        assert_eq!(f.gyro_bias, fitted);
    }

    #[test]
    fn a_channel_clipped_through_the_period_fits_the_others_alone() {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = true;
        let mut f = FaultObserver::default();
        let y = Vector3::new(0.0, 0.05, 0.3);
        let bias = Vector3::new(0.01, -0.02, 0.01);
        for _ in 0..300 {
            f.update(&cfg, &y, Some(&bias), &[false, true, true], &NOISE, DT);
        }
        assert!(f.bias_fitted);
        assert_eq!(f.gyro_bias[0], 0.0, "roll had no rows: {:?}", f.gyro_bias);
        assert!((f.gyro_bias.remove_row(0) - bias.remove_row(0)).amax() < 1e-6);
        assert!(f.reference.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn sensors_noisier_than_stated_do_not_make_a_bias_of_their_noise() {
        // Three times the stated noise on both sensors: a period ended on
        // the few samples before a false change fitted 6 deg/s here.
        let cfg = crate::presets::composite_default().fault;
        for seed in 1..=16u64 {
            let mut noise = Gauss(0x9e37_79b9_7f4a_7c15 ^ seed);
            let mut f = FaultObserver::default();
            for k in 0..=2000 {
                let (x, w) = truth(k as f64 * DT);
                let y = x + noise.vector(3.0 * NOISE.attitude);
                let g = w + noise.vector(3.0 * NOISE.gyro);
                f.update(&cfg, &y, Some(&g), &[true; 3], &NOISE, DT);
            }
            assert!(f.bias_fitted, "seed {seed}");
            assert!(
                f.gyro_bias.amax() < 0.002,
                "seed {seed}: bias {:?}",
                f.gyro_bias
            );
            assert!(
                f.estimate.amax() < 0.01,
                "seed {seed}: estimate {:?}",
                f.estimate
            );
        }
    }

    #[test]
    fn an_offset_from_the_start_is_not_fitted_as_a_bias_and_shows_where_it_stands_out() {
        // A sensor askew in roll from the first sample, through the
        // manoeuvre: fitted without the offset term it read as a bias.
        let cfg = crate::presets::composite_default().fault;
        let fly_offset = |offset: Vector3<f64>| {
            let mut f = FaultObserver::default();
            // To the end of the healthy period: the estimate is the fit's.
            let mut k = 0;
            while !f.bias_fitted {
                let (x, w) = truth(k as f64 * DT);
                f.update(&cfg, &(x + offset), Some(&w), &[true; 3], &NOISE, DT);
                k += 1;
            }
            assert_eq!(f.gyro_bias, Vector3::zeros(), "no bias for {offset:?}");
            assert_eq!(f.estimate[2], 0.0, "a yaw offset cannot show");
            f.estimate
        };
        // 3 deg: seen at 3.7 of its standard deviations here, short of 4,
        // so taken as the sensor's state.
        let small = fly_offset(Vector3::new(0.05, 0.0, 0.07));
        assert_eq!(small, Vector3::zeros());
        // 6 deg stands out and starts the estimate.
        let large = fly_offset(Vector3::new(0.1, 0.0, 0.07));
        assert!((large[0] - 0.1).abs() < 0.01, "{large:?}");
    }
}
