//! The mrldm traffic service, without the command line.
//!
//! - [`scene`]: a snapshot seen as a road: which lane each vehicle occupies,
//!   who follows whom, which main-lane vehicle lags which merger;
//! - [`service`]: the configuration, the per-step logic (`Stepper`:
//!   validate, scene, decide, commit; no transport, so the same code serves
//!   live hosts, replays and tests), the server loop over the ipc service
//!   endpoint, recording and replay.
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

pub mod scene;
pub mod service;
