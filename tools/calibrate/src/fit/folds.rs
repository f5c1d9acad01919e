//! Cross-validation: seeded folds by interaction, each calibrated on the
//! others and scored on itself, beside the baselines.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::data::Interaction;
use crate::labels::Label;
use crate::objective::{self, Baselines};
use mrldm_model::lag::decision::mix64;
use mrldm_model::lag::ModelError;

use super::*;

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
