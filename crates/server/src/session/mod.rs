//! Controller sessions and every rule about them: ids, presets, sequence
//! numbers, batches and limits. Nothing here knows gRPC; the service only
//! converts its requests into these calls.

mod batch;
mod caller;
pub mod checkpoint;
mod configure;
mod controller_session;
pub mod durability;
mod fault_injection;
mod formation;
mod id;
mod observer;
mod page_token;
mod state;
pub mod step_log;
mod store;

pub use batch::{AnswerSize, BATCH_THREAD, BatchStep, MAX_BATCH_STEPS, MIN_STEPS_PER_THREAD};
pub use caller::{Access, Caller};
pub use controller_session::{Session, SessionSnapshot, SessionSummary, StepRecord};
pub use fault_injection::{
    FAULT_INJECTION_PANIC, FAULT_INJECTION_SEQUENCE, enable_fault_injection,
};
pub use formation::{Formation, FormationRow};
pub use id::{MAX_ID_LEN, generate_id, id_violation, require_id};
pub use observer::{Removal, StoreObserver, Unobserved};
pub use state::SessionState;
pub use store::{DEFAULT_PAGE_SIZE, MAX_PAGE_SIZE, NewSession, Page, SessionStore, StoreConfig};
