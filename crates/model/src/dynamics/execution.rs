//! Behaviour execution: each MR-LDM decision run as MR-IDM / IDM with
//! adjusted parameters (paper, Section IV; docs/MODEL.md, "Execution").
//!
//! ```text
//! yield behind: MR-IDM with the driver's parameters (a safe gap behind the merger)
//! yield ahead:  IDM to the leader, v0 + dv0, s0' = k s0,
//!               T' = clamp((g* - s0') / v, T_min, T),  g* = min(D/2, s0 + v T - D/2)
//! block:        as yield ahead with g* = D (the lag's front level with the merger's)
//! do nothing:   IDM to the leader with the driver's parameters, or, right after
//!               another decision, with the parameters that hold the speed and
//!               spacing that decision left (kept until the next non-do-nothing)
//! ```
//!
//! `D` is the room between the merger's front and the leader's rear.

use serde::{Deserialize, Serialize};

use crate::dynamics::mr_idm::MrIdmParams;
use crate::dynamics::{DynamicsError, FollowingInput, IdmParams};
use crate::model::game::LagAction;
use crate::model::pth::SPEED_FLOOR_MPS;

/// Largest time headway block or a preserved do-nothing spacing may use, s.
const T_MAX_S: f64 = 10.0;

/// How yield ahead and block adjust the driver's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExecutionParams {
    /// Raise of the desired speed `v0` for yield ahead and block, m/s; the
    /// paper raises it "by up to 5 m/s", so `[0, 5]`.
    pub v0_boost_mps: f64,
    /// Factor on the standstill distance `s0` for yield ahead and block, `(0, 1]`.
    pub s0_factor: f64,
    /// Floor of the reduced time headway `T'`, s.
    pub time_headway_min_s: f64,
}

impl Default for ExecutionParams {
    fn default() -> Self {
        Self { v0_boost_mps: 5.0, s0_factor: 0.5, time_headway_min_s: 0.5 }
    }
}

impl ExecutionParams {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let bad = |name, value, rule| Err(DynamicsError::InvalidParam { name, value, rule });
        if !(0.0..=5.0).contains(&self.v0_boost_mps) {
            return bad("v0_boost_mps", self.v0_boost_mps, "must be in [0, 5] m/s");
        }
        if !(self.s0_factor > 0.0 && self.s0_factor <= 1.0) {
            return bad("s0_factor", self.s0_factor, "must be in (0, 1]");
        }
        if !(self.time_headway_min_s > 0.0 && self.time_headway_min_s <= 5.0) {
            return bad("time_headway_min_s", self.time_headway_min_s, "must be in (0, 5] s");
        }
        Ok(())
    }
}

/// Per-lag execution memory: the last executed decision and the parameters a
/// do-nothing phase preserves.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExecutionState {
    last: Option<LagAction>,
    preserved: Option<IdmParams>,
}

impl ExecutionState {
    /// Back to the start of an interaction: no last decision, nothing preserved.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The parameters do nothing currently holds, if an earlier decision left
    /// an adjusted state.
    pub fn preserved(&self) -> Option<&IdmParams> {
        self.preserved.as_ref()
    }
}

/// Executes decisions for drivers of one profile.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Executor {
    /// The driver's MR-IDM parameters (the defaults every decision starts from).
    pub mr_idm: MrIdmParams,
    /// How yield ahead and block adjust them.
    pub exec: ExecutionParams,
}

impl Executor {
    /// Validates both parameter sets.
    pub fn new(mr_idm: MrIdmParams, exec: ExecutionParams) -> Result<Self, DynamicsError> {
        mr_idm.validate()?;
        exec.validate()?;
        Ok(Self { mr_idm, exec })
    }

    /// The parameters yield ahead or block drive with.
    pub fn closing_params(&self, input: &FollowingInput, action: LagAction) -> IdmParams {
        let base = self.mr_idm.idm;
        let v = input.v_mps.max(SPEED_FLOOR_MPS);
        let s0 = base.s0_m * self.exec.s0_factor;
        // Without a leader (or merger) the room is unbounded and T stays.
        let room = input.merger.and_then(|m| m.room_ahead_m).unwrap_or(f64::INFINITY);
        let (target_gap, t_max) = match action {
            // Level with the merger: may be longer than the default gap.
            LagAction::Block => (room, T_MAX_S),
            // At least half the room shorter than now, and no longer than T.
            _ => {
                let now = input.leader.map_or(f64::INFINITY, |l| l.gap_m);
                ((0.5 * room).min(now - 0.5 * room), base.time_headway_s)
            }
        };
        let t_min = self.exec.time_headway_min_s;
        let time_headway_s = if target_gap.is_finite() {
            ((target_gap - s0) / v).clamp(t_min, t_max.max(t_min))
        } else {
            base.time_headway_s
        };
        IdmParams { v0_mps: base.v0_mps + self.exec.v0_boost_mps, time_headway_s, s0_m: s0, ..base }
    }

    /// For a do-nothing that follows `prev`: `prev`'s `v0` and `s0`, and the
    /// `T` that makes the current gap the IDM equilibrium gap at the current
    /// speed, so the spacing the earlier decision made is held.
    fn preserve(&self, input: &FollowingInput, prev: LagAction) -> IdmParams {
        let base = self.mr_idm.idm;
        let p = match prev {
            LagAction::YieldAhead | LagAction::Block => self.closing_params(input, prev),
            _ => base,
        };
        let time_headway_s = match input.leader {
            Some(l) => {
                let v = input.v_mps.max(SPEED_FLOOR_MPS);
                let s_star = l.gap_m.max(0.0) * p.free_term(v).max(0.0).sqrt();
                ((s_star - p.s0_m) / v).clamp(self.exec.time_headway_min_s, T_MAX_S)
            }
            None => base.time_headway_s,
        };
        IdmParams { time_headway_s, ..p }
    }

    /// The acceleration that executes `action` this step; updates `state`.
    ///
    /// A switch of decision changes the parameter set at once (the paper
    /// accepts the acceleration step; the decision window limits how often it
    /// happens). Entering do nothing from another decision captures the
    /// preserved parameters; entering any other decision drops them.
    pub fn acceleration(&self, state: &mut ExecutionState, action: LagAction, input: &FollowingInput) -> f64 {
        let leader = input.leader;
        let a = match action {
            LagAction::YieldBehind => self.mr_idm.acceleration_with(&self.mr_idm.idm, input),
            LagAction::YieldAhead | LagAction::Block => {
                self.closing_params(input, action).acceleration(input.v_mps, leader)
            }
            LagAction::DoNothing => {
                if let Some(prev) = state.last.filter(|a| *a != LagAction::DoNothing) {
                    state.preserved = Some(self.preserve(input, prev));
                }
                state.preserved.unwrap_or(self.mr_idm.idm).acceleration(input.v_mps, leader)
            }
        };
        if action != LagAction::DoNothing {
            state.preserved = None;
        }
        state.last = Some(action);
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{LeaderGap, MergerView};

    fn input(v: f64, leader_gap: Option<f64>, merger_front: f64) -> FollowingInput {
        let merger = MergerView {
            gap_m: merger_front - 5.0,
            v_mps: 20.0,
            dy_m: 3.5,
            dx_ramp_m: 200.0,
            room_ahead_m: leader_gap.map(|g| g - merger_front),
        };
        FollowingInput { v_mps: v, leader: leader_gap.map(|gap_m| LeaderGap { gap_m, v_mps: v }), merger: Some(merger) }
    }

    #[test]
    fn decisions_order_their_accelerations() {
        let ex = Executor::default();
        // The lag at its equilibrium gap, the merger's front 20 m ahead of its own.
        let inp = input(25.0, Some(ex.mr_idm.idm.equilibrium_gap(25.0)), 20.0);
        let mut st = ExecutionState::default();
        let yb = ex.acceleration(&mut st, LagAction::YieldBehind, &inp);
        let dn = ex.acceleration(&mut ExecutionState::default(), LagAction::DoNothing, &inp);
        let bk = ex.acceleration(&mut st, LagAction::Block, &inp);
        let ya = ex.acceleration(&mut st, LagAction::YieldAhead, &inp);
        assert!(yb < dn && dn < bk && bk <= ya, "yb {yb} dn {dn} bk {bk} ya {ya}");
    }

    #[test]
    fn closing_targets() {
        let ex = Executor::default();
        // Room merger-leader 60 m: block targets 60 m, yield ahead 30 m.
        let inp = input(25.0, Some(80.0), 20.0);
        let bk = ex.closing_params(&inp, LagAction::Block);
        let ya = ex.closing_params(&inp, LagAction::YieldAhead);
        assert!((bk.s0_m + 25.0 * bk.time_headway_s - 60.0).abs() < 1e-9);
        assert!((ya.s0_m + 25.0 * ya.time_headway_s - 30.0).abs() < 1e-9);
        assert_eq!(bk.v0_mps, ex.mr_idm.idm.v0_mps + 5.0);
        assert_eq!(ya.s0_m, 1.0);
        // No leader: only the speed boost.
        let free = ex.closing_params(&input(25.0, None, 20.0), LagAction::Block);
        assert_eq!(free.time_headway_s, ex.mr_idm.idm.time_headway_s);
    }

    #[test]
    fn do_nothing_preserves_an_earlier_adjustment() {
        let ex = Executor::default();
        let mut st = ExecutionState::default();
        ex.acceleration(&mut st, LagAction::YieldBehind, &input(18.0, Some(70.0), 20.0));
        let inp = input(18.0, Some(70.0), 20.0);
        let a = ex.acceleration(&mut st, LagAction::DoNothing, &inp);
        let kept = *st.preserved().unwrap();
        assert_eq!(kept.v0_mps, ex.mr_idm.idm.v0_mps);
        assert!((kept.equilibrium_gap(18.0) - 70.0).abs() < 1e-9);
        assert!(a.abs() < 1e-12, "{a}");
        // Holding speed and spacing: (almost) no acceleration, unlike defaults.
        let fresh = ex.acceleration(&mut ExecutionState::default(), LagAction::DoNothing, &inp);
        assert!(a.abs() < fresh.abs(), "{a} vs {fresh}");
        // Still preserved on the next do-nothing step, dropped by a new decision.
        ex.acceleration(&mut st, LagAction::DoNothing, &inp);
        assert_eq!(st.preserved(), Some(&kept));
        ex.acceleration(&mut st, LagAction::Block, &inp);
        assert!(st.preserved().is_none());
    }

    #[test]
    fn invalid_exec_params() {
        let p = ExecutionParams { v0_boost_mps: 6.0, ..Default::default() };
        assert!(p.validate().unwrap_err().to_string().contains("v0_boost_mps"));
        let p = ExecutionParams { s0_factor: 0.0, ..Default::default() };
        assert!(p.validate().unwrap_err().to_string().contains("s0_factor"));
    }
}
