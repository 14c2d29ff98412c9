//! Step requests and responses between proto and domain.
//!
//! Values are checked by the controller (`Controller::validate_input`); here
//! only the presence of required messages is checked. Nothing in this file
//! allocates except the error path.
//!
//! A response is rendered from the session's `StepRecord` in the view the
//! request asks for, so a retried step can be answered in another view than
//! the first time without stepping again.

use nalgebra::{Matrix3, Vector3};

use skyhold_control::{StepInput, StepOutput};
use skyhold_proto as proto;

use crate::error::{Error, FieldViolation};
use crate::session::StepRecord;

fn attitude(a: &proto::Attitude) -> Vector3<f64> {
    Vector3::new(a.roll, a.pitch, a.yaw)
}

fn body_rates(r: &proto::BodyRates) -> Vector3<f64> {
    Vector3::new(r.p, r.q, r.r)
}

fn to_attitude(v: &Vector3<f64>) -> Option<proto::Attitude> {
    Some(proto::Attitude {
        roll: v.x,
        pitch: v.y,
        yaw: v.z,
    })
}

fn to_body_rates(v: &Vector3<f64>) -> Option<proto::BodyRates> {
    Some(proto::BodyRates {
        p: v.x,
        q: v.y,
        r: v.z,
    })
}

fn to_surfaces(v: &Vector3<f64>) -> Option<proto::Surfaces> {
    Some(proto::Surfaces {
        aileron: v.x,
        elevator: v.y,
        rudder: v.z,
    })
}

fn to_effectiveness(m: &Matrix3<f64>) -> Option<proto::EffectivenessMatrix> {
    let row = |i: usize| {
        Some(proto::SurfaceRow {
            aileron: Some(m[(i, 0)]),
            elevator: Some(m[(i, 1)]),
            rudder: Some(m[(i, 2)]),
        })
    };
    Some(proto::EffectivenessMatrix {
        p: row(0),
        q: row(1),
        r: row(2),
    })
}

/// The domain input of a step request; the session id and sequence are the
/// session layer's to check.
pub fn step_input(req: &proto::StepRequest) -> Result<StepInput, Error> {
    match (&req.attitude, &req.reference) {
        (Some(measured), Some(reference)) => Ok(StepInput {
            dt: req.dt,
            attitude: attitude(measured),
            gyro: req.gyro.as_ref().map(body_rates),
            airspeed: req.airspeed,
            reference: attitude(reference),
            reference_rates: req.reference_rates.as_ref().map(attitude),
        }),
        _ => {
            let mut violations = Vec::new();
            if req.attitude.is_none() {
                violations.push(FieldViolation::new("attitude", "required"));
            }
            if req.reference.is_none() {
                violations.push(FieldViolation::new("reference", "required"));
            }
            // The time step's rule too, as far as it holds whatever the
            // session (its upper bound is the session's, not known here).
            violations.extend(skyhold_control::dt_violation(req.dt, None));
            Err(Error::InvalidArgument(violations))
        }
    }
}

/// The view a batch asks for; unspecified means full. An unknown value is an
/// INVALID_ARGUMENT on `view`, so that a client built against a newer
/// contract is told rather than silently answered in another view.
pub fn response_view(value: i32) -> Result<proto::ResponseView, FieldViolation> {
    match proto::ResponseView::try_from(value) {
        Ok(proto::ResponseView::Unspecified) => Ok(proto::ResponseView::Full),
        Ok(view) => Ok(view),
        Err(_) => Err(FieldViolation::new(
            "view",
            format!(
                "unknown value {value} (expected RESPONSE_VIEW_FULL or RESPONSE_VIEW_COMMANDS)"
            ),
        )),
    }
}

/// The response to one step in `view`; `session_id` is moved in from the request.
pub fn render_step(
    session_id: String,
    record: &StepRecord,
    view: proto::ResponseView,
) -> proto::StepResponse {
    match view {
        proto::ResponseView::Commands => commands_response(session_id, record),
        proto::ResponseView::Full | proto::ResponseView::Unspecified => {
            step_response(session_id, record)
        }
    }
}

/// `RESPONSE_VIEW_COMMANDS`: the fields a vehicle flies with, about a fifth
/// of the full response's bytes.
fn commands_response(session_id: String, record: &StepRecord) -> proto::StepResponse {
    let out: &StepOutput = &record.output;
    proto::StepResponse {
        session_id,
        sequence: record.sequence,
        step_index: record.step_index,
        command: to_surfaces(&out.command),
        unsaturated_command: None,
        saturated: Some(surface_flags(&out.saturated)),
        estimates: None,
        fault_observable: out.fault_observable,
        tracking_error: None,
        compute_time_ns: record.compute_time_ns,
        reference: None,
        durable_sequence: record.durable_sequence,
    }
}

fn surface_flags(saturated: &[bool; 3]) -> proto::SurfaceFlags {
    proto::SurfaceFlags {
        aileron: saturated[0],
        elevator: saturated[1],
        rudder: saturated[2],
    }
}

/// The full response to one step; `session_id` is moved in from the request.
pub fn step_response(session_id: String, record: &StepRecord) -> proto::StepResponse {
    let out: &StepOutput = &record.output;
    let est = &out.estimates;
    proto::StepResponse {
        session_id,
        sequence: record.sequence,
        step_index: record.step_index,
        command: to_surfaces(&out.command),
        unsaturated_command: to_surfaces(&out.unsaturated),
        saturated: Some(surface_flags(&out.saturated)),
        estimates: Some(proto::Estimates {
            attitude: to_attitude(&est.attitude),
            rates: to_body_rates(&est.rates),
            sensor_fault: to_attitude(&est.sensor_fault),
            kinematic_disturbance: to_attitude(&est.kinematic_disturbance),
            dynamic_disturbance: to_body_rates(&est.dynamic_disturbance),
            auxiliary: Some(proto::Auxiliary {
                zeta1: to_attitude(&est.zeta1),
                zeta2: to_body_rates(&est.zeta2),
            }),
            effectiveness: to_effectiveness(&est.effectiveness),
        }),
        fault_observable: out.fault_observable,
        tracking_error: to_attitude(&out.tracking_error),
        compute_time_ns: record.compute_time_ns,
        reference: to_attitude(&out.reference),
        durable_sequence: record.durable_sequence,
    }
}
