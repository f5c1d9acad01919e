//! The calibration report: the paper's Table II (model, MAE, parameters,
//! time per iteration) as Markdown, and the per-lag parameters grouped by
//! each lag's dominant ground-truth behaviour, which `mrldm-plot` draws as
//! the paper's Figure 6.

use std::path::{Path, PathBuf};

use crate::fit::NAMES;

/// One per-lag row: the nine parameters and the dominant label.
#[derive(Debug, Clone, PartialEq)]
pub struct LagRow {
    /// phi1..phi8, tau.
    pub values: [f64; 9],
    /// `do_nothing`, `yield_behind` or `gap_closing`.
    pub dominant_label: String,
}

/// Why a per-lag file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading the CSV failed.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The CSV reader's error.
        #[source]
        source: csv::Error,
    },
    /// A column is missing or a value is not a number.
    #[error("{}: {message}", path.display())]
    Content {
        /// The file.
        path: PathBuf,
        /// Which column or line, and what is wrong.
        message: String,
    },
}

/// Reads a `mrldm calibrate per-lag` CSV.
pub fn read_per_lag(path: &Path) -> Result<Vec<LagRow>, ReportError> {
    let err = |m: String| ReportError::Content { path: path.into(), message: m };
    let read = |source| ReportError::Read { path: path.into(), source };
    let mut r = csv::Reader::from_path(path).map_err(read)?;
    let headers = r.headers().map_err(read)?.clone();
    let col = |n: &str| headers.iter().position(|h| h == n).ok_or_else(|| err(format!("no column {n:?}")));
    let cols: Vec<usize> = NAMES.iter().map(|n| col(n)).collect::<Result<_, _>>()?;
    let cl = col("dominant_label")?;
    let mut out = Vec::new();
    for (k, rec) in r.records().enumerate() {
        let rec = rec.map_err(read)?;
        let mut values = [0.0; 9];
        for (v, &c) in values.iter_mut().zip(&cols) {
            *v = rec[c].parse().map_err(|_| err(format!("line {}: {:?} is not a number", k + 2, &rec[c])))?;
        }
        out.push(LagRow { values, dominant_label: rec[cl].to_string() });
    }
    Ok(out)
}

/// One row of the comparison table; `None` where not measured.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The model's name.
    pub model: String,
    /// MAE over all labelled observations.
    pub mae: Option<f64>,
    /// MAE over the yield-behind and gap-closing observations.
    pub mae_without_do_nothing: Option<f64>,
    /// Calibrated parameters.
    pub parameters: usize,
    /// Time of one decision of one lag, µs.
    pub us_per_decision: Option<f64>,
}

/// What `mrldm calibrate global` reports (its JSON summary, written and
/// read with serde).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GlobalSummary {
    /// The model calibrated (`mrldm` or `rglc`; summaries from before the
    /// field existed are MR-LDM's).
    #[serde(default = "mrldm_name")]
    pub model: String,
    /// The data file.
    pub data: String,
    /// MAE of the calibrated parameters over all observations.
    pub mae: f64,
    /// The same without the do-nothing observations.
    pub mae_without_do_nothing: f64,
    /// Labelled observations.
    pub observations: usize,
    /// MAE and count per label.
    #[serde(default)]
    pub per_label: std::collections::BTreeMap<String, crate::objective::LabelScore>,
    /// Interactions.
    pub interactions: usize,
    /// Calibrated parameters.
    pub parameters: usize,
    /// Objective evaluations, all starts.
    #[serde(default)]
    pub evaluations: u64,
    /// The optimiser (summaries from before the field existed: Nelder-Mead).
    #[serde(default)]
    pub method: crate::fit::Method,
    /// What the search minimised (summaries from before the field existed:
    /// the MAE).
    #[serde(default)]
    pub loss: crate::fit::Loss,
    /// The labels' mean negative log-likelihood under the calibrated
    /// parameters (`None` in summaries from before the field existed).
    #[serde(default)]
    pub log_loss: Option<f64>,
    /// Wall time of the calibration, s.
    pub time_s: f64,
    /// Time of one decision of one lag, µs.
    #[serde(default)]
    pub us_per_decision: Option<f64>,
    /// The calibrated parameters by name.
    #[serde(default)]
    pub params: std::collections::BTreeMap<String, f64>,
    /// The label prior and label frequencies on the same observations.
    #[serde(default)]
    pub baselines: Option<crate::objective::Baselines>,
    /// Whether the calibrated MAE is below the label prior's (in sample).
    #[serde(default)]
    pub beats_prior: Option<bool>,
    /// With `--folds K`: the held-out MAE per fold and overall, beside the
    /// held-out baselines.
    #[serde(default)]
    pub held_out: Option<crate::fit::CrossValidation>,
    /// With `--anneal`: each stage's beta and MAE.
    #[serde(default)]
    pub anneal: Vec<crate::fit::AnnealStage>,
    /// How the labels were scored, where not as in the paper.
    #[serde(flatten)]
    pub scored_with: ScoredWith,
}

/// How a calibration scored its labels, where not as the paper does; the
/// fields of [`GlobalSummary`] and [`PerLagSummary`] in their JSON.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScoredWith {
    /// With `--label-model FILE`: the file the log-likelihood went
    /// through (`None`: the paper's mapping).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_model: Option<String>,
    /// With `--scoring held-window`: that scoring (`None`: each sample by
    /// its own state, the paper's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scoring: Option<crate::objective::Scoring>,
    /// With `--horizon H`: each label was scored from the state `H` s
    /// earlier (`None`: from its own sample's state).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_s: Option<f64>,
}

/// What `mrldm calibrate per-lag` reports beside its CSV: the pooled
/// in-sample fit over all lags (each lag's parameters fitted on its own
/// observations).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PerLagSummary {
    /// The model calibrated (`mrldm` or `rglc`).
    pub model: String,
    /// The data file.
    pub data: String,
    /// MAE over all observations of all lags, each with its own parameters.
    pub mae: f64,
    /// The same without the do-nothing observations.
    pub mae_without_do_nothing: f64,
    /// Labelled observations.
    pub observations: usize,
    /// Interactions (lags) calibrated.
    pub interactions: usize,
    /// Calibrated parameters per lag.
    pub parameters: usize,
    /// Wall time, s.
    pub time_s: f64,
    /// Always true: each lag is scored on the observations it was fitted
    /// to, so this MAE is not comparable with a held-out one.
    #[serde(default)]
    pub in_sample: bool,
    /// The label prior and label frequencies on the same observations.
    #[serde(default)]
    pub baselines: Option<crate::objective::Baselines>,
    /// How the labels were scored, where not as in the paper.
    #[serde(flatten)]
    pub scored_with: ScoredWith,
}

/// What `mrldm calibrate car-following` reports beside its TOML.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FollowingSummary {
    /// The data file.
    pub data: String,
    /// The calibrated IDM parameters by name.
    pub params: std::collections::BTreeMap<String, f64>,
    /// Their replay's errors.
    pub score: crate::following::FollowingScore,
    /// The starting parameters by name.
    pub start: std::collections::BTreeMap<String, f64>,
    /// The starting parameters' replay errors.
    pub start_score: crate::following::FollowingScore,
    /// Cost evaluations.
    pub evaluations: u64,
    /// Wall time, s.
    pub time_s: f64,
}

fn mrldm_name() -> String {
    "mrldm".into()
}

impl Row {
    /// The two baseline rows of a global calibration's summary (label prior
    /// and label frequencies, on the same observations), if it has them.
    pub fn baselines(summary: &GlobalSummary) -> Vec<Row> {
        let Some(b) = &summary.baselines else { return Vec::new() };
        let without_dn = |k: usize| {
            let (mut err, mut n) = (0.0, 0usize);
            for (label, score) in &summary.per_label {
                if label == "do_nothing" {
                    continue;
                }
                if let Some(e) = b.per_label.get(label) {
                    err += e[k] * score.observations as f64;
                    n += score.observations;
                }
            }
            (n > 0).then(|| err / n as f64)
        };
        vec![
            Row {
                model: format!("label prior (always {})", b.prior_label),
                mae: Some(b.prior_mae),
                mae_without_do_nothing: without_dn(0),
                parameters: 0,
                us_per_decision: None,
            },
            Row {
                model: "label frequencies".into(),
                mae: Some(b.frequencies_mae),
                mae_without_do_nothing: without_dn(1),
                parameters: 0,
                us_per_decision: None,
            },
        ]
    }

    /// The row of a global calibration's summary, under the name `model`.
    pub fn from_summary(model: &str, summary: &GlobalSummary) -> Row {
        Row {
            model: model.to_string(),
            mae: Some(summary.mae),
            mae_without_do_nothing: Some(summary.mae_without_do_nothing),
            parameters: summary.parameters,
            us_per_decision: summary.us_per_decision,
        }
    }
}

/// The held-out table of a cross-validation: per fold and overall, the
/// model's held-out MAE beside the held-out baselines.
pub fn held_out_table(model: &str, cv: &crate::fit::CrossValidation) -> String {
    let mut s = format!(
        "{model}, {}-fold cross-validation by interaction (seed {}), held out:\n\n| fold | interactions held out | observations | MAE (train) | MAE held out | label prior | label frequencies |\n| --- | --- | --- | --- | --- | --- | --- |\n",
        cv.folds, cv.seed
    );
    for f in &cv.per_fold {
        s += &format!(
            "| {} | {} | {} | {:.4} | {:.4} | {:.4} ({}) | {:.4} |\n",
            f.fold,
            f.test_interactions,
            f.test_observations,
            f.train_mae,
            f.test_mae,
            f.baselines.prior_mae,
            f.baselines.prior_label,
            f.baselines.frequencies_mae
        );
    }
    s += &format!(
        "| all | | | | **{:.4}** | {:.4} | {:.4} |\n\n{}\n",
        cv.mae,
        cv.prior_mae,
        cv.frequencies_mae,
        if cv.beats_prior {
            "The model beats the label prior held out."
        } else {
            "**The model does not beat the label prior held out**: it learned nothing the label shares do not say."
        }
    );
    s
}

/// The Markdown comparison table.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from(
        "| model | MAE | MAE without do nothing | parameters | time per iteration (one actor) |\n| --- | --- | --- | --- | --- |\n",
    );
    let mae = |m: Option<f64>| m.map_or("not measured".to_string(), |m| format!("{m:.3}"));
    for r in rows {
        let us = r.us_per_decision.map_or("not measured".to_string(), |t| format!("{t:.2} µs"));
        s += &format!(
            "| {} | {} | {} | {} | {us} |\n",
            r.model,
            mae(r.mae),
            mae(r.mae_without_do_nothing),
            r.parameters
        );
    }
    s
}
