//! Scripted scenes that run MR-LDM and the dynamics together, without a host:
//! the paper's Figure 4 merge and its bounded-rationality sweep (Figure 5).

pub mod grid;
pub mod merge;
pub mod report;

pub use merge::{Agent, MergeScene, Run, Sample, SceneError};
