//! The estimators' own speed where the control period holds an axis's rate
//! loop back (docs/controller.md, "Gains from bandwidths").

use nalgebra::{Matrix3, Vector3};

use super::composite::surface_noise;

/// How much faster than the rest of its axis each axis's gyro-rate
/// estimators may run. When the control period, not the noise, holds the
/// rate loop back (rule 1 on `Ke2`), slowing the estimators with it lets
/// the rate estimate lag the gyro in a manoeuvre: at 50 Hz the observer's
/// attitude fell 2.3 deg behind a perfect sensor in the paper's bank step
/// and the bank overshot by 20%. The estimators have per-step limits of
/// their own (rule 1 on `L`; the disturbance observer and the attitude
/// injection go with `L`), so they keep the speed those allow, if the axis
/// then still meets rule 3 and the surfaces rule 4; else they stay with the
/// axis (boost 1). `limits(i, blend)` are the speeds rule 1 allows the rate
/// loop and the gyro injection; `check(i, speed, blend, boost)` the axis's
/// noise spread if it is robust. A period that does not hold the rate loop
/// back (100 Hz and faster for the presets) boosts nothing.
pub(super) fn estimator_boost(
    with: &[(f64, f64); 3],
    g_inv: &Matrix3<f64>,
    budget: &Vector3<f64>,
    limits: impl Fn(usize, f64) -> (f64, f64),
    check: impl Fn(usize, f64, f64, f64) -> Option<f64>,
) -> [f64; 3] {
    let top: [f64; 3] = std::array::from_fn(|i| {
        let (speed, blend) = with[i];
        let (control, injection) = limits(i, blend);
        if control >= 1.0 {
            1.0
        } else {
            (injection.min(1.0) / speed).max(1.0)
        }
    });
    if top == [1.0; 3] {
        return top;
    }
    // Each axis's robust boosts with their noise spread, fastest first, down
    // to none, in `BOOST_RUNGS` steps of equal ratio.
    let ladders: [Vec<(f64, f64)>; 3] = std::array::from_fn(|i| {
        let (speed, blend) = with[i];
        let rungs = if top[i] > 1.0 { BOOST_RUNGS } else { 0 };
        (0..=rungs)
            .map(|n| top[i].powf(1.0 - n as f64 / BOOST_RUNGS as f64))
            .filter_map(|k| {
                let sigma = check(i, speed, blend, k);
                // Unboosted, the axis is as the derivation found it.
                if k == 1.0 {
                    Some((k, sigma.unwrap_or(f64::INFINITY)))
                } else {
                    sigma.map(|s| (k, s))
                }
            })
            .collect()
    });
    let mut rung = [0usize; 3];
    // The surfaces' noise with every boost; the largest boosted share of a
    // surface over its budget steps down a rung until every one fits.
    loop {
        let sigma = Vector3::from_fn(|i, _| ladders[i][rung[i]].1);
        let contribution = surface_noise(g_inv, &sigma);
        let over = (0..3).find(|&j| contribution.row(j).sum().sqrt() > budget[j]);
        let lowerable = (0..3).filter(|&i| rung[i] + 1 < ladders[i].len());
        let lower = over.and_then(|j| {
            lowerable.max_by(|&a, &b| contribution[(j, a)].total_cmp(&contribution[(j, b)]))
        });
        match lower {
            Some(i) => rung[i] += 1,
            None => return std::array::from_fn(|i| ladders[i][rung[i]].0),
        }
    }
}

/// Steps from the fastest estimators an axis allows down to none.
const BOOST_RUNGS: usize = 8;
