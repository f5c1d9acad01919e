//! Calibration of MR-LDM on trajectory data: the data format ([`data`]),
//! extraction from mock-host runs ([`extract`]), the ground-truth labels
//! ([`labels`]) and per-sample label and decision files ([`samples`]). The
//! bi-level optimiser, the RGLC
//! baseline and the report build on these.

pub mod data;
pub mod extract;
pub mod fit;
pub mod labels;
pub mod objective;
pub mod report;
pub mod samples;
pub mod synth;
