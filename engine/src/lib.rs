//! The mrldm engine, without any transport.
//!
//! - [`config`]: the configuration, from TOML, checked;
//! - [`stepper`]: the per-step logic (validate, scene, decide, commit), so
//!   the same code serves live hosts, replays and tests;
//! - [`in_process`]: the stepper behind the hosts' `Transport` trait, for a
//!   host that runs the model in its own process;
//! - [`pool`]: the worker threads that decide a large snapshot's agents.
//!
//! Data flows one way: snapshot -> scene (`mrldm-road`: the road checked,
//! who follows whom, which vehicle lags which merger) -> the model per
//! agent -> response. It may depend on the wire contract, the road, the
//! model, and small crates for
//! hashing, errors and configuration; no transport, no clock but the one
//! the in-process transport reads, no I/O but reading a configuration
//! file. The service (`mrldm-service`) serves it over shared memory.

#![warn(missing_docs)]

pub mod config;
pub mod in_process;
pub mod pool;
pub mod stepper;

pub use config::{ConfigError, ServiceConfig};
pub use in_process::InProcess;
pub use stepper::{StepFaults, Stepper};
