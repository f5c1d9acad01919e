//! The round-trip benchmark behind `mrldm bench`: a dense synthetic merge
//! scene of any size ([`synthetic`]) stepped through the host client
//! against a running service, beside a raw iceoryx2 ping-pong with the same
//! payloads ([`round_trip`]). Its figures are drawn by `mrldm-plot`.
//!
//! What it may depend on: ipc (the host client) and the service (the one
//! latency histogram every measurement counts in); not on the model, the
//! hosts or calibration.

#![warn(missing_docs)]

pub mod round_trip;
pub mod synthetic;

pub use round_trip::{latency_histogram, measure, BenchError, BenchRun, Machine, Measured, Percentiles};
