//! The mrldm traffic service, without the command line.
//!
//! - [`scene`]: a snapshot seen as a road: which lane each vehicle occupies,
//!   who follows whom, which main-lane vehicle lags which merger;
//! - [`config`]: the configuration, from TOML, checked;
//! - [`stepper`]: the per-step logic (validate, scene, decide, commit; no
//!   transport, so the same code serves live hosts, replays and tests);
//! - [`server`]: the loop that waits, validates, steps and responds over the
//!   ipc service endpoint;
//! - [`record`]: recording and replay;
//! - [`in_process`]: the stepper behind the hosts' `Transport` trait, for a
//!   host that runs the model in its own process.
//!
//! Data flows one way: snapshot -> scene -> the model per agent -> response.
//! It is not a host (the mock host and the benchmarks drive it from outside)
//! and not a calibration tool.
//!
//! What it may depend on: the model, the wire contract and its service
//! endpoint (`mrldm-ipc`; never iceoryx2 itself), serialisation, a channel
//! to the recorder's thread, histograms and logging. No plotting, no
//! optimiser, no terminal.

#![warn(missing_docs)]

pub mod config;
pub mod in_process;
pub mod record;
pub mod scene;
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

/// An empty latency histogram in nanoseconds, 1 ns to 60 s at three
/// significant digits: the service's compute times, the hosts' round trips
/// and the benchmarks all count in it.
pub fn latency_histogram() -> hdrhistogram::Histogram<u64> {
    hdrhistogram::Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("1 ns to 60 s at 3 digits are valid bounds")
}

impl Default for RateLimit {
    fn default() -> Self {
        Self::every(server::FAULT_LOG_INTERVAL)
    }
}
