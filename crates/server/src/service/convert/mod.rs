//! Conversions between the proto messages and the domain types.

mod airframe;
mod answer_size;
mod config;
mod formation;
mod session;
mod snapshot;
mod step;

pub use airframe::airframe_from_proto;
pub use answer_size::{
    batch_answer_bound, fit_batch_answer, fit_formation_answer, formation_answer_bound,
};
pub use config::{ToProto, kind_from_proto, kind_to_proto, overlay};
pub use formation::{formation_answer, formation_committed, formation_opened, formation_rows};
pub use session::session_info;
pub use snapshot::{snapshot_from_proto, snapshot_to_proto};
pub use step::{render_step, response_view, step_input, step_response};
