//! The kiosk daemon: pipeline, frame loop, states, selector, supervision.

pub mod delay;
pub mod engagement;
pub mod mailbox;
pub mod state;
pub mod stats;
