//! `mrldm serve` without the command line: the engine's stepper served over
//! shared memory, with recording and replay.
//!
//! - [`server`]: the loop that waits, steps and responds over the shm
//!   service endpoint, cleans up after crashed peers and stops on request;
//! - [`record`]: recording and replay.
//!
//! What it may depend on: the engine, the model (for profile errors), the
//! wire contract and its shared-memory transport, a checksum, a channel to
//! the recorder's thread, histograms and logging. No plotting, no
//! optimiser, no terminal.

#![warn(missing_docs)]

pub mod record;
pub mod server;

pub use mrldm_engine::{ConfigError, ServiceConfig, StepFaults, Stepper};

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

pub use mrldm_shm::latency_histogram;

impl Default for RateLimit {
    fn default() -> Self {
        Self::every(server::FAULT_LOG_INTERVAL)
    }
}
