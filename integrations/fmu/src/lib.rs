//! mrldm as an FMI 3.0 co-simulation FMU (`mrldm.fmu`), so that any FMI
//! importer can use it without writing a host: each `fmi3DoStep` is one
//! step of a running `mrldm serve` through the host client (`service`
//! mode), or of the same stepper inside the FMU (`embedded` mode).
//!
//! - [`variables`]: the variable table, `modelDescription.xml` from it.
//! - [`access`]: the table's accessor column: where each variable lives.
//! - [`instance`]: one instance in safe Rust: state machine, storage, step.
//! - [`fallback`]: IDM accelerations for controlled agents left unanswered.
//! - [`fmi3`]: the exported C API.
//! - [`pack`]: writes the FMU archive.
//!
//! It depends on the wire contract and host client (`mrldm-wire`), the
//! service's stepper and configuration (`mrldm-service`) and the model's
//! IDM; it has no CLI and draws nothing.
#![warn(missing_docs)]

pub mod access;
pub mod fallback;
pub mod fmi3;
pub mod instance;
pub mod pack;
pub mod variables;
