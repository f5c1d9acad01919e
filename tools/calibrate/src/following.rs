//! Car-following calibration: the IDM parameters under which each lag,
//! replayed from its first recorded state behind the recorded vehicles
//! ahead of it, keeps the positions it kept in the data (docs/CALIBRATION.md,
//! "Car-following calibration").
//!
//! The replay is closed loop: the lag's simulated position and speed carry
//! from step to step, and only the vehicle ahead comes from the data. The
//! cost is the mean squared position error over every replayed sample, the
//! gap error (the leader is the recorded one), which does not need the
//! noisy accelerations of the data.

use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::data::{Interaction, Sample, Vehicle};
use crate::fit::{bounded, simplex_around, unbounded, SD_TOLERANCE};
use mrldm_model::dynamics::{integrate, IdmParams, LeaderGap};

/// The calibrated IDM parameters, in [`IdmParams`]' field names; `delta`
/// and `b_max_mps2` are held.
pub const NAMES: [&str; 5] = ["v0_mps", "time_headway_s", "s0_m", "a_mps2", "b_mps2"];
/// Their lower bounds.
pub const LOWER: [f64; 5] = [5.0, 0.1, 0.1, 0.1, 0.1];
/// Their upper bounds.
pub const UPPER: [f64; 5] = [60.0, 4.0, 10.0, 6.0, 8.0];
/// A merger counts as the vehicle ahead of the lag once its centre is
/// within this of the lag's, laterally, and its rear is ahead of the lag's
/// front in the data, m.
pub const IN_LANE_M: f64 = 1.0;

/// How well a parameter set replays the lags.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FollowingScore {
    /// Root mean squared position (gap) error over the replayed samples, m.
    pub rmse_gap_m: f64,
    /// Root mean squared speed error over the replayed samples, m/s.
    pub rmse_speed_mps: f64,
    /// Samples replayed (each interaction's first is the start, not scored).
    pub samples: usize,
    /// Interactions replayed.
    pub interactions: usize,
    /// Interactions whose replayed lag ran into the vehicle ahead.
    pub collisions: usize,
}

/// The vehicle ahead of the lag at a sample: its leader, or the merger once
/// it is in the lag's lane ahead of it, whichever is nearer.
fn ahead(s: &Sample) -> Option<Vehicle> {
    let merger_in_lane =
        (s.merger.kin.d - s.lag.kin.d).abs() < IN_LANE_M && s.merger.kin.s - s.merger.len > s.lag.kin.s;
    let merger = merger_in_lane.then_some(s.merger);
    match (s.leader, merger) {
        (Some(l), Some(m)) => Some(if m.kin.s < l.kin.s { m } else { l }),
        (l, m) => l.or(m),
    }
}

/// Sums of squared position and speed errors, samples, and whether the
/// replayed lag ran into the vehicle ahead, for one interaction.
fn replay(params: &IdmParams, it: &Interaction) -> (f64, f64, usize, bool) {
    let (Some(first), rest) = (it.samples.first(), it.samples.get(1..).unwrap_or_default()) else {
        return (0.0, 0.0, 0, false);
    };
    let (mut s, mut v) = (first.lag.kin.s, first.lag.kin.v);
    let (mut se_s, mut se_v, mut collided) = (0.0, 0.0, false);
    let mut previous = first;
    for sample in rest {
        let dt = sample.t - previous.t;
        let leader = ahead(previous).map(|a| LeaderGap::new(a.kin.s - a.len - s, a.kin.v));
        collided |= leader.is_some_and(|l| l.gap_m < 0.0);
        let a = params.acceleration(v, leader);
        (s, v) = integrate(s, v, a, dt);
        se_s += (s - sample.lag.kin.s).powi(2);
        se_v += (v - sample.lag.kin.v).powi(2);
        previous = sample;
    }
    (se_s, se_v, rest.len(), collided)
}

/// Replays every interaction with `params` (in parallel; the sums are
/// taken in the interactions' order, so the score is bit-reproducible).
pub fn score(params: &IdmParams, interactions: &[&Interaction]) -> FollowingScore {
    let parts: Vec<_> = interactions.par_iter().map(|it| replay(params, it)).collect();
    let (mut se_s, mut se_v, mut n, mut collisions) = (0.0, 0.0, 0, 0);
    for (a, b, k, c) in parts {
        se_s += a;
        se_v += b;
        n += k;
        collisions += usize::from(c);
    }
    let rms = |se: f64| if n > 0 { (se / n as f64).sqrt() } else { 0.0 };
    FollowingScore {
        rmse_gap_m: rms(se_s),
        rmse_speed_mps: rms(se_v),
        samples: n,
        interactions: interactions.len(),
        collisions,
    }
}

/// `base` with the calibrated fields set from `x` (in [`NAMES`] order).
pub fn with_values(base: &IdmParams, x: &[f64]) -> IdmParams {
    let mut p = *base;
    for (field, v) in
        [&mut p.v0_mps, &mut p.time_headway_s, &mut p.s0_m, &mut p.a_mps2, &mut p.b_mps2].into_iter().zip(x)
    {
        *field = *v;
    }
    p
}

/// The calibrated fields of `p`, in [`NAMES`] order.
pub fn values(p: &IdmParams) -> [f64; 5] {
    [p.v0_mps, p.time_headway_s, p.s0_m, p.a_mps2, p.b_mps2]
}

/// The search: seeded starts, each a Nelder-Mead run in the logit space of
/// the bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowingSearch {
    /// Starts: `base`, then seeded uniform draws within the bounds.
    pub starts: usize,
    /// Seed of the draws.
    pub seed: u64,
    /// Iterations per start.
    pub max_iters: u64,
}

impl Default for FollowingSearch {
    fn default() -> Self {
        Self { starts: 4, seed: 1, max_iters: 300 }
    }
}

/// A car-following calibration's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FollowingFit {
    /// The best parameters found.
    pub params: IdmParams,
    /// Their score.
    pub score: FollowingScore,
    /// The starting parameters.
    pub base_params: IdmParams,
    /// Their score.
    pub base_score: FollowingScore,
    /// Cost evaluations over all starts.
    pub evaluations: u64,
}

/// Why a car-following calibration could not run.
#[derive(Debug, thiserror::Error)]
pub enum FollowingError {
    /// No interaction has two samples.
    #[error("no interaction has two samples to replay")]
    NoData,
    /// The starting parameters are invalid.
    #[error("the starting IDM parameters: {0}")]
    Base(String),
    /// The optimiser failed.
    #[error("the optimiser: {0}")]
    Optimiser(#[from] argmin::core::Error),
}

#[derive(Clone)]
struct Cost<'a> {
    base: IdmParams,
    interactions: &'a [&'a Interaction],
}

impl Cost<'_> {
    fn params(&self, z: &[f64]) -> IdmParams {
        let x: Vec<f64> = z.iter().zip(LOWER.iter().zip(UPPER)).map(|(z, (lo, hi))| bounded(*z, *lo, hi)).collect();
        with_values(&self.base, &x)
    }
}

impl CostFunction for Cost<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, z: &Self::Param) -> Result<f64, argmin::core::Error> {
        let r = score(&self.params(z), self.interactions).rmse_gap_m;
        Ok(r * r)
    }
}

/// Calibrates the calibrated fields of `base` ([`NAMES`]) on the lags of
/// `interactions`: the lowest mean squared position error of the replay
/// over `search`'s starts.
pub fn calibrate(
    interactions: &[&Interaction],
    base: IdmParams,
    search: FollowingSearch,
) -> Result<FollowingFit, FollowingError> {
    base.validate().map_err(|e| FollowingError::Base(e.to_string()))?;
    if !interactions.iter().any(|it| it.samples.len() >= 2) {
        return Err(FollowingError::NoData);
    }
    let cost = Cost { base, interactions };
    let mut rng = ChaCha8Rng::seed_from_u64(search.seed);
    let mut starts = vec![values(&base).to_vec()];
    for _ in 1..search.starts.max(1) {
        starts.push(LOWER.iter().zip(UPPER).map(|(lo, hi)| rng.random_range(*lo..hi)).collect());
    }
    let (mut best, mut best_cost, mut evaluations): (Option<Vec<f64>>, f64, u64) = (None, f64::INFINITY, 0);
    for x0 in starts {
        let z0: Vec<f64> = x0.iter().zip(LOWER.iter().zip(UPPER)).map(|(x, (lo, hi))| unbounded(*x, *lo, hi)).collect();
        let solver = NelderMead::new(simplex_around(&z0)).with_sd_tolerance(SD_TOLERANCE)?;
        let res = Executor::new(cost.clone(), solver).configure(|s| s.max_iters(search.max_iters)).run()?;
        let state = res.state();
        evaluations += state.get_func_counts().get("cost_count").copied().unwrap_or_else(|| state.get_iter());
        if state.get_best_cost() < best_cost {
            best_cost = state.get_best_cost();
            best = Some(state.get_best_param().cloned().unwrap_or(z0));
        }
    }
    let params = best.map_or(base, |z| cost.params(&z));
    Ok(FollowingFit {
        params,
        score: score(&params, interactions),
        base_params: base,
        base_score: score(&base, interactions),
        evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mrldm_model::lag::Kinematics;

    fn vehicle(s: f64, d: f64, v: f64) -> Vehicle {
        Vehicle { kin: Kinematics { s, d, v }, len: 4.8 }
    }

    /// A lag driven by `truth` behind a leader whose speed follows
    /// `leader_v(t)`, sampled every 0.1 s for `seconds`; the merger stays
    /// on its ramp, behind.
    fn follow(truth: &IdmParams, gap0: f64, v0: f64, seconds: f64, leader_v: impl Fn(f64) -> f64) -> Interaction {
        let dt = 0.1;
        let (mut s, mut v) = (0.0, v0);
        let (mut ls, mut lv) = (gap0 + 4.8, leader_v(0.0));
        let mut samples = Vec::new();
        for k in 0..=(seconds / dt) as usize {
            let t = k as f64 * dt;
            let sample = Sample {
                t,
                lag: vehicle(s, 0.0, v),
                merger: vehicle(-100.0, -3.5, 20.0),
                leader: Some(vehicle(ls, 0.0, lv)),
                ramp_end_s: 500.0,
            };
            let a = truth.acceleration(v, ahead(&sample).map(|l| LeaderGap::new(l.kin.s - l.len - s, l.kin.v)));
            (s, v) = integrate(s, v, a, dt);
            let next_v = leader_v(t + dt);
            ls += 0.5 * (lv + next_v) * dt;
            lv = next_v;
            samples.push(sample);
        }
        Interaction { id: format!("follow-{gap0}-{v0}"), samples }
    }

    fn truth() -> IdmParams {
        IdmParams { v0_mps: 30.0, time_headway_s: 1.1, s0_m: 2.5, a_mps2: 2.2, b_mps2: 3.5, ..IdmParams::default() }
    }

    /// Free road, a leader that brakes and recovers, one that slows for good,
    /// one that speeds up, one that stops (the standstill gap is `s0`).
    fn scenes(p: &IdmParams) -> Vec<Interaction> {
        vec![
            follow(p, 200.0, 20.0, 30.0, |_| 29.0),
            follow(p, 25.0, 25.0, 30.0, |t| {
                if (5.0..10.0).contains(&t) {
                    25.0 - 2.0 * (t - 5.0)
                } else if t >= 10.0 {
                    (15.0 + (t - 10.0)).min(25.0)
                } else {
                    25.0
                }
            }),
            follow(p, 40.0, 28.0, 30.0, |t| (28.0 - t).max(18.0)),
            follow(p, 15.0, 15.0, 30.0, |t| 15.0 + 0.3 * t),
            follow(p, 20.0, 10.0, 30.0, |t| (10.0 - t).max(0.0)),
        ]
    }

    #[test]
    fn the_generating_parameters_replay_their_own_lags_exactly() {
        let p = truth();
        let its = scenes(&p);
        let refs: Vec<&Interaction> = its.iter().collect();
        let own = score(&p, &refs);
        // (The data's times are k dt, the replay's steps their differences.)
        assert!(own.rmse_gap_m < 1e-9 && own.rmse_speed_mps < 1e-9, "{own:?}");
        assert_eq!(own.interactions, 5);
        assert_eq!(own.samples, its.iter().map(|i| i.samples.len() - 1).sum::<usize>());
        let other = score(&IdmParams::default(), &refs);
        assert!(other.rmse_gap_m > 1.0, "{other:?}");
    }

    #[test]
    fn a_calibration_from_the_defaults_gives_back_the_generating_parameters() {
        let p = truth();
        let its = scenes(&p);
        let refs: Vec<&Interaction> = its.iter().collect();
        let search = FollowingSearch { starts: 2, seed: 3, max_iters: 400 };
        let fit = calibrate(&refs, IdmParams::default(), search).unwrap();
        assert!(fit.score.rmse_gap_m < 0.05, "{:?}", fit.score);
        assert!(fit.base_score.rmse_gap_m > 1.0, "{:?}", fit.base_score);
        for ((name, got), want) in NAMES.iter().zip(values(&fit.params)).zip(values(&p)) {
            assert!((got - want).abs() <= 0.05 * want, "{name} = {got}, generated with {want}");
        }
        // Seeded: the same search twice gives the same bits.
        let again = calibrate(&refs, IdmParams::default(), search).unwrap();
        assert_eq!(values(&again.params).map(f64::to_bits), values(&fit.params).map(f64::to_bits));
    }

    #[test]
    fn a_merger_in_the_lane_ahead_is_the_vehicle_ahead() {
        let mut s = Sample {
            t: 0.0,
            lag: vehicle(0.0, 0.0, 20.0),
            merger: vehicle(20.0, -3.5, 18.0),
            leader: Some(vehicle(60.0, 0.0, 22.0)),
            ramp_end_s: 300.0,
        };
        assert_eq!(ahead(&s).unwrap().kin.s, 60.0, "still on its ramp");
        s.merger.kin.d = -0.5;
        assert_eq!(ahead(&s).unwrap().kin.s, 20.0, "in the lane, nearer than the leader");
        s.merger.kin.s = 3.0;
        assert_eq!(ahead(&s).unwrap().kin.s, 60.0, "in the lane but beside the lag (its rear behind the lag's front)");
        s.leader = None;
        assert!(ahead(&s).is_none(), "free road");
    }

    #[test]
    fn no_data_and_bad_starting_parameters_are_refused() {
        let one = Interaction { id: "one".into(), samples: follow(&truth(), 30.0, 20.0, 0.0, |_| 20.0).samples };
        let err = calibrate(&[&one], IdmParams::default(), FollowingSearch::default()).unwrap_err();
        assert!(err.to_string().contains("no interaction has two samples"), "{err}");
        let its = scenes(&truth());
        let bad = IdmParams { time_headway_s: f64::NAN, ..IdmParams::default() };
        let err = calibrate(&[&its[0]], bad, FollowingSearch::default()).unwrap_err();
        assert!(err.to_string().contains("time_headway_s"), "{err}");
    }
}
