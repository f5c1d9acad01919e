//! Round trips over the network beside shared memory, in one run: the same
//! synthetic merge scene stepped through the Rust host client (shared
//! memory) and through `RemoteClient` -> zenoh over loopback TCP ->
//! `mrldm-gateway` -> shared memory.
//!
//! ```sh
//! cargo build --release --bins --workspace
//! cargo run --release -p mrldm-zenoh --example zenoh_bench -- [--agents 1,20,100,1000] [--steps 3000]
//! ```
//!
//! It starts `mrldm serve` (spin mode) and `mrldm-gateway` from the same
//! target directory and prints one Markdown table.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use mrldm_bench::synthetic::SyntheticScene;
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_testkit::ChildGuard;
use mrldm_wire::{Transport, WaitMode};
use mrldm_zenoh::{self as remote, RemoteClient};

/// Starts `program` (`mrldm` or `mrldm-gateway`) of this target folder.
fn spawn(program: &str, args: &[&str]) -> ChildGuard {
    let exe = std::env::current_exe().unwrap();
    let path = exe.parent().and_then(|d| d.parent()).unwrap().join(program);
    assert!(path.exists(), "{} is missing: run `cargo build --release --bins --workspace` first", path.display());
    ChildGuard::new(
        Command::new(path).args(args).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("mrldm starts"),
    )
}

fn measure<C: Transport>(client: &mut C, n: usize, steps: u64) -> (Histogram<u64>, u64) {
    let mut scene = SyntheticScene::new(n);
    let mut h = mrldm_bench::latency_histogram();
    let mut misses = 0;
    for k in 0..steps + steps / 10 {
        scene.advance();
        let t0 = Instant::now();
        let ok = client.step(&scene.header, &scene.agents, t0 + Duration::from_secs(1)).is_ok();
        let dt = t0.elapsed();
        if k >= steps / 10 {
            h.record(dt.as_nanos().max(1) as u64).unwrap();
            misses += u64::from(!ok);
        }
    }
    (h, misses)
}

fn main() {
    let mut agents = vec![1usize, 20, 100, 1000];
    let mut steps = 3000u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--agents" => agents = args.next().unwrap().split(',').map(|x| x.parse().unwrap()).collect(),
            "--steps" => steps = args.next().unwrap().parse().unwrap(),
            other => panic!("unknown argument {other}"),
        }
    }
    let prefix = format!("mrldm_zbench_{}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", 27000 + std::process::id() % 1000);
    let _service = spawn("mrldm", &["serve", "--prefix", &prefix, "--wait-mode", "spin", "--capacity", "2048"]);
    let _gateway = spawn("mrldm-gateway", &["--prefix", &prefix, "--listen", &endpoint]);
    println!("| agents | transport | p50 µs | p99 µs | max µs | unanswered | steps |\n| ---: | --- | ---: | ---: | ---: | ---: | ---: |");
    for &n in &agents {
        let mut shm =
            HostClient::connect(&prefix, ClientOptions { max_agents: n, wait: WaitMode::Spin, ..Default::default() })
                .unwrap();
        shm.wait_for_service(Duration::from_secs(20)).unwrap();
        let (h, misses) = measure(&mut shm, n, steps);
        drop(shm);
        let row = |name: &str, h: &Histogram<u64>, misses: u64| {
            let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
            println!(
                "| {n} | {name} | {:.1} | {:.1} | {:.1} | {misses} | {} |",
                us(0.5),
                us(0.99),
                h.max() as f64 / 1000.0,
                h.len()
            );
        };
        row("shared memory (HostClient)", &h, misses);
        let mut net =
            RemoteClient::connect(&prefix, remote::config(&[], std::slice::from_ref(&endpoint)).unwrap()).unwrap();
        net.wait_for_service(Duration::from_secs(20)).unwrap();
        let (h, misses) = measure(&mut net, n, steps);
        row("zenoh, loopback TCP, through the gateway (RemoteClient)", &h, misses);
    }
    let _ = mrldm_shm::channels::release_prefix(&prefix);
}
