//! The kiosk daemon: the frame loop and its operations side (selector
//! inputs and their queue, gestures, systemd notification, signals, logs).

pub mod gesture;
pub mod logging;
pub mod notify;
pub mod queue;
pub mod signals;
mod sys;
