//! Subcommands, one file each: parse, call the library, print.

mod bench;
mod calibrate;
mod child;
mod clean;
mod demo;
mod eval;
mod evaluate;
mod extract;
mod gateway;
mod label;
mod mock_host;
mod replay;
mod report;
mod serve;
mod simulate;
mod synth;

use std::path::Path;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};

/// Which decision model a calibration command works on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelKind {
    /// MR-LDM (the paper's model).
    Mrldm,
    /// The RGLC baseline (yield or block only).
    Rglc,
}

impl ModelKind {
    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Mrldm => "mrldm",
            ModelKind::Rglc => "rglc",
        }
    }
}

/// `--scoring` of `calibrate` and `evaluate`: which state's probabilities
/// score a sample (docs/DATA.md, "Recovering a generating set").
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

/// mrldm: merge-reactive traffic behaviour (MR-LDM + MR-IDM) for driving simulators.
#[derive(Debug, Parser)]
#[command(name = "mrldm", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Measure the host's round trip through the service and through a raw iceoryx2 ping-pong.
    Bench(bench::BenchArgs),
    /// Calibrate MR-LDM (or the RGLC baseline) on interaction data (bi-level, as in the paper).
    Calibrate(calibrate::CalibrateArgs),
    /// Remove what crashed processes left under a prefix (dead nodes, the last shared-memory file).
    Clean(clean::CleanArgs),
    /// Start a service and a mock host on the default merge scene; write the CSV and a space-time plot.
    Demo(demo::DemoArgs),
    /// Carry a prefix's snapshots and responses between zenoh and the local service (hosts on other machines).
    Gateway(gateway::GatewayArgs),
    /// Inspect the model: usmht values, a game's equilibria, one full decision (JSON on stdin).
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Re-run the service logic on a recording (serve --record) and check it bit for bit.
    Replay(replay::ReplayArgs),
    /// Write a calibration's comparison table and per-lag box plots.
    Report(report::ReportArgs),
    /// Run the traffic service: answer scene snapshots from a host over iceoryx2 shared memory.
    Serve(serve::ServeArgs),
    /// Score an MR-LDM (or RGLC) parameter set on labelled interaction data (MAE as in the paper's Table II).
    Evaluate(evaluate::EvaluateArgs),
    /// Turn a mock-host trajectory CSV into lag-merger interaction data (docs/DATA.md).
    Extract(extract::ExtractArgs),
    /// Label interaction data with the paper's ground truth (do nothing, yield behind, gap closing).
    Label(label::LabelArgs),
    /// Run a mock vehicle-dynamics host (an on-ramp merge) against a running service.
    MockHost(mock_host::MockHostArgs),
    /// Simulate interactions with known parameters, as calibration ground truth.
    Synth(synth::SynthArgs),
    /// Run the paper's Figure 4 scene (or, with --beta-sweep, Figure 5) and write CSV + PNG.
    Simulate(simulate::SimulateArgs),
}

/// Writes a command's output to stdout. A reader that went away (`| head`)
/// ends the output quietly instead of failing the command.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// Creates the directory an output file goes into, if missing.
pub fn output_dir(path: &Path) -> Result<()> {
    use anyhow::Context;
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
        }
        _ => Ok(()),
    }
}

/// Logs to stderr; `RUST_LOG` filters (default `info`).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    use std::io::IsTerminal;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
    mrldm_ipc::channels::quiet_transport_logs();
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Bench(args) => bench::run(args),
        Command::Calibrate(args) => calibrate::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Eval(cmd) => eval::run(cmd),
        Command::Clean(args) => clean::run(args),
        Command::Gateway(args) => gateway::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Report(args) => report::run(args),
        Command::Serve(args) => serve::run(args),
        Command::MockHost(args) => mock_host::run(args),
        Command::Extract(args) => extract::run(args),
        Command::Evaluate(args) => evaluate::run(args),
        Command::Label(args) => label::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Synth(args) => synth::run(args),
    }
}
