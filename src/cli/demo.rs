//! `mrldm demo`: a service and a mock host on the default scene, a live
//! summary, and the run's CSV and space-time plot.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Args;

use mrldm::mock::{self, MockHostOptions, Scene};
use mrldm_wire::WaitMode;

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Where the CSV, the plot, the summary and the service log go.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Steps of 0.1 s to run.
    #[arg(long, default_value_t = 1200)]
    steps: u64,
    /// Most vehicles at once [default: 40, on the corridor 60].
    #[arg(long)]
    agents: Option<usize>,
    /// Seed of the traffic and of the decisions.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The road: one on-ramp merge, or a corridor of three ramps (one on
    /// the left, one a weave) drawn a panel per ramp.
    #[arg(long, value_enum, default_value_t = Scene::Merge)]
    scene: Scene,
}

pub fn run(args: DemoArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let prefix = format!("mrldm-demo-{}", std::process::id());
    let log_path = args.out.join("serve.log");
    let log = std::fs::File::create(&log_path).with_context(|| format!("creating {}", log_path.display()))?;
    let exe = std::env::current_exe().context("finding the mrldm executable")?;
    let mut service = mrldm::process::ChildGuard::new(
        Command::new(exe)
            .args(["serve", "--prefix", &prefix, "--wait-mode", "hybrid", "--seed", &args.seed.to_string()])
            // Killed, the demo takes its service with it.
            .arg("--exit-with-parent")
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .context("starting mrldm serve")?,
    );
    println!("started mrldm serve under prefix {prefix} (log: {})", log_path.display());

    let csv = args.out.join("demo.csv");
    let summary_path = args.out.join("demo_summary.json");
    let options = MockHostOptions {
        prefix: prefix.clone(),
        steps: args.steps,
        agents: args.agents.unwrap_or(if args.scene == Scene::Corridor { 60 } else { 40 }),
        seed: args.seed,
        deadline: Duration::from_millis(5),
        csv: Some(csv.clone()),
        summary: Some(summary_path.clone()),
        wait_mode: WaitMode::Hybrid,
        scene: args.scene,
        ..MockHostOptions::default()
    };
    let summary = mock::run(&options, |s| println!("{}", super::mock_host::line(s)))?;
    let status = service.stop().context("stopping the service")?;
    if !status.success() {
        bail!("mrldm serve exited with {status} (see {})", log_path.display());
    }
    let png = args.out.join("demo.png");
    mrldm_plot::host::space_time(&csv, &png, &args.scene.layout())?;
    println!("{}", super::mock_host::line(&summary));
    if summary.merged_by_ramp.len() > 1 {
        let by_ramp: Vec<String> = summary.merged_by_ramp.iter().map(|(id, n)| format!("ramp {id}: {n}")).collect();
        println!("merged by ramp: {}; {} left by the weave's exit", by_ramp.join(", "), summary.exited);
    }
    println!(
        "{} mergers merged; {} of the {} that met a lag got a lag decision; {} collisions; the longest a merger stood \
         on the ramp: {:.1} s",
        summary.merged,
        summary.mergers_with_lag_decision,
        summary.mergers_with_lag_candidate,
        summary.collisions,
        summary.merger_longest_standing_s
    );
    println!("wrote {}, {} and {}", csv.display(), png.display(), summary_path.display());
    Ok(())
}
