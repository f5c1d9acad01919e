//! Soak: `mrldm serve` driven at full speed for a long time by the mock
//! host's traffic (vehicles entering and leaving), with the service's
//! resident memory and the host's deadline misses sampled every second.
//!
//! ```sh
//! cargo build --release
//! cargo run --release --example soak -- --minutes 60 --agents 200 --out out/soak
//! ```
//!
//! Demand: `--main-headway-s` (1.0 s per main lane by default, denser than
//! the demo, so that about a hundred vehicles are on the road at once).
//! Starts its own service (spin mode, its own prefix), writes
//! `soak.csv` (one row per second) and `soak.png` (RSS and misses over
//! time), prints a summary, and stops the service with SIGTERM.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mrldm::mock::traffic::{RoadLayout, Traffic, TrafficConfig};
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{SnapshotHeader, StepError};
use plotters::prelude::*;

struct Args {
    minutes: f64,
    agents: usize,
    deadline: Duration,
    out: PathBuf,
    mrldm: PathBuf,
    main_headway_s: f64,
}

fn args() -> Args {
    let mut a = Args {
        minutes: 60.0,
        agents: 200,
        deadline: Duration::from_millis(1),
        out: PathBuf::from("out/soak"),
        mrldm: PathBuf::from("target/release/mrldm"),
        main_headway_s: 1.0,
    };
    let argv: Vec<String> = std::env::args().skip(1).collect();
    for pair in argv.chunks(2) {
        let value = pair.get(1).cloned().unwrap_or_default();
        match pair[0].as_str() {
            "--minutes" => a.minutes = value.parse().expect("--minutes: a number"),
            "--agents" => a.agents = value.parse().expect("--agents: a whole number"),
            "--deadline-us" => a.deadline = Duration::from_micros(value.parse().expect("--deadline-us: a number")),
            "--out" => a.out = PathBuf::from(value),
            "--mrldm" => a.mrldm = PathBuf::from(value),
            "--main-headway-s" => a.main_headway_s = value.parse().expect("--main-headway-s: a number"),
            other => panic!("unknown argument {other}: --minutes M --agents N --deadline-us D --main-headway-s H --out DIR --mrldm BIN"),
        }
    }
    a
}

fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap_or("VmRSS: 0 kB");
    line.split_whitespace().nth(1).and_then(|v| v.parse().ok()).unwrap_or(0)
}

/// One second of the run.
struct Sample {
    t_s: f64,
    steps: u64,
    misses: u64,
    rss_kb: u64,
    p99_us: f64,
    agents: usize,
}

/// The soak from start to report. Longer than 80 lines: it is one script
/// (start the service, drive, sample the memory, report) read in order.
#[allow(clippy::too_many_lines)]
fn main() {
    let args = args();
    std::fs::create_dir_all(&args.out).expect("creating the output directory");
    let prefix = format!("mrldmsoak_{}", std::process::id());
    let mut service = Command::new(&args.mrldm)
        .args(["serve", "--prefix", &prefix, "--wait-mode", "spin", "--capacity", &(args.agents + 8).to_string()])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting mrldm serve (build it first: cargo build --release)");
    let pid = service.id();
    let options = ClientOptions { max_agents: args.agents + 1, ..ClientOptions::default() };
    let mut client = HostClient::connect(&prefix, options).expect("connecting");
    client.wait_for_service(Duration::from_secs(10)).expect("the service starts");

    let layout = RoadLayout::default();
    let config =
        TrafficConfig { max_agents: args.agents, main_headway_s: args.main_headway_s, ..TrafficConfig::default() };
    let mut traffic = Traffic::new(layout, config);
    let (lanes, lane_count) = layout.lanes();
    let mut agents = Vec::with_capacity(args.agents + 1);
    let dt = 0.1;
    let end = Instant::now() + Duration::from_secs_f64(args.minutes * 60.0);
    let started = Instant::now();
    let mut samples = Vec::new();
    let mut round_trip = mrldm::service::latency_histogram();
    let (mut steps, mut misses, mut total_steps, mut total_misses) = (0u64, 0u64, 0u64, 0u64);
    let mut next_sample = started + Duration::from_secs(1);
    let mut sequence = 0u64;
    let mut commands = Vec::with_capacity(args.agents + 1);
    while Instant::now() < end {
        let mut header =
            SnapshotHeader { lane_count, sequence, time_s: sequence as f64 * dt, dt_s: dt, ..Default::default() };
        header.lanes = lanes;
        agents.clear();
        traffic.snapshot(&mut agents);
        let sent = Instant::now();
        let answered = match client.step(&header, &agents, sent + args.deadline) {
            Ok(r) => {
                let _ = round_trip.record(sent.elapsed().as_nanos().max(1) as u64);
                commands.clear();
                commands.extend_from_slice(r.agents());
                true
            }
            Err(StepError::Timeout) => {
                misses += 1;
                false
            }
            Err(e) => panic!("step {sequence}: {e}"),
        };
        traffic.advance(header.time_s, dt, answered.then_some(&commands[..]));
        steps += 1;
        sequence += 1;
        let now = Instant::now();
        if now >= next_sample {
            samples.push(Sample {
                t_s: (now - started).as_secs_f64(),
                steps,
                misses,
                rss_kb: rss_kb(pid),
                p99_us: round_trip.value_at_quantile(0.99) as f64 / 1e3,
                agents: agents.len(),
            });
            total_steps += steps;
            total_misses += misses;
            (steps, misses) = (0, 0);
            round_trip.reset();
            next_sample += Duration::from_secs(1);
        }
    }
    drop(client);
    let _ = Command::new("kill").args(["-TERM", &pid.to_string()]).status();
    let status = service.wait().expect("the service is our child");

    let csv = args.out.join("soak.csv");
    let mut w = std::fs::File::create(&csv).expect("creating soak.csv");
    writeln!(w, "t_s,steps,misses,rss_kb,round_trip_p99_us,agents").expect("writing soak.csv");
    for s in &samples {
        writeln!(w, "{:.1},{},{},{},{:.1},{}", s.t_s, s.steps, s.misses, s.rss_kb, s.p99_us, s.agents)
            .expect("writing soak.csv");
    }
    let png = args.out.join("soak.png");
    plot(&png, &samples).expect("drawing soak.png");
    let rss: Vec<u64> = samples.iter().map(|s| s.rss_kb).collect();
    let first_minute = rss.iter().take(60).copied().max().unwrap_or(0);
    println!(
        "{:.0} s, {total_steps} steps ({:.0}/s), {total_misses} misses at {:?}; service RSS {} kB after 1 min, {} kB max, {} kB at the end; \
         service exited with {status}; wrote {} and {}",
        started.elapsed().as_secs_f64(),
        total_steps as f64 / started.elapsed().as_secs_f64(),
        args.deadline,
        first_minute,
        rss.iter().max().unwrap_or(&0),
        rss.last().unwrap_or(&0),
        csv.display(),
        png.display()
    );
}

fn plot(path: &std::path::Path, samples: &[Sample]) -> Result<(), mrldm_plot::PlotError> {
    mrldm_plot::png(path, (1000, 600), |root| {
        root.fill(&WHITE)?;
        let (top, bottom) = root.split_vertically(300);
        let t_max = samples.last().map_or(1.0, |s| s.t_s / 60.0);
        let rss_max = samples.iter().map(|s| s.rss_kb).max().unwrap_or(1) as f64 / 1024.0;
        let mut chart = ChartBuilder::on(&top)
            .caption("mrldm serve under a full-speed host: resident memory", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_max, 0.0..(rss_max * 1.2).max(1.0))?;
        chart.configure_mesh().x_desc("minutes").y_desc("RSS, MiB").draw()?;
        chart.draw_series(LineSeries::new(samples.iter().map(|s| (s.t_s / 60.0, s.rss_kb as f64 / 1024.0)), &BLUE))?;
        let miss_max = samples.iter().map(|s| s.misses).max().unwrap_or(0).max(1) as f64;
        let mut chart = ChartBuilder::on(&bottom)
            .caption("deadline misses per second", ("sans-serif", 18))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_max, 0.0..miss_max * 1.2)?;
        chart.configure_mesh().x_desc("minutes").y_desc("misses / s").draw()?;
        chart.draw_series(samples.iter().map(|s| Circle::new((s.t_s / 60.0, s.misses as f64), 2, RED.filled())))?;
        Ok(())
    })
}
