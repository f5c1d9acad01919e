//! `mrldm serve`: the long-running service.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use clap::Args;

use mrldm::engine::config::Overrides;
use mrldm::engine::ServiceConfig;
use mrldm::service::record::RecordMode;
use mrldm::service::server::{self, ServeOptions};
use mrldm_wire::WaitMode;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// The iceoryx2 prefix hosts connect to (overrides the config file).
    #[arg(long)]
    prefix: Option<String>,
    /// A TOML configuration (see examples/serve.toml); built-in defaults without.
    #[arg(long)]
    config: Option<PathBuf>,
    /// How the service waits for a snapshot (overrides the config file).
    #[arg(long, value_enum)]
    wait_mode: Option<WaitMode>,
    /// Most agents per snapshot (overrides the config file).
    #[arg(long)]
    capacity: Option<usize>,
    /// Seed of the agents' random decisions (overrides the config file).
    #[arg(long)]
    seed: Option<u64>,
    /// Benchmark baseline: answer every snapshot with zeroed commands, running no model.
    ///
    /// `mrldm bench` uses it for the raw ping-pong.
    #[arg(long, hide = true)]
    echo: bool,
    /// Start even when another service answers under the prefix; both then answer every snapshot.
    #[arg(long)]
    force: bool,
    /// Record every snapshot and response to FILE (replay with `mrldm replay FILE`).
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// With --record: drop (and count) steps when the writer falls behind instead of waiting.
    ///
    /// Without it nothing is lost.
    #[arg(long, requires = "record")]
    record_lossy: bool,
    /// With --record: memory for steps waiting for the disk, MiB.
    ///
    /// When it is full the service waits for the writer (with
    /// --record-lossy, drops steps).
    #[arg(long, requires = "record", value_name = "MIB", default_value_t = 256)]
    record_buffer_mib: usize,
    /// Stop (cleanly, releasing the shared memory) when the process that started this one ends.
    ///
    /// For hosts that start their own service: however the host ends (a
    /// crash, SIGKILL), the service follows within 50 ms.
    #[arg(long)]
    exit_with_parent: bool,
    /// Threads that decide the agents of snapshots of 512 agents and more, the service's own included.
    ///
    /// The outputs are the same for any number. 1 (the default) keeps the
    /// service on one core, which a spinning host on a small machine needs.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=256))]
    threads: u16,
}

/// Reads the configuration with the command line's overrides applied.
pub fn load_config(args: &ServeArgs) -> Result<ServiceConfig> {
    let (text, what) = match &args.config {
        Some(path) => (
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?,
            path.display().to_string(),
        ),
        None => (String::new(), "the configuration".to_string()),
    };
    let mut config = ServiceConfig::from_toml(&text).with_context(|| format!("in {what}"))?;
    let overrides =
        Overrides { prefix: args.prefix.clone(), wait_mode: args.wait_mode, capacity: args.capacity, seed: args.seed };
    config.apply(&overrides).context("on the command line")?;
    Ok(config)
}

/// The run's switches from the command line.
fn serve_options(args: &ServeArgs) -> ServeOptions {
    let budget_bytes = args.record_buffer_mib.saturating_mul(1 << 20);
    ServeOptions {
        threads: usize::from(args.threads),
        echo: args.echo,
        force: args.force,
        record: args.record.clone(),
        record_mode: if args.record_lossy {
            RecordMode::Lossy { budget_bytes }
        } else {
            RecordMode::Lossless { budget_bytes }
        },
    }
}

pub fn run(args: ServeArgs) -> Result<()> {
    super::init_logging();
    let config = load_config(&args)?;
    mrldm_shm::signals::install();
    if args.exit_with_parent {
        mrldm_shm::signals::stop_when_parent_exits();
    }
    let stop = AtomicBool::new(false);
    server::serve(&config, &serve_options(&args), &stop)?;
    Ok(())
}
