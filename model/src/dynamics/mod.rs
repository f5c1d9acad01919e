//! Car-following dynamics: IDM, MR-IDM, and the execution of each MR-LDM
//! decision as car-following with adjusted parameters.
//!
//! One trait, [`CarFollowing`], two models behind it ([`idm::Idm`],
//! [`mr_idm::MrIdm`]). Pure functions of the input and parameters.

pub mod execution;
pub mod idm;
pub mod lane_change;
pub mod merger;
pub mod mr_idm;

pub use execution::{Closing, ExecutionParams, ExecutionState, Executor};
pub use idm::{integrate, Idm, IdmParams};
pub use lane_change::{lateral_progress, Gap, GapAcceptance, GapSeeking};
pub use merger::{ramp_end_accel, Body, MergerDriver, MergerSituation, Urgency};
pub use mr_idm::{MrIdm, MrIdmParams};

use thiserror::Error;

/// Why a dynamics parameter set was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DynamicsError {
    /// A parameter outside its domain.
    #[error("parameter {name} = {value}: {rule}")]
    InvalidParam {
        /// The parameter's name as in files.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The rule it broke.
        rule: &'static str,
    },
}

/// The vehicle directly ahead in the follower's lane, as car-following
/// sees it (also a follower behind a merger: the gap from its front to the
/// merger's rear, and its speed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderGap {
    /// Bumper-to-bumper gap: leader's rear minus follower's front, m.
    pub gap_m: f64,
    /// Leader's speed, m/s.
    pub v_mps: f64,
}

impl LeaderGap {
    /// A leader `gap_m` ahead at `v_mps`.
    pub const fn new(gap_m: f64, v_mps: f64) -> Self {
        Self { gap_m, v_mps }
    }
}

/// A merging vehicle as the lag's car-following sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MergerView {
    /// Merger's rear minus the lag's front, m: negative while the merger is
    /// beside or behind the lag.
    pub gap_m: f64,
    /// Merger's speed, m/s.
    pub v_mps: f64,
    /// Lateral distance between merger and lag centres, m (>= 0).
    pub dy_m: f64,
    /// Merger's remaining length of ramp, m (>= 0).
    pub dx_ramp_m: f64,
    /// Room between the merger's front and the rear of the lag's leader (the
    /// leader other than the merger), m; `None` without such a leader.
    pub room_ahead_m: Option<f64>,
}

/// Everything a car-following model reads for one vehicle and step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowingInput {
    /// Own speed, m/s.
    pub v_mps: f64,
    /// The nearest vehicle ahead in the own lane, including a merger that has
    /// begun to enter it; `None` on a free road.
    pub leader: Option<LeaderGap>,
    /// The merger this vehicle lags, if any.
    pub merger: Option<MergerView>,
}

/// A longitudinal model: an acceleration from the situation.
pub trait CarFollowing {
    /// The commanded acceleration, m/s^2. Finite for finite input.
    fn acceleration(&self, input: &FollowingInput) -> f64;
}
