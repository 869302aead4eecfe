//! The kiosk daemon: pipeline, frame loop, states, selector, supervision.

pub mod delay;
pub mod engagement;
pub mod mailbox;
pub mod state;
pub mod stats;
//! The kiosk daemon: the frame loop and its operations side (selector
//! inputs and their queue, gestures, systemd notification, signals, logs).

pub mod notify;
pub mod signals;
mod sys;
