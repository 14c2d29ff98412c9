// Temporary tuning harness (deleted before hand-off).
use skyhold::control::*;
use skyhold::sim::{self, Airframe, Scenario, AttitudeController};

struct C(Controller);
impl AttitudeController for C {
    fn step(&mut self, i: &StepInput) -> skyhold::Result<StepOutput> { self.0.step(i) }
}

fn env_f(name: &str) -> Option<f64> { std::env::var(name).ok().and_then(|v| v.parse().ok()) }

fn tweak(cfg: &mut ControllerConfig) {
    if let ControllerConfig::Composite(c) = cfg {
        let s = |v: f64| Axes { roll: v, pitch: v, yaw: v };
        if let Some(v) = env_f("KE1") { c.tracking.ke1 = s(v); }
        if let Some(v) = env_f("KE2") { c.tracking.ke2 = s(v); }
        if let Some(v) = env_f("K2") { c.disturbance.k2 = s(v); }
        if let Some(v) = env_f("K2Y") { c.disturbance.k2.yaw = v; }
        if let Some(v) = env_f("G2") { c.rbf.gamma2 = v; }
        if let Some(v) = env_f("C1") { c.observer.c1 = s(v); }
        if let Some(v) = env_f("C2") { c.observer.c2 = s(v); }
        if let Some(v) = env_f("L") { c.observer.gyro_gain = s(v); }
        if let Some(v) = env_f("A2") { c.observer.a2 = s(v); }
        if let Some(v) = env_f("A1") { c.observer.a1 = s(v); }
        if let Some(v) = env_f("FR") { c.fault.rate = s(v); }
        if let Some(v) = env_f("TA") { c.tracking.filter_time_constant = v; }
        if let Some(v) = env_f("GG") { c.effectiveness.gamma = v; }
        if let Some(v) = env_f("TAU1") { c.auxiliary.tau1 = s(v); }
        if let Some(v) = env_f("TAU2") { c.auxiliary.tau2 = s(v); }
    }
}

#[test]
fn tune() {
    let kinds = std::env::var("KINDS").unwrap_or("composite".into());
    let seeds: u64 = env_f("SEEDS").unwrap_or(1.0) as u64;
    let preset_name = std::env::var("PRESET").unwrap_or("default".into());
    let mut scenario = Scenario::paper();
    if std::env::var("NOGYRO").is_ok() { scenario.gyro = false; }
    let airframe = Airframe::aerosonde();
    for kind in kinds.split(',') {
        let k = match kind { "composite" => ControllerKind::Composite, "backstepping" => ControllerKind::Backstepping, _ => ControllerKind::Cascade };
        let mut cfg = preset(k, if k == ControllerKind::Composite { &preset_name } else { "default" }).unwrap();
        sim::configure_for(&scenario, &mut cfg);
        tweak(&mut cfg);
        let (mut worst, mut settle, mut obs, mut fe) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for seed in 1..=seeds {
            let mut c = C(Controller::new(&cfg).unwrap());
            let r = sim::run_with(&scenario, &airframe, seed, &mut c, kind).unwrap();
            let s = &r.summary;
            let a = |x: &Axes| format!("{:.3}/{:.3}/{:.3}", x.roll, x.pitch, x.yaw);
            if std::env::var("BRIEF").is_err() { println!("{kind} seed {seed}: lost {} {:?} t={:.2} maxerr {} obs2 {} fault10 {} sat {:.3} settle {:?} drift- {}",
                s.lost_control, s.lost_control_reason, s.completed_s, a(&s.max_abs_tracking_error_deg_after_5s), a(&s.observer_error_deg_at_2s),
                a(&s.fault_estimate_error_deg_max_after_10s), s.saturated_fraction,
                s.disturbance_settle_s.iter().map(|e| (e.roll, e.pitch, e.yaw)).collect::<Vec<_>>(), a(&s.max_tracking_error_minus_drift_deg_after_5s)); }
            worst = worst.max(s.max_abs_tracking_error_deg_after_5s.roll).max(s.max_abs_tracking_error_deg_after_5s.pitch).max(s.max_abs_tracking_error_deg_after_5s.yaw);
            for e in &s.disturbance_settle_s { settle = settle.max(e.worst().unwrap_or(99.0)); }
            obs = obs.max(s.observer_error_deg_at_2s.roll).max(s.observer_error_deg_at_2s.pitch).max(s.observer_error_deg_at_2s.yaw);
            fe = fe.max(s.fault_estimate_error_deg_max_after_10s.pitch).max(s.fault_estimate_error_deg_max_after_10s.yaw);
            if std::env::var("DUMP").is_ok() {
                for smp in r.trace.samples.iter().step_by(env_f("EVERY").unwrap_or(20.0) as usize) {
                    let e = &smp.output.estimates;
                    println!("x1hat {:.3} {:.3} {:.3} x2hat {:.3} {:.3} {:.3} y {:.3} {:.3} {:.3} true {:.3} {:.3} {:.3}", e.attitude[0].to_degrees(), e.attitude[1].to_degrees(), e.attitude[2].to_degrees(), e.rates[0], e.rates[1], e.rates[2], smp.measurement[0].to_degrees(), smp.measurement[1].to_degrees(), smp.measurement[2].to_degrees(), smp.attitude[0].to_degrees(), smp.attitude[1].to_degrees(), smp.attitude[2].to_degrees());
                    println!("t {:.2} err {:.3} {:.3} {:.3} u {:.3} {:.3} {:.3} d2 {:.2} {:.2} {:.2} true {:.2} {:.2} {:.2} s {:.2} {:.2} {:.2} fault {:.2} {:.2} {:.2}", smp.t,
                        smp.tracking_error[0].to_degrees(), smp.tracking_error[1].to_degrees(), smp.tracking_error[2].to_degrees(),
                        smp.output.command[0].to_degrees(), smp.output.command[1].to_degrees(), smp.output.command[2].to_degrees(),
                        e.dynamic_disturbance[0], e.dynamic_disturbance[1], e.dynamic_disturbance[2],
                        smp.lumped_disturbance[0], smp.lumped_disturbance[1], smp.lumped_disturbance[2],
                        e.sensor_fault[0].to_degrees(), e.sensor_fault[1].to_degrees(), e.sensor_fault[2].to_degrees(),
                        smp.fault[0].to_degrees(), smp.fault[1].to_degrees(), smp.fault[2].to_degrees());
                }
            }
        }
        println!("SUMMARY {kind}: worst maxerr {worst:.3} settle {settle:.2} obs2 {obs:.3} fault(p,y) {fe:.3}");
    }
}
