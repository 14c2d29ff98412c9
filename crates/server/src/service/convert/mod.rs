//! Conversions between the proto messages and the domain types.

mod airframe;
mod answer_size;
mod config;
mod session;
mod snapshot;
mod step;

pub use airframe::airframe_from_proto;
pub use answer_size::{batch_answer_bound, fit_batch_answer};
pub use config::{ToProto, kind_from_proto, kind_to_proto, overlay};
pub use session::session_info;
pub use snapshot::{snapshot_from_proto, snapshot_to_proto};
pub use step::{render_step, response_view, step_input, step_response};
