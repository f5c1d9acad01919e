//! Calibration of MR-LDM on trajectory data: the data format ([`data`]),
//! the ground-truth labels ([`labels`]) and what each decision leaves of
//! them ([`label_model`]), per-sample label and decision
//! files ([`samples`]), parameter files ([`params`]), the bi-level fit with
//! its RGLC baseline ([`fit`], [`objective`]), the lag's car-following
//! ([`following`]), synthetic data from the
//! scripted scene ([`synth`]) and the report ([`report`]).
//!
//! What it may depend on: the model, the scripted scenes (for synthetic
//! data), an optimiser, CSV and serde. It knows
//! nothing of the transport or the service; progress goes through the
//! [`fit::Progress`] trait, so it needs no terminal crate.

#![warn(missing_docs)]

pub mod data;
pub mod fit;
pub mod following;
pub mod label_model;
pub mod labels;
pub mod objective;
pub mod params;
pub mod report;
pub mod samples;
pub mod synth;
