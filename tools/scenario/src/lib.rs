//! Scripted scenes that run MR-LDM and the dynamics together, without a host:
//! the paper's Figure 4 merge ([`merge`]), its bounded-rationality sweep
//! (Figure 5, [`grid`]) and their CSV files ([`report`]); `mrldm-plot` draws them.
//!
//! What it may depend on: the model, CSV and serde. It knows
//! nothing of the transport, the service or calibration (calibration uses
//! it for synthetic data, not the other way round).

#![warn(missing_docs)]

pub mod grid;
pub mod merge;
pub mod report;

pub use merge::{Agent, MergeScene, Run, Sample, SceneError};
