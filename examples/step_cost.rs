//! The in-process cost of one service step (`Stepper::step`) on the
//! synthetic merge scene, per size: the fastest and the median of several
//! timed blocks. The fastest block is the one least disturbed by the rest of
//! a shared machine, so two builds are compared by it, run alternately.
//!
//! Run: `cargo run --release --example step_cost -- [agents,...] [blocks]`
//! (default `20,1000,4000,16000` and 15 blocks).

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
    let config = ServiceConfig::default();
    println!("agents,steps_per_block,blocks,best_us,median_us");
    for n in sizes {
        let mut stepper = Stepper::new(n, &config.profiles, 1).expect("the default profiles are valid");
        let mut scene = SyntheticScene::new(n);
        for _ in 0..200 {
            scene.advance();
            stepper.step(&scene.header, &scene.agents);
        }
        let steps = steps_per_block(n);
        let mut per_step: Vec<f64> = (0..blocks)
            .map(|_| {
                let start = Instant::now();
                for _ in 0..steps {
                    scene.advance();
                    black_box(stepper.step(black_box(&scene.header), black_box(&scene.agents)).1.len());
                }
                start.elapsed().as_secs_f64() * 1e6 / steps as f64
            })
            .collect();
        per_step.sort_by(f64::total_cmp);
        println!("{n},{steps},{blocks},{:.2},{:.2}", per_step[0], per_step[blocks / 2]);
    }
}
