//! The mrldm traffic service, without the command line.
//!
//! - [`scene`]: a snapshot seen as a road: which lane each vehicle occupies,
//!   who follows whom, which main-lane vehicle lags which merger;
//! - [`service`]: the configuration, the per-step logic (`Stepper`:
//!   validate, scene, decide, commit; no transport, so the same code serves
//!   live hosts, replays and tests), the iceoryx2 server loop, recording and
//!   replay.
//!
//! Data flows one way: snapshot -> scene -> the model per agent -> response.
//! It is not a host (the mock host and the benchmarks drive it from outside)
//! and not a calibration tool.

#![warn(missing_docs)]

pub mod scene;
pub mod service;
