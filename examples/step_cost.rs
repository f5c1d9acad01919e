//! The in-process cost of one service step (`Stepper::step`) on the
//! synthetic merge scene, per size: the fastest and the median of several
//! timed blocks. The fastest block is the one least disturbed by the rest of
//! a shared machine, so two builds are compared by it, run alternately.
//!
//! Run: `cargo run --release --example step_cost -- [agents,...] [blocks] [threads,...] [scenes,...]`
//! (default `20,1000,4000,16000`, 15 blocks, 1 thread and the `merge`
//! scene). With several thread counts or scenes (`merge`: one ramp;
//! `corridor`: the same agents over 24 ramps on both sides), each size is
//! measured with each in turn, interleaved block by block so that all see
//! the same machine.

use std::hint::black_box;
use std::time::Instant;

use mrldm::bench::synthetic::SyntheticScene;
use mrldm::service::{ServiceConfig, Stepper};

/// Steps in each timed block: about 20 ms of work whatever the size.
fn steps_per_block(agents: usize) -> usize {
    (200_000 / agents.max(1)).clamp(10, 20_000)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let sizes: Vec<usize> = match args.next() {
        Some(list) => list.split(',').map(|n| n.trim().parse().expect("agents: a comma-separated list")).collect(),
        None => vec![20, 1000, 4000, 16000],
    };
    let blocks: usize = args.next().map_or(15, |b| b.parse().expect("blocks: a number"));
    let threads: Vec<usize> = match args.next() {
        Some(list) => list.split(',').map(|n| n.trim().parse().expect("threads: a comma-separated list")).collect(),
        None => vec![1],
    };
    let scenes: Vec<String> = match args.next() {
        Some(list) => list.split(',').map(|s| s.trim().to_string()).collect(),
        None => vec!["merge".into()],
    };
    let cases: Vec<(usize, &str)> = threads.iter().flat_map(|&t| scenes.iter().map(move |s| (t, s.as_str()))).collect();
    let config = ServiceConfig::default();
    println!("agents,scene,threads,steps_per_block,blocks,best_us,median_us");
    for n in sizes {
        // One stepper and scene per case, stepped alike.
        let mut runs: Vec<(Stepper, SyntheticScene)> = cases
            .iter()
            .map(|&(t, kind)| {
                let mut stepper = Stepper::new(n, &config.profiles, 1).expect("the default profiles are valid");
                stepper.set_threads(t).expect("threads start");
                let mut scene = match kind {
                    "merge" => SyntheticScene::new(n),
                    "corridor" => SyntheticScene::corridor(n, 24),
                    other => match other.strip_prefix("corridor").and_then(|k| k.parse().ok()) {
                        Some(ramps) => SyntheticScene::corridor(n, ramps),
                        None => panic!("scene {other}: merge, corridor or corridorN (N ramps)"),
                    },
                };
                for _ in 0..200 {
                    scene.advance();
                    stepper.step(&scene.header, &scene.agents);
                }
                (stepper, scene)
            })
            .collect();
        let steps = steps_per_block(n);
        let mut per_step = vec![Vec::with_capacity(blocks); cases.len()];
        for _ in 0..blocks {
            for (k, (stepper, scene)) in runs.iter_mut().enumerate() {
                let start = Instant::now();
                for _ in 0..steps {
                    scene.advance();
                    black_box(stepper.step(black_box(&scene.header), black_box(&scene.agents)).1.len());
                }
                per_step[k].push(start.elapsed().as_secs_f64() * 1e6 / steps as f64);
            }
        }
        for (k, (t, kind)) in cases.iter().enumerate() {
            let times = &mut per_step[k];
            times.sort_by(f64::total_cmp);
            println!("{n},{kind},{t},{steps},{blocks},{:.2},{:.2}", times[0], times[blocks / 2]);
        }
    }
}
