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

use std::time::{Duration, Instant};

/// Lets a repeated warning through at most once per interval (by default
/// once a second, the service's fault log interval).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RateLimit {
    every: Duration,
    last: Option<Instant>,
}

impl RateLimit {
    /// At most once per `every`; the first call passes.
    pub(crate) const fn every(every: Duration) -> Self {
        Self { every, last: None }
    }

    /// Whether a warning may go out now (and, if so, the interval restarts).
    pub(crate) fn ready(&mut self) -> bool {
        let ok = self.last.is_none_or(|t| t.elapsed() >= self.every);
        if ok {
            self.last = Some(Instant::now());
        }
        ok
    }
}

impl Default for RateLimit {
    fn default() -> Self {
        Self::every(server::FAULT_LOG_INTERVAL)
    }
}
