//! The upper-level objective of the paper's bi-level calibration: for every
//! labelled observation, one minus the probability the model gives the
//! observed behaviour (paper, Section III-C).

use std::collections::BTreeMap;
use std::convert::Infallible;

use serde::Serialize;

use crate::data::{Interaction, Sample};
use crate::labels::Label;
use mrldm_model::model::{Equilibrium, LagAction, MergerSpacing, ModelError, MrLdm};
use mrldm_model::rglc::{Rglc, RglcHistory};

/// The probability the model gives a label: `q_DN`, `q_YB`, or for gap
/// closing (yield ahead and block are not separable longitudinally) the
/// larger of `q_YA` and `q_Bk`, as the paper scores it.
pub fn label_probability(q: &[f64; 4], label: Label) -> f64 {
    match label {
        Label::DoNothing => q[LagAction::DoNothing.index()],
        Label::YieldBehind => q[LagAction::YieldBehind.index()],
        Label::GapClosing => q[LagAction::YieldAhead.index()].max(q[LagAction::Block.index()]),
    }
}

/// MAE over observations, overall and per label.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Score {
    /// Mean of `1 - q_label` over all observations.
    pub mae: f64,
    /// The same over the yield-behind and gap-closing observations only (the
    /// two behaviours RGLC has), as the first MAE of the paper's Table II.
    pub mae_without_do_nothing: f64,
    /// Number of labelled observations.
    pub observations: usize,
    /// The same, per label: `{label: {"mae", "observations"}}`.
    pub per_label: BTreeMap<String, LabelScore>,
}

/// MAE and count of one label.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct LabelScore {
    /// Mean of `1 - q_label`.
    pub mae: f64,
    /// Observations with this label.
    pub observations: usize,
}

/// Scores `model` on interactions and their labels (one label per sample).
/// The lower level: at every observation the game is solved afresh
/// (equilibria, selection with continuity along the interaction, QRE).
pub fn score(model: &MrLdm, spacing: &MergerSpacing, labelled: &[(&Interaction, &[Label])]) -> Score {
    let scored = tally(labelled, |s, previous: &mut Option<Equilibrium>| {
        let (eq, q) = model.respond(&s.game_state(), spacing, previous.as_ref());
        *previous = Some(eq);
        Ok::<_, Infallible>(q)
    });
    match scored {
        Ok(score) => score,
        Err(never) => match never {},
    }
}

/// Scores the RGLC baseline: its stage games accumulate along each
/// interaction. It gives do nothing probability 0, so every do-nothing
/// observation counts an error of 1 in [`Score::mae`];
/// [`Score::mae_without_do_nothing`] is its MAE on its own two behaviours.
pub fn score_rglc(model: &Rglc, labelled: &[(&Interaction, &[Label])]) -> Result<Score, ModelError> {
    tally(labelled, |s, history: &mut RglcHistory| model.step(s.t, &s.rglc_state(), history))
}

/// The scoring loop both models share: `predict` gives the probabilities of
/// one sample, with a memory `M` that starts afresh for every interaction.
fn tally<M: Default, E>(
    labelled: &[(&Interaction, &[Label])],
    mut predict: impl FnMut(&Sample, &mut M) -> Result<[f64; 4], E>,
) -> Result<Score, E> {
    let mut sums: BTreeMap<Label, (f64, usize)> = BTreeMap::new();
    for (it, labels) in labelled {
        let mut memory = M::default();
        for (s, l) in it.samples.iter().zip(labels.iter()) {
            let q = predict(s, &mut memory)?;
            let e = sums.entry(*l).or_default();
            e.0 += 1.0 - label_probability(&q, *l);
            e.1 += 1;
        }
    }
    let mean = |(total, n): (f64, usize)| if n > 0 { total / n as f64 } else { 0.0 };
    let sum = |skip: Option<Label>| {
        sums.iter().filter(|(l, _)| Some(**l) != skip).fold((0.0, 0), |(a, b), (_, (s, k))| (a + s, b + k))
    };
    let all = sum(None);
    Ok(Score {
        mae: mean(all),
        mae_without_do_nothing: mean(sum(Some(Label::DoNothing))),
        observations: all.1,
        per_label: sums
            .into_iter()
            .map(|(l, (s, k))| (l.name().to_string(), LabelScore { mae: s / k as f64, observations: k }))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gap_closing_takes_the_larger_of_yield_ahead_and_block() {
        let q = [0.1, 0.2, 0.6, 0.1];
        assert_eq!(label_probability(&q, Label::GapClosing), 0.6);
        assert_eq!(label_probability(&q, Label::YieldBehind), 0.1);
        assert_eq!(label_probability(&q, Label::DoNothing), 0.1);
    }
}
