//! The integration tests of the `mrldm` package, in one test binary (one
//! link instead of a dozen): processes over real shared memory, the command
//! line, the C kit, the FMU, the OSMP FMU, the Python kit, SUMO,
//! highway-env, calibration, the paper's findings, the allocation proof,
//! the stepper's fuzzing, the worker threads, and the README against the workspace.
//!
//! Filter by module as usual: `cargo test --test it service::`.

mod common;

mod architecture;
mod c_host;
mod calibrate;
mod cli;
mod docs;
mod fmu;
mod fuzz_stepper;
mod highway;
mod no_alloc;
mod osmp;
mod paper_findings;
mod python_host;
mod service;
mod sumo;
mod threads;
