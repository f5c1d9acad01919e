//! `mrldm mock-host`: a stand-in vehicle-dynamics host for tests and demos.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;

use mrldm::mock::{self, faults, MockHostOptions, Scene, Summary};
use mrldm_wire::{Decision, WaitMode};

#[derive(Debug, Args)]
pub struct MockHostArgs {
    /// The service's prefix.
    #[arg(long, default_value = "mrldm")]
    pub prefix: String,
    /// Steps to run.
    #[arg(long, default_value_t = 600)]
    pub steps: u64,
    /// Most vehicles at once.
    #[arg(long, default_value_t = 40)]
    pub agents: usize,
    /// Step length, s.
    #[arg(long, default_value_t = 0.1)]
    pub dt: f64,
    /// Seed of the traffic demand.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Pace the steps in wall-clock time.
    #[arg(long)]
    pub realtime: bool,
    /// How long each step waits for the service, µs.
    #[arg(long, default_value_t = 1000)]
    pub deadline_us: u64,
    /// Faults to inject in turn, every 20 steps (a comma list).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub inject_faults: Vec<faults::Fault>,
    /// Write the trajectories here (CSV).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Write the summary here (JSON).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// How the host waits for responses.
    #[arg(long, value_enum, default_value_t = WaitMode::Spin)]
    pub wait_mode: WaitMode,
    /// How many driver profiles the service has (vehicles use id % N).
    #[arg(long, default_value_t = 5)]
    pub profiles: u32,
    /// How long to wait for the service at start, s.
    #[arg(long, default_value_t = 10.0)]
    pub connect_timeout_s: f64,
    /// The road: one on-ramp merge, or a corridor of three ramps (one on
    /// the left, one a weave).
    #[arg(long, value_enum, default_value_t = Scene::Merge)]
    pub scene: Scene,
}

impl MockHostArgs {
    /// The library options these arguments describe.
    pub fn options(&self) -> Result<MockHostOptions> {
        Ok(MockHostOptions {
            prefix: self.prefix.clone(),
            steps: self.steps,
            agents: self.agents,
            dt_s: self.dt,
            seed: self.seed,
            realtime: self.realtime,
            deadline: Duration::from_micros(self.deadline_us),
            faults: self.inject_faults.clone(),
            csv: self.csv.clone(),
            summary: self.summary.clone(),
            wait_mode: self.wait_mode,
            profiles: self.profiles.max(1),
            connect_timeout: Duration::try_from_secs_f64(self.connect_timeout_s).context("--connect-timeout-s")?,
            scene: self.scene,
        })
    }
}

/// One line of a run's totals.
pub fn line(s: &Summary) -> String {
    let d = |k: Decision| s.decisions.get(k.name()).copied().unwrap_or(0);
    format!(
        "steps {:>5}  answered {:>5}  timeouts {:>3}  collisions {}  merged {:>2}/{:<2}  decisions YB {} YA {} Bk {} DN {}  round trip p50 {:.1} us p99 {:.1} us",
        s.steps,
        s.responses,
        s.timeouts,
        s.collisions,
        s.merged,
        s.mergers,
        d(Decision::YieldBehind),
        d(Decision::YieldAhead),
        d(Decision::Block),
        d(Decision::DoNothing),
        s.round_trip_us.p50,
        s.round_trip_us.p99
    )
}

pub fn run(args: MockHostArgs) -> Result<()> {
    super::init_logging();
    let options = args.options()?;
    let summary = mock::run(&options, |s| eprintln!("{}", line(s)))?;
    super::emit(&(serde_json::to_string_pretty(&summary)? + "\n"))
}
