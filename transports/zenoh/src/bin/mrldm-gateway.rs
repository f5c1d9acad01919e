//! `mrldm-gateway`: carry a prefix's snapshots and responses between zenoh
//! and the local `mrldm serve`, for hosts on other machines
//! (docs/REMOTE.md). A program of its own, so that the `mrldm` binary does
//! not build zenoh.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use mrldm_zenoh::gateway::{self, GatewayOptions};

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
    #[arg(long, value_name = "ENDPOINT", default_value = mrldm_zenoh::DEFAULT_ENDPOINT)]
    listen: Vec<String>,
    /// Peers to connect to instead of (or besides) listening (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// How long to wait for the service's answer to one snapshot, ms.
    #[arg(long, default_value_t = 1000)]
    deadline_ms: u64,
    /// The most agents a snapshot may carry (the service's --capacity); larger payloads are refused.
    #[arg(long, default_value_t = gateway::DEFAULT_MAX_AGENTS as u32, value_parser = clap::value_parser!(u32).range(1..=65536))]
    max_agents: u32,
}

fn run(args: Args) -> anyhow::Result<()> {
    mrldm_shm::channels::quiet_transport_logs();
    mrldm_shm::signals::install();
    let zenoh = match &args.zenoh_config {
        Some(path) => mrldm_zenoh::config_file(path)?,
        None => mrldm_zenoh::config(&args.listen, &args.connect)?,
    };
    let where_ = match &args.zenoh_config {
        Some(p) => format!("zenoh configuration {}", p.display()),
        None => format!("listening on {:?}, connecting to {:?}", args.listen, args.connect),
    };
    eprintln!("mrldm-gateway: prefix {}, {where_}", args.prefix);
    let options = GatewayOptions {
        prefix: args.prefix,
        zenoh,
        deadline: Duration::from_millis(args.deadline_ms),
        max_agents: args.max_agents as usize,
    };
    // Refusals as they happen, at most one line a second.
    let mut refused_before = 0;
    let stats = gateway::run(options, mrldm_shm::signals::termination_requested, |s| {
        let refused = s.malformed + s.oversized + s.wrong_protocol + s.evicted;
        if refused > refused_before {
            eprintln!("mrldm-gateway: {}", refusals(s));
            refused_before = refused;
        }
    })?;
    eprintln!(
        "mrldm-gateway: stopped; {} snapshots received ({} superseded), {} answered, {} unanswered; {}",
        stats.received,
        stats.superseded,
        stats.answered,
        stats.unanswered,
        refusals(&stats)
    );
    Ok(())
}

/// What the gateway refused so far.
fn refusals(s: &gateway::GatewayStats) -> String {
    format!(
        "refused {} malformed, {} oversized, {} of another protocol, {} displaced by other sessions",
        s.malformed, s.oversized, s.wrong_protocol, s.evicted
    )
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
