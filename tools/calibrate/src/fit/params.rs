//! What can be fitted: the `Calibrated` trait and its implementations, the
//! bounds, the extra parameters and the space of free parameters.

use serde::Serialize;

use crate::data::Interaction;
use crate::label_model::LabelModel;
use crate::labels::Label;
use crate::objective::{self, Score, Scoring};
use mrldm_model::lag::{MergerSpacing, ModelError, MrLdm, MrLdmParams};
use mrldm_model::rglc::{Rglc, RglcParams};

use super::*;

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
pub(super) const fn with_extra(nine: [f64; 9], extra: f64) -> [f64; 10] {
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
pub(super) fn to_unbounded<C: Calibrated>(x: &[f64]) -> Vec<f64> {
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
pub(super) struct Space {
    /// Indices of the free parameters.
    pub(super) free: Vec<usize>,
    /// Every parameter's value, the held ones as held.
    template: Vec<f64>,
}

impl Space {
    pub(super) fn new<C: Calibrated>(base: &C, fixed: &[Option<f64>; MAX_PARAMS]) -> Self {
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
    pub(super) fn to_free<C: Calibrated>(&self, x: &[f64]) -> Vec<f64> {
        let z = to_unbounded::<C>(x);
        self.free.iter().map(|&i| z[i]).collect()
    }

    /// The whole bounded vector of the free parameters' bounded values `x`.
    pub(super) fn with_free(&self, x: &[f64]) -> Vec<f64> {
        let mut full = self.template.clone();
        for (&i, x) in self.free.iter().zip(x) {
            full[i] = *x;
        }
        full
    }

    /// The free parameters' bounds.
    pub(super) fn bounds<C: Calibrated>(&self) -> (Vec<f64>, Vec<f64>) {
        (self.free.iter().map(|&i| C::LOWER[i]).collect(), self.free.iter().map(|&i| C::UPPER[i]).collect())
    }

    /// The whole bounded vector of free coordinates `z`.
    pub(super) fn to_full<C: Calibrated>(&self, z: &[f64]) -> Vec<f64> {
        let mut x = self.template.clone();
        for (&i, z) in self.free.iter().zip(z) {
            x[i] = bounded(*z, C::LOWER[i], C::UPPER[i]);
        }
        x
    }
}
