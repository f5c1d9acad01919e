//! MR-IDM, merge-reactive IDM: car-following that also targets a safe gap
//! behind a merging vehicle, weighted by how far the merger has come.
//!
//! The MR-IDM paper's equations are not available to us; this design follows
//! the MR-LDM paper's description (docs/MODEL.md, "MR-IDM"):
//!
//! ```text
//! w_lat  = clamp((y_start - dy) / (y_start - y_full), 0, 1)
//! w_ramp = clamp(1 - (dx_ramp / v_MA) / t_ramp, 0, 1)
//! w      = 1 - (1 - w_lat) (1 - w_ramp)
//! a_m    = a [1 - (v / v0)^delta - w (s*(v, v - v_MA) / max(g_MA, s_min))^2]
//! a      = min(a_IDM(leader), max(a_m, -b))
//! ```
//!
//! The merger term is a courtesy: it brakes at most with the comfortable
//! deceleration `b`; the leader term keeps IDM's full range.

use serde::{Deserialize, Serialize};

use crate::dynamics::idm::{IdmParams, GAP_FLOOR_M};
use crate::dynamics::{CarFollowing, DynamicsError, FollowingInput, MergerView};
use crate::lag::pth::SPEED_FLOOR_MPS;

/// MR-IDM parameters: IDM's plus the three that shape the merge weight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MrIdmParams {
    /// The IDM parameters of the driver.
    pub idm: IdmParams,
    /// Lateral distance merger-lag at which the reaction starts, m (`y_start`).
    pub lateral_start_m: f64,
    /// Lateral distance at which the reaction is full, m (`y_full`).
    pub lateral_full_m: f64,
    /// Merger's time to the ramp end at which the reaction starts to grow; it
    /// is full at the ramp end, s (`t_ramp`).
    pub ramp_horizon_s: f64,
}

impl Default for MrIdmParams {
    fn default() -> Self {
        Self { idm: IdmParams::default(), lateral_start_m: 5.0, lateral_full_m: 1.0, ramp_horizon_s: 8.0 }
    }
}

impl MrIdmParams {
    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        self.idm.validate()?;
        let bad = |name, value, rule| Err(DynamicsError::InvalidParam { name, value, rule });
        if !(self.lateral_full_m >= 0.0 && self.lateral_full_m < 20.0) {
            return bad("lateral_full_m", self.lateral_full_m, "must be in [0, 20) m");
        }
        if !(self.lateral_start_m > self.lateral_full_m && self.lateral_start_m <= 20.0) {
            return bad("lateral_start_m", self.lateral_start_m, "must be in (lateral_full_m, 20] m");
        }
        if !(self.ramp_horizon_s > 0.0 && self.ramp_horizon_s <= 120.0) {
            return bad("ramp_horizon_s", self.ramp_horizon_s, "must be in (0, 120] s");
        }
        Ok(())
    }

    /// The merge weight `w` in `[0, 1]`.
    #[inline]
    pub fn merge_weight(&self, m: &MergerView) -> f64 {
        let w_lat = ((self.lateral_start_m - m.dy_m) / (self.lateral_start_m - self.lateral_full_m)).clamp(0.0, 1.0);
        let t_end = m.dx_ramp_m.max(0.0) / m.v_mps.max(SPEED_FLOOR_MPS);
        let w_ramp = (1.0 - t_end / self.ramp_horizon_s).clamp(0.0, 1.0);
        1.0 - (1.0 - w_lat) * (1.0 - w_ramp)
    }

    /// MR-IDM acceleration with the driver parameters `idm` (the executed
    /// behaviour may have adjusted them).
    #[inline]
    pub fn acceleration_with(&self, idm: &IdmParams, input: &FollowingInput) -> f64 {
        let lead = idm.acceleration(input.v_mps, input.leader);
        let Some(m) = input.merger else {
            return lead;
        };
        let w = self.merge_weight(&m);
        let ratio = idm.desired_gap(input.v_mps, input.v_mps - m.v_mps) / m.gap_m.max(GAP_FLOOR_M);
        let merge = idm.a_mps2 * (idm.free_term(input.v_mps) - w * ratio * ratio);
        lead.min(merge.max(-idm.b_mps2))
    }
}

/// MR-IDM as a [`CarFollowing`] model, with its own driver parameters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MrIdm(pub MrIdmParams);

impl CarFollowing for MrIdm {
    fn acceleration(&self, input: &FollowingInput) -> f64 {
        self.0.acceleration_with(&self.0.idm, input)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::LeaderGap;

    fn merger(gap_m: f64, dy_m: f64, dx_ramp_m: f64) -> MergerView {
        MergerView { gap_m, v_mps: 20.0, dy_m, dx_ramp_m, room_ahead_m: None }
    }

    #[test]
    fn weight_grows_with_lateral_and_ramp_progress() {
        let p = MrIdmParams::default();
        assert_eq!(p.merge_weight(&merger(10.0, 10.0, 1e4)), 0.0);
        assert_eq!(p.merge_weight(&merger(10.0, 0.5, 1e4)), 1.0);
        assert_eq!(p.merge_weight(&merger(10.0, 10.0, 0.0)), 1.0);
        let a = p.merge_weight(&merger(10.0, 3.5, 1e4));
        let b = p.merge_weight(&merger(10.0, 2.0, 1e4));
        let c = p.merge_weight(&merger(10.0, 3.5, 60.0));
        assert!(0.0 < a && a < b && b < 1.0, "{a} {b}");
        assert!(a < c && c < 1.0, "{a} {c}");
    }

    #[test]
    fn no_merger_is_idm_and_far_merger_changes_nothing() {
        let p = MrIdmParams::default();
        let lead = Some(LeaderGap { gap_m: 40.0, v_mps: 20.0 });
        let plain = FollowingInput { v_mps: 22.0, leader: lead, merger: None };
        let idm = p.idm.acceleration(22.0, Some(LeaderGap::new(40.0, 20.0)));
        assert_eq!(MrIdm(p).acceleration(&plain), idm);
        let far = FollowingInput { merger: Some(merger(10.0, 10.0, 1e4)), ..plain };
        assert_eq!(MrIdm(p).acceleration(&far), idm);
    }

    #[test]
    fn close_merger_brakes_comfortably_at_most() {
        let p = MrIdmParams::default();
        let input = FollowingInput { v_mps: 25.0, leader: None, merger: Some(merger(-2.0, 1.0, 50.0)) };
        let a = MrIdm(p).acceleration(&input);
        assert_eq!(a, -p.idm.b_mps2);
        // A real leader that close still gets the full braking range.
        let input = FollowingInput { leader: Some(LeaderGap { gap_m: 0.5, v_mps: 0.0 }), ..input };
        assert_eq!(MrIdm(p).acceleration(&input), -p.idm.b_max_mps2);
    }

    #[test]
    fn reaction_is_monotone_in_the_weight() {
        let p = MrIdmParams::default();
        let mut last = f64::INFINITY;
        for dy in [6.0, 4.0, 3.0, 2.0, 1.0] {
            let input = FollowingInput { v_mps: 25.0, leader: None, merger: Some(merger(15.0, dy, 1e4)) };
            let a = MrIdm(p).acceleration(&input);
            assert!(a <= last, "dy={dy}: {a} > {last}");
            last = a;
        }
    }
}
