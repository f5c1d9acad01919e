//! The upper level of the bi-level calibration: minimise the paper's
//! objective `sum(1 - q_a)`, or the labels' negative log-likelihood
//! ([`Loss`]), within bounds (MR-LDM: phi1..phi8 and tau, and optionally
//! one extra parameter; the RGLC baseline: its 26 parameters) with a
//! selectable method ([`Method`]):
//! Nelder-Mead from several seeded starts on a bounded transform (the
//! default), L-BFGS on central differences from the same starts, or a
//! particle swarm over the bounds (all argmin's).

use std::sync::Arc;

use argmin::core::observers::{Observe, ObserverMode};
use argmin::core::{CostFunction, Executor, Gradient, State, KV};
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
use crate::label_model::LabelModel;
use crate::labels::Label;
use crate::objective::{self, Baselines, Score, Scoring};
use mrldm_model::lag::decision::mix64;
use mrldm_model::lag::{MergerSpacing, ModelError, MrLdm, MrLdmParams};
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
/// other fields (beta, window, composition), the lag's model of the
/// merger's `spacing` and what each decision leaves of the labels held
/// fixed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MrLdmSetup {
    /// The parameters.
    pub params: MrLdmParams,
    /// The lag's model of the merger's spacing (Eq. 9).
    pub spacing: MergerSpacing,
    /// What labels each decision leaves, for the log-likelihood (the
    /// paper's mapping unless a measured one is given).
    #[serde(skip)]
    pub labels: LabelModel,
    /// Which state's probabilities score a sample (the paper's: its own).
    #[serde(skip)]
    pub scoring: Scoring,
}

impl MrLdmSetup {
    /// `params` and `spacing` with the paper's mapping of decisions to
    /// labels.
    pub fn new(params: MrLdmParams, spacing: MergerSpacing) -> Self {
        Self { params, spacing, labels: LabelModel::paper(), scoring: Scoring::EachSample }
    }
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
        Ok(objective::score_through(&MrLdm::new(self.params)?, &self.spacing, data, &self.labels, self.scoring))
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

/// One MR-LDM parameter calibrated beside the paper's nine (off by
/// default): its name, its search bounds and where it lives.
pub trait ExtraParam: Copy + Send + Sync + 'static {
    /// The nine names and this one's.
    const NAMES: [&'static str; 10];
    /// Its lower search bound.
    const LOWER: f64;
    /// Its upper search bound.
    const UPPER: f64;
    /// Its value in `params`.
    fn get(params: &MrLdmParams) -> f64;
    /// Sets it in `params`.
    fn set(params: &mut MrLdmParams, value: f64);
}

/// MR-LDM with one more calibrated parameter `E`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MrLdmWith<E> {
    /// The nine parameters' setup (and the extra one's value, in its params).
    pub setup: MrLdmSetup,
    #[serde(skip)]
    extra: std::marker::PhantomData<E>,
}

impl<E> MrLdmWith<E> {
    /// `setup` with `E` calibrated too, starting from its value there.
    pub fn new(setup: MrLdmSetup) -> Self {
        Self { setup, extra: std::marker::PhantomData }
    }
}

/// Bounds of the nine parameters followed by the extra one's.
const fn with_extra(nine: [f64; 9], extra: f64) -> [f64; 10] {
    let mut out = [extra; 10];
    let mut i = 0;
    while i < 9 {
        out[i] = nine[i];
        i += 1;
    }
    out
}

/// An [`ExtraParam`] named `$name`: the `MrLdmParams` field `$field`,
/// searched within `[$lower, $upper]`.
macro_rules! extra_param {
    ($(#[$doc:meta])* $name:ident, $field:ident, $lower:expr, $upper:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name;

        impl ExtraParam for $name {
            const NAMES: [&'static str; 10] =
                ["phi1", "phi2", "phi3", "phi4", "phi5", "phi6", "phi7", "phi8", "tau", stringify!($field)];
            const LOWER: f64 = $lower;
            const UPPER: f64 = $upper;
            fn get(params: &MrLdmParams) -> f64 {
                params.$field
            }
            fn set(params: &mut MrLdmParams, value: f64) {
                params.$field = value;
            }
        }
    };
}

extra_param!(
    /// The ramp-yield extension's weight (docs/MODEL.md section 14).
    RampYield, ramp_yield, 0.0, 3.0
);
extra_param!(
    /// The leader-rate extension's weight (docs/MODEL.md section 15).
    LeaderRate, leader_rate, 0.0, 3.0
);
extra_param!(
    /// Bounded rationality, which the paper holds fixed.
    Beta, beta, 0.001, 1.0
);

/// MR-LDM with the ramp-yield extension calibrated too.
pub type MrLdmRampYield = MrLdmWith<RampYield>;
/// MR-LDM with the leader-rate extension calibrated too.
pub type MrLdmLeaderRate = MrLdmWith<LeaderRate>;
/// MR-LDM with beta calibrated too.
pub type MrLdmWithBeta = MrLdmWith<Beta>;

impl<E: ExtraParam + std::fmt::Debug + PartialEq> Calibrated for MrLdmWith<E> {
    const NAMES: &'static [&'static str] = &E::NAMES;
    const LOWER: &'static [f64] = &with_extra(LOWER, E::LOWER);
    const UPPER: &'static [f64] = &with_extra(UPPER, E::UPPER);

    fn values(&self) -> Vec<f64> {
        let mut v = self.setup.values();
        v.push(E::get(&self.setup.params));
        v
    }

    fn with_values(&self, x: &[f64]) -> Self {
        let mut s = Self::new(self.setup.with_values(x));
        if let Some(v) = x.get(9) {
            E::set(&mut s.setup.params, *v);
        }
        s
    }

    fn score(&self, data: &[(&Interaction, &[Label])]) -> Result<Score, ModelError> {
        self.setup.score(data)
    }
}

/// From the bounds to the unbounded search space (a logit per parameter;
/// the inverse of [`bounded`]).
fn to_unbounded<C: Calibrated>(x: &[f64]) -> Vec<f64> {
    x.iter().zip(C::LOWER.iter().zip(C::UPPER)).map(|(x, (lo, hi))| unbounded(*x, *lo, *hi)).collect()
}

/// `x` in `[lo, hi]` as a coordinate of the unbounded search space: the
/// logit of its place in the interval (clamped 1e-6 inside the bounds).
pub(crate) fn unbounded(x: f64, lo: f64, hi: f64) -> f64 {
    let u = ((x - lo) / (hi - lo)).clamp(1e-6, 1.0 - 1e-6);
    (u / (1.0 - u)).ln()
}

/// A coordinate `z` of the unbounded search space in `[lo, hi]` (a
/// logistic).
pub(crate) fn bounded(z: f64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) / (1.0 + (-z).exp())
}

/// The parameters the optimiser moves: the free ones, in an unbounded
/// space; the held ones keep their values.
struct Space {
    /// Indices of the free parameters.
    free: Vec<usize>,
    /// Every parameter's value, the held ones as held.
    template: Vec<f64>,
}

impl Space {
    fn new<C: Calibrated>(base: &C, fixed: &[Option<f64>; MAX_PARAMS]) -> Self {
        let mut template = base.values();
        let mut free = Vec::new();
        for (i, v) in template.iter_mut().enumerate() {
            match fixed.get(i).copied().flatten() {
                Some(x) => *v = x,
                None => free.push(i),
            }
        }
        Space { free, template }
    }

    /// The free coordinates of `x` (bounded) in the unbounded space.
    fn to_free<C: Calibrated>(&self, x: &[f64]) -> Vec<f64> {
        let z = to_unbounded::<C>(x);
        self.free.iter().map(|&i| z[i]).collect()
    }

    /// The whole bounded vector of the free parameters' bounded values `x`.
    fn with_free(&self, x: &[f64]) -> Vec<f64> {
        let mut full = self.template.clone();
        for (&i, x) in self.free.iter().zip(x) {
            full[i] = *x;
        }
        full
    }

    /// The free parameters' bounds.
    fn bounds<C: Calibrated>(&self) -> (Vec<f64>, Vec<f64>) {
        (self.free.iter().map(|&i| C::LOWER[i]).collect(), self.free.iter().map(|&i| C::UPPER[i]).collect())
    }

    /// The whole bounded vector of free coordinates `z`.
    fn to_full<C: Calibrated>(&self, z: &[f64]) -> Vec<f64> {
        let mut x = self.template.clone();
        for (&i, z) in self.free.iter().zip(z) {
            x[i] = bounded(*z, C::LOWER[i], C::UPPER[i]);
        }
        x
    }
}

#[derive(Clone)]
struct Objective<'a, C> {
    data: &'a [(&'a Interaction, &'a [Label])],
    base: C,
    space: &'a Space,
    loss: Loss,
    prior: Prior,
}

/// [`Search::shrink`] as the cost adds it: `weight / n * |z - centre|^2`
/// over the free coordinates in the unbounded space, `n` the observations.
#[derive(Clone)]
struct Prior {
    per_observation: f64,
    centre: Vec<f64>,
}

impl Prior {
    fn of<C: Calibrated>(shrink: f64, space: &Space, base: &C, data: &[(&Interaction, &[Label])]) -> Self {
        let n: usize = data.iter().map(|(_, l)| l.len()).sum();
        Prior { per_observation: shrink / n.max(1) as f64, centre: space.to_free::<C>(&base.values()) }
    }

    fn penalty(&self, z: &[f64]) -> f64 {
        if self.per_observation == 0.0 {
            return 0.0;
        }
        self.per_observation * z.iter().zip(&self.centre).map(|(a, b)| (a - b) * (a - b)).sum::<f64>()
    }
}

impl<C: Calibrated> CostFunction for Objective<'_, C> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let score = self.base.with_values(&self.space.to_full::<C>(z)).score(self.data)?;
        Ok(self.loss.of(&score) + self.prior.penalty(z))
    }
}

/// Step of the central differences, in the unbounded space (about 0.1 %
/// of a parameter's range near the middle of its bounds).
pub const GRADIENT_STEP: f64 = 4e-3;

impl<C: Calibrated> Gradient for Objective<'_, C> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;
    /// Central differences, one coordinate at a time: the objective has a
    /// slope only where some probability moves with the parameters (a
    /// plateau gives zero, and L-BFGS stops there).
    fn gradient(&self, z: &Vec<f64>) -> Result<Vec<f64>, argmin::core::Error> {
        (0..z.len())
            .map(|i| {
                let mut up = z.clone();
                let mut down = z.clone();
                up[i] += GRADIENT_STEP;
                down[i] -= GRADIENT_STEP;
                Ok((self.cost(&up)? - self.cost(&down)?) / (2.0 * GRADIENT_STEP))
            })
            .collect()
    }
}

/// The same objective over the free parameters' bounded values (the
/// particle swarm keeps its particles within the bounds itself).
struct BoundedObjective<'a, C>(Objective<'a, C>);

impl<C: Calibrated> CostFunction for BoundedObjective<'_, C> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        let Objective { data, base, space, loss, prior } = &self.0;
        let full = space.with_free(x);
        let z = space.to_free::<C>(&full);
        Ok(loss.of(&base.with_values(&full).score(data)?) + prior.penalty(&z))
    }
}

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
struct Tick(ProgressSink);

impl<I> Observe<I> for Tick {
    fn observe_iter(&mut self, _state: &I, _kv: &KV) -> Result<(), argmin::core::Error> {
        self.0.advance(1);
        Ok(())
    }
}

/// Why a calibration failed (the optimiser's error).
pub type FitError = argmin::core::Error;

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
struct Run {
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
fn nelder_mead<C: Calibrated>(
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
fn nelder_mead_restarted<C: Calibrated>(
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
fn lbfgs<C: Calibrated>(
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
fn particle_swarm<C: Calibrated>(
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

trait CostCount {
    fn cost_count_or_iter(&self) -> u64;
}

impl<S: argmin::core::State> CostCount for S {
    fn cost_count_or_iter(&self) -> u64 {
        self.get_func_counts().get("cost_count").copied().unwrap_or_else(|| self.get_iter())
    }
}

/// One stage of an annealed calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct AnnealStage {
    /// The bounded rationality the stage calibrated at.
    pub beta: f64,
    /// The stage's best MAE, at that beta.
    pub mae: f64,
    /// Its objective evaluations.
    pub evaluations: u64,
}

/// MR-LDM's calibration through a smoother objective: the MAE at a large
/// `beta` (probabilities that change gradually with the parameters) first,
/// then at each smaller `beta` of `betas` in turn, every stage starting from
/// the previous stage's best. The first stage uses all of `search`'s starts,
/// the later ones refine from one. The result is scored at the last `beta`.
pub fn anneal(
    data: &[(&Interaction, &[Label])],
    base: MrLdmSetup,
    search: Search,
    betas: &[f64],
    progress: &ProgressSink,
) -> Result<(Fit<MrLdmSetup>, Vec<AnnealStage>), argmin::core::Error> {
    let mut current = base;
    let mut stages = Vec::with_capacity(betas.len());
    let mut last: Option<Fit<MrLdmSetup>> = None;
    let mut evaluations = 0;
    for (k, &beta) in betas.iter().enumerate() {
        current.params.beta = beta;
        let stage_search = if k == 0 { search } else { Search { starts: 1, ..search } };
        let fit = calibrate(data, current, stage_search, progress)?;
        evaluations += fit.evaluations;
        stages.push(AnnealStage { beta, mae: fit.score.mae, evaluations: fit.evaluations });
        current = fit.params;
        last = Some(fit);
    }
    let mut fit = match last {
        Some(f) => f,
        None => calibrate(data, base, search, progress)?,
    };
    fit.evaluations = evaluations.max(fit.evaluations);
    Ok((fit, stages))
}

/// One fold of a cross-validation: calibrated on the other folds, scored on
/// this one.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct FoldScore {
    /// The fold's index, from 0.
    pub fold: usize,
    /// Interactions calibrated on.
    pub train_interactions: usize,
    /// Interactions held out.
    pub test_interactions: usize,
    /// Observations held out.
    pub test_observations: usize,
    /// The calibrated parameters' MAE on the training folds.
    pub train_mae: f64,
    /// Their MAE on this fold.
    pub test_mae: f64,
    /// The baselines counted on the training folds, scored on this fold.
    pub baselines: Baselines,
    /// Whether `test_mae` is below the held-out prior's.
    pub beats_prior: bool,
}

/// A K-fold cross-validation by interaction: every interaction is held out
/// once, from a model calibrated on the others.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct CrossValidation {
    /// Number of folds.
    pub folds: usize,
    /// Seed of the split.
    pub seed: u64,
    /// Per fold.
    pub per_fold: Vec<FoldScore>,
    /// Held-out MAE over all observations (each observation once).
    pub mae: f64,
    /// The held-out label prior's MAE, the same way.
    pub prior_mae: f64,
    /// The held-out label frequencies' MAE, the same way.
    pub frequencies_mae: f64,
    /// Whether the held-out MAE is below the held-out prior's.
    pub beats_prior: bool,
}

/// Why a cross-validation could not run.
#[derive(Debug, thiserror::Error)]
pub enum FoldError {
    /// Fewer than two folds, or more folds than interactions.
    #[error("--folds {folds}: needs 2 <= folds <= interactions ({interactions})")]
    Folds {
        /// Folds asked for.
        folds: usize,
        /// Interactions there are.
        interactions: usize,
    },
    /// A calibration failed.
    #[error(transparent)]
    Fit(#[from] argmin::core::Error),
    /// A parameter set was refused.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Which fold each interaction falls in: a seeded shuffle, then round robin.
pub fn fold_of(interactions: usize, folds: usize, seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..interactions).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed ^ 0x5eed_f01d));
    for i in (1..order.len()).rev() {
        order.swap(i, rng.random_range(0..=i));
    }
    let mut fold = vec![0; interactions];
    for (pos, &i) in order.iter().enumerate() {
        fold[i] = pos % folds;
    }
    fold
}

/// Calibrates on all folds but one and scores on that one, for each fold
/// (the folds one after another, each calibration's starts in parallel).
/// `progress` advances by [`Search::iterations`] per fold.
pub fn cross_validate<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    base: C,
    search: Search,
    folds: usize,
    seed: u64,
    progress: &ProgressSink,
) -> Result<CrossValidation, FoldError> {
    cross_validate_with(data, folds, seed, |train| calibrate(train, base, search, progress))
}

/// [`cross_validate`] with any calibration `fit` (an annealed one, say),
/// called once per fold on the training interactions.
pub fn cross_validate_with<C: Calibrated>(
    data: &[(&Interaction, &[Label])],
    folds: usize,
    seed: u64,
    fit: impl Fn(&[(&Interaction, &[Label])]) -> Result<Fit<C>, argmin::core::Error>,
) -> Result<CrossValidation, FoldError> {
    if folds < 2 || folds > data.len() {
        return Err(FoldError::Folds { folds, interactions: data.len() });
    }
    let fold = fold_of(data.len(), folds, seed);
    let mut per_fold = Vec::with_capacity(folds);
    let (mut err, mut prior, mut freq, mut n) = (0.0, 0.0, 0.0, 0usize);
    for k in 0..folds {
        let train: Vec<_> = data.iter().zip(&fold).filter(|(_, f)| **f != k).map(|(d, _)| *d).collect();
        let test: Vec<_> = data.iter().zip(&fold).filter(|(_, f)| **f == k).map(|(d, _)| *d).collect();
        let fit = fit(&train)?;
        let score = fit.params.score(&test)?;
        let baselines = Baselines::of(&objective::label_counts(&train), &objective::label_counts(&test));
        let m = score.observations;
        err += score.mae * m as f64;
        prior += baselines.prior_mae * m as f64;
        freq += baselines.frequencies_mae * m as f64;
        n += m;
        per_fold.push(FoldScore {
            fold: k,
            train_interactions: train.len(),
            test_interactions: test.len(),
            test_observations: m,
            train_mae: fit.score.mae,
            test_mae: score.mae,
            beats_prior: score.mae < baselines.prior_mae - 1e-12,
            baselines,
        });
    }
    let mean = |x: f64| if n > 0 { x / n as f64 } else { 0.0 };
    Ok(CrossValidation {
        folds,
        seed,
        per_fold,
        mae: mean(err),
        prior_mae: mean(prior),
        frequencies_mae: mean(freq),
        beats_prior: mean(err) < mean(prior) - 1e-12,
    })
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

/// [`calibrate`] and [`calibrate_per_lag`] for each calibrated model,
/// compiled here once per model: a caller that goes through this trait
/// does not compile the optimisers again for its own crate (in a release
/// build, that was most of the command line's build).
pub trait Fitting: Calibrated {
    /// [`calibrate`] for this model.
    fn fit(
        data: &[(&Interaction, &[Label])],
        base: Self,
        search: Search,
        progress: &ProgressSink,
    ) -> Result<Fit<Self>, argmin::core::Error>;
    /// [`calibrate_per_lag`] for this model.
    fn fit_per_lag(
        data: &[(&Interaction, &[Label])],
        base: Self,
        search: Search,
        progress: &ProgressSink,
    ) -> Result<Vec<LagFit<Self>>, argmin::core::Error>;
}

macro_rules! fitting {
    ($($model:ty),*) => {$(
        impl Fitting for $model {
            fn fit(
                data: &[(&Interaction, &[Label])],
                base: Self,
                search: Search,
                progress: &ProgressSink,
            ) -> Result<Fit<Self>, argmin::core::Error> {
                calibrate(data, base, search, progress)
            }
            fn fit_per_lag(
                data: &[(&Interaction, &[Label])],
                base: Self,
                search: Search,
                progress: &ProgressSink,
            ) -> Result<Vec<LagFit<Self>>, argmin::core::Error> {
                calibrate_per_lag(data, base, search, progress)
            }
        }
    )*};
}

fitting!(MrLdmSetup, RglcParams, MrLdmWithBeta, MrLdmRampYield, MrLdmLeaderRate);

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
                mrldm_model::lag::most_frequent([Label::DoNothing, Label::YieldBehind, Label::GapClosing], count)
                    .unwrap_or(Label::DoNothing);
            Ok(LagFit { interaction_id: it.id.clone(), fit, dominant_label })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Sample, Vehicle};
    use mrldm_model::lag::Kinematics;

    #[test]
    fn fixing_an_unknown_or_out_of_bounds_parameter_is_a_typed_error() {
        let mut search = Search::default();
        assert_eq!(search.fix::<MrLdmSetup>("tau", 1.2), Ok(()));
        match search.fix::<MrLdmSetup>("phi9", 1.0) {
            Err(FixError::Unknown { name, known }) => {
                assert!(name == "phi9" && known.starts_with("phi1, phi2"), "{known}")
            }
            other => panic!("{other:?}"),
        }
        let e = search.fix::<MrLdmSetup>("tau", 1e9).unwrap_err();
        assert!(matches!(e, FixError::OutOfBounds { value: 1e9, .. }), "{e:?}");
        assert!(e.to_string().starts_with("--fix tau=1000000000: outside its bounds ["), "{e}");
    }

    fn interaction(id: &str, n: usize) -> Interaction {
        let veh = |s: f64, d: f64, v: f64| Vehicle { kin: Kinematics { s, d, v }, len: 4.8 };
        let samples = (0..n)
            .map(|k| {
                let t = k as f64 * 0.1;
                Sample {
                    t,
                    lag: veh(25.0 * t, 0.0, 25.0),
                    merger: veh(30.0 + 22.0 * t, -3.5, 22.0),
                    leader: Some(veh(90.0 + 25.0 * t, 0.0, 25.0)),
                    ramp_end_s: 250.0,
                }
            })
            .collect();
        Interaction { id: id.into(), samples }
    }

    #[test]
    fn a_latin_hypercube_puts_one_start_in_every_stratum() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 8;
        let pts = design_points(Design::LatinHypercube, n, &LOWER, &UPPER, &mut rng);
        for d in 0..LOWER.len() {
            let mut strata: Vec<usize> =
                pts.iter().map(|p| (((p[d] - LOWER[d]) / (UPPER[d] - LOWER[d])) * n as f64).floor() as usize).collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..n).collect::<Vec<_>>(), "coordinate {d}");
        }
        // The uniform design draws the same way it always did.
        let mut a = ChaCha8Rng::seed_from_u64(3);
        let u = design_points(Design::Uniform, 2, &LOWER, &UPPER, &mut a);
        let mut b = ChaCha8Rng::seed_from_u64(3);
        let first: Vec<f64> = LOWER.iter().zip(&UPPER).map(|(lo, hi)| b.random_range(*lo..*hi)).collect();
        assert_eq!(u[0], first);
    }

    #[test]
    fn folds_split_by_interaction_evenly_and_by_seed() {
        let f = fold_of(10, 3, 7);
        assert_eq!(f, fold_of(10, 3, 7), "seeded");
        let sizes: Vec<usize> = (0..3).map(|k| f.iter().filter(|x| **x == k).count()).collect();
        assert_eq!(sizes, [4, 3, 3]);
        assert_ne!(f, fold_of(10, 3, 8), "another seed, another split");
    }

    #[test]
    fn held_out_baselines_by_hand() {
        // Two interactions of 10 do-nothing observations, two of 10 yield
        // behind; two folds of two interactions each.
        let its = [interaction("a", 10), interaction("b", 10), interaction("c", 10), interaction("d", 10)];
        let dn = vec![Label::DoNothing; 10];
        let yb = vec![Label::YieldBehind; 10];
        let data: Vec<(&Interaction, &[Label])> = vec![(&its[0], &dn), (&its[1], &dn), (&its[2], &yb), (&its[3], &yb)];
        let base = MrLdmSetup::new(MrLdmParams::default(), MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 });
        let search = Search { starts: 1, seed: 1, max_iters: 5, ..Search::default() };
        let seed = 3;
        let cv = cross_validate(&data, base, search, 2, seed, &silent()).unwrap();
        let fold = fold_of(4, 2, seed);
        assert_eq!(cv.per_fold.len(), 2);
        for f in &cv.per_fold {
            let test: Vec<usize> = (0..4).filter(|i| fold[*i] == f.fold).collect();
            let test_dn = test.iter().filter(|i| **i < 2).count();
            // Training: the other two. Both of one label -> that label is the
            // prior, and every held-out observation of the other is an error;
            // one of each -> a tie, do nothing, half wrong.
            let (want_prior, want_mae) = match test_dn {
                2 => ("yield_behind", 1.0),
                0 => ("do_nothing", 1.0),
                _ => ("do_nothing", 0.5),
            };
            assert_eq!(f.baselines.prior_label, want_prior, "fold {f:?}");
            assert!((f.baselines.prior_mae - want_mae).abs() < 1e-12, "fold {f:?}");
            // Frequencies: each label's training share; held out 1 - share.
            let train_dn = 2 - test_dn;
            let share_dn = train_dn as f64 / 2.0;
            let want_freq = (test_dn as f64 * (1.0 - share_dn) + (2 - test_dn) as f64 * share_dn) / 2.0;
            assert!((f.baselines.frequencies_mae - want_freq).abs() < 1e-12, "fold {f:?}");
            assert_eq!((f.test_interactions, f.test_observations), (2, 20));
        }
        let weighted = cv.per_fold.iter().map(|f| f.test_mae * 20.0).sum::<f64>() / 40.0;
        assert!((cv.mae - weighted).abs() < 1e-12);
        assert!(matches!(cross_validate(&data, base, search, 5, 1, &silent()), Err(FoldError::Folds { .. })));
        assert!(matches!(cross_validate(&data, base, search, 1, 1, &silent()), Err(FoldError::Folds { .. })));
    }
}
