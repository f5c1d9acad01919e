//! The model of mrldm: what a main-lane driver decides when a car merges in
//! front of it, and how it drives that decision.
//!
//! - [`lag`]: MR-LDM, the repeated 2x4 game of the lag vehicle (usmht, PTH,
//!   payoffs, the game, all equilibria, the quantal response, the decision
//!   window);
//! - [`dynamics`]: IDM and MR-IDM car-following, the execution of each
//!   decision, and a host-driven merger's gap seeking, gap acceptance and
//!   lateral motion;
//! - [`profile`]: named driver profiles (decision and dynamics parameters);
//! - [`rglc`]: the RGLC baseline (yield or block only), for comparison.
//!
//! Everything here is a pure function of a state and parameters: no I/O, no
//! clock, no global, no allocation per step. The service, the calibration,
//! the scripted scenes and the benchmarks all call this same code. It is not
//! for transport (`mrldm-wire`), scenes of many vehicles (the service), or
//! fitting parameters (the calibration): those depend on it, never the other
//! way round.
//!
//! What it may depend on: rand (seeded, reproducible sampling), serde and
//! toml (parameters and profile tables from text), strum, thiserror and
//! arrayvec. No I/O, no transport, no plotting, no optimiser.

#![warn(missing_docs)]

pub mod dynamics;
pub mod lag;
pub mod profile;
pub mod rglc;
