//! `mrldm calibrate global | per-lag | car-following | evaluate | report`:
//! fit MR-LDM (or the RGLC baseline) to interaction data, score a parameter
//! set, and write the comparison report. Each subcommand takes only its own
//! flags, so clap refuses the combinations that make no sense. This file
//! holds the flags and the dispatch; each fit writes its results from its
//! own file.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

use mrldm::calibrate::data::Interaction;
use mrldm::calibrate::fit::{self, Calibrated};
use mrldm::calibrate::labels::Label;
use mrldm::lag::{MergerSpacing, MrLdmParams};
use mrldm::rglc::RglcParams;

mod car_following;
mod evaluate;
mod global;
mod per_lag;
mod report;

/// Which decision model a calibration command works on (`--rglc` or not).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    /// MR-LDM (the paper's model).
    Mrldm,
    /// The RGLC baseline (yield or block only).
    Rglc,
}

impl ModelKind {
    /// The model's name in the JSON summaries.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Mrldm => "mrldm",
            ModelKind::Rglc => "rglc",
        }
    }
}

/// `--scoring` of `calibrate` and `evaluate`: which state's probabilities
/// score a sample (docs/results/CALIBRATION.md, "Recovering a generating set").
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ScoringArg {
    /// The paper's: each sample by the QRE of its own state.
    EachSample,
    /// As the lag decides: each sample by the QRE where its decision window
    /// began (windows of the parameters' window_s from the first sample).
    HeldWindow,
}

impl ScoringArg {
    /// The objective's scoring.
    pub fn scoring(self) -> mrldm::calibrate::objective::Scoring {
        use mrldm::calibrate::objective::Scoring;
        match self {
            ScoringArg::EachSample => Scoring::EachSample,
            ScoringArg::HeldWindow => Scoring::HeldWindow,
        }
    }
}

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Fit one parameter set to all interactions (bi-level, as in the paper); writes a profile `serve` loads.
    Global(GlobalArgs),
    /// Fit one parameter set per interaction; writes a CSV and a population profile.
    PerLag(PerLagArgs),
    /// Fit MR-IDM's car-following (IDM v0, T, s0, a, b) by replaying each lag behind its recorded leaders.
    CarFollowing(CarFollowingArgs),
    /// Score a parameter set on labelled data (MAE as in the paper's Table II, and the baselines).
    Evaluate(evaluate::EvaluateArgs),
    /// Write a calibration's comparison table and per-lag box plots.
    Report(report::ReportArgs),
}

/// The data every fit reads.
#[derive(Debug, Args)]
struct DataArgs {
    /// Interaction data (docs/CALIBRATION.md).
    input: PathBuf,
    /// Labels from `mrldm data label`; computed from the data when absent.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Drop malformed data rows (counted) instead of failing on the first.
    #[arg(long)]
    skip_invalid: bool,
    /// Score each label from the lag's state this many seconds earlier (docs/CALIBRATION.md, "Horizon").
    #[arg(long, default_value_t = 0.0, value_name = "H", value_parser = horizon)]
    horizon: f64,
}

/// How the search runs.
#[derive(Debug, Args)]
struct SearchArgs {
    /// Number of starts (the default parameters, then seeded random ones); with --method pso, the particles.
    #[arg(long, default_value_t = 4)]
    starts: usize,
    /// Seed of the starts (and of the folds).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Iterations per start (with --method pso, generations of the swarm).
    #[arg(long, default_value_t = 300)]
    max_iters: u64,
    /// The optimiser (docs/CALIBRATION.md, "Search methods").
    #[arg(long, value_enum, default_value = "nelder-mead")]
    method: SearchMethod,
    /// What the search minimises; the results are reported with the MAE either way.
    #[arg(long, value_enum, default_value = "mae")]
    loss: SearchLoss,
    /// How the random starts cover the bounds.
    #[arg(long, value_enum, default_value = "uniform")]
    design: StartDesign,
    /// Hold a parameter at a value, NAME=VALUE, as in --fix tau=1.5 (repeatable, or a comma list).
    #[arg(long, value_delimiter = ',', value_name = "NAME=VALUE")]
    fix: Vec<String>,
    /// Nelder-Mead: run again from a start's best point at most this many times while the cost still falls.
    #[arg(long, default_value_t = 0)]
    restarts: u32,
    /// Pull the fit towards its start: the cost gains W/n times the squared logit-space distance (0: none).
    #[arg(long, default_value_t = 0.0, value_name = "W", value_parser = weight)]
    shrink: f64,
}

/// MR-LDM's own options (none of them apply to RGLC).
#[derive(Debug, Args)]
struct MrLdmArgs {
    /// Calibrate the RGLC baseline (26 parameters) instead of MR-LDM.
    #[arg(long, conflicts_with_all = ["params", "beta", "scoring", "label_model"])]
    rglc: bool,
    /// Start from these MR-LDM parameters (a TOML table, or a service configuration's first profile).
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Hold beta (bounded rationality) at this value.
    #[arg(long)]
    beta: Option<f64>,
    /// Score each sample by its own state's QRE (the paper's) or by the QRE where its decision window began.
    #[arg(long, value_enum, default_value = "each-sample")]
    scoring: ScoringArg,
    /// With --loss log-loss: score the labels through this label model (`mrldm data label --label-model`).
    #[arg(long, value_name = "FILE")]
    label_model: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct GlobalArgs {
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    model: MrLdmArgs,
    #[command(flatten)]
    search: SearchArgs,
    /// Where to write the TOML (MR-LDM: a profile `mrldm serve --config` loads); the JSON summary goes beside it.
    #[arg(long)]
    out: PathBuf,
    /// Also a K-fold cross-validation by interaction: the held-out MAE beside the held-out baselines.
    #[arg(long, value_name = "K")]
    folds: Option<usize>,
    /// MR-LDM: calibrate at each beta of this comma list in turn, each stage from the previous one's best.
    #[arg(long, value_delimiter = ',', conflicts_with = "rglc")]
    anneal: Vec<f64>,
    /// MR-LDM: calibrate an extension of the paper's model as well (docs/MODEL.md).
    #[arg(long, value_enum, conflicts_with_all = ["rglc", "anneal"])]
    extension: Option<Extension>,
    /// MR-LDM: calibrate beta as a tenth parameter (in [0.001, 1]; the paper holds it fixed).
    #[arg(long, conflicts_with_all = ["rglc", "anneal", "beta", "extension"])]
    calibrate_beta: bool,
}

#[derive(Debug, Args)]
pub struct PerLagArgs {
    #[command(flatten)]
    data: DataArgs,
    #[command(flatten)]
    model: MrLdmArgs,
    #[command(flatten)]
    search: SearchArgs,
    /// Where to write the CSV (a row per lag); the JSON summary and, for MR-LDM, FILE.population.toml beside it.
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
pub struct CarFollowingArgs {
    /// Interaction data (docs/CALIBRATION.md).
    input: PathBuf,
    /// Drop malformed data rows (counted) instead of failing on the first.
    #[arg(long)]
    skip_invalid: bool,
    /// The profile to write the fitted IDM into (a service configuration's first profile); else the default.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// Number of starts (the profile's IDM, then seeded random ones).
    #[arg(long, default_value_t = 4)]
    starts: usize,
    /// Seed of the starts.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Iterations per start.
    #[arg(long, default_value_t = 300)]
    max_iters: u64,
    /// Where to write the profile with the fitted IDM; the JSON summary goes beside it.
    #[arg(long)]
    out: PathBuf,
}

/// A finite weight >= 0.
fn weight(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(w) if w.is_finite() && w >= 0.0 => Ok(w),
        _ => Err(format!("{text}: must be a finite weight >= 0")),
    }
}

/// `--horizon`: a number of seconds in [0, 10].
pub fn horizon(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(h) if (0.0..=10.0).contains(&h) => Ok(h),
        _ => Err(format!("{text}: must be a number of seconds in [0, 10]")),
    }
}

/// The labelled interactions of `data` (labels from `labels`, else the
/// paper's rule), each label paired with the state `horizon_s` earlier;
/// `owned` keeps the shifted copies the pairs point into.
pub fn labelled<'a>(
    data: &'a [Interaction],
    labels: Option<&Path>,
    horizon_s: f64,
    owned: &'a mut Vec<(Interaction, Vec<Label>)>,
    borrowed: &'a mut Vec<(&'a Interaction, Vec<Label>)>,
) -> Result<Vec<(&'a Interaction, &'a [Label])>> {
    *borrowed = mrldm::calibrate::samples::labelled(data, labels)?;
    if horizon_s > 0.0 {
        *owned = mrldm::calibrate::samples::ahead(borrowed, horizon_s)?;
        let owned: &'a [(Interaction, Vec<Label>)] = owned;
        return Ok(owned.iter().map(|(i, l)| (i, l.as_slice())).collect());
    }
    let borrowed: &'a [(&'a Interaction, Vec<Label>)] = borrowed;
    Ok(borrowed.iter().map(|(i, l)| (*i, l.as_slice())).collect())
}

/// One fit, whichever subcommand asked for it: what the fitting code reads.
struct CalibrateArgs {
    input: PathBuf,
    labels: Option<PathBuf>,
    skip_invalid: bool,
    horizon: f64,
    per_lag: bool,
    model: ModelKind,
    out: PathBuf,
    starts: usize,
    seed: u64,
    max_iters: u64,
    method: SearchMethod,
    loss: SearchLoss,
    label_model: Option<PathBuf>,
    scoring: ScoringArg,
    shrink: f64,
    restarts: u32,
    folds: Option<usize>,
    params: Option<PathBuf>,
    beta: Option<f64>,
    anneal: Vec<f64>,
    design: StartDesign,
    fix: Vec<String>,
    extension: Extension,
    calibrate_beta: bool,
}

impl CalibrateArgs {
    fn of(data: DataArgs, model: MrLdmArgs, search: SearchArgs, out: PathBuf, per_lag: bool) -> Self {
        Self {
            input: data.input,
            labels: data.labels,
            skip_invalid: data.skip_invalid,
            horizon: data.horizon,
            per_lag,
            model: if model.rglc { ModelKind::Rglc } else { ModelKind::Mrldm },
            out,
            starts: search.starts,
            seed: search.seed,
            max_iters: search.max_iters,
            method: search.method,
            loss: search.loss,
            label_model: model.label_model,
            scoring: model.scoring,
            shrink: search.shrink,
            restarts: search.restarts,
            folds: None,
            params: model.params,
            beta: model.beta,
            anneal: Vec::new(),
            design: search.design,
            fix: search.fix,
            extension: Extension::None,
            calibrate_beta: false,
        }
    }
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
        search.fix::<C>(name.trim(), value)?;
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

/// Runs one `mrldm calibrate` subcommand.
pub fn run(command: CalibrateCommand) -> Result<()> {
    match command {
        CalibrateCommand::Global(a) => {
            let mut args = CalibrateArgs::of(a.data, a.model, a.search, a.out, false);
            args.folds = a.folds;
            args.anneal = a.anneal;
            args.extension = a.extension.unwrap_or(Extension::None);
            args.calibrate_beta = a.calibrate_beta;
            fit_mrldm_or_rglc(args)
        }
        CalibrateCommand::PerLag(a) => fit_mrldm_or_rglc(CalibrateArgs::of(a.data, a.model, a.search, a.out, true)),
        CalibrateCommand::CarFollowing(a) => car_following::run(&a),
        CalibrateCommand::Evaluate(a) => evaluate::run(a),
        CalibrateCommand::Report(a) => report::run(a),
    }
}

fn fit_mrldm_or_rglc(args: CalibrateArgs) -> Result<()> {
    let started = Instant::now();
    let data = mrldm::calibrate::data::read(&args.input, args.skip_invalid)?;
    let (mut owned, mut borrowed) = (Vec::new(), Vec::new());
    let refs = labelled(&data.interactions, args.labels.as_deref(), args.horizon, &mut owned, &mut borrowed)?;
    if refs.is_empty() {
        bail!(
            "no interaction of {} could be labelled (each needs 3 s and a leader, and more than --horizon)",
            args.input.display()
        );
    }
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
    mrldm::lag::MrLdm::new(params).context("the starting parameters")?;
    if args.anneal.iter().any(|b| !(1e-6..=1e6).contains(b)) {
        bail!("--anneal: every beta must be in [1e-6, 1e6]");
    }
    let mut mrldm = fit::MrLdmSetup::new(params, spacing);
    if let Some(path) = &args.label_model {
        if args.loss != SearchLoss::LogLoss {
            bail!("--label-model needs --loss log-loss (the paper's MAE scores one label per decision)");
        }
        mrldm.labels = mrldm::calibrate::label_model::LabelModel::read(path)?;
    }
    mrldm.scoring = args.scoring.scoring();
    let betas = args.anneal.clone();
    if args.calibrate_beta {
        return global::extended::<fit::Beta>(&args, &refs, started, mrldm);
    }
    match args.extension {
        Extension::None => {}
        Extension::RampYield => return global::extended::<fit::RampYield>(&args, &refs, started, mrldm),
        Extension::LeaderRate => return global::extended::<fit::LeaderRate>(&args, &refs, started, mrldm),
    }
    match (args.model, args.per_lag) {
        (ModelKind::Mrldm, false) if !betas.is_empty() => {
            let search = search_for::<fit::MrLdmSetup>(&args)?;
            let fitter = |data: &[(&Interaction, &[Label])], sink: &fit::ProgressSink| {
                fit::anneal(data, mrldm, search, &betas, sink)
            };
            global::global(&args, &refs, started, global::profile_toml, betas.len() as u64, fitter)
        }
        (ModelKind::Mrldm, false) => {
            let search = search_for::<fit::MrLdmSetup>(&args)?;
            global::global(&args, &refs, started, global::profile_toml, 1, global::plain(mrldm, search))
        }
        (ModelKind::Rglc, false) => {
            let search = search_for::<RglcParams>(&args)?;
            global::global(&args, &refs, started, global::rglc_toml, 1, global::plain(RglcParams::default(), search))
        }
        (ModelKind::Mrldm, true) => {
            let fits = per_lag::per_lag(&args, &refs, mrldm, started)?;
            per_lag::write_population(&args.out, &fits)
        }
        (ModelKind::Rglc, true) => per_lag::per_lag(&args, &refs, RglcParams::default(), started).map(|_| ()),
    }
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

/// The summary's account of how the labels were scored: each field absent
/// where it is the paper's.
fn scored_with(args: &CalibrateArgs) -> mrldm::calibrate::report::ScoredWith {
    mrldm::calibrate::report::ScoredWith {
        label_model: args.label_model.as_ref().map(|p| p.display().to_string()),
        scoring: (args.scoring != ScoringArg::EachSample).then(|| args.scoring.scoring()),
        horizon_s: (args.horizon > 0.0).then_some(args.horizon),
    }
}

/// Writes the JSON summary next to `out` and prints it.
fn write_json(out: &Path, report: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(report)? + "\n";
    let path = out.with_extension("json");
    std::fs::write(&path, &text).with_context(|| format!("writing {}", path.display()))?;
    super::emit(&text)
}
