//! The kiosk daemon: the pipeline, the frame loop and its states, and the
//! operations side (systemd notification, signals, logs, status). The
//! selector inputs, their gestures and their queue are in
//! [`crate::hw::selector`]; nothing here renders synthetic material (the
//! demo's is built by the evaluation layer above).

pub mod daemon;
pub mod delay;
pub mod engagement;
pub mod garment_set;
pub mod logging;
pub mod mailbox;
pub mod metrics;
pub mod notify;
pub mod offline;
pub mod output;
pub mod pipeline;
pub mod recent;
pub mod session;
pub mod signals;
pub mod state;
mod state_text;
pub mod stats;
pub mod status;
mod sys;
pub mod telemetry;
pub mod watch;
