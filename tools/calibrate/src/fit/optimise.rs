//! `calibrate`: the seeded starts and the three optimisers (Nelder-Mead,
//! L-BFGS, particle swarm).

use std::sync::Arc;

use argmin::core::observers::ObserverMode;
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::neldermead::NelderMead;
use argmin::solver::particleswarm::{Particle, ParticleSwarm};
use argmin::solver::quasinewton::LBFGS;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_xoshiro::rand_core::SeedableRng as _;
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::Serialize;

use crate::data::Interaction;
use crate::labels::Label;
use crate::objective::Score;
use mrldm_model::lag::decision::mix64;

use super::*;

/// Why a calibration failed (the optimiser's error).
pub type FitError = argmin::core::Error;

/// One start's best MAE, parameters and evaluations.
pub(super) type StartResult = (f64, Vec<f64>, u64);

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

/// Calibrates `base`'s calibrated parameters on `data` with `search`
/// (its [`Method`]), advancing `progress` by one per iteration (up to
/// [`Search::iterations`]; [`silent`] for none). Deterministic for a seed:
/// the starts run in parallel and the best wins, ties to the earliest; the
/// swarm's random moves come from the seed too.
pub fn calibrate<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    base: C,
    search: Search,
    progress: &ProgressSink,
) -> Result<Fit<C>, argmin::core::Error> {
    let Search { starts, seed, max_iters, design, method, fixed, loss, restarts, shrink } = search;
    let space = Space::new(&base, &fixed);
    let prior = Prior::of(shrink, &space, &base, data);
    let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed));
    let mut points = vec![base.values()];
    points.extend(design_points(design, starts.max(1) - 1, C::LOWER, C::UPPER, &mut rng));
    let objective = Objective { data, base, space: &space, loss, prior };
    let (x, evaluations) = match method {
        Method::ParticleSwarm => particle_swarm(objective, &points, max_iters, &mut rng, progress)?,
        Method::NelderMead | Method::Lbfgs => {
            let runs: Vec<Result<StartResult, argmin::core::Error>> = points
                .par_iter()
                .map(|x0| {
                    let z0 = space.to_free::<C>(x0);
                    let (run, budget) = match method {
                        Method::Lbfgs => (lbfgs(&objective, &z0, max_iters, progress)?, max_iters),
                        _ => (
                            nelder_mead_restarted(&objective, &z0, max_iters, restarts, progress)?,
                            max_iters * (1 + u64::from(restarts)),
                        ),
                    };
                    // A start that converged early hands over the rest of its share.
                    progress.advance(budget.saturating_sub(run.iters));
                    Ok((run.cost, space.to_full::<C>(&run.z), run.evals))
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
            (best.expect("at least one start").1, evaluations)
        }
    };
    let params = base.with_values(&x);
    Ok(Fit { params, score: params.score(data)?, evaluations })
}

/// One local run's best point, its cost, iterations and evaluations.
pub(super) struct Run {
    z: Vec<f64>,
    cost: f64,
    iters: u64,
    evals: u64,
}

impl Run {
    fn of<S: State<Param = Vec<f64>, Float = f64>>(state: &S, z0: &[f64]) -> Self {
        Run {
            z: state.get_best_param().cloned().unwrap_or_else(|| z0.to_vec()),
            cost: state.get_best_cost(),
            iters: state.get_iter(),
            evals: state.cost_count_or_iter(),
        }
    }
}

/// The starting simplex around `z0` in the unbounded space: `z0` and one
/// vertex 0.7 along each axis.
pub(crate) fn simplex_around(z0: &[f64]) -> Vec<Vec<f64>> {
    std::iter::once(z0.to_vec())
        .chain((0..z0.len()).map(|i| {
            let mut z = z0.to_vec();
            z[i] += 0.7;
            z
        }))
        .collect()
}

/// Nelder-Mead from `z0` (unbounded space) for at most `max_iters`.
pub(super) fn nelder_mead<C: Calibrated>(
    objective: &Objective<'_, C>,
    z0: &[f64],
    max_iters: u64,
    progress: &ProgressSink,
) -> Result<Run, argmin::core::Error> {
    let solver = NelderMead::new(simplex_around(z0)).with_sd_tolerance(SD_TOLERANCE)?;
    let res = Executor::new(objective.clone(), solver)
        .configure(|s| s.max_iters(max_iters))
        .add_observer(Tick(Arc::clone(progress)), ObserverMode::Always)
        .run()?;
    Ok(Run::of(res.state(), z0))
}

/// [`nelder_mead`] from `z0`, then again from each run's best point, at
/// most `restarts` times, while a run lowers the cost by more than
/// [`SD_TOLERANCE`]. Iterations and evaluations are summed over the runs.
pub(super) fn nelder_mead_restarted<C: Calibrated>(
    objective: &Objective<'_, C>,
    z0: &[f64],
    max_iters: u64,
    restarts: u32,
    progress: &ProgressSink,
) -> Result<Run, argmin::core::Error> {
    let mut best = nelder_mead(objective, z0, max_iters, progress)?;
    for _ in 0..restarts {
        let next = nelder_mead(objective, &best.z, max_iters, progress)?;
        let gained = best.cost - next.cost;
        best = Run {
            iters: best.iters + next.iters,
            evals: best.evals + next.evals,
            ..if gained > 0.0 { next } else { best }
        };
        if gained <= SD_TOLERANCE {
            break;
        }
    }
    Ok(best)
}

/// L-BFGS (memory 7) from `z0` (unbounded space) on central differences.
pub(super) fn lbfgs<C: Calibrated>(
    objective: &Objective<'_, C>,
    z0: &[f64],
    max_iters: u64,
    progress: &ProgressSink,
) -> Result<Run, argmin::core::Error> {
    let solver = LBFGS::new(MoreThuenteLineSearch::new(), 7).with_tolerance_cost(SD_TOLERANCE)?;
    let res = Executor::new(objective.clone(), solver)
        .configure(|s| s.param(z0.to_vec()).max_iters(max_iters))
        .add_observer(Tick(Arc::clone(progress)), ObserverMode::Always)
        .run()?;
    let mut run = Run::of(res.state(), z0);
    // Each gradient costs two evaluations per coordinate.
    let grads = res.state().get_func_counts().get("gradient_count").copied().unwrap_or(0);
    run.evals += grads * 2 * z0.len() as u64;
    Ok(run)
}

/// A particle swarm over the free parameters' bounds, starting from
/// `points` (bounded, full vectors; velocities drawn from `rng`), for
/// `max_iters` generations. The best point and the evaluations.
pub(super) fn particle_swarm<C: Calibrated>(
    objective: Objective<'_, C>,
    points: &[Vec<f64>],
    max_iters: u64,
    rng: &mut ChaCha8Rng,
    progress: &ProgressSink,
) -> Result<(Vec<f64>, u64), argmin::core::Error> {
    let space = objective.space;
    let (lower, upper) = space.bounds::<C>();
    let bounded = BoundedObjective(objective);
    let positions: Vec<Vec<f64>> = points.iter().map(|x| space.free.iter().map(|&i| x[i]).collect()).collect();
    let costs = positions.par_iter().map(|x| bounded.cost(x)).collect::<Result<Vec<f64>, _>>()?;
    let swarm: Vec<Particle<Vec<f64>, f64>> = positions
        .into_iter()
        .zip(costs)
        .map(|(x, cost)| {
            let velocity = lower.iter().zip(&upper).map(|(lo, hi)| rng.random_range(-1.0..=1.0) * (hi - lo)).collect();
            Particle::new(x, cost, velocity)
        })
        .collect();
    let initial = swarm.len() as u64;
    let solver = ParticleSwarm::new((lower, upper), swarm.len())
        .with_rng_generator(Xoshiro256PlusPlus::seed_from_u64(rng.random()));
    let res = Executor::new(bounded, solver)
        .configure(|s| s.population(swarm).max_iters(max_iters))
        .add_observer(Tick(Arc::clone(progress)), ObserverMode::Always)
        .run()?;
    let state = res.state();
    let best = state
        .get_best_param()
        .map(|p| p.position.clone())
        .ok_or_else(|| argmin::core::Error::msg("particle swarm: no best particle"))?;
    Ok((space.with_free(&best), initial + state.cost_count_or_iter()))
}

pub(super) trait CostCount {
    fn cost_count_or_iter(&self) -> u64;
}

impl<S: argmin::core::State> CostCount for S {
    fn cost_count_or_iter(&self) -> u64 {
        self.get_func_counts().get("cost_count").copied().unwrap_or_else(|| self.get_iter())
    }
}
