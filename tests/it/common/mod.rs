//! What the tests of this binary share: the workspace's test kit
//! (`mrldm-testkit`) and an FMU driven through its C functions.

// Each test module uses a part of it.
#![allow(dead_code)]

pub mod fmu;

pub use mrldm_testkit::*;
