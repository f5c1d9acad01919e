//! mrldm: human-like reactions of main-lane traffic to merging vehicles, for
//! driving simulators.
//!
//! - [`lag`]: MR-LDM, the game-theoretic decision of the lag vehicle.
//! - [`dynamics`]: IDM and MR-IDM car-following, and how each decision is
//!   executed.
//! - [`profile`]: named driver profiles (decision and dynamics parameters).
//! - [`rglc`]: the RGLC baseline (yield or block only), for comparison.
//! - [`scenario`]: scripted scenes (the paper's Figure 4 merge) that run the
//!   model and the dynamics together.
//! - [`road`]: the road rules, the scene (who follows and who lags whom) and
//!   centre-line frames (`mrldm-road`); [`engine`]: the stepper and the
//!   configuration (`mrldm-engine`); [`service`]: `mrldm serve`'s loop, recording and
//!   replay (`mrldm-service`).
//! - `calibrate`: calibration on trajectory data (`mrldm-calibrate`), with
//!   the `calibrate` feature.
//! - [`mock`]: the mock host (`mrldm-mock`).
//! - [`bench`]: the round-trip benchmark (`mrldm-bench`).
//! - [`process`]: a child process stopped on every path out (the command
//!   line's services, the tests' and the examples' processes).
//!
//! Each is its own crate (README, "Layout and architecture"); this one re-exports them under
//! one name and holds the `mrldm` command line, which parses, calls them and
//! prints. Embed `mrldm-model` alone for the model without any of the rest.
//!
//! One lag decision, executed:
//!
//! ```
//! use mrldm::dynamics::{FollowingInput, ExecutionState};
//! use mrldm::lag::{GameState, Kinematics, LagDecision, MergerSpacing};
//! use mrldm::profile::Profile;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let (model, executor) = Profile::builtin("polite").unwrap().prepare()?;
//! let mut decision = LagDecision::new(1, 7); // seed, agent id
//! let state = GameState {
//!     lag: Kinematics { s: 0.0, d: 0.0, v: 25.0 },
//!     merger: Kinematics { s: 30.0, d: -3.5, v: 22.0 },
//!     leader: None,
//!     ramp_end_s: 250.0,
//! };
//! let spacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };
//! let step = decision.step(&model, &state, &spacing, 0.1)?;
//! assert!((step.probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-12);
//! let input = FollowingInput { v_mps: 25.0, leader: None, merger: None };
//! let a = executor.acceleration(&mut ExecutionState::default(), step.action, &input);
//! assert!(a.is_finite());
//! # Ok(())
//! # }
//! ```
//!
//! The crate is not a vehicle-dynamics simulator: hosts (CarMaker, CARLA,
//! esmini, a custom rig) integrate the vehicles; mrldm decides accelerations.

#![warn(missing_docs)]

pub mod process;

pub use mrldm_engine as engine;
pub use mrldm_model::{dynamics, lag, profile, rglc};
pub use mrldm_road as road;
pub use mrldm_service as service;

pub use mrldm_bench as bench;
#[cfg(feature = "calibrate")]
pub use mrldm_calibrate as calibrate;
pub use mrldm_mock as mock;
pub use mrldm_scenario as scenario;
