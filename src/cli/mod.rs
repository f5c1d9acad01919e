//! Subcommands, one file each: parse, call the library, print.

mod bench;
#[cfg(feature = "calibrate")]
mod calibrate;
mod clean;
mod demo;
mod eval;
#[cfg(feature = "calibrate")]
mod extract;
#[cfg(feature = "calibrate")]
mod label;
mod mock_host;
mod replay;
mod serve;
mod simulate;
#[cfg(feature = "calibrate")]
mod synth;

use clap::{Parser, Subcommand};

/// mrldm: merge-reactive traffic behaviour (MR-LDM + MR-IDM) for driving simulators.
/// `mrldm --version`: the version and the commit built from.
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (commit ", env!("MRLDM_COMMIT"), ")");

#[derive(Debug, Parser)]
#[command(name = "mrldm", version = VERSION, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The commands, grouped by job: running the service and its hosts, the
/// data, calibration, and the model on its own.
#[derive(Debug, Subcommand)]
enum Command {
    /// Run the traffic service: answer scene snapshots from a host over iceoryx2 shared memory.
    Serve(serve::ServeArgs),
    /// Start a service and a mock host on the default merge scene; write the CSV and a space-time plot.
    Demo(demo::DemoArgs),
    /// Run a mock vehicle-dynamics host (an on-ramp merge) against a running service.
    MockHost(mock_host::MockHostArgs),
    /// Measure the host's round trip through the service and through a raw iceoryx2 ping-pong.
    Bench(bench::BenchArgs),
    /// Re-run the service logic on a recording (serve --record) and check it bit for bit.
    Replay(replay::ReplayArgs),
    /// Remove what crashed processes left under a prefix (dead nodes, the last shared-memory file).
    Clean(clean::CleanArgs),
    /// Interaction data: label it, extract it from mock-host runs, synthesise it.
    #[cfg(feature = "calibrate")]
    #[command(subcommand)]
    Data(DataCommand),
    /// Calibrate MR-LDM (or the RGLC baseline) on interaction data, score and report.
    #[cfg(feature = "calibrate")]
    #[command(subcommand)]
    Calibrate(calibrate::CalibrateCommand),
    /// Interaction data (not in this build: `cargo build --release --features calibrate`).
    #[cfg(not(feature = "calibrate"))]
    Data(NotBuilt),
    /// Calibration (not in this build: `cargo build --release --features calibrate`).
    #[cfg(not(feature = "calibrate"))]
    Calibrate(NotBuilt),
    /// The model on its own: its equations and games (JSON on stdin), the paper's figures.
    #[command(subcommand)]
    Model(ModelCommand),
}

/// A command group this build leaves out: its arguments, unread.
#[cfg(not(feature = "calibrate"))]
#[derive(Debug, clap::Args)]
struct NotBuilt {
    /// The command's arguments.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
}

/// `mrldm data`.
#[cfg(feature = "calibrate")]
#[derive(Debug, Subcommand)]
enum DataCommand {
    /// Label interaction data with the paper's ground truth (do nothing, yield behind, gap closing).
    Label(label::LabelArgs),
    /// Turn a mock-host trajectory CSV into lag-merger interaction data.
    Extract(extract::ExtractArgs),
    /// Simulate interactions with known parameters, as calibration ground truth.
    Synth(synth::SynthArgs),
}

/// `mrldm model`.
#[derive(Debug, Subcommand)]
enum ModelCommand {
    #[command(flatten)]
    Eval(eval::EvalCommand),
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
#[cfg(feature = "calibrate")]
pub fn output_dir(path: &std::path::Path) -> anyhow::Result<()> {
    use anyhow::Context;
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
        }
        _ => Ok(()),
    }
}

/// Logs to stderr; `RUST_LOG` filters (default `info`): a level
/// (`debug`), or targets with levels (`info,mrldm_service=debug`).
pub fn init_logging() {
    use std::io::IsTerminal;
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::prelude::*;
    let filter = match std::env::var("RUST_LOG") {
        Ok(spec) => spec.parse::<Targets>().unwrap_or_else(|e| {
            eprintln!("warning: RUST_LOG={spec:?} is not a log filter ({e}); logging at info");
            Targets::new().with_default(LevelFilter::INFO)
        }),
        Err(_) => Targets::new().with_default(LevelFilter::INFO),
    };
    let layer =
        tracing_subscriber::fmt::layer().with_ansi(std::io::stderr().is_terminal()).with_writer(std::io::stderr);
    let _ = tracing_subscriber::registry().with(layer).with(filter).try_init();
    mrldm_shm::channels::quiet_transport_logs();
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Serve(args) => serve::run(args),
        Command::Demo(args) => demo::run(args),
        Command::MockHost(args) => mock_host::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Clean(args) => clean::run(args),
        #[cfg(feature = "calibrate")]
        Command::Data(DataCommand::Label(args)) => label::run(args),
        #[cfg(feature = "calibrate")]
        Command::Data(DataCommand::Extract(args)) => extract::run(args),
        #[cfg(feature = "calibrate")]
        Command::Data(DataCommand::Synth(args)) => synth::run(args),
        #[cfg(feature = "calibrate")]
        Command::Calibrate(command) => calibrate::run(command),
        #[cfg(not(feature = "calibrate"))]
        Command::Data(_) | Command::Calibrate(_) => Err(anyhow::anyhow!(
            "this mrldm was built without calibration; build it with `cargo build --release --features calibrate`"
        )),
        Command::Model(ModelCommand::Eval(command)) => eval::run(command),
        Command::Model(ModelCommand::Simulate(args)) => simulate::run(args),
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Every help line of every command and flag that is longer than one
    /// short sentence (120 characters): `mrldm X -h` shows each as one line.
    fn long_helps(command: &clap::Command, path: &str, out: &mut Vec<String>) {
        let one_sentence =
            |text: &str| !text.contains('\n') && !text.trim_end_matches('.').contains(". ") && text.len() <= 120;
        if let Some(about) = command.get_about() {
            if !one_sentence(&about.to_string()) {
                out.push(format!("{path}: {about}"));
            }
        }
        for arg in command.get_arguments() {
            if let Some(help) = arg.get_help() {
                if !one_sentence(&help.to_string()) {
                    out.push(format!("{path} --{}: {help}", arg.get_id()));
                }
            }
        }
        for sub in command.get_subcommands() {
            long_helps(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_help_line_is_one_sentence() {
        let mut long = Vec::new();
        long_helps(&super::Cli::command(), "mrldm", &mut long);
        assert!(long.is_empty(), "help lines of more than one sentence:\n{}", long.join("\n"));
    }

    #[test]
    fn the_command_tree_is_well_formed() {
        super::Cli::command().debug_assert();
    }
}
