//! RGLC, the baseline of the paper's Table II: Kang and Rakha's repeated
//! lane-changing game (Sensors 2020, 20(6), 1554), in which the lag can only
//! yield or block.
//!
//! What the publications give and what is reconstructed here is in
//! docs/MODEL.md, section 13. In short: the merger (change lanes, wait) and
//! the lag (yield, block) play a 2x2 game at every observation; the payoffs
//! are bounded (hyperbolic tangents) functions of the gaps expected after a
//! short horizon under each pair of actions, plus a forced-merging urgency
//! for the merger; payoffs accumulate over the interaction (the repeated
//! game); the lag plays its part of a Nash equilibrium, without bounded
//! rationality. The 26 parameters are the [`RglcParams`] fields.
//!
//! The equilibria come from the same solver and selection as MR-LDM
//! ([`crate::lag::nash`]): the 2x2 game is embedded in the 2x4 one with
//! the two extra lag columns strictly dominated, so they are never played.

use serde::{Deserialize, Serialize};

use crate::lag::nash::{self, Equilibrium};
use crate::lag::payoffs::RAMP_DISTANCE_FLOOR_M;
use crate::lag::pth::SPEED_FLOOR_MPS;
use crate::lag::{Game, LagAction, ModelError};

/// Declares the parameter struct once: each field with its default, its
/// calibration bounds and its valid range.
macro_rules! rglc_params {
    ($( $(#[doc = $doc:literal])* $name:ident = $default:expr, search [$lo:expr, $hi:expr], valid [$vlo:expr, $vhi:expr]; )*) => {
        /// The RGLC parameters (docs/MODEL.md, section 13). Every field has a
        /// default, so a TOML table may name only what it changes.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct RglcParams {
            $( $(#[doc = $doc])* pub $name: f64, )*
        }

        impl Default for RglcParams {
            fn default() -> Self {
                Self { $( $name: $default, )* }
            }
        }

        impl RglcParams {
            /// The parameter names, in the order of [`RglcParams::values`].
            pub const NAMES: &'static [&'static str] = &[$( stringify!($name) ),*];
            /// Lower calibration bounds, same order.
            pub const LOWER: &'static [f64] = &[$( $lo ),*];
            /// Upper calibration bounds, same order.
            pub const UPPER: &'static [f64] = &[$( $hi ),*];

            /// All values, in [`RglcParams::NAMES`] order.
            pub fn values(&self) -> Vec<f64> {
                vec![$( self.$name ),*]
            }

            /// `self` with the values of `x` (in [`RglcParams::NAMES`] order;
            /// missing trailing values keep `self`'s).
            pub fn with_values(&self, x: &[f64]) -> Self {
                let mut it = x.iter().copied();
                Self { $( $name: it.next().unwrap_or(self.$name), )* }
            }

            /// Checks every field; the error names the field and its range.
            pub fn validate(&self) -> Result<(), ModelError> {
                $(
                    // A NaN fails the range test.
                    if !($vlo..=$vhi).contains(&self.$name) {
                        return Err(ModelError::param(
                            stringify!($name),
                            self.$name,
                            concat!("must be in [", stringify!($vlo), ", ", stringify!($vhi), "]"),
                        ));
                    }
                )*
                Ok(())
            }
        }
    };
}

rglc_params! {
    /// Prediction horizon of the expected gaps, s.
    horizon_s = 2.0, search [0.0, 6.0], valid [0.0, 60.0];
    /// The merger's anticipated acceleration when it changes lanes, m/s².
    a_change = 0.5, search [-3.0, 3.0], valid [-20.0, 20.0];
    /// The merger's anticipated acceleration when it waits, m/s².
    a_wait = -1.0, search [-4.0, 2.0], valid [-20.0, 20.0];
    /// The lag's anticipated acceleration when it yields, m/s².
    a_yield = -2.0, search [-4.0, 0.0], valid [-20.0, 20.0];
    /// The lag's anticipated acceleration when it blocks, m/s².
    a_block = 1.0, search [0.0, 3.0], valid [-20.0, 20.0];
    /// Rear-gap safety: the gap (m) at which the safety payoff is 0.
    rear_gap_m = 5.0, search [-10.0, 30.0], valid [-1000.0, 1000.0];
    /// Rear-gap safety: the gap scale of the tanh, m.
    rear_scale_m = 10.0, search [1.0, 40.0], valid [0.01, 1000.0];
    /// Front-gap safety: the gap (m) at which the safety payoff is 0.
    front_gap_m = 5.0, search [-10.0, 30.0], valid [-1000.0, 1000.0];
    /// Front-gap safety: the gap scale of the tanh, m.
    front_scale_m = 10.0, search [1.0, 40.0], valid [0.01, 1000.0];
    /// Forced merging: the remaining ramp, in seconds of the merger's travel,
    /// at which the urgency is tanh(1) ≈ 0.76.
    forced_time_s = 3.0, search [0.1, 10.0], valid [0.001, 1000.0];
    /// Merger, change against yield: weight of the rear-gap safety.
    sv_rear_yield = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against yield: weight of the front-gap safety.
    sv_front_yield = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against yield: weight of the forced-merging urgency.
    sv_forced_yield = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against yield: constant.
    sv_const_yield = -1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against block: weight of the rear-gap safety.
    sv_rear_block = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against block: weight of the front-gap safety.
    sv_front_block = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against block: weight of the forced-merging urgency.
    sv_forced_block = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Merger, change against block: constant.
    sv_const_block = -1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, yield against change: weight of the safety of its gap to the merger.
    lv_rear_change_yield = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, block against change: weight of the safety of its gap to the merger.
    lv_rear_change_block = 1.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, yield against wait: weight of the safety of its gap to the merger.
    lv_rear_wait_yield = 0.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, block against wait: weight of the safety of its gap to the merger.
    lv_rear_wait_block = 0.0, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, yield: weight of the safety of its gap to its own leader.
    lv_front_yield = 0.5, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, block: weight of the safety of its gap to its own leader.
    lv_front_block = 0.5, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Lag, block: constant (what keeping its speed is worth).
    lv_block = 0.2, search [-3.0, 3.0], valid [-1000.0, 1000.0];
    /// Repeated game: time constant of the accumulated payoffs, s (0: every
    /// observation is a one-shot game).
    memory_s = 1.0, search [0.0, 10.0], valid [0.0, 3600.0];
}

/// What RGLC reads of one observation: speeds and bumper-to-bumper gaps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RglcState {
    /// The lag's speed, m/s.
    pub lag_v: f64,
    /// The merger's speed, m/s.
    pub merger_v: f64,
    /// Merger rear bumper minus lag front bumper, m (negative when the
    /// merger is not yet ahead of the lag).
    pub lag_gap_m: f64,
    /// The leader (the vehicle ahead of the lag other than the merger): its
    /// speed, its gap to the merger's front and to the lag's front, m.
    pub leader: Option<LeaderGaps>,
    /// The merger's remaining ramp, m (negative past its end).
    pub remaining_m: f64,
}

/// The leader as RGLC sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LeaderGaps {
    /// Its speed, m/s.
    pub v: f64,
    /// Leader rear bumper minus merger front bumper, m.
    pub merger_gap_m: f64,
    /// Leader rear bumper minus lag front bumper, m.
    pub lag_gap_m: f64,
}

impl RglcState {
    /// The first non-finite field, named, or `Ok`.
    pub fn validate(&self) -> Result<(), ModelError> {
        let l = self.leader.unwrap_or(LeaderGaps { v: 0.0, merger_gap_m: 0.0, lag_gap_m: 0.0 });
        let fields = [
            ("lag", "v", self.lag_v),
            ("merger", "v", self.merger_v),
            ("lag", "gap", self.lag_gap_m),
            ("merger", "remaining", self.remaining_m),
            ("leader", "v", l.v),
            ("leader", "merger_gap", l.merger_gap_m),
            ("leader", "lag_gap", l.lag_gap_m),
        ];
        match fields.into_iter().find(|(_, _, v)| !v.is_finite()) {
            Some((vehicle, field, value)) => Err(ModelError::State { vehicle, field, value }),
            None => Ok(()),
        }
    }
}

/// One stage game: rows the merger's actions (change, wait), columns the
/// lag's (yield, block).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StageGame {
    /// The merger's payoffs.
    pub merger: [[f64; 2]; 2],
    /// The lag's payoffs.
    pub lag: [[f64; 2]; 2],
}

impl StageGame {
    /// `self * rho + other`, cell by cell.
    fn accumulate(&self, rho: f64, other: &StageGame) -> StageGame {
        let f = |a: [[f64; 2]; 2], b: [[f64; 2]; 2]| -> [[f64; 2]; 2] {
            core::array::from_fn(|i| core::array::from_fn(|j| rho * a[i][j] + b[i][j]))
        };
        StageGame { merger: f(self.merger, other.merger), lag: f(self.lag, other.lag) }
    }

    /// The 2x4 game of [`crate::lag::nash`]: yield in the yield-behind
    /// column, block in the block column, and the other two lag columns
    /// worth one less to the lag than its worst real cell, so strictly
    /// dominated (the merger's payoffs there are 0 and never matter).
    pub fn embed(&self) -> Game {
        let worst = self.lag.iter().flatten().fold(f64::INFINITY, |m, &x| m.min(x)) - 1.0;
        let (yb, bk) = (LagAction::YieldBehind.index(), LagAction::Block.index());
        let mut game = Game { p: [[0.0; 4]; 2], q: [[worst; 4]; 2] };
        for i in 0..2 {
            game.p[i][yb] = self.merger[i][YIELD];
            game.p[i][bk] = self.merger[i][BLOCK];
            game.q[i][yb] = self.lag[i][YIELD];
            game.q[i][bk] = self.lag[i][BLOCK];
        }
        game
    }
}

const CHANGE: usize = 0;
const WAIT: usize = 1;
const YIELD: usize = 0;
const BLOCK: usize = 1;

/// What one lag carries from one observation to the next: the accumulated
/// payoffs and the equilibrium it played.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RglcHistory {
    accumulated: Option<(f64, StageGame)>,
    previous: Option<Equilibrium>,
}

/// A validated RGLC parameter set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rglc {
    params: RglcParams,
}

/// Speeds above this (m/s) are taken as this in the expected gaps: no road
/// vehicle is faster, and it keeps `v²` and `v h` far from overflow.
const MAX_SPEED_MPS: f64 = 1e3;

/// Distance travelled in `h` seconds from speed `v` at constant acceleration
/// `a`, stopping at standstill instead of reversing.
fn travel(v: f64, a: f64, h: f64) -> f64 {
    let v = v.clamp(0.0, MAX_SPEED_MPS);
    if a < 0.0 && v + a * h < 0.0 {
        v * v / (-2.0 * a)
    } else {
        v * h + 0.5 * a * h * h
    }
}

impl Rglc {
    /// Validates `params`.
    pub fn new(params: RglcParams) -> Result<Self, ModelError> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &RglcParams {
        &self.params
    }

    /// The stage game of one observation (docs/MODEL.md, Eqs. R1-R6). Finite
    /// for every finite state: every factor is a tanh or 1.
    pub fn stage(&self, s: &RglcState) -> StageGame {
        let p = &self.params;
        let h = p.horizon_s;
        let merger_a = [p.a_change, p.a_wait];
        let lag_a = [p.a_yield, p.a_block];
        let rear = |g: f64| ((g - p.rear_gap_m) / p.rear_scale_m).tanh();
        let front = |g: f64| ((g - p.front_gap_m) / p.front_scale_m).tanh();
        // Expected gap lag -> merger after the horizon, per action pair.
        let lag_gap =
            |i: usize, j: usize| s.lag_gap_m + travel(s.merger_v, merger_a[i], h) - travel(s.lag_v, lag_a[j], h);
        // Without a leader, the limit of one infinitely far ahead: safety 1.
        let merger_front =
            s.leader.map_or(1.0, |l| front(l.merger_gap_m + travel(l.v, 0.0, h) - travel(s.merger_v, p.a_change, h)));
        let lag_front = |j: usize| {
            s.leader.map_or(1.0, |l| front(l.lag_gap_m + travel(l.v, 0.0, h) - travel(s.lag_v, lag_a[j], h)))
        };
        let forced =
            (p.forced_time_s * s.merger_v.max(SPEED_FLOOR_MPS) / s.remaining_m.max(RAMP_DISTANCE_FLOOR_M)).tanh();

        let sv = [
            (p.sv_rear_yield, p.sv_front_yield, p.sv_forced_yield, p.sv_const_yield),
            (p.sv_rear_block, p.sv_front_block, p.sv_forced_block, p.sv_const_block),
        ];
        let mut g = StageGame::default();
        for j in [YIELD, BLOCK] {
            let (w_rear, w_front, w_forced, c) = sv[j];
            g.merger[CHANGE][j] = w_rear * rear(lag_gap(CHANGE, j)) + w_front * merger_front + w_forced * forced + c;
            // Waiting is the merger's reference: 0.
            g.merger[WAIT][j] = 0.0;
        }
        let lv_rear = [[p.lv_rear_change_yield, p.lv_rear_change_block], [p.lv_rear_wait_yield, p.lv_rear_wait_block]];
        let lv_front = [p.lv_front_yield, p.lv_front_block];
        for i in [CHANGE, WAIT] {
            for j in [YIELD, BLOCK] {
                g.lag[i][j] = lv_rear[i][j] * rear(lag_gap(i, j)) + lv_front[j] * lag_front(j);
            }
            g.lag[i][BLOCK] += p.lv_block;
        }
        g
    }

    /// One observation at time `t_s` of a lag's interaction: the stage game
    /// is added to the accumulated payoffs (decayed by `exp(-dt / memory_s)`;
    /// a time that does not advance starts afresh), and the lag plays its part
    /// of the selected Nash equilibrium. Returns the probabilities in MR-LDM's
    /// order `[yield behind, yield ahead, block, do nothing]`: yield is
    /// reported as yield behind, block as block, the other two are always 0.
    pub fn step(&self, t_s: f64, state: &RglcState, history: &mut RglcHistory) -> Result<[f64; 4], ModelError> {
        state.validate()?;
        if !t_s.is_finite() {
            return Err(ModelError::State { vehicle: "road", field: "t", value: t_s });
        }
        let stage = self.stage(state);
        let game = match history.accumulated {
            Some((t0, acc)) if t_s > t0 && self.params.memory_s > 0.0 => {
                acc.accumulate((-(t_s - t0) / self.params.memory_s).exp(), &stage)
            }
            _ => stage,
        };
        history.accumulated = Some((t_s, game));
        let embedded = game.embed();
        let eqs = nash::equilibria(&embedded);
        let selected = nash::select(&embedded, eqs.as_slice(), history.previous.as_ref());
        let eq = eqs.as_slice().get(selected).copied().unwrap_or_default();
        history.previous = Some(eq);
        let (yb, bk) = (LagAction::YieldBehind.index(), LagAction::Block.index());
        let mut q = [0.0; 4];
        q[yb] = eq.q[yb];
        q[bk] = eq.q[bk];
        Ok(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(lag_gap_m: f64, remaining_m: f64) -> RglcState {
        RglcState {
            lag_v: 25.0,
            merger_v: 22.0,
            lag_gap_m,
            leader: Some(LeaderGaps { v: 24.0, merger_gap_m: 30.0, lag_gap_m: 60.0 }),
            remaining_m,
        }
    }

    #[test]
    fn there_are_26_parameters_and_the_defaults_are_valid_and_inside_the_search_bounds() {
        let p = RglcParams::default();
        p.validate().unwrap();
        assert_eq!(RglcParams::NAMES.len(), 26);
        assert_eq!(p.values().len(), 26);
        for (k, v) in p.values().iter().enumerate() {
            assert!((RglcParams::LOWER[k]..=RglcParams::UPPER[k]).contains(v), "{}", RglcParams::NAMES[k]);
        }
        let x: Vec<f64> = (0..26).map(|k| k as f64 * 0.01).collect();
        assert_eq!(p.with_values(&x).values(), x);
    }

    #[test]
    fn bad_parameters_name_their_field() {
        for (set, name) in [
            ((|p: &mut RglcParams| p.rear_scale_m = 0.0) as fn(&mut RglcParams), "rear_scale_m"),
            (|p| p.horizon_s = f64::NAN, "horizon_s"),
            (|p| p.memory_s = -1.0, "memory_s"),
            (|p| p.lv_block = f64::INFINITY, "lv_block"),
        ] {
            let mut p = RglcParams::default();
            set(&mut p);
            let e = Rglc::new(p).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let e = toml::from_str::<RglcParams>("phi1 = 2.0").unwrap_err().to_string();
        assert!(e.contains("phi1"), "{e}");
        let p: RglcParams = toml::from_str("a_yield = -3.0").unwrap();
        assert_eq!(p.a_yield, -3.0);
        assert_eq!(p.a_block, RglcParams::default().a_block);
    }

    #[test]
    fn travel_stops_instead_of_reversing() {
        assert_eq!(travel(10.0, -2.0, 10.0), 25.0);
        assert_eq!(travel(10.0, -2.0, 2.0), 16.0);
        assert_eq!(travel(0.0, -3.0, 5.0), 0.0);
        assert_eq!(travel(-1.0, 1.0, 2.0), 2.0);
        assert_eq!(travel(1e300, 0.0, 1.0), MAX_SPEED_MPS);
    }

    #[test]
    fn the_probabilities_are_a_distribution_over_yield_and_block_only() {
        let m = Rglc::new(RglcParams::default()).unwrap();
        for gap in [-30.0, -5.0, 0.0, 3.0, 10.0, 40.0] {
            for remaining in [-10.0, 0.0, 5.0, 50.0, 300.0] {
                let q = m.step(0.0, &state(gap, remaining), &mut RglcHistory::default()).unwrap();
                assert_eq!(q[LagAction::YieldAhead.index()], 0.0);
                assert_eq!(q[LagAction::DoNothing.index()], 0.0);
                assert!((q.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{q:?}");
                assert!(q.iter().all(|x| (0.0..=1.0 + 1e-12).contains(x)), "{q:?}");
            }
        }
    }

    #[test]
    fn the_lag_plays_a_nash_equilibrium_of_the_stage_game() {
        let m = Rglc::new(RglcParams { memory_s: 0.0, ..RglcParams::default() }).unwrap();
        for gap in [-20.0, 0.0, 6.0, 25.0] {
            let s = state(gap, 40.0);
            let mut h = RglcHistory::default();
            m.step(0.0, &s, &mut h).unwrap();
            let game = m.stage(&s).embed();
            assert!(nash::is_equilibrium(&game, &h.previous.unwrap(), 1e-9));
        }
    }

    #[test]
    fn a_lag_close_behind_an_urgent_merger_yields_more_than_one_far_behind() {
        // With the defaults the lag yields to protect a short gap and blocks
        // when the gap is comfortable (RGLC has no do nothing).
        let m = Rglc::new(RglcParams { memory_s: 0.0, ..RglcParams::default() }).unwrap();
        let yb = LagAction::YieldBehind.index();
        let close = m.step(0.0, &state(2.0, 20.0), &mut RglcHistory::default()).unwrap()[yb];
        let far = m.step(0.0, &state(40.0, 20.0), &mut RglcHistory::default()).unwrap()[yb];
        assert!(close > far, "close {close}, far {far}");
    }

    #[test]
    fn memory_accumulates_and_zero_memory_is_a_one_shot_game() {
        let a = state(2.0, 20.0);
        let b = state(40.0, 20.0);
        let one_shot = Rglc::new(RglcParams { memory_s: 0.0, ..RglcParams::default() }).unwrap();
        let mut h = RglcHistory::default();
        one_shot.step(0.0, &a, &mut h).unwrap();
        let q = one_shot.step(0.1, &b, &mut h).unwrap();
        assert_eq!(q, one_shot.step(0.0, &b, &mut RglcHistory::default()).unwrap());

        let repeated = Rglc::new(RglcParams { memory_s: 5.0, ..RglcParams::default() }).unwrap();
        let mut h = RglcHistory::default();
        repeated.step(0.0, &a, &mut h).unwrap();
        let (_, acc) = h.accumulated.unwrap();
        repeated.step(0.1, &b, &mut h).unwrap();
        let (t, acc2) = h.accumulated.unwrap();
        assert_eq!(t, 0.1);
        let rho = (-0.1_f64 / 5.0).exp();
        let expect = acc.accumulate(rho, &repeated.stage(&b));
        assert_eq!(acc2, expect);
        // Time going backwards starts afresh.
        repeated.step(0.05, &b, &mut h).unwrap();
        assert_eq!(h.accumulated.unwrap().1, repeated.stage(&b));
    }

    #[test]
    fn extreme_but_finite_states_give_finite_payoffs_and_bad_states_are_refused() {
        let m = Rglc::new(RglcParams::default()).unwrap();
        let mut s = state(1e12, -1e12);
        s.lag_v = 0.0;
        s.merger_v = 0.0;
        s.leader = None;
        let g = m.stage(&s);
        assert!(g.merger.iter().chain(g.lag.iter()).flatten().all(|x| x.is_finite()));
        let huge = RglcState {
            lag_v: 1e300,
            merger_v: 1e300,
            lag_gap_m: -1e308,
            leader: Some(LeaderGaps { v: 1e300, merger_gap_m: 1e308, lag_gap_m: -1e308 }),
            remaining_m: 1e-300,
        };
        let g = m.stage(&huge);
        assert!(g.merger.iter().chain(g.lag.iter()).flatten().all(|x| x.is_finite()), "{g:?}");
        m.step(0.0, &s, &mut RglcHistory::default()).unwrap();
        s.lag_v = f64::NAN;
        let e = m.step(0.0, &s, &mut RglcHistory::default()).unwrap_err().to_string();
        assert!(e.contains("lag.v"), "{e}");
        let e = m.step(f64::INFINITY, &state(0.0, 1.0), &mut RglcHistory::default()).unwrap_err().to_string();
        assert!(e.contains("road.t"), "{e}");
    }

    #[test]
    fn ties_are_broken_deterministically() {
        // All weights zero: every profile is an equilibrium; the answer is
        // the same every time and still a distribution.
        let zero = RglcParams::default().with_values(&[0.0; 26]);
        let zero = RglcParams { rear_scale_m: 1.0, front_scale_m: 1.0, forced_time_s: 1.0, ..zero };
        let m = Rglc::new(zero).unwrap();
        let q1 = m.step(0.0, &state(5.0, 50.0), &mut RglcHistory::default()).unwrap();
        let q2 = m.step(0.0, &state(5.0, 50.0), &mut RglcHistory::default()).unwrap();
        assert_eq!(q1, q2);
        assert!((q1.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
