//! The mock host on another machine: the on-ramp merge of `mrldm
//! mock-host`, driven over zenoh through `mrldm-gateway`. Prints the run's
//! JSON summary.
//!
//! ```sh
//! # beside the service:  mrldm serve & mrldm-gateway --listen tcp/0.0.0.0:7447
//! cargo run --release -p mrldm-zenoh --example mock_host -- --connect tcp/SERVICE-HOST:7447
//! ```

use std::time::Duration;

use clap::Parser;
use mrldm_mock::MockHostOptions;
use mrldm_zenoh::RemoteClient;

/// The mock host over zenoh.
#[derive(Debug, Parser)]
struct Args {
    /// The service's prefix.
    #[arg(long, default_value = "mrldm")]
    prefix: String,
    /// The gateway's endpoint (repeatable).
    #[arg(long, value_name = "ENDPOINT", default_value = mrldm_zenoh::DEFAULT_ENDPOINT)]
    connect: Vec<String>,
    /// Steps to run.
    #[arg(long, default_value_t = 600)]
    steps: u64,
    /// Most vehicles at once.
    #[arg(long, default_value_t = 40)]
    agents: usize,
    /// How long each step waits for the service, µs.
    #[arg(long, default_value_t = 20_000)]
    deadline_us: u64,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let options = MockHostOptions {
        prefix: args.prefix.clone(),
        steps: args.steps,
        agents: args.agents,
        deadline: Duration::from_micros(args.deadline_us),
        ..MockHostOptions::default()
    };
    let mut client = RemoteClient::connect(&args.prefix, mrldm_zenoh::config(&[], &args.connect)?)?;
    let summary = mrldm_mock::run_with(&mut client, &options, |_| {})?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
