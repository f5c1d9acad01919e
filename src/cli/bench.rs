//! `mrldm bench`: round-trip latency against the service and a raw iceoryx2
//! ping-pong, side by side, for several agent counts.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use mrldm::bench::{measure, BenchRun, Machine};
use mrldm_wire::WaitMode;

#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Agent counts, a comma list.
    #[arg(long, value_delimiter = ',', default_value = "1,20,100,1000,4000")]
    agents: Vec<usize>,
    /// Measured steps per agent count (after a warm-up of a tenth, at least 1000).
    #[arg(long, default_value_t = 20_000)]
    steps: u64,
    /// Wait mode of the host and the service.
    #[arg(long, value_enum, default_value_t = WaitMode::Spin)]
    mode: WaitMode,
    /// Deadline per step, µs.
    #[arg(long, default_value_t = 1000)]
    deadline_us: u64,
    /// Use a running service under this prefix instead of starting one.
    #[arg(long)]
    prefix: Option<String>,
    /// Write the results as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Draw percentiles against agent count (PNG).
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// A child `mrldm serve` that is stopped on every path out (when dropped).
struct Served {
    _child: mrldm::process::ChildGuard,
}

impl Served {
    fn start(prefix: &str, mode: WaitMode, capacity: usize, echo: bool) -> Result<Self> {
        let exe = std::env::current_exe().context("finding the mrldm executable")?;
        let mut cmd = Command::new(exe);
        cmd.args(["serve", "--prefix", prefix, "--wait-mode", mode.name(), "--capacity", &capacity.to_string()]);
        // Killed, `mrldm bench` takes its service with it.
        cmd.arg("--exit-with-parent");
        if echo {
            cmd.arg("--echo");
        }
        let child = cmd
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .context("starting mrldm serve")?;
        Ok(Self { _child: mrldm::process::ChildGuard::new(child) })
    }
}

#[derive(Serialize)]
struct Report {
    machine: Machine,
    deadline_us: u64,
    runs: Vec<BenchRun>,
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1e3)
}

/// The table's header.
fn print_header() {
    println!(
        "{:>6} {:>6} | {:>9} {:>9} {:>9} {:>9} {:>9} {:>5} | {:>9} {:>9} {:>9} {:>5} | {:>6} {:>8}",
        "agents",
        "mode",
        "p50 us",
        "p90",
        "p99",
        "p99.9",
        "max",
        "miss",
        "raw p50",
        "raw p99",
        "raw p99.9",
        "miss",
        "ratio",
        "compute"
    );
}

/// One row of the table: the service beside the raw ping-pong.
fn print_row(r: &BenchRun) {
    println!(
        "{:>6} {:>6} | {:>9} {:>9} {:>9} {:>9} {:>9} {:>5} | {:>9} {:>9} {:>9} {:>5} | {:>6.2} {:>8}",
        r.agents,
        r.mode,
        us(r.service.p50_ns),
        us(r.service.p90_ns),
        us(r.service.p99_ns),
        us(r.service.p999_ns),
        us(r.service.max_ns),
        r.service.deadline_misses,
        us(r.raw.p50_ns),
        us(r.raw.p99_ns),
        us(r.raw.p999_ns),
        r.raw.deadline_misses,
        r.service.p50_ns as f64 / r.raw.p50_ns.max(1) as f64,
        us(r.compute_p50_ns),
    )
}

pub fn run(args: BenchArgs) -> Result<()> {
    super::init_logging();
    let agents = args.agents.clone();
    if agents.is_empty() || agents.iter().any(|&n| n == 0 || n > mrldm::engine::config::MAX_CAPACITY) {
        bail!("--agents: counts must be in 1..={}", mrldm::engine::config::MAX_CAPACITY);
    }
    let mode = args.mode;
    let deadline = Duration::from_micros(args.deadline_us);
    let capacity = *agents.iter().max().expect("not empty");
    let warmup = (args.steps / 10).max(1000);
    let tag = std::process::id();
    let service_prefix = args.prefix.clone().unwrap_or_else(|| format!("mrldm-bench-{tag}"));
    let raw_prefix = format!("mrldm-bench-raw-{tag}");
    // One server at a time: on a small machine a second spinning server
    // would steal the core the measured one needs.
    let serve = |prefix: &str, echo: bool| -> Result<Option<Served>> {
        if !echo && args.prefix.is_some() {
            return Ok(None);
        }
        Served::start(prefix, mode, capacity, echo).map(Some)
    };

    let total = agents.len() as u64 * 2 * (warmup + args.steps);
    let bar = ProgressBar::new(total);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} steps {msg} ({eta})").expect("valid template"));
    let mut runs = Vec::new();
    print_header();
    for &n in &agents {
        bar.set_message(format!("{n} agents, service"));
        let server = serve(&service_prefix, false)?;
        let service = measure(&service_prefix, n, warmup, args.steps, mode, deadline, |k| bar.inc(k))?;
        drop(server);
        bar.set_message(format!("{n} agents, raw"));
        let server = serve(&raw_prefix, true)?;
        let raw = measure(&raw_prefix, n, warmup, args.steps, mode, deadline, |k| bar.inc(k))?;
        drop(server);
        let r = BenchRun::new(n, mode, args.steps, &service, &raw);
        bar.suspend(|| print_row(&r));
        runs.push(r);
    }
    bar.finish_and_clear();
    let report = Report { machine: Machine::detect(), deadline_us: args.deadline_us, runs };
    println!(
        "{} steps per count after {} warm-up steps; deadline {} us; {} ({} cores); ratio = service p50 / raw p50; compute = service p50",
        args.steps, warmup, args.deadline_us, report.machine.cpu, report.machine.cores
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.plot {
        mrldm_plot::host::bench_percentiles(path, &report.runs)?;
    }
    Ok(())
}
