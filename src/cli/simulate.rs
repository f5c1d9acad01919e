//! `mrldm model simulate`: the paper's Figure 4 scene, or its Figure 5 beta sweep.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use mrldm::scenario::report::{self, FIGURE4_PROFILES};
use mrldm::scenario::MergeScene;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Directory for the CSV and PNG files (created if missing).
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Seed of the lag's random decisions.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// A TOML file overriding the scene (mrldm::scenario::MergeScene fields).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Run Figure 5 instead: 50 runs per beta, the mode behaviour per beta.
    #[arg(long)]
    beta_sweep: bool,
    /// Profile of the beta sweep (one of the Figure 4 sets).
    #[arg(long, default_value = "polite")]
    profile: String,
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let scene = match &args.scene {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?
        }
        None => MergeScene::default(),
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    if args.beta_sweep {
        let profile = report::figure4_profile(&args.profile, &scene).with_context(|| {
            format!("--profile {}: not a built-in profile (try one of {})", args.profile, FIGURE4_PROFILES.join(", "))
        })?;
        let rows = report::beta_sweep(&scene, &profile, args.seed)?;
        let (csv, png) = (args.out.join("beta_sweep.csv"), args.out.join("beta_sweep.png"));
        report::write_sweep_csv(&csv, &rows)?;
        mrldm_plot::scenario::sweep(&png, &rows)?;
        let mut text = format!("{:>8}  {:<13} {:>6} {:>6} {:>6} {:>6}\n", "beta", "mode", "YB", "YA", "Bk", "DN");
        for r in &rows {
            let [a, b, c, d] = r.mode_counts;
            text += &format!("{:>8}  {:<13} {a:>6} {b:>6} {c:>6} {d:>6}\n", r.beta, r.mode().name());
        }
        text += &format!("wrote {} and {}\n", csv.display(), png.display());
        super::emit(&text)?;
    } else {
        let runs = report::figure4(&scene, args.seed)?;
        let (csv, png) = (args.out.join("figure4.csv"), args.out.join("figure4.png"));
        report::write_runs_csv(&csv, &runs)?;
        mrldm_plot::scenario::figure4(&png, &runs)?;
        let mut text = format!("{:<12} {:<13} {:>10} {:>10}\n", "run", "mode", "merged_s", "collisions");
        for (name, run) in &runs {
            let mode = run.mode_decision().map_or("-", |m| m.name());
            let merged = run.merged_at_s.map_or("-".to_string(), |t| format!("{t:.1}"));
            text += &format!("{name:<12} {mode:<13} {merged:>10} {:>10}\n", run.collisions);
        }
        text += &format!("wrote {} and {}\n", csv.display(), png.display());
        super::emit(&text)?;
    }
    Ok(())
}
