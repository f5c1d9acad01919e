//! `mrldm-gateway`: carry a prefix's snapshots and responses between zenoh
//! and the local `mrldm serve`, for hosts on other machines
//! (docs/REMOTE.md). A program of its own, so that the `mrldm` binary does
//! not build zenoh.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use mrldm_remote::gateway::{self, GatewayOptions};

/// Carry a prefix's snapshots and responses between zenoh and the local service.
#[derive(Debug, Parser)]
#[command(name = "mrldm-gateway", version, about)]
struct Args {
    /// The prefix of the local `mrldm serve`.
    #[arg(long, default_value = "mrldm")]
    prefix: String,
    /// A zenoh configuration file (JSON5: endpoints, TLS, access control) instead of the defaults.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["listen", "connect"])]
    zenoh_config: Option<PathBuf>,
    /// Where to listen for remote hosts (repeatable); default loopback only.
    #[arg(long, value_name = "ENDPOINT", default_value = mrldm_remote::DEFAULT_ENDPOINT)]
    listen: Vec<String>,
    /// Peers to connect to instead of (or besides) listening (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// How long to wait for the service's answer to one snapshot, ms.
    #[arg(long, default_value_t = 1000)]
    deadline_ms: u64,
}

fn run(args: Args) -> anyhow::Result<()> {
    mrldm_ipc::channels::quiet_transport_logs();
    mrldm_ipc::signals::install();
    let zenoh = match &args.zenoh_config {
        Some(path) => mrldm_remote::config_file(path)?,
        None => mrldm_remote::config(&args.listen, &args.connect)?,
    };
    let where_ = match &args.zenoh_config {
        Some(p) => format!("zenoh configuration {}", p.display()),
        None => format!("listening on {:?}, connecting to {:?}", args.listen, args.connect),
    };
    eprintln!("mrldm-gateway: prefix {}, {where_}", args.prefix);
    let options = GatewayOptions { prefix: args.prefix, zenoh, deadline: Duration::from_millis(args.deadline_ms) };
    let stats = gateway::run(options, mrldm_ipc::signals::termination_requested, |_| {})?;
    eprintln!(
        "mrldm-gateway: stopped; {} snapshots received ({} superseded, {} malformed), {} answered, {} unanswered",
        stats.received, stats.superseded, stats.malformed, stats.answered, stats.unanswered
    );
    Ok(())
}

fn main() -> ExitCode {
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
