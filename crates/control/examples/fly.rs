//! The shortest useful program: a composite controller flying a toy
//! aircraft into a 20 degree bank, with no server in sight.
//!
//! The "aircraft" is a rigid body whose angular acceleration is the
//! Aerosonde's control effectiveness times the applied deflection, plus a
//! constant pitching moment the controller is not told about (the trim it
//! has to find). Run it with `cargo run --release -p skyhold-control --example fly`;
//! `cargo test` flies it too, and checks that the bank is held.

use nalgebra::Vector3;
use skyhold_control::{
    Controller, ControllerKind, StepInput, aerosonde_effectiveness, euler_kinematics, preset,
};

fn main() -> Result<(), skyhold_control::Error> {
    fly(|line| println!("{line}")).map(|_| ())
}

/// Flies 3 s, reporting every half second, and returns the final attitude.
fn fly(mut report: impl FnMut(String)) -> Result<Vector3<f64>, skyhold_control::Error> {
    let config = preset(ControllerKind::Composite, "default")?;
    let mut controller = Controller::new(&config)?;

    let g = aerosonde_effectiveness().matrix();
    let unknown_moment = Vector3::new(0.0, -4.0, 0.0); // rad/s^2
    let (mut attitude, mut rates) = (Vector3::zeros(), Vector3::<f64>::zeros());
    let reference = Vector3::new(20f64.to_radians(), 0.0, 0.0);
    let dt = 0.01;

    for step in 0..=300 {
        let output = controller.step(&StepInput {
            dt,
            attitude,
            gyro: Some(rates),
            airspeed: Some(25.0),
            reference,
            reference_rates: None,
        })?;
        if step % 50 == 0 {
            let deg = |v: Vector3<f64>| v.map(f64::to_degrees);
            report(format!(
                "t = {:4.2} s  attitude {:6.2?} deg  command {:6.2?} deg",
                step as f64 * dt,
                deg(attitude).as_slice(),
                deg(output.command).as_slice(),
            ));
        }
        // Explicit Euler is plenty for a toy plant at this step.
        let acceleration = g * output.command + unknown_moment;
        attitude += euler_kinematics(attitude.x, attitude.y) * rates * dt;
        rates += acceleration * dt;
    }
    Ok(attitude)
}

#[test]
fn the_toy_aircraft_holds_the_bank_against_the_unknown_moment() {
    let mut lines = Vec::new();
    let attitude = fly(|line| lines.push(line)).unwrap();
    let error = (attitude - Vector3::new(20f64.to_radians(), 0.0, 0.0)).map(f64::to_degrees);
    assert!(
        error.abs().max() < 1.0,
        "{error:?} deg off at the end:\n{}",
        lines.join("\n")
    );
    assert_eq!(lines.len(), 7, "one report every half second");
}
