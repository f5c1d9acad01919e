//! The upper-level objective of the paper's bi-level calibration: for every
//! labelled observation, one minus the probability the model gives the
//! observed behaviour (paper, Section III-C).

use std::collections::BTreeMap;
use std::convert::Infallible;

use serde::Serialize;

use crate::data::{Interaction, Sample};
use crate::label_model::LabelModel;
use crate::labels::Label;
use mrldm_model::lag::decision::window_expired;
use mrldm_model::lag::{Equilibrium, LagAction, MergerSpacing, ModelError, MrLdm};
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

/// The likelihood of a label under the model's decision probabilities:
/// `q_DN`, `q_YB`, or for gap closing `q_YA + q_Bk` (either decision
/// leaves it), floored at [`LIKELIHOOD_FLOOR`]. Unlike
/// [`label_probability`] it sums to one over the three labels.
pub fn label_likelihood(q: &[f64; 4], label: Label) -> f64 {
    LabelModel::paper().likelihood(q, label).max(LIKELIHOOD_FLOOR)
}

/// Floor of [`label_likelihood`]: a label the model gives probability 0
/// (RGLC's do nothing, a QRE far from it) costs `-ln(1e-6)`, about 13.8,
/// instead of infinity.
pub const LIKELIHOOD_FLOOR: f64 = 1e-6;

/// MAE over observations, overall and per label.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Score {
    /// Mean of `1 - q_label` over all observations.
    pub mae: f64,
    /// Mean negative log-likelihood of the labels,
    /// `-ln label_likelihood(q, label)` (or, scored through a measured
    /// [`LabelModel`], `-ln max(sum_d q_d P(label | d), floor)`): a proper
    /// scoring rule, lowest in expectation for the probabilities that
    /// generated the labels, which the MAE is not (it rewards putting all
    /// probability on the likelier label).
    pub log_loss: f64,
    /// The same over the yield-behind and gap-closing observations only (the
    /// two behaviours RGLC has), as the first MAE of the paper's Table II.
    pub mae_without_do_nothing: f64,
    /// Number of labelled observations.
    pub observations: usize,
    /// The same, per label: `{label: {"mae", "observations"}}`.
    pub per_label: BTreeMap<String, LabelScore>,
    /// What the label shares of these observations predict on their own.
    pub baselines: Baselines,
    /// Whether the model's MAE is below the label prior's: a model that does
    /// not beat it learned nothing the label shares do not say.
    pub beats_prior: bool,
}

/// The two predictors that know only the labels' shares, scored on the
/// observations they were counted on (or, held out, counted on the
/// training observations and scored on the held-out ones).
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct Baselines {
    /// The most frequent label (earliest of do nothing, yield behind, gap
    /// closing on ties): the **label prior** predicts it with probability 1.
    pub prior_label: String,
    /// The label prior's MAE: the share of observations with another label.
    pub prior_mae: f64,
    /// Each label's share: the **label frequencies** predictor gives each
    /// label its share as probability.
    pub frequencies: BTreeMap<String, f64>,
    /// The label frequencies' MAE, `sum_l n_l (1 - share_l) / n`.
    pub frequencies_mae: f64,
    /// Each predictor's MAE per label: `{label: [prior, frequencies]}`.
    pub per_label: BTreeMap<String, [f64; 2]>,
}

/// The three labels in their fixed order.
const LABELS: [Label; 3] = [Label::DoNothing, Label::YieldBehind, Label::GapClosing];

impl Baselines {
    /// The predictors counted on `train` (observations per label), scored on
    /// `test` (the same counts for in-sample baselines).
    pub fn of(train: &BTreeMap<Label, usize>, test: &BTreeMap<Label, usize>) -> Self {
        let n_train: usize = train.values().sum();
        let n_test: usize = test.values().sum();
        let count = |m: &BTreeMap<Label, usize>, l: Label| m.get(&l).copied().unwrap_or(0);
        let prior = mrldm_model::lag::most_frequent(LABELS, |l| count(train, l)).unwrap_or(Label::DoNothing);
        let share = |l: Label| if n_train > 0 { count(train, l) as f64 / n_train as f64 } else { 0.0 };
        let mean = |err: &dyn Fn(Label) -> f64| {
            let total: f64 = LABELS.iter().map(|&l| count(test, l) as f64 * err(l)).sum();
            if n_test > 0 {
                total / n_test as f64
            } else {
                0.0
            }
        };
        let prior_err = |l: Label| if l == prior { 0.0 } else { 1.0 };
        let freq_err = |l: Label| 1.0 - share(l);
        Baselines {
            prior_label: prior.name().to_string(),
            prior_mae: mean(&prior_err),
            frequencies: LABELS.iter().map(|&l| (l.name().to_string(), share(l))).collect(),
            frequencies_mae: mean(&freq_err),
            per_label: LABELS
                .iter()
                .filter(|&&l| count(test, l) > 0)
                .map(|&l| (l.name().to_string(), [prior_err(l), freq_err(l)]))
                .collect(),
        }
    }
}

/// Observations per label.
pub fn label_counts(labelled: &[(&Interaction, &[Label])]) -> BTreeMap<Label, usize> {
    let mut counts = BTreeMap::new();
    for (_, labels) in labelled {
        for l in labels.iter() {
            *counts.entry(*l).or_insert(0) += 1;
        }
    }
    counts
}

/// MAE and count of one label.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct LabelScore {
    /// Mean of `1 - q_label`.
    pub mae: f64,
    /// Observations with this label.
    pub observations: usize,
}

/// Which state's probabilities a sample is scored by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scoring {
    /// The paper's: every sample by the QRE of its own state.
    #[default]
    EachSample,
    /// As the lag decides (the decision window): a sample by the QRE of the
    /// state where the window in force began, windows of `window_s` from the
    /// interaction's first sample (with `sigma_s > 0` the model draws their
    /// lengths; this scoring takes the mean).
    HeldWindow,
}

/// What one interaction's scoring remembers: the equilibrium last selected
/// (continuity) and, for [`Scoring::HeldWindow`], the probabilities held,
/// the time left in their window and the last sample's time.
#[derive(Default)]
struct Held {
    previous: Option<Equilibrium>,
    held: Option<[f64; 4]>,
    remaining_s: f64,
    last_t: Option<f64>,
}

/// Scores `model` on interactions and their labels (one label per sample).
/// The lower level: at every observation the game is solved afresh
/// (equilibria, selection with continuity along the interaction, QRE).
pub fn score(model: &MrLdm, spacing: &MergerSpacing, labelled: &[(&Interaction, &[Label])]) -> Score {
    score_through(model, spacing, labelled, &LabelModel::paper(), Scoring::EachSample)
}

/// As [`score`], with the log-likelihood taken through `labels`, what each
/// decision leaves (the MAE stays the paper's), and each sample scored as
/// `scoring` says. The game is solved at every sample either way, so that
/// equilibrium continuity follows the interaction as the lag's does.
pub fn score_through(
    model: &MrLdm,
    spacing: &MergerSpacing,
    labelled: &[(&Interaction, &[Label])],
    labels: &LabelModel,
    scoring: Scoring,
) -> Score {
    let window_s = model.params().window_s;
    let scored = tally(labelled, labels, |s, m: &mut Held| {
        let (eq, q) = model.respond(&s.game_state(), spacing, m.previous.as_ref());
        m.previous = Some(eq);
        if scoring == Scoring::EachSample {
            return Ok::<_, Infallible>(q);
        }
        // The lag's own rule (`LagDecision::step`): a decision is taken when
        // the window has expired and held for `window_s`.
        let dt = m.last_t.map_or(0.0, |t0| s.t - t0);
        m.last_t = Some(s.t);
        m.remaining_s -= dt;
        match m.held {
            Some(held) if !window_expired(m.remaining_s, dt) => Ok(held),
            _ => {
                m.held = Some(q);
                m.remaining_s = window_s;
                Ok(q)
            }
        }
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
    tally(labelled, &LabelModel::paper(), |s, history: &mut RglcHistory| model.step(s.t, &s.rglc_state(), history))
}

/// The scoring loop both models share: `predict` gives the probabilities of
/// one sample, with a memory `M` that starts afresh for every interaction;
/// the log-likelihood goes through `label_model`.
fn tally<M: Default, E>(
    labelled: &[(&Interaction, &[Label])],
    label_model: &LabelModel,
    mut predict: impl FnMut(&Sample, &mut M) -> Result<[f64; 4], E>,
) -> Result<Score, E> {
    let mut sums: BTreeMap<Label, (f64, usize)> = BTreeMap::new();
    let mut log_loss = 0.0;
    for (it, labels) in labelled {
        let mut memory = M::default();
        for (s, l) in it.samples.iter().zip(labels.iter()) {
            let q = predict(s, &mut memory)?;
            let e = sums.entry(*l).or_default();
            e.0 += 1.0 - label_probability(&q, *l);
            e.1 += 1;
            log_loss -= label_model.likelihood(&q, *l).max(LIKELIHOOD_FLOOR).ln();
        }
    }
    let mean = |(total, n): (f64, usize)| if n > 0 { total / n as f64 } else { 0.0 };
    let sum = |skip: Option<Label>| {
        sums.iter().filter(|(l, _)| Some(**l) != skip).fold((0.0, 0), |(a, b), (_, (s, k))| (a + s, b + k))
    };
    let all = sum(None);
    let counts: BTreeMap<Label, usize> = sums.iter().map(|(l, (_, k))| (*l, *k)).collect();
    let baselines = Baselines::of(&counts, &counts);
    Ok(Score {
        beats_prior: mean(all) < baselines.prior_mae - 1e-12,
        baselines,
        mae: mean(all),
        log_loss: mean((log_loss, all.1)),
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
    fn baselines_by_hand() {
        // 6 do nothing, 3 yield behind, 1 gap closing.
        let counts: BTreeMap<Label, usize> =
            [(Label::DoNothing, 6), (Label::YieldBehind, 3), (Label::GapClosing, 1)].into_iter().collect();
        let b = Baselines::of(&counts, &counts);
        assert_eq!(b.prior_label, "do_nothing");
        assert!((b.prior_mae - 0.4).abs() < 1e-12);
        // 6 (1 - 0.6) + 3 (1 - 0.3) + 1 (1 - 0.1) = 2.4 + 2.1 + 0.9 = 5.4, over 10.
        assert!((b.frequencies_mae - 0.54).abs() < 1e-12);
        assert_eq!(b.per_label["yield_behind"], [1.0, 0.7]);
        // Held out: counted on the training observations, scored on others.
        let test: BTreeMap<Label, usize> = [(Label::YieldBehind, 2), (Label::DoNothing, 2)].into_iter().collect();
        let h = Baselines::of(&counts, &test);
        assert!((h.prior_mae - 0.5).abs() < 1e-12);
        assert!((h.frequencies_mae - (2.0 * 0.4 + 2.0 * 0.7) / 4.0).abs() < 1e-12);
        assert!(!h.per_label.contains_key("gap_closing"));
        // Ties go to the earliest label.
        let tie: BTreeMap<Label, usize> = [(Label::YieldBehind, 2), (Label::GapClosing, 2)].into_iter().collect();
        assert_eq!(Baselines::of(&tie, &tie).prior_label, "yield_behind");
    }

    #[test]
    fn gap_closing_takes_the_larger_of_yield_ahead_and_block() {
        let q = [0.1, 0.2, 0.6, 0.1];
        assert_eq!(label_probability(&q, Label::GapClosing), 0.6);
        assert_eq!(label_probability(&q, Label::YieldBehind), 0.1);
        assert_eq!(label_probability(&q, Label::DoNothing), 0.1);
    }

    #[test]
    fn the_likelihood_sums_yield_ahead_and_block_and_is_floored() {
        // q in LagAction order: yield behind, yield ahead, block, do nothing.
        let q = [0.1, 0.2, 0.6, 0.1];
        assert_eq!(label_likelihood(&q, Label::GapClosing), 0.8);
        let total: f64 = Label::ALL.iter().map(|l| label_likelihood(&q, *l)).sum();
        assert!((total - 1.0).abs() < 1e-12);
        assert_eq!(label_likelihood(&[0.0, 1.0, 0.0, 0.0], Label::DoNothing), LIKELIHOOD_FLOOR);
    }

    /// The merger's spacing the synthetic scenes' lags assume.
    fn scene_spacing() -> MergerSpacing {
        let idm = mrldm_model::dynamics::IdmParams::default();
        MergerSpacing { s0_m: idm.s0_m, time_headway_s: idm.time_headway_s }
    }

    /// Synthetic interactions of the default profile (2-s windows, no
    /// noise) with their decisions, and those decisions as labels.
    fn decided(n: usize) -> (Vec<crate::synth::Decided>, Vec<Vec<Label>>) {
        let profile = mrldm_model::profile::Profile::builtin("default").unwrap();
        let runs = crate::synth::population_in(crate::synth::Scenes::Ramp, &[profile], n, 3, 0.0).unwrap();
        let labels = runs.iter().map(|(_, d)| d.iter().map(|d| Label::of_decision(d.unwrap())).collect()).collect();
        (runs, labels)
    }

    /// The default profile with `window_s`, and its held-window and
    /// each-sample scores on `runs` labelled `labels`.
    fn held_and_each(window_s: f64, runs: &[crate::synth::Decided], labels: &[Vec<Label>]) -> (MrLdm, Score, Score) {
        let mut profile = mrldm_model::profile::Profile::builtin("default").unwrap();
        profile.mrldm.window_s = window_s;
        let model = MrLdm::new(profile.mrldm).unwrap();
        let refs: Vec<(&Interaction, &[Label])> =
            runs.iter().zip(labels).map(|((i, _), l)| (i, l.as_slice())).collect();
        let score = |scoring| score_through(&model, &scene_spacing(), &refs, &LabelModel::paper(), scoring);
        let (held, each) = (score(Scoring::HeldWindow), score(Scoring::EachSample));
        (model, held, each)
    }

    #[test]
    fn held_window_scoring_holds_the_probabilities_where_the_lag_held_its_decision() {
        let (runs, labels) = decided(6);
        let (model, held, each) = held_and_each(2.0, &runs, &labels);
        let spacing = scene_spacing();
        // By hand, by index: 0.1-s samples, a window every 20 of them.
        let (mut total, mut n) = (0.0, 0);
        for ((it, ds), ls) in runs.iter().zip(&labels) {
            let mut previous = None;
            let mut window_q = [0.0; 4];
            for (k, (s, l)) in it.samples.iter().zip(ls).enumerate() {
                let (eq, q) = model.respond(&s.game_state(), &spacing, previous.as_ref());
                previous = Some(eq);
                if k % 20 == 0 {
                    window_q = q;
                } else {
                    // The lag changed its decision only where a window began.
                    assert_eq!(ds[k], ds[k - 1], "{} changed decision inside a window at sample {k}", it.id);
                }
                total += 1.0 - label_probability(&window_q, *l);
                n += 1;
            }
        }
        assert_eq!(held.observations, n);
        assert!((held.mae - total / n as f64).abs() < 1e-12, "{} against {}", held.mae, total / n as f64);
        assert!((held.mae - each.mae).abs() > 1e-3, "held {} and each-sample {} should differ", held.mae, each.mae);
    }

    #[test]
    fn with_a_zero_window_held_window_scoring_is_the_papers() {
        let (runs, labels) = decided(3);
        let (_, held, each) = held_and_each(0.0, &runs, &labels);
        assert_eq!(held, each);
    }
}
