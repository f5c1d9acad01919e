//! `mrldm calibrate report`: the comparison table and the per-lag box plots of a calibration.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;

use mrldm::calibrate::report::{self, GlobalSummary, Row};

#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The JSON of `mrldm calibrate global` (next to its TOML).
    #[arg(long)]
    global: PathBuf,
    /// The JSON of `mrldm calibrate global --rglc`, for the RGLC row.
    #[arg(long)]
    rglc: Option<PathBuf>,
    /// The CSV of `mrldm calibrate per-lag`, for the box plots.
    #[arg(long)]
    per_lag: Option<PathBuf>,
    /// A population profile (`calibrate per-lag` writes FILE.population.toml), for histograms of its members' parameters.
    #[arg(long)]
    population: Option<PathBuf>,
    /// Directory for report.md and per_lag_params.png.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

/// Reads a `calibrate global` JSON summary of `model`.
fn summary(path: &Path, model: &str) -> Result<GlobalSummary> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: GlobalSummary =
        serde_json::from_str(&text).with_context(|| format!("{}: not a calibrate global summary", path.display()))?;
    if v.model != model {
        bail!("{}: a calibration of {}, where one of {model} was expected", path.display(), v.model);
    }
    Ok(v)
}

pub fn run(args: ReportArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let g = summary(&args.global, "mrldm")?;
    let mut rows = vec![Row::from_summary("MR-LDM", &g)];
    rows.extend(Row::baselines(&g));
    let rglc = args.rglc.as_deref().map(|p| summary(p, "rglc")).transpose()?;
    match &rglc {
        Some(r) => rows.push(Row::from_summary("RGLC (reconstructed, docs/MODEL.md §13)", r)),
        None => rows.push(Row {
            model: "RGLC (not calibrated: give --rglc)".into(),
            mae: None,
            mae_without_do_nothing: None,
            parameters: mrldm::rglc::RglcParams::NAMES.len(),
            us_per_decision: None,
        }),
    }
    let mut md = String::from("# Calibration report\n\n");
    for (name, s) in [("MR-LDM", Some(&g)), ("RGLC", rglc.as_ref())] {
        if let Some(s) = s {
            md += &format!(
                "{name} global calibration on {}: {} observations of {} interactions, {:.1} s.\n",
                s.data, s.observations, s.interactions, s.time_s
            );
        }
    }
    if !g.per_label.is_empty() {
        let counts: Vec<String> = g.per_label.iter().map(|(l, v)| format!("{l} {}", v.observations)).collect();
        md += &format!("Observations per ground-truth label: {}.\n", counts.join(", "));
    }
    md += "\n";
    md += &report::table(&rows);
    md += "\nTime per iteration: one decision of one lag, measured on this machine over the calibration data.\n";
    md += "The label prior predicts the most frequent label everywhere, the label frequencies predict each label with its share: a model that does not beat them learned nothing the label shares do not say. These rows are in sample, like the calibrations above.\n";
    if g.beats_prior == Some(false) {
        md += "\n**MR-LDM's global calibration does not beat the label prior.**\n";
    }
    for (name, s) in [("MR-LDM", Some(&g)), ("RGLC", rglc.as_ref())] {
        if let Some(cv) = s.and_then(|s| s.held_out.as_ref()) {
            md += "\n";
            md += &report::held_out_table(name, cv);
        }
    }
    md += "The paper's Table II: RGLC 0.27 (0.87 with do nothing), 26 parameters, 0.3 ms; MR-LDM 0.17, 9 parameters, 0.5 ms (MATLAB).\n";
    if let Some(p) = &args.per_lag {
        let rows = report::read_per_lag(p)?;
        let png = args.out.join("per_lag_params.png");
        mrldm_plot::calibration::box_plots(&png, &rows)?;
        md += &format!(
            "\n![per-lag parameters by dominant behaviour](per_lag_params.png)\n\n{} lags calibrated one by one (in sample: each lag is scored on the observations it was fitted to).\n",
            rows.len()
        );
    }
    if let Some(p) = &args.population {
        let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let config = mrldm::engine::ServiceConfig::from_toml(&text).with_context(|| format!("in {}", p.display()))?;
        let spec = config
            .profiles
            .iter()
            .find(|s| !s.members.is_empty())
            .with_context(|| format!("{}: no population profile", p.display()))?;
        let members = &spec.members;
        let png = args.out.join("population_params.png");
        mrldm_plot::calibration::population_histograms(&png, members)?;
        md += &format!(
            "\n![the population's parameters](population_params.png)\n\nPopulation `{}`: {} members, each agent drives with one (docs/SERVICE.md, \"Population profiles\").\n",
            spec.name,
            members.len()
        );
    }
    let path = args.out.join("report.md");
    std::fs::write(&path, &md).with_context(|| format!("writing {}", path.display()))?;
    super::super::emit(&(md + &format!("\nwrote {}\n", path.display())))
}
