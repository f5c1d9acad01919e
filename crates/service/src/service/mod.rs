//! The long-running service: configuration, the per-step logic
//! ([`stepper`]) and the loop that waits, validates, steps and responds over
//! iceoryx2 ([`server`]). Nothing outside this module and `mrldm-ipc` knows
//! iceoryx2.

pub mod config;
pub mod record;
pub mod server;
pub mod stepper;

pub use config::{ConfigError, ServiceConfig};
pub use stepper::{StepFaults, Stepper};
