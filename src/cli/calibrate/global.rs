//! `mrldm calibrate global`: one parameter set fitted to all interactions,
//! plain, annealed in beta or with an extra term, written as a profile
//! `mrldm serve` loads and a JSON summary.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use mrldm::calibrate::data::Interaction;
use mrldm::calibrate::fit::{self, Calibrated, Fitting};
use mrldm::calibrate::labels::Label;
use mrldm::calibrate::report::GlobalSummary;
use mrldm::rglc::RglcParams;

use super::{bar, scored_with, search_for, write_json, CalibrateArgs, ModelKind};

/// MR-LDM's result: a `[[profile]]` the service loads.
pub(super) fn profile_toml(setup: &fit::MrLdmSetup) -> Result<String> {
    let mut table = toml::Table::new();
    table.insert("name".into(), "calibrated".into());
    table.insert("mrldm".into(), toml::Value::try_from(setup.params)?);
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Array(vec![toml::Value::Table(table)]));
    Ok(toml::to_string(&root)?)
}

/// RGLC's result: its parameters, as `mrldm calibrate evaluate --rglc` reads them.
pub(super) fn rglc_toml(params: &RglcParams) -> Result<String> {
    Ok(toml::to_string(params)?)
}

/// The time of one decision (one observation of one lag) with `params`,
/// µs: scoring passes over all the data until at least 200 ms have passed.
/// The "time per iteration for one actor" of the paper's Table II.
pub(super) fn decision_time_us<C: Calibrated>(
    params: &C,
    refs: &[(&Interaction, &[Label])],
    observations: usize,
) -> Result<f64> {
    let started = Instant::now();
    let mut passes = 0u32;
    while passes == 0 || started.elapsed() < Duration::from_millis(200) {
        std::hint::black_box(params.score(refs)?);
        passes += 1;
    }
    Ok(started.elapsed().as_secs_f64() * 1e6 / (f64::from(passes) * observations.max(1) as f64))
}

/// A calibration: the fit and, when annealed, its stages.
pub(super) type Fitted<C> = Result<(fit::Fit<C>, Vec<fit::AnnealStage>), fit::FitError>;

/// The plain (not annealed) calibration of `base`.
pub(super) fn plain<C: Fitting>(
    base: C,
    search: fit::Search,
) -> impl Fn(&[(&Interaction, &[Label])], &fit::ProgressSink) -> Fitted<C> {
    move |data, sink| C::fit(data, base, search, sink).map(|f| (f, Vec::new()))
}

/// A global calibration of MR-LDM with the extra parameter `E` too.
pub(super) fn extended<E: fit::ExtraParam + std::fmt::Debug + PartialEq>(
    args: &CalibrateArgs,
    refs: &[(&Interaction, &[Label])],
    started: Instant,
    mrldm: fit::MrLdmSetup,
) -> Result<()>
where
    fit::MrLdmWith<E>: Fitting,
{
    let search = search_for::<fit::MrLdmWith<E>>(args)?;
    let base = fit::MrLdmWith::<E>::new(mrldm);
    global(args, refs, started, |s: &fit::MrLdmWith<E>| profile_toml(&s.setup), 1, plain(base, search))
}

pub(super) fn global<C: Calibrated>(
    args: &CalibrateArgs,
    refs: &[(&Interaction, &[Label])],
    started: Instant,
    to_toml: fn(&C) -> Result<String>,
    stages: u64,
    fitter: impl Fn(&[(&Interaction, &[Label])], &fit::ProgressSink) -> Fitted<C>,
) -> Result<()> {
    let search = search_for::<C>(args)?;
    let folds = args.folds.unwrap_or(0);
    let (progress, sink) = bar(search.iterations() * stages * (1 + folds as u64), "iterations")?;
    let (f, anneal) = fitter(refs, &sink)?;
    let held_out = match args.folds {
        Some(k) => Some(fit::cross_validate_with(refs, k, args.seed, |train| fitter(train, &sink).map(|(f, _)| f))?),
        None => None,
    };
    progress.finish_and_clear();
    let time_s = started.elapsed().as_secs_f64();
    let score = &f.score;
    let header = format!(
        "# Calibrated by mrldm calibrate global ({}) on {} ({} observations, MAE {:.4}).\n",
        args.model.name(),
        args.input.display(),
        score.observations,
        score.mae
    );
    let usage = match args.model {
        ModelKind::Mrldm => format!("# Load with: mrldm serve --config {}\n", args.out.display()),
        ModelKind::Rglc => format!("# Score with: mrldm calibrate evaluate --rglc --params {}\n", args.out.display()),
    };
    std::fs::write(&args.out, header + &usage + &to_toml(&f.params)?)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let report = GlobalSummary {
        model: args.model.name().into(),
        data: args.input.display().to_string(),
        mae: score.mae,
        mae_without_do_nothing: score.mae_without_do_nothing,
        observations: score.observations,
        per_label: score.per_label.clone(),
        interactions: refs.len(),
        parameters: C::NAMES.len(),
        evaluations: f.evaluations,
        method: search.method,
        loss: search.loss,
        log_loss: Some(score.log_loss),
        time_s,
        us_per_decision: Some(decision_time_us(&f.params, refs, score.observations)?),
        params: C::NAMES.iter().map(|n| n.to_string()).zip(f.params.values()).collect(),
        baselines: Some(score.baselines.clone()),
        beats_prior: Some(score.beats_prior),
        held_out,
        anneal,
        scored_with: scored_with(args),
    };
    warn_prior(score, report.held_out.as_ref());
    write_json(&args.out, &report)
}

/// Says so on stderr when a calibration does not beat the label prior.
pub(super) fn warn_prior(score: &mrldm::calibrate::objective::Score, held_out: Option<&fit::CrossValidation>) {
    let b = &score.baselines;
    if !score.beats_prior {
        eprintln!(
            "warning: the calibrated MAE {:.4} does not beat the label prior ({} everywhere: {:.4}); the model \
             learned nothing the label shares do not say",
            score.mae, b.prior_label, b.prior_mae
        );
    }
    if let Some(cv) = held_out.filter(|cv| !cv.beats_prior) {
        eprintln!("warning: held out, the MAE {:.4} does not beat the label prior ({:.4})", cv.mae, cv.prior_mae);
    }
}
