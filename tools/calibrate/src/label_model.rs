//! What labels each decision leaves: the observation model between the
//! lag's four decisions and the paper's three labels, which the
//! log-likelihood ([`crate::objective`]) scores the labels through.
//!
//! The paper's mapping is exact: yield behind leaves yield behind, yield
//! ahead and block leave gap closing, do nothing leaves do nothing. In
//! traffic the labels are noisier than that (a lag that does nothing behind
//! a leader that speeds up is labelled yield behind). A measured model,
//! from runs whose decisions are known (`mrldm data label --decisions
//! --label-model`), lets a fit explain a label by any decision that leaves
//! it as often as it does.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::labels::{Agreement, Label};
use mrldm_model::lag::LagAction;

/// For each decision (by [`LagAction::index`]), the probabilities of the
/// three labels (by their place in [`Label::ALL`]); every row sums to 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelModel {
    rows: [[f64; 3]; 4],
}

impl Default for LabelModel {
    /// The paper's mapping.
    fn default() -> Self {
        Self::paper()
    }
}

/// A label model that cannot be used, with where it went wrong.
#[derive(Debug, Error)]
pub enum LabelModelError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not TOML, or not tables of three numbers.
    #[error("{path}: {}", source.message())]
    Parse {
        /// The file.
        path: String,
        /// The TOML reader's error.
        #[source]
        source: Box<toml::de::Error>,
    },
    /// The tables are not a label model.
    #[error("{path}: {message}")]
    Invalid {
        /// The file.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// Fewest samples of a decision for its measured row to be used: below,
/// [`LabelModel::measured`] keeps the paper's row for it.
pub const MIN_SAMPLES: usize = 200;

/// One decision's row in a label-model file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Row {
    do_nothing: f64,
    yield_behind: f64,
    gap_closing: f64,
    /// Samples it was measured on (0: the paper's row).
    #[serde(default)]
    samples: usize,
}

fn position(label: Label) -> usize {
    Label::ALL.iter().position(|l| *l == label).unwrap_or(0)
}

impl LabelModel {
    /// The paper's mapping: each decision leaves its own label.
    pub fn paper() -> Self {
        let mut rows = [[0.0; 3]; 4];
        for d in LagAction::ALL {
            rows[d.index()][position(Label::of_decision(d))] = 1.0;
        }
        Self { rows }
    }

    /// Each decision's label shares in `agreement`, for decisions with at
    /// least [`MIN_SAMPLES`] samples; the paper's row for the others. Also
    /// returns the samples each row was measured on (0 where it is the
    /// paper's).
    pub fn measured(agreement: &Agreement) -> (Self, [usize; 4]) {
        let mut model = Self::paper();
        let mut samples = [0; 4];
        for d in LagAction::ALL {
            let (all, _) = agreement.of(d);
            if all < MIN_SAMPLES {
                continue;
            }
            for l in Label::ALL {
                model.rows[d.index()][position(l)] = agreement.count(Some(d), l) as f64 / all as f64;
            }
            samples[d.index()] = all;
        }
        (model, samples)
    }

    /// The probability of `label` when the lag decides `decision`.
    pub fn p(&self, decision: LagAction, label: Label) -> f64 {
        self.rows[decision.index()][position(label)]
    }

    /// The probability of `label` under decision probabilities `q` (by
    /// [`LagAction::index`]): `sum_d q_d P(label | d)`.
    pub fn likelihood(&self, q: &[f64; 4], label: Label) -> f64 {
        let l = position(label);
        (0..4).map(|d| q[d] * self.rows[d][l]).sum()
    }

    /// Whether this is the paper's mapping.
    pub fn is_paper(&self) -> bool {
        *self == Self::paper()
    }

    /// The model as a TOML document: one table per decision, its label
    /// probabilities and the samples they were measured on.
    pub fn to_toml(&self, samples: &[usize; 4]) -> String {
        let mut table = BTreeMap::new();
        for d in LagAction::ALL {
            let r = &self.rows[d.index()];
            let row = Row {
                do_nothing: r[position(Label::DoNothing)],
                yield_behind: r[position(Label::YieldBehind)],
                gap_closing: r[position(Label::GapClosing)],
                samples: samples[d.index()],
            };
            table.insert(d.name(), row);
        }
        let body = toml::to_string(&table).unwrap_or_default();
        format!(
            "# What labels each decision leaves (mrldm data label --decisions --label-model): per decision, the share of\n\
             # its samples that carry each label. A decision with samples = 0 had fewer than {MIN_SAMPLES} and keeps\n\
             # the paper's mapping. Use with: mrldm calibrate global --loss log-loss --label-model FILE\n{body}"
        )
    }

    /// Parses a model written by [`LabelModel::to_toml`] (or by hand): a
    /// table for each of the four decisions with the three labels'
    /// probabilities, each finite, in [0, 1], summing to 1 within 1e-6.
    pub fn parse(text: &str, path: &str) -> Result<Self, LabelModelError> {
        let invalid = |message: String| LabelModelError::Invalid { path: path.to_string(), message };
        let mut table: BTreeMap<String, Row> =
            toml::from_str(text).map_err(|e| LabelModelError::Parse { path: path.to_string(), source: Box::new(e) })?;
        let mut rows = [[0.0; 3]; 4];
        for d in LagAction::ALL {
            let row = table.remove(d.name()).ok_or_else(|| invalid(format!("no [{}] table", d.name())))?;
            let values = [
                (Label::DoNothing, row.do_nothing),
                (Label::YieldBehind, row.yield_behind),
                (Label::GapClosing, row.gap_closing),
            ];
            for (l, v) in values {
                if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                    return Err(invalid(format!("{}.{} = {v}: must be a probability in [0, 1]", d.name(), l.name())));
                }
                rows[d.index()][position(l)] = v;
            }
            let sum: f64 = rows[d.index()].iter().sum();
            if (sum - 1.0).abs() > 1e-6 {
                return Err(invalid(format!("[{}]: the label probabilities sum to {sum}, not 1", d.name())));
            }
        }
        if let Some(name) = table.keys().next() {
            return Err(invalid(format!(
                "unknown table [{name}] (the decisions are yield_behind, yield_ahead, block, do_nothing)"
            )));
        }
        Ok(Self { rows })
    }

    /// Reads a model file ([`LabelModel::parse`]).
    pub fn read(path: &Path) -> Result<Self, LabelModelError> {
        let shown = path.display().to_string();
        let text =
            std::fs::read_to_string(path).map_err(|source| LabelModelError::Read { path: shown.clone(), source })?;
        Self::parse(&text, &shown)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_mapping_gives_each_decision_its_label() {
        let m = LabelModel::paper();
        let q = [0.1, 0.2, 0.3, 0.4];
        assert_eq!(m.likelihood(&q, Label::YieldBehind), q[LagAction::YieldBehind.index()]);
        assert_eq!(m.likelihood(&q, Label::GapClosing), q[LagAction::YieldAhead.index()] + q[LagAction::Block.index()]);
        assert_eq!(m.likelihood(&q, Label::DoNothing), q[LagAction::DoNothing.index()]);
        assert!(m.is_paper());
    }

    #[test]
    fn a_measured_model_counts_by_hand_and_keeps_the_paper_row_where_samples_are_few() {
        let mut a = Agreement::default();
        // Do nothing: 300 samples, 60 labelled yield behind, 30 gap closing.
        for (l, n) in [(Label::DoNothing, 210), (Label::YieldBehind, 60), (Label::GapClosing, 30)] {
            (0..n).for_each(|_| a.add(Some(LagAction::DoNothing), l));
        }
        // Yield behind: 250 samples, 150 of them its own label.
        for (l, n) in [(Label::DoNothing, 100), (Label::YieldBehind, 150)] {
            (0..n).for_each(|_| a.add(Some(LagAction::YieldBehind), l));
        }
        // Block: 10 samples, too few.
        (0..10).for_each(|_| a.add(Some(LagAction::Block), Label::DoNothing));
        // Before the first decision: not counted in any row.
        (0..500).for_each(|_| a.add(None, Label::YieldBehind));
        let (m, samples) = LabelModel::measured(&a);
        assert_eq!(samples, [250, 0, 0, 300]);
        assert_eq!(m.p(LagAction::DoNothing, Label::YieldBehind), 0.2);
        assert_eq!(m.p(LagAction::DoNothing, Label::GapClosing), 0.1);
        assert_eq!(m.p(LagAction::YieldBehind, Label::YieldBehind), 0.6);
        assert_eq!(m.p(LagAction::Block, Label::GapClosing), 1.0);
        assert_eq!(m.p(LagAction::YieldAhead, Label::GapClosing), 1.0);
        // q all on do nothing: a yield-behind label is as likely as do nothing leaves it.
        assert_eq!(m.likelihood(&[0.0, 0.0, 0.0, 1.0], Label::YieldBehind), 0.2);
        // Written and read back, the same model.
        let text = m.to_toml(&samples);
        assert_eq!(LabelModel::parse(&text, "m.toml").unwrap(), m);
    }

    #[test]
    fn a_bad_file_is_refused_with_what_is_wrong() {
        let good = LabelModel::paper().to_toml(&[0; 4]);
        let err = |text: &str| LabelModel::parse(text, "m.toml").unwrap_err().to_string();
        assert!(
            err(&good.replace("[block]", "[blok]")).contains("no [block] table"),
            "{}",
            err(&good.replace("[block]", "[blok]"))
        );
        let half = good.replacen("do_nothing = 1.0", "do_nothing = 0.5", 1);
        assert!(err(&half).contains("sum to 0.5"), "{}", err(&half));
        let nan = good.replacen("do_nothing = 1.0", "do_nothing = nan", 1);
        assert!(err(&nan).contains("must be a probability"), "{}", err(&nan));
        assert!(err(&(good.clone() + "[merge]\ndo_nothing = 1.0\nyield_behind = 0.0\ngap_closing = 0.0\n"))
            .contains("unknown table [merge]"));
        assert!(err("[do_nothing]\ndo_nothing = 1.0\n").contains("m.toml"));
        // Not TOML at all: the reader's own error underneath, kept typed.
        let e = LabelModel::parse("[block\n", "m.toml").unwrap_err();
        assert!(matches!(e, LabelModelError::Parse { .. }), "{e}");
        assert!(std::error::Error::source(&e).is_some() && e.to_string().starts_with("m.toml: "), "{e}");
    }
}
