//! Scaled headways, urgency factors and the per-action payoffs of MR-LDM
//! (paper, Section II-E, Eqs. 2-9).

use serde::{Deserialize, Serialize};

use crate::lag::pth::{pth, Kinematics, SPEED_FLOOR_MPS};
use crate::lag::usmht::Usmht;
use crate::lag::{ModelError, MrLdmParams};

/// Floor on the merger's remaining ramp length in `P*_Change`, m.
///
/// `P*_Change` grows like `1 / dx_ramp` as the ramp end nears; at or past the
/// end the distance is taken as this floor, which keeps the payoff finite
/// (the merger's urgency is then at its largest).
pub const RAMP_DISTANCE_FLOOR_M: f64 = 1.0;

/// `d` of the urgency factors `s_lat`, `s_ramp` (paper, Eqs. 6-7).
pub const URGENCY_D: f64 = 1000.0;

/// The situation one lag decision is taken in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GameState {
    /// The main-lane lag vehicle (the decision maker).
    pub lag: Kinematics,
    /// The merging vehicle the lag is behind or beside.
    pub merger: Kinematics,
    /// The vehicle ahead of the lag in its lane other than the merger, if any.
    pub leader: Option<Kinematics>,
    /// Where the merger's lane (the ramp) ends, m along the road.
    pub ramp_end_s: f64,
}

impl GameState {
    /// The first non-finite field, named, or `Ok`.
    pub fn validate(&self) -> Result<(), ModelError> {
        let vehicles = [("lag", Some(self.lag)), ("merger", Some(self.merger)), ("leader", self.leader)];
        for (name, k) in vehicles {
            if let Some(k) = k {
                for (field, v) in [("s", k.s), ("d", k.d), ("v", k.v)] {
                    if !v.is_finite() {
                        return Err(ModelError::State { vehicle: name, field, value: v });
                    }
                }
            }
        }
        if !self.ramp_end_s.is_finite() {
            return Err(ModelError::State { vehicle: "road", field: "ramp_end_s", value: self.ramp_end_s });
        }
        Ok(())
    }
}

/// The lag's model of how the merger wants to space itself: the IDM `s0` and
/// `T` in the urgency term of `P*_Change` (Eq. 9).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MergerSpacing {
    /// Standstill distance `s0`, m.
    pub s0_m: f64,
    /// Safe time headway `T`, s.
    pub time_headway_s: f64,
}

/// The lag's payoffs `Q*` and the merger's payoffs `P*`, one per own action.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ActionPayoffs {
    /// `Q*_YB`, Eq. (2).
    pub yield_behind: f64,
    /// `Q*_YA`, Eq. (3).
    pub yield_ahead: f64,
    /// `Q*_Bk`, Eq. (5).
    pub block: f64,
    /// `Q*_DN = phi6`, Eq. (4).
    pub do_nothing: f64,
    /// `P*_Change`, Eq. (9).
    pub change: f64,
    /// `P*_Keep`, Eq. (8).
    pub keep: f64,
}

/// Every intermediate value of one payoff evaluation, for inspection.
///
/// Leader terms are `None` when there is no leader; the payoffs then use the
/// limit of a leader infinitely far ahead (its usmht term is 0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PayoffTrace {
    /// `PTH_Lag^MA`, s.
    pub pth_lag_merger: f64,
    /// `PTH_Lag^Lead`, s.
    pub pth_lag_leader: Option<f64>,
    /// `PTH_MA^Lead`, s.
    pub pth_merger_leader: Option<f64>,
    /// `PTH_MA^Lag`, s.
    pub pth_merger_lag: f64,
    /// Lateral distance merger-lag `|d_MA - d_Lag|`, m.
    pub dy_m: f64,
    /// Merger's remaining ramp length `max(ramp_end_s - s_MA, 0)`, m.
    pub dx_ramp_m: f64,
    /// `s_lat`, Eq. (6).
    pub s_lat: f64,
    /// `s_ramp`, Eq. (7).
    pub s_ramp: f64,
    /// `Psi_Lag,MA`.
    pub psi_lag_merger: f64,
    /// `Psi_Lag,Lead`.
    pub psi_lag_leader: Option<f64>,
    /// `Psi_MA,Lead`.
    pub psi_merger_leader: Option<f64>,
    /// `Psi_MA,Lag`.
    pub psi_merger_lag: f64,
    /// The payoffs built from these values.
    pub payoffs: ActionPayoffs,
}

/// The time scale of the ramp-yield extension, s: the remaining ramp below
/// which, in SUMO merges, yield behind is the most frequent label
/// (docs/results/CALIBRATION.md, "Why the global fit collapses onto the prior").
pub const RAMP_YIELD_TIME_S: f64 = 2.0;

/// The rate scale of the leader-rate extension, s/s: the opening rate of
/// the lag's time gap to its leader at which, in SUMO merges, yield behind
/// and gap closing take the majority from do nothing (docs/results/CALIBRATION.md, "What
/// the lag's approach to its leader says").
pub const LEADER_RATE_SCALE: f64 = 0.1;

/// The payoff functions of one parameter set, with every usmht shift solved.
#[derive(Debug, Clone, Copy)]
pub struct PayoffModel {
    tau: f64,
    phi6: f64,
    ramp_yield: f64,
    leader_rate: f64,
    yb: Usmht,
    ya: Usmht,
    lead: Usmht,
    lat: Usmht,
    ramp: Usmht,
    block: Usmht,
    merger_lag: Usmht,
}

impl PayoffModel {
    /// Validates `params` and precomputes the seven usmht shifts.
    pub fn new(params: &MrLdmParams) -> Result<Self, ModelError> {
        params.validate()?;
        Ok(Self {
            tau: params.tau,
            phi6: params.phi6,
            ramp_yield: params.ramp_yield,
            leader_rate: params.leader_rate,
            yb: Usmht::new(params.phi1, 1.0)?,
            ya: Usmht::new(params.phi2, 1.0)?,
            lead: Usmht::new(params.phi3, 1.0)?,
            lat: Usmht::new(params.phi4, URGENCY_D)?,
            ramp: Usmht::new(params.phi5, URGENCY_D)?,
            block: Usmht::new(params.phi7, 1.0)?,
            merger_lag: Usmht::new(params.phi8, 1.0)?,
        })
    }

    /// `s_lat = usmht(dy, phi4, 1000, 1) + 1`, Eq. (6).
    #[inline]
    pub fn s_lat(&self, dy_m: f64) -> f64 {
        self.lat.eval(dy_m, 1.0) + 1.0
    }

    /// `s_ramp = usmht(dx_ramp / v_MA, phi5, 1000, 1) + 1`, Eq. (7), with the
    /// merger's speed floored at [`SPEED_FLOOR_MPS`].
    #[inline]
    pub fn s_ramp(&self, dx_ramp_m: f64, v_merger: f64) -> f64 {
        self.ramp.eval(dx_ramp_m / v_merger.max(SPEED_FLOOR_MPS), 1.0) + 1.0
    }

    /// `Q*_YB = usmht(Psi_Lag,MA, phi1, 1, 1)`, Eq. (2).
    #[inline]
    pub fn q_yield_behind(&self, psi_lag_merger: f64) -> f64 {
        self.yb.eval(psi_lag_merger, 1.0)
    }

    /// The ramp-yield extension's term of the yield-behind payoff,
    /// `ramp_yield * exp(-t_ramp / RAMP_YIELD_TIME_S)` with `t_ramp =
    /// dx_ramp / max(v_MA, SPEED_FLOOR_MPS)`; 0 for the paper's model
    /// (`ramp_yield = 0`). In `[0, ramp_yield]`: the exponent is never
    /// positive.
    #[inline]
    pub fn ramp_yield_term(&self, dx_ramp_m: f64, v_merger: f64) -> f64 {
        if self.ramp_yield == 0.0 {
            return 0.0;
        }
        let t_ramp = dx_ramp_m.max(0.0) / v_merger.max(SPEED_FLOOR_MPS);
        self.ramp_yield * (-t_ramp / RAMP_YIELD_TIME_S).exp()
    }

    /// The leader-rate extension's terms `(yield behind, yield ahead)`:
    /// with `r = (v_Lead - v_Lag) / max(v_Lag, SPEED_FLOOR_MPS)`, the rate
    /// at which the lag's time gap to its leader opens at constant speeds,
    /// and `x = tanh(r / LEADER_RATE_SCALE)`: `leader_rate * max(x, 0)` for
    /// yield behind (the lag is falling back) and `leader_rate * max(-x, 0)`
    /// for yield ahead (it is closing up). Each in `[0, leader_rate]`; both
    /// 0 without a leader and for the paper's model (`leader_rate = 0`).
    #[inline]
    pub fn leader_rate_terms(&self, lag: &Kinematics, leader: Option<&Kinematics>) -> (f64, f64) {
        match leader {
            Some(l) if self.leader_rate != 0.0 => {
                let r = (l.v - lag.v) / lag.v.max(SPEED_FLOOR_MPS);
                let x = (r / LEADER_RATE_SCALE).tanh();
                (self.leader_rate * x.max(0.0), self.leader_rate * (-x).max(0.0))
            }
            _ => (0.0, 0.0),
        }
    }

    /// `Q*_YA = usmht(Psi_Lag,MA, phi2, 1, -1) - usmht(Psi_Lag,Lead, phi3, 1, 1)`,
    /// Eq. (3); without a leader the second term is its limit, 0.
    #[inline]
    pub fn q_yield_ahead(&self, psi_lag_merger: f64, psi_lag_leader: Option<f64>) -> f64 {
        self.ya.eval(psi_lag_merger, -1.0) - psi_lag_leader.map_or(0.0, |p| self.lead.eval(p, 1.0))
    }

    /// `Q*_DN = phi6`, Eq. (4).
    #[inline]
    pub fn q_do_nothing(&self) -> f64 {
        self.phi6
    }

    /// `Q*_Bk = usmht(Psi_Lag,MA, phi7, 1, 1)`, Eq. (5).
    #[inline]
    pub fn q_block(&self, psi_lag_merger: f64) -> f64 {
        self.block.eval(psi_lag_merger, 1.0)
    }

    /// `P*_Keep = 0.5 (usmht(Psi_MA,Lead, phi1, 1, 1) + usmht(Psi_MA,Lag, phi8, 1, -1))`,
    /// Eq. (8); without a leader the first term is its limit, 0.
    #[inline]
    pub fn p_keep(&self, psi_merger_leader: Option<f64>, psi_merger_lag: f64) -> f64 {
        0.5 * (psi_merger_leader.map_or(0.0, |p| self.yb.eval(p, 1.0)) + self.merger_lag.eval(psi_merger_lag, -1.0))
    }

    /// `P*_Change = -P*_Keep + (s0 + v_MA T) / dx_ramp`, Eq. (9), with
    /// `dx_ramp` floored at [`RAMP_DISTANCE_FLOOR_M`].
    #[inline]
    pub fn p_change(&self, p_keep: f64, v_merger: f64, dx_ramp_m: f64, spacing: &MergerSpacing) -> f64 {
        -p_keep + (spacing.s0_m + v_merger.max(0.0) * spacing.time_headway_s) / dx_ramp_m.max(RAMP_DISTANCE_FLOOR_M)
    }

    /// All payoffs with their intermediate values.
    ///
    /// Pure and allocation-free. Finite for every finite state and any
    /// `spacing` with finite fields: `s_lat, s_ramp` lie in `[1, 2]`, every
    /// usmht in `[-1, 1]`, and the ramp distance is floored.
    pub fn evaluate(&self, state: &GameState, spacing: &MergerSpacing) -> PayoffTrace {
        let GameState { lag, merger, leader, ramp_end_s } = *state;
        let tau = self.tau;
        let pth_lag_merger = pth(&lag, &merger, tau);
        let pth_merger_lag = pth(&merger, &lag, tau);
        let pth_lag_leader = leader.map(|l| pth(&lag, &l, tau));
        let pth_merger_leader = leader.map(|l| pth(&merger, &l, tau));

        let dy_m = (merger.d - lag.d).abs();
        let dx_ramp_m = (ramp_end_s - merger.s).max(0.0);
        let s_lat = self.s_lat(dy_m);
        let s_ramp = self.s_ramp(dx_ramp_m, merger.v);
        let scale = s_lat * s_ramp;
        let psi = |p: f64| p / scale;
        let psi_lag_merger = psi(pth_lag_merger);
        let psi_merger_lag = psi(pth_merger_lag);
        let psi_lag_leader = pth_lag_leader.map(psi);
        let psi_merger_leader = pth_merger_leader.map(psi);

        let keep = self.p_keep(psi_merger_leader, psi_merger_lag);
        let (rate_yb, rate_ya) = self.leader_rate_terms(&lag, leader.as_ref());
        let payoffs = ActionPayoffs {
            yield_behind: self.q_yield_behind(psi_lag_merger) + self.ramp_yield_term(dx_ramp_m, merger.v) + rate_yb,
            yield_ahead: self.q_yield_ahead(psi_lag_merger, psi_lag_leader) + rate_ya,
            block: self.q_block(psi_lag_merger),
            do_nothing: self.q_do_nothing(),
            change: self.p_change(keep, merger.v, dx_ramp_m, spacing),
            keep,
        };

        PayoffTrace {
            pth_lag_merger,
            pth_lag_leader,
            pth_merger_leader,
            pth_merger_lag,
            dy_m,
            dx_ramp_m,
            s_lat,
            s_ramp,
            psi_lag_merger,
            psi_lag_leader,
            psi_merger_leader,
            psi_merger_lag,
            payoffs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(dx: f64, leader: Option<f64>) -> GameState {
        GameState {
            lag: Kinematics { s: 0.0, d: 0.0, v: 25.0 },
            merger: Kinematics { s: dx, d: 3.5, v: 22.0 },
            leader: leader.map(|s| Kinematics { s, d: 0.0, v: 25.0 }),
            ramp_end_s: 250.0,
        }
    }

    const SPACING: MergerSpacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };

    #[test]
    fn the_ramp_yield_extension_is_off_by_default_and_grows_near_the_ramp_end() {
        let p = MrLdmParams::default();
        let off = PayoffModel::new(&p).unwrap();
        let on = PayoffModel::new(&MrLdmParams { ramp_yield: 0.5, ..p }).unwrap();
        for dx in [30.0, 200.0, 245.0] {
            let st = state(dx, Some(300.0));
            let (a, b) = (off.evaluate(&st, &SPACING).payoffs, on.evaluate(&st, &SPACING).payoffs);
            // By hand: 0.5 exp(-(250 - dx) / 22 / 2).
            let want = 0.5 * (-(250.0 - dx) / 22.0 / RAMP_YIELD_TIME_S).exp();
            assert!((b.yield_behind - a.yield_behind - want).abs() < 1e-12, "dx {dx}");
            assert_eq!((a.yield_ahead, a.block, a.do_nothing), (b.yield_ahead, b.block, b.do_nothing));
        }
        assert_eq!(off.ramp_yield_term(0.0, 0.0), 0.0);
        assert_eq!(on.ramp_yield_term(0.0, 0.0), 0.5, "at the ramp end, standing: the whole weight");
        assert!(on.ramp_yield_term(1e9, 30.0) >= 0.0);
        assert!(MrLdmParams { ramp_yield: -0.1, ..p }.validate().is_err());
        assert!(MrLdmParams { ramp_yield: f64::NAN, ..p }.validate().is_err());
    }

    #[test]
    fn the_leader_rate_extension_is_off_by_default_and_follows_the_approach_rate() {
        let p = MrLdmParams::default();
        let off = PayoffModel::new(&p).unwrap();
        let on = PayoffModel::new(&MrLdmParams { leader_rate: 0.8, ..p }).unwrap();
        // The leader at 25 m/s; the lag slower (falling back), level, faster (closing up).
        for (v_lag, yb, ya) in [
            (20.0, 0.8 * (0.25f64 / 0.1).tanh(), 0.0),
            (25.0, 0.0, 0.0),
            (30.0, 0.0, 0.8 * (5.0f64 / 30.0 / 0.1).tanh()),
        ] {
            let mut st = state(30.0, Some(80.0));
            st.lag.v = v_lag;
            let (a, b) = (off.evaluate(&st, &SPACING).payoffs, on.evaluate(&st, &SPACING).payoffs);
            assert!((b.yield_behind - a.yield_behind - yb).abs() < 1e-12, "v_lag {v_lag}");
            assert!((b.yield_ahead - a.yield_ahead - ya).abs() < 1e-12, "v_lag {v_lag}");
            assert_eq!((a.block, a.do_nothing, a.change, a.keep), (b.block, b.do_nothing, b.change, b.keep));
        }
        // Bounded by the weight, 0 without a leader, finite for a standing lag.
        let lag = Kinematics { s: 0.0, d: 0.0, v: 0.0 };
        let fast = Kinematics { s: 50.0, d: 0.0, v: 1e9 };
        let (yb, ya) = on.leader_rate_terms(&lag, Some(&fast));
        assert!(yb <= 0.8 && yb > 0.79 && ya == 0.0, "{yb} {ya}");
        assert_eq!(on.leader_rate_terms(&lag, None), (0.0, 0.0));
        assert_eq!(off.leader_rate_terms(&lag, Some(&fast)), (0.0, 0.0));
        assert!(MrLdmParams { leader_rate: -0.1, ..p }.validate().is_err());
        assert!(MrLdmParams { leader_rate: f64::INFINITY, ..p }.validate().is_err());
    }

    #[test]
    fn matches_the_equations_by_hand() {
        let p = MrLdmParams::default();
        let m = PayoffModel::new(&p).unwrap();
        let st = state(30.0, Some(80.0));
        let t = m.evaluate(&st, &SPACING);
        let f = |c: f64, d: f64, x: f64, r: f64| Usmht::new(c, d).unwrap().eval(x, r);
        let pth_lm = (30.0 + p.tau * (22.0 - 25.0)) / 25.0;
        let s_lat = f(p.phi4, 1000.0, 3.5, 1.0) + 1.0;
        let s_ramp = f(p.phi5, 1000.0, 220.0 / 22.0, 1.0) + 1.0;
        let psi_lm = pth_lm / (s_lat * s_ramp);
        let psi_ll = (80.0 / 25.0) / (s_lat * s_ramp);
        let psi_ml = ((50.0 + p.tau * 3.0) / 22.0) / (s_lat * s_ramp);
        let psi_mg = ((-30.0 + p.tau * 3.0) / 22.0) / (s_lat * s_ramp);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * (1.0 + b.abs());
        assert!(close(t.payoffs.yield_behind, f(p.phi1, 1.0, psi_lm, 1.0)));
        assert!(close(t.payoffs.yield_ahead, f(p.phi2, 1.0, psi_lm, -1.0) - f(p.phi3, 1.0, psi_ll, 1.0)));
        assert!(close(t.payoffs.block, f(p.phi7, 1.0, psi_lm, 1.0)));
        assert_eq!(t.payoffs.do_nothing, p.phi6);
        let keep = 0.5 * (f(p.phi1, 1.0, psi_ml, 1.0) + f(p.phi8, 1.0, psi_mg, -1.0));
        assert!(close(t.payoffs.keep, keep));
        assert!(close(t.payoffs.change, -keep + (2.0 + 22.0 * 1.5) / 220.0));
    }

    #[test]
    fn no_leader_is_the_far_leader_limit() {
        let m = PayoffModel::new(&MrLdmParams::default()).unwrap();
        let none = m.evaluate(&state(30.0, None), &SPACING).payoffs;
        let far = m.evaluate(&state(30.0, Some(1e9)), &SPACING).payoffs;
        assert!((none.yield_ahead - far.yield_ahead).abs() < 1e-12);
        assert!((none.keep - far.keep).abs() < 1e-12);
    }

    #[test]
    fn extreme_states_stay_finite() {
        let m = PayoffModel::new(&MrLdmParams::default()).unwrap();
        for dx in [-1e6, -1.0, 0.0, 1e-9, 1e6] {
            for v in [0.0, 1e-12, 80.0] {
                for ramp in [-1e6, 0.0, 1e6] {
                    let mut st = state(dx, Some(dx + 10.0));
                    st.lag.v = v;
                    st.merger.v = v;
                    st.ramp_end_s = ramp;
                    let p = m.evaluate(&st, &SPACING).payoffs;
                    for x in [p.yield_behind, p.yield_ahead, p.block, p.keep, p.change] {
                        assert!(x.is_finite(), "dx={dx} v={v} ramp={ramp}: {p:?}");
                    }
                }
            }
        }
    }
}
