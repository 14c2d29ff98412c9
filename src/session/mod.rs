//! Controller sessions and the one type that stores them.

mod controller_session;
mod id;
mod store;

pub use controller_session::{Session, SessionSnapshot, SessionSummary, StepRecord};
pub use id::{MAX_ID_LEN, generate_id, id_violation};
pub use store::{DEFAULT_PAGE_SIZE, MAX_PAGE_SIZE, Page, SessionStore, StoreConfig};
