//! The upper level of the bi-level calibration: minimise the paper's
//! objective `sum(1 - q_a)` within bounds (MR-LDM: phi1..phi8 and tau; the
//! RGLC baseline: its 26 parameters), from several seeded starts, with
//! Nelder-Mead (argmin) on a bounded transform.

use std::sync::Arc;

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{CostFunction, Executor, KV};
use argmin::solver::neldermead::NelderMead;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

use crate::data::Interaction;
use crate::labels::Label;
use crate::objective::{self, Score};
use mrldm_model::model::decision::mix64;
use mrldm_model::model::{MergerSpacing, ModelError, MrLdm, MrLdmParams};
use mrldm_model::rglc::{Rglc, RglcParams};

/// A parameter set the calibration can fit: its calibrated values as a
/// vector, their bounds, and the objective.
pub trait Calibrated: Copy + Send + Sync {
    /// The calibrated parameters' names, in vector order.
    const NAMES: &'static [&'static str];
    /// Their lower bounds.
    const LOWER: &'static [f64];
    /// Their upper bounds.
    const UPPER: &'static [f64];
    /// The calibrated values, in [`Calibrated::NAMES`] order.
    fn values(&self) -> Vec<f64>;
    /// `self` with the calibrated values replaced by `x` (in
    /// [`Calibrated::NAMES`] order; missing trailing values keep `self`'s).
    fn with_values(&self, x: &[f64]) -> Self;
    /// The objective on labelled data; an error for an invalid set.
    fn score(&self, data: &[(&Interaction, &[Label])]) -> Result<Score, ModelError>;
}

/// MR-LDM's calibrated parameters, in this order.
pub const NAMES: [&str; 9] = ["phi1", "phi2", "phi3", "phi4", "phi5", "phi6", "phi7", "phi8", "tau"];
/// Lower bounds (curvatures just above 1, where usmht is defined).
pub const LOWER: [f64; 9] = [1.01, 1.01, 1.01, 1.01, 1.01, -0.5, 1.01, 1.01, 0.0];
/// Upper bounds.
pub const UPPER: [f64; 9] = [6.0, 6.0, 6.0, 6.0, 6.0, 1.0, 6.0, 6.0, 6.0];

/// MR-LDM as the calibration fits it: phi1..phi8 and tau of `params`, the
/// other fields (beta, window, composition) and the lag's model of the
/// merger's `spacing` held fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MrLdmSetup {
    /// The parameters.
    pub params: MrLdmParams,
    /// The lag's model of the merger's spacing (Eq. 9).
    pub spacing: MergerSpacing,
}

impl Calibrated for MrLdmSetup {
    const NAMES: &'static [&'static str] = &NAMES;
    const LOWER: &'static [f64] = &LOWER;
    const UPPER: &'static [f64] = &UPPER;

    fn values(&self) -> Vec<f64> {
        let p = &self.params;
        vec![p.phi1, p.phi2, p.phi3, p.phi4, p.phi5, p.phi6, p.phi7, p.phi8, p.tau]
    }

    fn with_values(&self, x: &[f64]) -> Self {
        let mut p = self.params;
        let fields = [
            &mut p.phi1,
            &mut p.phi2,
            &mut p.phi3,
            &mut p.phi4,
            &mut p.phi5,
            &mut p.phi6,
            &mut p.phi7,
            &mut p.phi8,
            &mut p.tau,
        ];
        // Missing trailing values keep the current ones.
        for (field, v) in fields.into_iter().zip(x) {
            *field = *v;
        }
        Self { params: p, ..*self }
    }

    fn score(&self, data: &[(&Interaction, &[Label])]) -> Result<Score, ModelError> {
        Ok(objective::score(&MrLdm::new(self.params)?, &self.spacing, data))
    }
}

impl Calibrated for RglcParams {
    const NAMES: &'static [&'static str] = RglcParams::NAMES;
    const LOWER: &'static [f64] = RglcParams::LOWER;
    const UPPER: &'static [f64] = RglcParams::UPPER;

    fn values(&self) -> Vec<f64> {
        RglcParams::values(self)
    }

    fn with_values(&self, x: &[f64]) -> Self {
        RglcParams::with_values(self, x)
    }

    fn score(&self, data: &[(&Interaction, &[Label])]) -> Result<Score, ModelError> {
        objective::score_rglc(&Rglc::new(*self)?, data)
    }
}

/// From the unbounded search space to the bounds (a logistic per parameter).
fn to_bounded<C: Calibrated>(z: &[f64]) -> Vec<f64> {
    z.iter().zip(C::LOWER.iter().zip(C::UPPER)).map(|(z, (lo, hi))| lo + (hi - lo) / (1.0 + (-z).exp())).collect()
}

fn to_unbounded<C: Calibrated>(x: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(C::LOWER.iter().zip(C::UPPER))
        .map(|(x, (lo, hi))| {
            let u = ((x - lo) / (hi - lo)).clamp(1e-6, 1.0 - 1e-6);
            (u / (1.0 - u)).ln()
        })
        .collect()
}

struct Objective<'a, C> {
    data: &'a [(&'a Interaction, &'a [Label])],
    base: C,
}

impl<C: Calibrated> CostFunction for Objective<'_, C> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.base.with_values(&to_bounded::<C>(z)).score(self.data)?.mae)
    }
}

/// Nelder-Mead stops when the standard deviation of the simplex's MAEs falls
/// below this: a tenth of a thousandth of the objective's 0-1 range.
pub const SD_TOLERANCE: f64 = 1e-5;

/// How hard to search: starts (the first is the base parameters, the
/// others uniform within the bounds from `seed`) and Nelder-Mead iterations
/// per start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Search {
    /// Number of starts.
    pub starts: usize,
    /// Seed of the random starts.
    pub seed: u64,
    /// Iterations per start, at most.
    pub max_iters: u64,
}

impl Search {
    /// Nelder-Mead iterations of a whole calibration, at most: the length of
    /// its progress bar.
    pub fn iterations(&self) -> u64 {
        self.starts.max(1) as u64 * self.max_iters
    }
}

/// Told how a long computation advances: a progress bar, a log line, or
/// nothing ([`silent`]). The calibration calls it from several threads.
pub trait Progress: Send + Sync {
    /// `units` more are done.
    fn advance(&self, units: u64);
}

/// Reports nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn advance(&self, _units: u64) {}
}

/// A shared [`Progress`] (the optimiser's observers keep a handle).
pub type ProgressSink = Arc<dyn Progress>;

/// A sink that reports nothing.
pub fn silent() -> ProgressSink {
    Arc::new(Silent)
}

/// Advances a progress sink by one per Nelder-Mead iteration.
struct Tick(ProgressSink);

impl<I> Observe<I> for Tick {
    fn observe_iter(&mut self, _state: &I, _kv: &KV) -> Result<(), argmin::core::Error> {
        self.0.advance(1);
        Ok(())
    }
}

/// One start's best MAE, parameters and evaluations.
type StartResult = (f64, Vec<f64>, u64);

/// The result of a calibration.
#[derive(Debug, Clone, Serialize)]
pub struct Fit<C> {
    /// The best parameters found.
    pub params: C,
    /// Their score on the data: MAE (also without do nothing and per
    /// label) and observations.
    pub score: Score,
    /// Objective evaluations, all starts.
    pub evaluations: u64,
}

/// Calibrates `base`'s calibrated parameters on `data` with `search`, the
/// starts in parallel, advancing `progress` by one per iteration (up to
/// [`Search::iterations`]; [`silent`] for none). Deterministic
/// for a seed: the best start wins, ties to the earliest.
pub fn calibrate<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    base: C,
    search: Search,
    progress: &ProgressSink,
) -> Result<Fit<C>, argmin::core::Error> {
    let Search { starts, seed, max_iters } = search;
    let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed));
    let mut points = vec![base.values()];
    for _ in 1..starts.max(1) {
        points.push(C::LOWER.iter().zip(C::UPPER).map(|(lo, hi)| rng.random_range(*lo..*hi)).collect());
    }
    let runs: Vec<Result<StartResult, argmin::core::Error>> = points
        .par_iter()
        .map(|x0| {
            let run = nelder_mead(data, base, &to_unbounded::<C>(x0), max_iters, progress)?;
            // A start that converged early hands over the rest of its share.
            progress.advance(max_iters.saturating_sub(run.iters));
            Ok((run.cost, to_bounded::<C>(&run.z), run.evals))
        })
        .collect();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut evaluations = 0;
    for r in runs {
        let (mae, x, evals) = r?;
        evaluations += evals;
        if best.as_ref().is_none_or(|(b, _)| mae < *b) {
            best = Some((mae, x));
        }
    }
    let (_, x) = best.expect("at least one start");
    let params = base.with_values(&x);
    Ok(Fit { params, score: params.score(data)?, evaluations })
}

/// One Nelder-Mead run's best point, its cost, iterations and evaluations.
struct Run {
    z: Vec<f64>,
    cost: f64,
    iters: u64,
    evals: u64,
}

/// Nelder-Mead from `z0` (unbounded space) for at most `max_iters`.
fn nelder_mead<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    base: C,
    z0: &[f64],
    max_iters: u64,
    progress: &ProgressSink,
) -> Result<Run, argmin::core::Error> {
    let simplex: Vec<Vec<f64>> = std::iter::once(z0.to_vec())
        .chain((0..z0.len()).map(|i| {
            let mut z = z0.to_vec();
            z[i] += 0.7;
            z
        }))
        .collect();
    let solver = NelderMead::new(simplex).with_sd_tolerance(SD_TOLERANCE)?;
    let res = Executor::new(Objective { data, base }, solver)
        .configure(|s| s.max_iters(max_iters))
        .add_observer(Tick(Arc::clone(progress)), ObserverMode::Always)
        .run()?;
    let state = res.state();
    Ok(Run {
        z: state.best_param.clone().unwrap_or_else(|| z0.to_vec()),
        cost: state.best_cost,
        iters: argmin::core::State::get_iter(state),
        evals: state.cost_count_or_iter(),
    })
}

trait CostCount {
    fn cost_count_or_iter(&self) -> u64;
}

impl<S: argmin::core::State> CostCount for S {
    fn cost_count_or_iter(&self) -> u64 {
        self.get_func_counts().get("cost_count").copied().unwrap_or_else(|| self.get_iter())
    }
}

/// One interaction's own calibration (driver heterogeneity).
#[derive(Debug, Clone, Serialize)]
pub struct LagFit<C> {
    /// The interaction.
    pub interaction_id: String,
    /// Its calibrated parameters and MAE.
    pub fit: Fit<C>,
    /// The label most of its observations carry.
    pub dominant_label: Label,
}

/// Calibrates every interaction on its own observations, in parallel over
/// interactions (interaction `k` with `search`'s seed plus `k`), advancing
/// `progress` by one per interaction. Deterministic for a seed.
pub fn calibrate_per_lag<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    base: C,
    search: Search,
    progress: &ProgressSink,
) -> Result<Vec<LagFit<C>>, argmin::core::Error> {
    data.par_iter()
        .enumerate()
        .map(|(k, (it, labels))| {
            let one = [(*it, *labels)];
            let seed = search.seed.wrapping_add(k as u64);
            let fit = calibrate(&one, base, Search { seed, ..search }, &silent())?;
            progress.advance(1);
            let count = |l: Label| labels.iter().filter(|x| **x == l).count();
            let dominant_label =
                mrldm_model::model::most_frequent([Label::DoNothing, Label::YieldBehind, Label::GapClosing], count)
                    .unwrap_or(Label::DoNothing);
            Ok(LagFit { interaction_id: it.id.clone(), fit, dominant_label })
        })
        .collect()
}
