//! `mrldm calibrate`: one parameter set for all interactions (`--global`) or
//! one per interaction (`--per-lag`), of MR-LDM or of the RGLC baseline.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use mrldm::calibrate::data::Interaction;
use mrldm::calibrate::fit::{self, Calibrated};
use mrldm::calibrate::labels::Label;
use mrldm::calibrate::report::{GlobalSummary, PerLagSummary};
use mrldm::model::{MergerSpacing, MrLdmParams};
use mrldm::rglc::RglcParams;

use super::{ModelKind, ScoringArg};

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Interaction data (docs/DATA.md).
    input: PathBuf,
    /// Labels from `mrldm label`; computed from the data when absent.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// One parameter set for all interactions.
    #[arg(long, conflicts_with = "per_lag")]
    global: bool,
    /// One parameter set per interaction (a CSV row each).
    #[arg(long)]
    per_lag: bool,
    /// The lags' car-following instead of MR-LDM: the IDM parameters
    /// (v0, T, s0, a, b) under which each lag, replayed from its first
    /// recorded state behind the recorded vehicles ahead, keeps its
    /// recorded positions (docs/DATA.md, "Car-following calibration"). Writes
    /// the --params profile (else the default) with that IDM; --starts,
    /// --seed and --max-iters apply, the MR-LDM options are refused.
    #[arg(long, conflicts_with_all = ["global", "per_lag", "labels", "folds"])]
    car_following: bool,
    /// The model to calibrate: MR-LDM (9 parameters) or the RGLC baseline (26).
    #[arg(long, value_enum, default_value = "mrldm")]
    model: ModelKind,
    /// Where to write: with --global a TOML (for MR-LDM a driver profile
    /// loadable by `mrldm serve --config`; for RGLC its parameters), with
    /// --per-lag a CSV. The JSON summary goes next to it (.json).
    #[arg(long)]
    out: PathBuf,
    /// Number of starts (the default parameters, then seeded random ones);
    /// with --method pso, the particles.
    #[arg(long, default_value_t = 4)]
    starts: usize,
    /// Seed of the starts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Iterations per start (with --method pso, generations of the swarm).
    #[arg(long, default_value_t = 300)]
    max_iters: u64,
    /// The optimiser: Nelder-Mead from each start, L-BFGS on central
    /// differences from each start, or a particle swarm over the bounds
    /// (docs/DATA.md, "Search methods").
    #[arg(long, value_enum, default_value = "nelder-mead")]
    method: SearchMethod,
    /// What the search minimises: the paper's MAE, or the labels' negative
    /// log-likelihood, a proper scoring rule (docs/DATA.md, "Recovering a
    /// generating set"). The results are reported with the MAE either way.
    #[arg(long, value_enum, default_value = "mae")]
    loss: SearchLoss,
    /// With --loss log-loss: score the labels through this label model
    /// (`mrldm label --decisions --label-model`), what each decision
    /// leaves of the labels in the traffic it was measured in, instead of
    /// the paper's one label per decision (docs/DATA.md, "Labels"). The
    /// JSON's log_loss is then through it; the MAE stays the paper's.
    #[arg(long)]
    label_model: Option<PathBuf>,
    /// MR-LDM: score each sample by the QRE of its own state (the paper's),
    /// or by the QRE where its decision window began, as the lag holds its
    /// decisions (docs/DATA.md, "Recovering a generating set").
    #[arg(long, value_enum, default_value = "each-sample")]
    scoring: ScoringArg,
    /// Shrink the fit towards the starting parameters (--params, else the
    /// defaults): the cost gains `W / n` times the squared distance from
    /// them in the search's logit space, `n` the observations fitted. For
    /// per-lag fits of few observations, with --loss log-loss a prior
    /// around a global fit (docs/DATA.md, "Populations, closed loop"). 0:
    /// none.
    #[arg(long, default_value_t = 0.0)]
    shrink: f64,
    /// Nelder-Mead: when a start's run ends, run again from its best point,
    /// at most this many times, while that still lowers the cost (each
    /// restart has --max-iters of its own).
    #[arg(long, default_value_t = 0)]
    restarts: u32,
    /// Drop malformed data rows (counted) instead of failing on the first.
    #[arg(long)]
    skip_invalid: bool,
    /// With --global: also a K-fold cross-validation by interaction (seeded
    /// by --seed): the held-out MAE per fold and overall, beside the
    /// held-out label prior and label frequencies.
    #[arg(long, conflicts_with = "per_lag", value_name = "K")]
    folds: Option<usize>,
    /// MR-LDM: start from these parameters (a TOML table of MR-LDM
    /// parameters or a service configuration's first profile) instead of the
    /// defaults; beta and the window come from it too.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// MR-LDM: hold beta (bounded rationality) at this value.
    #[arg(long)]
    beta: Option<f64>,
    /// MR-LDM, --global: calibrate at each beta of this comma list in turn
    /// (large to small), each stage from the previous one's best; the
    /// result is the last beta's (docs/DATA.md, "Why the global fit
    /// collapsed").
    #[arg(long, value_delimiter = ',', conflicts_with = "per_lag")]
    anneal: Vec<f64>,
    /// How the random starts cover the bounds.
    #[arg(long, value_enum, default_value = "uniform")]
    design: StartDesign,
    /// Hold a calibrated parameter at a value, NAME=VALUE (repeatable, or a
    /// comma list): e.g. --fix tau=1.5. The others are calibrated.
    #[arg(long, value_delimiter = ',', value_name = "NAME=VALUE")]
    fix: Vec<String>,
    /// MR-LDM, --global: calibrate an extension of the paper's model as
    /// well (docs/MODEL.md); `none` is the paper's model.
    #[arg(long, value_enum, default_value = "none", conflicts_with = "per_lag")]
    extension: Extension,
    /// MR-LDM, --global: calibrate beta as a tenth parameter (in [0.001, 1];
    /// the paper holds it fixed, and so does the default).
    #[arg(long, conflicts_with_all = ["per_lag", "anneal", "beta"])]
    calibrate_beta: bool,
}

/// `--extension`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Extension {
    /// The paper's model.
    None,
    /// A yield-behind term that grows as the merger runs out of ramp.
    RampYield,
    /// Yield-behind and yield-ahead terms that grow with the rate at which
    /// the lag falls back from or closes up to its leader.
    LeaderRate,
}

/// The search of `args`, with `--fix` applied for model `C`.
fn search_for<C: Calibrated>(args: &CalibrateArgs) -> Result<fit::Search> {
    let mut search = fit::Search {
        starts: args.starts,
        seed: args.seed,
        max_iters: args.max_iters,
        design: args.design.into(),
        method: args.method.into(),
        loss: match args.loss {
            SearchLoss::Mae => fit::Loss::Mae,
            SearchLoss::LogLoss => fit::Loss::LogLoss,
        },
        restarts: args.restarts,
        shrink: args.shrink,
        ..fit::Search::default()
    };
    for f in &args.fix {
        let (name, value) = f.split_once('=').with_context(|| format!("--fix {f}: use NAME=VALUE"))?;
        let value: f64 = value.trim().parse().with_context(|| format!("--fix {f}: {value:?} is not a number"))?;
        search.fix::<C>(name.trim(), value).map_err(anyhow::Error::msg)?;
    }
    Ok(search)
}

/// `--loss`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SearchLoss {
    /// The paper's mean of `1 - q_label`.
    Mae,
    /// The labels' mean negative log-likelihood.
    LogLoss,
}

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SearchMethod {
    /// Nelder-Mead from each start.
    NelderMead,
    /// L-BFGS on central differences from each start.
    Lbfgs,
    /// A particle swarm over the bounds (--starts particles).
    Pso,
}

impl From<SearchMethod> for fit::Method {
    fn from(m: SearchMethod) -> Self {
        match m {
            SearchMethod::NelderMead => fit::Method::NelderMead,
            SearchMethod::Lbfgs => fit::Method::Lbfgs,
            SearchMethod::Pso => fit::Method::ParticleSwarm,
        }
    }
}

/// `--design`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum StartDesign {
    /// Each coordinate uniform and independent.
    Uniform,
    /// A Latin hypercube: one start in every stratum of every parameter.
    Lhs,
}

impl From<StartDesign> for fit::Design {
    fn from(d: StartDesign) -> Self {
        match d {
            StartDesign::Uniform => fit::Design::Uniform,
            StartDesign::Lhs => fit::Design::LatinHypercube,
        }
    }
}

pub fn run(args: CalibrateArgs) -> Result<()> {
    if args.car_following {
        return car_following(&args);
    }
    if !args.global && !args.per_lag {
        bail!("give --global, --per-lag or --car-following");
    }
    if !(args.shrink.is_finite() && args.shrink >= 0.0) {
        bail!("--shrink {}: must be a finite weight >= 0", args.shrink);
    }
    let started = Instant::now();
    let data = mrldm::calibrate::data::read(&args.input, args.skip_invalid)?;
    let labelled = mrldm::calibrate::samples::labelled(&data.interactions, args.labels.as_deref())?;
    if labelled.is_empty() {
        bail!("no interaction of {} could be labelled (each needs 3 s and a leader)", args.input.display());
    }
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    super::output_dir(&args.out)?;
    let (mut params, spacing) = match &args.params {
        Some(p) => mrldm::calibrate::params::read(p)?,
        None => {
            let idm = mrldm::dynamics::IdmParams::default();
            (MrLdmParams::default(), MergerSpacing { s0_m: idm.s0_m, time_headway_s: idm.time_headway_s })
        }
    };
    if let Some(b) = args.beta {
        params.beta = b;
    }
    mrldm::model::MrLdm::new(params).context("the starting parameters")?;
    if args.anneal.iter().any(|b| !(1e-6..=1e6).contains(b)) {
        bail!("--anneal: every beta must be in [1e-6, 1e6]");
    }
    if !args.anneal.is_empty() && args.model != ModelKind::Mrldm {
        bail!("--anneal is for MR-LDM (beta is its parameter)");
    }
    let mut mrldm = fit::MrLdmSetup::new(params, spacing);
    if let Some(path) = &args.label_model {
        if args.loss != SearchLoss::LogLoss || args.model != ModelKind::Mrldm {
            bail!("--label-model is for MR-LDM with --loss log-loss (the paper's MAE scores one label per decision)");
        }
        mrldm.labels = mrldm::calibrate::label_model::LabelModel::read(path)?;
    }
    if args.scoring != ScoringArg::EachSample && args.model != ModelKind::Mrldm {
        bail!("--scoring is for MR-LDM (RGLC's stage games accumulate along the interaction)");
    }
    mrldm.scoring = args.scoring.scoring();
    let betas = args.anneal.clone();
    if args.calibrate_beta {
        if args.model != ModelKind::Mrldm || args.extension != Extension::None {
            bail!("--calibrate-beta is for the paper's MR-LDM (no --model rglc, no --extension)");
        }
        return extended::<fit::Beta>(&args, &refs, started, mrldm);
    }
    if args.extension != Extension::None && (args.model != ModelKind::Mrldm || !betas.is_empty()) {
        bail!("--extension is for MR-LDM's plain global calibration (no --anneal, no --model rglc)");
    }
    match args.extension {
        Extension::None => {}
        Extension::RampYield => return extended::<fit::RampYield>(&args, &refs, started, mrldm),
        Extension::LeaderRate => return extended::<fit::LeaderRate>(&args, &refs, started, mrldm),
    }
    match (args.model, args.per_lag) {
        (ModelKind::Mrldm, false) if !betas.is_empty() => {
            let search = search_for::<fit::MrLdmSetup>(&args)?;
            let fitter = |data: &[(&Interaction, &[Label])], sink: &fit::ProgressSink| {
                fit::anneal(data, mrldm, search, &betas, sink)
            };
            global(&args, &refs, started, profile_toml, betas.len() as u64, fitter)
        }
        (ModelKind::Mrldm, false) => {
            let search = search_for::<fit::MrLdmSetup>(&args)?;
            global(&args, &refs, started, profile_toml, 1, plain(mrldm, search))
        }
        (ModelKind::Rglc, false) => {
            let search = search_for::<RglcParams>(&args)?;
            global(&args, &refs, started, rglc_toml, 1, plain(RglcParams::default(), search))
        }
        (ModelKind::Mrldm, true) => {
            let fits = per_lag(&args, &refs, mrldm, started)?;
            write_population(&args.out, &fits)
        }
        (ModelKind::Rglc, true) => per_lag(&args, &refs, RglcParams::default(), started).map(|_| ()),
    }
}

/// `--car-following`: the lags' IDM, written into the starting profile.
fn car_following(args: &CalibrateArgs) -> Result<()> {
    use mrldm::calibrate::following;
    if args.model != ModelKind::Mrldm {
        bail!("--car-following calibrates MR-IDM's car-following (no --model rglc)");
    }
    let mrldm_only = [
        (args.label_model.is_some(), "--label-model"),
        (args.shrink != 0.0, "--shrink"),
        (args.scoring != ScoringArg::EachSample, "--scoring"),
        (args.loss != SearchLoss::Mae, "--loss"),
        (!args.anneal.is_empty(), "--anneal"),
        (!args.fix.is_empty(), "--fix"),
        (args.extension != Extension::None, "--extension"),
        (args.calibrate_beta, "--calibrate-beta"),
        (args.beta.is_some(), "--beta"),
        (args.method != SearchMethod::NelderMead, "--method"),
        (args.restarts != 0, "--restarts"),
        (args.design != StartDesign::Uniform, "--design"),
    ];
    if let Some((_, flag)) = mrldm_only.iter().find(|(given, _)| *given) {
        bail!("{flag} is for MR-LDM's calibration; --car-following takes --params, --starts, --seed and --max-iters");
    }
    let started = Instant::now();
    let data = mrldm::calibrate::data::read(&args.input, args.skip_invalid)?;
    let mut profile = match &args.params {
        Some(p) => mrldm::calibrate::params::read_profile(p)?,
        None => mrldm::profile::Profile::default(),
    };
    let refs: Vec<&Interaction> = data.interactions.iter().collect();
    let search = following::FollowingSearch { starts: args.starts, seed: args.seed, max_iters: args.max_iters };
    let fit = following::calibrate(&refs, profile.mr_idm.idm, search)?;
    profile.mr_idm.idm = fit.params;
    let entry = mrldm::profile::ProfileEntry::of("calibrated", &profile, &[]);
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Array(vec![toml::Value::try_from(entry)?]));
    let header = format!(
        "# Car-following calibrated by mrldm calibrate --car-following on {} ({} samples, gap RMSE {:.3} m).\n# Load with: mrldm serve --config {}\n",
        args.input.display(),
        fit.score.samples,
        fit.score.rmse_gap_m,
        args.out.display()
    );
    std::fs::write(&args.out, header + &toml::to_string(&root)?)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let report = mrldm::calibrate::report::FollowingSummary {
        data: args.input.display().to_string(),
        params: following::NAMES.iter().map(|n| n.to_string()).zip(following::values(&fit.params)).collect(),
        score: fit.score,
        start: following::NAMES.iter().map(|n| n.to_string()).zip(following::values(&fit.base_params)).collect(),
        start_score: fit.base_score,
        evaluations: fit.evaluations,
        time_s: started.elapsed().as_secs_f64(),
    };
    write_json(&args.out, &report)
}

/// MR-LDM's result: a `[[profile]]` the service loads.
fn profile_toml(setup: &fit::MrLdmSetup) -> Result<String> {
    let mut table = toml::Table::new();
    table.insert("name".into(), "calibrated".into());
    table.insert("mrldm".into(), toml::Value::try_from(setup.params)?);
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Array(vec![toml::Value::Table(table)]));
    Ok(toml::to_string(&root)?)
}

/// RGLC's result: its parameters, as `mrldm evaluate --model rglc` reads them.
fn rglc_toml(params: &RglcParams) -> Result<String> {
    Ok(toml::to_string(params)?)
}

/// The calibration's progress on a terminal progress bar.
struct Bar(ProgressBar);

impl fit::Progress for Bar {
    fn advance(&self, units: u64) {
        self.0.inc(units);
    }
}

fn bar(len: u64, what: &str) -> Result<(ProgressBar, fit::ProgressSink)> {
    let bar = ProgressBar::new(len);
    bar.set_style(ProgressStyle::with_template(&format!("{{bar:40}} {{pos}}/{{len}} {what} ({{elapsed}})"))?);
    Ok((bar.clone(), std::sync::Arc::new(Bar(bar))))
}

/// The time of one decision (one observation of one lag) with `params`,
/// µs: scoring passes over all the data until at least 200 ms have passed.
/// The "time per iteration for one actor" of the paper's Table II.
fn decision_time_us<C: Calibrated>(params: &C, refs: &[(&Interaction, &[Label])], observations: usize) -> Result<f64> {
    let started = Instant::now();
    let mut passes = 0u32;
    while passes == 0 || started.elapsed() < Duration::from_millis(200) {
        std::hint::black_box(params.score(refs)?);
        passes += 1;
    }
    Ok(started.elapsed().as_secs_f64() * 1e6 / (f64::from(passes) * observations.max(1) as f64))
}

/// A calibration: the fit and, when annealed, its stages.
type Fitted<C> = Result<(fit::Fit<C>, Vec<fit::AnnealStage>), fit::FitError>;

/// The plain (not annealed) calibration of `base`.
fn plain<C: Calibrated>(
    base: C,
    search: fit::Search,
) -> impl Fn(&[(&Interaction, &[Label])], &fit::ProgressSink) -> Fitted<C> {
    move |data, sink| fit::calibrate(data, base, search, sink).map(|f| (f, Vec::new()))
}

/// A global calibration of MR-LDM with the extra parameter `E` too.
fn extended<E: fit::ExtraParam + std::fmt::Debug + PartialEq>(
    args: &CalibrateArgs,
    refs: &[(&Interaction, &[Label])],
    started: Instant,
    mrldm: fit::MrLdmSetup,
) -> Result<()> {
    let search = search_for::<fit::MrLdmWith<E>>(args)?;
    let base = fit::MrLdmWith::<E>::new(mrldm);
    global(args, refs, started, |s: &fit::MrLdmWith<E>| profile_toml(&s.setup), 1, plain(base, search))
}

fn global<C: Calibrated>(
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
        "# Calibrated by mrldm calibrate --global --model {} on {} ({} observations, MAE {:.4}).\n",
        args.model.name(),
        args.input.display(),
        score.observations,
        score.mae
    );
    let usage = match args.model {
        ModelKind::Mrldm => format!("# Load with: mrldm serve --config {}\n", args.out.display()),
        ModelKind::Rglc => format!("# Score with: mrldm evaluate --model rglc --params {}\n", args.out.display()),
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
        label_model: args.label_model.as_ref().map(|p| p.display().to_string()),
        scoring: scoring_name(args),
    };
    warn_prior(score, report.held_out.as_ref());
    write_json(&args.out, &report)
}

/// The JSON's `scoring`: absent for the paper's.
fn scoring_name(args: &CalibrateArgs) -> Option<mrldm::calibrate::objective::Scoring> {
    (args.scoring != ScoringArg::EachSample).then(|| args.scoring.scoring())
}

/// Says so on stderr when a calibration does not beat the label prior.
fn warn_prior(score: &mrldm::calibrate::objective::Score, held_out: Option<&fit::CrossValidation>) {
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

/// Writes the JSON summary next to `out` and prints it.
fn write_json(out: &Path, report: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(report)? + "\n";
    let path = out.with_extension("json");
    std::fs::write(&path, &text).with_context(|| format!("writing {}", path.display()))?;
    super::emit(&text)
}

/// Beside a per-lag CSV, `<out>.population.toml`: a service configuration
/// with one population profile whose members are the calibrated lags, so
/// `mrldm serve --config` gives each new agent one of their parameter sets.
fn write_population(out: &Path, fits: &[fit::LagFit<fit::MrLdmSetup>]) -> Result<()> {
    let members: Vec<MrLdmParams> = fits.iter().map(|f| f.fit.params.params).collect();
    let profile = mrldm::profile::Profile::default();
    let entry = mrldm::profile::ProfileEntry::of("population", &profile, &members);
    let mut root = toml::Table::new();
    root.insert("profile".into(), toml::Value::Array(vec![toml::Value::try_from(entry)?]));
    let path = out.with_extension("population.toml");
    let text = format!(
        "# {} lags calibrated one by one by mrldm calibrate --per-lag: each agent of profile 0 drives with one of\n# them, chosen by its id. Load with: mrldm serve --config {}\n{}",
        members.len(),
        path.display(),
        toml::to_string(&root)?
    );
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    eprintln!("wrote {} (a population of {} parameter sets)", path.display(), members.len());
    Ok(())
}

fn per_lag<C: Calibrated>(
    args: &CalibrateArgs,
    refs: &[(&Interaction, &[Label])],
    base: C,
    started: Instant,
) -> Result<Vec<fit::LagFit<C>>> {
    let search = search_for::<C>(args)?;
    let (progress, sink) = bar(refs.len() as u64, "lags")?;
    let fits = fit::calibrate_per_lag(refs, base, search, &sink)?;
    progress.finish_and_clear();
    let mut w = csv::Writer::from_path(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut header = vec!["interaction_id".to_string()];
    header.extend(C::NAMES.iter().map(|n| n.to_string()));
    header.extend(["mae", "observations", "dominant_label"].map(String::from));
    w.write_record(&header)?;
    let (mut total, mut n) = (0.0, 0usize);
    // Errors and observations without do nothing, over all lags.
    let (mut total_no_dn, mut n_no_dn) = (0.0, 0usize);
    for f in &fits {
        let score = &f.fit.score;
        let dn = score.per_label.get(Label::DoNothing.name()).map_or(0, |s| s.observations);
        total_no_dn += score.mae_without_do_nothing * (score.observations - dn) as f64;
        n_no_dn += score.observations - dn;
        let mut row = vec![f.interaction_id.clone()];
        row.extend(f.fit.params.values().iter().map(|v| v.to_string()));
        row.extend([score.mae.to_string(), score.observations.to_string(), f.dominant_label.name().to_string()]);
        w.write_record(&row)?;
        total += score.mae * score.observations as f64;
        n += score.observations;
    }
    w.flush()?;
    let report = PerLagSummary {
        model: args.model.name().into(),
        data: args.input.display().to_string(),
        mae: if n > 0 { total / n as f64 } else { 0.0 },
        mae_without_do_nothing: if n_no_dn > 0 { total_no_dn / n_no_dn as f64 } else { 0.0 },
        observations: n,
        interactions: fits.len(),
        parameters: C::NAMES.len(),
        time_s: started.elapsed().as_secs_f64(),
        in_sample: true,
        baselines: Some({
            let counts = mrldm::calibrate::objective::label_counts(refs);
            mrldm::calibrate::objective::Baselines::of(&counts, &counts)
        }),
        label_model: args.label_model.as_ref().map(|p| p.display().to_string()),
        scoring: scoring_name(args),
    };
    write_json(&args.out, &report)?;
    Ok(fits)
}
