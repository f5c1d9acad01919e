//! The cost of one `fmi3DoStep` of the FMU in both modes, beside the Rust
//! host client's round trip, in one run: the same synthetic merge scene
//! (`mrldm_bench::synthetic`), the FMU called through its C functions
//! as an importer calls them.
//!
//! ```sh
//! cargo build --release
//! cargo run --release --example fmu_bench -- [--agents 20,1000] [--steps 5000]
//! ```
//!
//! It starts `mrldm serve` (spin mode, from the same target directory) for
//! the client and the FMU's service mode, and prints one Markdown table:
//! median, 99th percentile and maximum per agent count and path. "exchange"
//! is a whole step as an importer makes it: every input set, `fmi3DoStep`,
//! every output read.

#[allow(dead_code)]
#[path = "../tests/it/common/fmu.rs"]
mod fmu;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use mrldm::bench::synthetic::SyntheticScene;
use mrldm::process::ChildGuard;
use mrldm_fmu::variables::Mode;
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::WaitMode;

/// The service, stopped and its prefix released when dropped.
struct Served(ChildGuard, String);

impl Drop for Served {
    fn drop(&mut self) {
        let _ = self.0.stop();
        let _ = mrldm_shm::channels::release_prefix(&self.1);
    }
}

fn serve(prefix: &str) -> Served {
    let exe = std::env::current_exe().unwrap();
    let mrldm = exe.parent().and_then(|d| d.parent()).unwrap().join("mrldm");
    assert!(mrldm.exists(), "{} is missing: run `cargo build --release` first", mrldm.display());
    let child = Command::new(mrldm)
        .args(["serve", "--prefix", prefix, "--wait-mode", "spin", "--capacity", "2048"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("mrldm serve starts");
    Served(ChildGuard::new(child), prefix.to_string())
}

fn row(name: &str, agents: usize, h: &Histogram<u64>) {
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
    println!("| {agents} | {name} | {:.1} | {:.1} | {:.1} | {} |", us(0.5), us(0.99), h.max() as f64 / 1000.0, h.len());
}

fn main() {
    let mut agents_list = vec![20usize, 1000];
    let mut steps = 5000u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--agents" => agents_list = args.next().unwrap().split(',').map(|x| x.parse().unwrap()).collect(),
            "--steps" => steps = args.next().unwrap().parse().unwrap(),
            other => panic!("unknown argument {other}"),
        }
    }
    let warmup = steps / 10;
    let prefix = format!("mrldm_fmubench_{}", std::process::id());
    let _service = serve(&prefix);
    println!("| agents | path | p50 µs | p99 µs | max µs | steps |\n| ---: | --- | ---: | ---: | ---: | ---: |");
    for &n in &agents_list {
        let hist = mrldm::service::latency_histogram;
        // 1. The Rust host client.
        let mut client =
            HostClient::connect(&prefix, ClientOptions { max_agents: n, wait: WaitMode::Spin, ..Default::default() })
                .unwrap();
        client.wait_for_service(Duration::from_secs(20)).unwrap();
        let mut scene = SyntheticScene::new(n);
        let mut h = hist();
        for k in 0..warmup + steps {
            scene.advance();
            let t0 = Instant::now();
            let r = client.step(&scene.header, &scene.agents, t0 + Duration::from_secs(1));
            let dt = t0.elapsed();
            assert!(r.is_ok(), "the service did not answer");
            if k >= warmup {
                h.record(dt.as_nanos().max(1) as u64).unwrap();
            }
        }
        drop(client);
        row("Rust host client round trip", n, &h);
        // 2. The FMU in both modes.
        for (mode, name) in [(Mode::Service, "service"), (Mode::Embedded, "embedded")] {
            let mut f = fmu::Fmu::initialised(n, mode as i64, &prefix, 1.0);
            let mut scene = SyntheticScene::new(n);
            let mut out = fmu::Outputs::default();
            let (mut step_h, mut exchange_h) = (hist(), hist());
            let mut t = 0.0;
            for k in 0..warmup + steps {
                scene.advance();
                let t0 = Instant::now();
                assert_eq!(f.set_snapshot(&scene.header, &scene.agents), 0);
                let t1 = Instant::now();
                let status = f.step(t, 0.001);
                let t2 = Instant::now();
                f.outputs_into(&mut out);
                let t3 = Instant::now();
                assert_eq!(status, 0, "{:?}", f.log());
                t += 0.001;
                if k >= warmup {
                    step_h.record((t2 - t1).as_nanos().max(1) as u64).unwrap();
                    exchange_h.record((t3 - t0).as_nanos().max(1) as u64).unwrap();
                }
            }
            row(&format!("FMU {name}: fmi3DoStep"), n, &step_h);
            row(&format!("FMU {name}: exchange (set, fmi3DoStep, get)"), n, &exchange_h);
        }
    }
}
