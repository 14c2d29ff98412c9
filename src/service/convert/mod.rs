//! Conversions between the proto messages and the domain types.

mod config;
mod session;
mod step;

pub use config::{effective_config, kind_from_proto, kind_name, kind_to_proto, prefix_fields};
pub use session::session_info;
pub use step::step_response;
pub use step::{render_step, response_view};
