//! In-process cost of a whole service step and of the neighbour search
//! (criterion). Run: `cargo bench --bench service`.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};

use mrldm::bench::synthetic::SyntheticScene;
use mrldm::road::{Road, Scene};
use mrldm::service::{ServiceConfig, Stepper};
use mrldm_wire::{AgentFlags, AgentState, Lane};

fn bench(c: &mut Criterion) {
    let config = ServiceConfig::default();
    let mut group = c.benchmark_group("service step");
    for n in [20usize, 1000, 4000] {
        let mut stepper = Stepper::new(n, &config.profiles, 1).unwrap();
        let mut scene = SyntheticScene::new(n);
        for _ in 0..100 {
            scene.advance();
            stepper.step(&scene.header, &scene.agents);
        }
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                scene.advance();
                black_box(stepper.step(black_box(&scene.header), black_box(&scene.agents)).1.len())
            })
        });
    }
    group.finish();

    let mut group = c.benchmark_group("neighbour search");
    for n in [20usize, 1000, 4000] {
        let synthetic = SyntheticScene::new(n);
        let lanes = &synthetic.header.lanes[..synthetic.header.lane_count as usize];
        let road = Road { lanes };
        let mut search = Scene::with_capacity(n);
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| {
                search.build(&road, black_box(&synthetic.agents), |_| true);
                black_box(search.relations(0))
            })
        });
    }
    group.finish();

    // Many vehicles merging at once, all overlapping the main lane they enter
    // (the case that used to cost a scan of every merger per merger).
    let mut group = c.benchmark_group("neighbour search, merging");
    group.sample_size(20);
    for (merging, total) in [(1024usize, 2048usize), (8192, 65536), (65536, 65536)] {
        let lanes = [Lane::main(0, 0.0, 3.5), Lane::ramp(10, 0, -3.5, 3.5, 0.0, 1e9)];
        let road = Road { lanes: &lanes };
        let agents: Vec<AgentState> = (0..total)
            .map(|k| {
                let merger = k < merging;
                let flags = if merger { AgentFlags::CONTROLLED | AgentFlags::MERGING } else { AgentFlags::CONTROLLED };
                AgentState::new(k as u64, if merger { 10 } else { 0 }, 7.0 * k as f64, 20.0)
                    .with_flags(flags)
                    .with_d(if merger { -1.5 } else { 0.0 }) // half way across: overlaps lane 0
            })
            .collect();
        let mut search = Scene::with_capacity(total);
        group.bench_with_input(BenchmarkId::new(format!("{merging} merging of"), total), &total, |b, _| {
            b.iter(|| {
                search.build(&road, black_box(&agents), |_| true);
                black_box(search.relations(0))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
