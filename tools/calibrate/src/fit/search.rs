//! How a search runs: its options (`Search`, `Loss`, `Method`), held
//! parameters, start designs and progress reports.

use std::sync::Arc;

use argmin::core::observers::Observe;
use argmin::core::KV;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::objective::Score;

use super::*;

/// Nelder-Mead stops when the standard deviation of the simplex's costs
/// falls below this: a tenth of a thousandth of the MAE's 0-1 range.
pub const SD_TOLERANCE: f64 = 1e-5;

/// Most calibrated parameters a model may have.
pub const MAX_PARAMS: usize = 32;

/// How hard to search: starts (the first is the base parameters, the
/// others drawn within the bounds from `seed` by `design`) and Nelder-Mead
/// iterations per start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Search {
    /// Number of starts.
    pub starts: usize,
    /// Seed of the random starts.
    pub seed: u64,
    /// Iterations per start, at most.
    pub max_iters: u64,
    /// How the random starts cover the bounds.
    pub design: Design,
    /// The optimiser.
    pub method: Method,
    /// Parameters held at a value (by index in [`Calibrated::NAMES`]);
    /// the others are calibrated.
    pub fixed: [Option<f64>; 32],
    /// What the search minimises; the result is reported with the paper's
    /// MAE whatever it is.
    pub loss: Loss,
    /// Nelder-Mead: when a start's run ends, start again this many times at
    /// most from a fresh simplex around its best point, as long as
    /// each restart lowers the cost by more than [`SD_TOLERANCE`] (a
    /// simplex collapsed in a curved valley stops short of its minimum; a
    /// new one walks on). Each restart has `max_iters` of its own. 0, the
    /// default, is one run per start.
    pub restarts: u32,
    /// Shrinkage towards the base parameters, for fits on few
    /// observations (one lag's): the cost gains `shrink / n * |z - z_base|^2`,
    /// `z` the free parameters in the search's unbounded (logit) space and
    /// `n` the observations. With the log-likelihood that is a Gaussian
    /// prior of variance `1 / (2 shrink)` around the base in that space
    /// (a maximum a posteriori fit); its weight falls as the data grow. 0,
    /// the default, is none.
    pub shrink: f64,
}

/// What a calibration minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// The paper's objective, the mean of `1 - q_label` (the default).
    #[default]
    Mae,
    /// The labels' mean negative log-likelihood ([`Score::log_loss`]): a
    /// proper scoring rule, so on data a parameter set generated it is
    /// lowest near that set, where the MAE prefers sharper predictions
    /// than the data's own.
    LogLoss,
}

impl Loss {
    /// This loss of a score.
    pub fn of(self, score: &Score) -> f64 {
        match self {
            Loss::Mae => score.mae,
            Loss::LogLoss => score.log_loss,
        }
    }
}

impl Default for Search {
    fn default() -> Self {
        Self {
            starts: 4,
            seed: 1,
            max_iters: 300,
            design: Design::Uniform,
            method: Method::NelderMead,
            fixed: [None; MAX_PARAMS],
            loss: Loss::Mae,
            restarts: 0,
            shrink: 0.0,
        }
    }
}

/// Why a parameter cannot be held fixed ([`Search::fix`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FixError {
    /// The model has no calibrated parameter of that name.
    #[error("--fix {name}: not a calibrated parameter (they are {known})")]
    Unknown {
        /// The name asked for.
        name: String,
        /// The model's parameters, comma-separated.
        known: String,
    },
    /// The value is outside the parameter's search bounds.
    #[error("--fix {name}={value}: outside its bounds [{lower}, {upper}]")]
    OutOfBounds {
        /// The parameter.
        name: String,
        /// The value asked for.
        value: f64,
        /// Its bounds.
        lower: f64,
        /// Its bounds.
        upper: f64,
    },
}

impl Search {
    /// Holds the parameter named `name` of `C` at `value`; an error names
    /// the parameter when it is unknown or `value` is outside its bounds.
    pub fn fix<C: Calibrated>(&mut self, name: &str, value: f64) -> Result<(), FixError> {
        let i = C::NAMES
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| FixError::Unknown { name: name.into(), known: C::NAMES.join(", ") })?;
        let (lower, upper) = (C::LOWER[i], C::UPPER[i]);
        if !(lower..=upper).contains(&value) {
            return Err(FixError::OutOfBounds { name: name.into(), value, lower, upper });
        }
        self.fixed[i] = Some(value);
        Ok(())
    }
}

/// The optimiser of a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Nelder-Mead from each start (the default): needs no slope, moves
    /// across small plateaus.
    #[default]
    NelderMead,
    /// L-BFGS from each start on central differences
    /// ([`GRADIENT_STEP`]), with a More-Thuente line search: uses the
    /// objective's slope where it has one, stops where it has none.
    Lbfgs,
    /// A particle swarm over the bounds: `starts` particles (the base
    /// parameters among them) for `max_iters` generations, evaluated in
    /// parallel; a global method that needs no slope.
    ParticleSwarm,
}

/// How random starts are drawn within the bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Design {
    /// Each coordinate uniform and independent.
    #[default]
    Uniform,
    /// A Latin hypercube: with `n` random starts, each coordinate's range is
    /// cut into `n` equal strata and every stratum holds exactly one start,
    /// so even a few starts spread over every parameter's whole range.
    LatinHypercube,
}

/// `n` points in `[lower, upper]` (per coordinate) drawn by `design`.
pub fn design_points(design: Design, n: usize, lower: &[f64], upper: &[f64], rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    match design {
        Design::Uniform => {
            (0..n).map(|_| lower.iter().zip(upper).map(|(lo, hi)| rng.random_range(*lo..*hi)).collect()).collect()
        }
        Design::LatinHypercube => {
            let mut points = vec![vec![0.0; lower.len()]; n];
            for (d, (lo, hi)) in lower.iter().zip(upper).enumerate() {
                let mut strata: Vec<usize> = (0..n).collect();
                for i in (1..n).rev() {
                    strata.swap(i, rng.random_range(0..=i));
                }
                for (p, k) in points.iter_mut().zip(strata) {
                    let u = (k as f64 + rng.random_range(0.0..1.0)) / n as f64;
                    p[d] = lo + (hi - lo) * u;
                }
            }
            points
        }
    }
}

impl Search {
    /// Iterations of a whole calibration, at most (every start's, or the
    /// swarm's generations): the length of its progress bar.
    pub fn iterations(&self) -> u64 {
        match self.method {
            Method::ParticleSwarm => self.max_iters,
            Method::Lbfgs => self.starts.max(1) as u64 * self.max_iters,
            Method::NelderMead => self.starts.max(1) as u64 * self.max_iters * (1 + u64::from(self.restarts)),
        }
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
pub(super) struct Tick(pub(super) ProgressSink);

impl<I> Observe<I> for Tick {
    fn observe_iter(&mut self, _state: &I, _kv: &KV) -> Result<(), argmin::core::Error> {
        self.0.advance(1);
        Ok(())
    }
}
