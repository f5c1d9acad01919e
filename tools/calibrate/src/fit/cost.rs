//! The cost the optimisers minimise: the objective over the data, the
//! prior that shrinks towards the start, and its bounded form.

use argmin::core::{CostFunction, Gradient};

use crate::data::Interaction;
use crate::labels::Label;

use super::*;

#[derive(Clone)]
pub(super) struct Objective<'a, C> {
    pub(super) data: &'a [(&'a Interaction, &'a [Label])],
    pub(super) base: C,
    pub(super) space: &'a Space,
    pub(super) loss: Loss,
    pub(super) prior: Prior,
}

/// [`Search::shrink`] as the cost adds it: `weight / n * |z - centre|^2`
/// over the free coordinates in the unbounded space, `n` the observations.
#[derive(Clone)]
pub(super) struct Prior {
    per_observation: f64,
    centre: Vec<f64>,
}

impl Prior {
    pub(super) fn of<C: Calibrated>(shrink: f64, space: &Space, base: &C, data: &[(&Interaction, &[Label])]) -> Self {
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
pub(super) struct BoundedObjective<'a, C>(pub(super) Objective<'a, C>);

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
