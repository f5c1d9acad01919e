//! Behaviour execution: each MR-LDM decision run as MR-IDM / IDM with
//! adjusted parameters and inputs (paper, Section IV; docs/MODEL.md,
//! "Execution").
//!
//! ```text
//! yield behind: MR-IDM with the driver's parameters (a safe gap behind the merger)
//! yield ahead:  target gap g* = min(D/2, G - D/2)
//! block:        target gap g* = D (the lag's front level with the merger's)
//! closing = "equilibrium" (default, the paper's): IDM to the leader with
//!               v0 + dv0, s0' = k s0, T' = clamp((g* - s0') / v, T_min, T)
//!               (block: T' up to T_max)
//! closing = "target": block's g* = min(D, G) (once beside or ahead of the
//!               merger, as close to the leader as is safe); the closing set
//!               v0 + dv0, s0' = k s0, T' = min(T, T_min), a' = f a, b' = f b:
//!               a = min(IDM'(v, leader), IDM'_{T=0}(v, gap G - g* + s0', leader's speed))
//!               (block: the second term floored at 0, it never brakes for its target)
//! do nothing:   IDM to the leader with the driver's parameters, or, right after
//!               another decision, with the parameters that hold the speed and
//!               spacing that decision left (kept until the next non-do-nothing)
//! ```
//!
//! `D` is the room between the merger's front and the leader's rear, `G`
//! the lag's gap to its leader. With `target`, the second IDM term follows
//! a virtual vehicle at the target, `G - g*` ahead, so that the lag closes
//! the distance it has to close at IDM's free-road rate rather than
//! creeping towards a new equilibrium gap; the first keeps it safe behind
//! its real leader.

use serde::{Deserialize, Serialize};

use crate::dynamics::mr_idm::MrIdmParams;
use crate::dynamics::{DynamicsError, FollowingInput, IdmParams, LeaderGap};
use crate::lag::game::LagAction;
use crate::lag::pth::SPEED_FLOOR_MPS;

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
    /// How yield ahead and block reach their target gap.
    pub closing: Closing,
    /// With [`Closing::Target`]: factor on the maximum acceleration `a` and
    /// the comfortable deceleration `b`, `[1, 4]`: how firmly a lag closes a
    /// gap (the paper: a block holds "if the magnitudes of parameters a and b
    /// were increased"). `b'` stays within `b_max`.
    pub closing_accel_factor: f64,
}

/// How yield ahead and block reach their target gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Closing {
    /// The paper's: IDM to the leader with a time headway whose equilibrium
    /// gap is the target. IDM approaches a new equilibrium slowly, so the lag's
    /// time gap often moves too little for the labels to see.
    #[default]
    Equilibrium,
    /// IDM towards a virtual vehicle at the target gap as well, with `a` and
    /// `b` raised: the gap closes visibly, as in recorded merges.
    Target,
}

impl Default for ExecutionParams {
    fn default() -> Self {
        Self {
            v0_boost_mps: 5.0,
            s0_factor: 0.5,
            time_headway_min_s: 0.5,
            closing: Closing::Equilibrium,
            closing_accel_factor: 2.5,
        }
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
        if !(1.0..=4.0).contains(&self.closing_accel_factor) {
            return bad("closing_accel_factor", self.closing_accel_factor, "must be in [1, 4]");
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

    /// The target gap to the leader of yield ahead or block, m (infinite
    /// without a leader or a merger, where only the parameters change).
    fn target_gap(&self, input: &FollowingInput, action: LagAction) -> f64 {
        let room = input.merger.and_then(|m| m.room_ahead_m).unwrap_or(f64::INFINITY);
        let now = input.leader.map_or(f64::INFINITY, |l| l.gap_m);
        match (action, self.exec.closing) {
            // Level with the merger: may be longer than the default gap.
            (LagAction::Block, Closing::Equilibrium) => room,
            // Level with the merger; once beside or ahead of it, the leader
            // itself (the room ahead of the lag is what the merger needs).
            (LagAction::Block, Closing::Target) => room.min(now),
            // At least half the room shorter than now.
            _ => (0.5 * room).min(now - 0.5 * room),
        }
    }

    /// The parameters yield ahead or block drive with. With
    /// [`Closing::Equilibrium`], `v0 + dv0`, `s0' = k s0` and the `T'` whose
    /// equilibrium gap is the target; with [`Closing::Target`], `T' =
    /// min(T, T_min)`, `a' = f a` and `b' = f b` instead.
    pub fn closing_params(&self, input: &FollowingInput, action: LagAction) -> IdmParams {
        let base = self.mr_idm.idm;
        let s0 = base.s0_m * self.exec.s0_factor;
        let v0_mps = base.v0_mps + self.exec.v0_boost_mps;
        let t_min = self.exec.time_headway_min_s;
        if self.exec.closing == Closing::Target {
            let f = self.exec.closing_accel_factor;
            return IdmParams {
                v0_mps,
                time_headway_s: base.time_headway_s.min(t_min),
                s0_m: s0,
                a_mps2: base.a_mps2 * f,
                b_mps2: (base.b_mps2 * f).min(base.b_max_mps2),
                ..base
            };
        }
        let v = input.v_mps.max(SPEED_FLOOR_MPS);
        let target_gap = self.target_gap(input, action);
        // Block may keep a gap longer than the default; yield ahead no longer than T.
        let t_max = if action == LagAction::Block { T_MAX_S } else { base.time_headway_s };
        let time_headway_s = if target_gap.is_finite() {
            ((target_gap - s0) / v).clamp(t_min, t_max.max(t_min))
        } else {
            base.time_headway_s
        };
        IdmParams { v0_mps, time_headway_s, s0_m: s0, ..base }
    }

    /// The acceleration of yield ahead or block: the closing parameters
    /// behind the real leader and, with [`Closing::Target`], behind a virtual
    /// vehicle at the target gap moving at the leader's speed, whichever is
    /// lower.
    fn closing_acceleration(&self, input: &FollowingInput, action: LagAction) -> f64 {
        let p = self.closing_params(input, action);
        let behind_leader = p.acceleration(input.v_mps, input.leader);
        let Some(leader) = input.leader.filter(|_| self.exec.closing == Closing::Target) else {
            return behind_leader;
        };
        let to_close = leader.gap_m - self.target_gap(input, action);
        if !(to_close > 0.0 && to_close.is_finite()) {
            return behind_leader;
        }
        let virtual_target = LeaderGap::new(to_close + p.s0_m, leader.v_mps);
        let towards_target = IdmParams { time_headway_s: 0.0, ..p }.acceleration(input.v_mps, Some(virtual_target));
        // A blocking lag does not brake for its target (a merger that falls
        // back moves it back): it holds its speed and stays ahead.
        let towards_target = if action == LagAction::Block { towards_target.max(0.0) } else { towards_target };
        behind_leader.min(towards_target)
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
        // The spacing and speed are held gently: the driver's own a and b.
        IdmParams { time_headway_s, a_mps2: base.a_mps2, b_mps2: base.b_mps2, ..p }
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
            LagAction::YieldAhead | LagAction::Block => self.closing_acceleration(input, action),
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

    fn target_executor() -> Executor {
        Executor { exec: ExecutionParams { closing: Closing::Target, ..Default::default() }, ..Default::default() }
    }

    #[test]
    fn target_closing_params_and_targets() {
        let ex = target_executor();
        let inp = input(25.0, Some(80.0), 20.0);
        let p = ex.closing_params(&inp, LagAction::Block);
        let base = ex.mr_idm.idm;
        assert_eq!((p.v0_mps, p.s0_m, p.time_headway_s), (base.v0_mps + 5.0, 1.0, 0.5));
        let f = ex.exec.closing_accel_factor;
        assert_eq!((p.a_mps2, p.b_mps2), (f * base.a_mps2, f * base.b_mps2));
        // Leader 80 m ahead, the merger's front 20 m ahead: room 60 m, so
        // block targets 60 m and yield ahead 30 m.
        assert_eq!(ex.target_gap(&inp, LagAction::Block), 60.0);
        assert_eq!(ex.target_gap(&inp, LagAction::YieldAhead), 30.0);
        // The merger behind: block keeps the gap it has, yield ahead still closes.
        let behind = input(25.0, Some(80.0), -10.0);
        assert_eq!(ex.target_gap(&behind, LagAction::Block), 80.0);
        assert_eq!(ex.target_gap(&behind, LagAction::YieldAhead), 35.0);
        // The paper's closing lets block open the gap to be level with a merger behind.
        assert_eq!(Executor::default().target_gap(&behind, LagAction::Block), 90.0);
    }

    #[test]
    fn target_closing_drives_towards_the_target_and_stays_behind_the_leader() {
        let ex = target_executor();
        let paper = Executor::default();
        let mut st = ExecutionState::default();
        // 20 m to close at the leader's speed: a firm acceleration, more than
        // the closing parameters' pull towards the leader alone would give.
        let far = input(25.0, Some(80.0), 20.0);
        let bk = ex.acceleration(&mut st, LagAction::Block, &far);
        let slow = paper.acceleration(&mut ExecutionState::default(), LagAction::Block, &far);
        assert!(bk > 1.0 && bk <= ex.closing_params(&far, LagAction::Block).a_mps2 && slow < 0.5 * bk, "{bk} {slow}");
        // Level with the merger, the leader at the driver's own equilibrium
        // gap: do nothing holds, block closes the room ahead of the lag.
        let level = input(25.0, Some(ex.mr_idm.idm.equilibrium_gap(25.0)), 0.0);
        let held = ex.acceleration(&mut ExecutionState::default(), LagAction::DoNothing, &level);
        let at = ex.acceleration(&mut st, LagAction::Block, &level);
        assert!(held.abs() < 1e-9 && at > 0.5, "do nothing {held}, block {at}");
        // Yield ahead arriving fast at its target brakes; block does not.
        let fast = FollowingInput { v_mps: 30.0, ..input(30.0, Some(40.0), 25.0) };
        let fast = FollowingInput { leader: fast.leader.map(|l| LeaderGap { v_mps: 22.0, ..l }), ..fast };
        assert!(ex.acceleration(&mut st, LagAction::YieldAhead, &fast) < 0.0);
        // A leader 5 m ahead, slower: both brake whatever the target says.
        let tight = FollowingInput { leader: Some(LeaderGap { gap_m: 5.0, v_mps: 15.0 }), ..far };
        assert!(ex.acceleration(&mut st, LagAction::Block, &tight) < -1.0);
        assert!(ex.acceleration(&mut st, LagAction::YieldAhead, &tight) < -1.0);
        // No leader: the closing parameters on a free road.
        let free = input(25.0, None, 20.0);
        let a = ex.acceleration(&mut st, LagAction::Block, &free);
        assert_eq!(a, ex.closing_params(&free, LagAction::Block).acceleration(25.0, None));
    }

    #[test]
    fn closing_accel_factor_is_checked() {
        for f in [0.5, 4.5, f64::NAN] {
            let p = ExecutionParams { closing_accel_factor: f, ..Default::default() };
            assert!(p.validate().unwrap_err().to_string().contains("closing_accel_factor"), "{f}");
        }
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
