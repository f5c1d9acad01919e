//! The cost of one doStep of the OSMP FMU (`mrldm_osmp`), serialization
//! included, on the synthetic merge scene of `mrldm bench` turned into OSI:
//! its lanes as straight OSI lanes (the ramp an `ENTRY` lane), its agents
//! as moving objects, every controlled agent driven by the one instance.
//!
//! ```sh
//! cargo run --release --example osmp_bench -- [--agents 20,1000] [--steps 5000]
//! ```
//!
//! "doStep" is the instance's step (SensorView decoded, the merge mapped,
//! the stepper, TrafficUpdate encoded); "exchange" adds what the master
//! does each step: encoding the SensorView and decoding the TrafficUpdate.
//! Compare with `cargo run --release --example fmu_bench`, the FMI 3.0
//! FMU's embedded mode on the same scene, run beside it.

use std::time::Instant;

use mrldm::bench::synthetic::SyntheticScene;
use mrldm_osmp::instance::{Input, Instance};
use mrldm_osmp::osi;
use mrldm_wire::{AgentFlags, LaneKind};
use prost::Message;

fn vector(x: f64, y: f64) -> osi::Vector3d {
    osi::Vector3d { x: Some(x), y: Some(y), z: Some(0.0) }
}

/// The scene's lanes as OSI lanes along x (ids = wire index + 1).
fn lanes(scene: &SyntheticScene) -> Vec<osi::Lane> {
    use osi::lane::classification::{Subtype, Type};
    let wire = &scene.header.lanes[..scene.header.lane_count as usize];
    let mut order: Vec<usize> = (0..wire.len()).collect();
    order.sort_by(|&a, &b| wire[a].center_d_m.total_cmp(&wire[b].center_d_m));
    let reach = scene.agents.iter().map(|a| a.s_m).fold(0.0f64, f64::max) + 2000.0;
    wire.iter()
        .enumerate()
        .map(|(k, l)| {
            let ramp = l.kind == LaneKind::Ramp.code();
            let to = if ramp { l.end_s_m } else { reach };
            let from = if ramp { 0.0 } else { -200.0 };
            let points = ((to - from) / 50.0).ceil() as usize;
            let at = order.iter().position(|&i| i == k).unwrap();
            let left = order.get(at + 1).map(|&i| osi::Identifier { value: Some(i as u64 + 1) });
            osi::Lane {
                id: Some(osi::Identifier { value: Some(k as u64 + 1) }),
                classification: Some(osi::lane::Classification {
                    r#type: Some(Type::Driving as i32),
                    subtype: Some(if ramp { Subtype::Entry } else { Subtype::Normal } as i32),
                    centerline: (0..=points)
                        .map(|p| vector(from + (to - from) * p as f64 / points as f64, l.center_d_m))
                        .collect(),
                    left_adjacent_lane_id: left.into_iter().collect(),
                    ..Default::default()
                }),
                ..Default::default()
            }
        })
        .collect()
}

/// The scene's agents as a SensorView.
fn view(scene: &SyntheticScene, lanes: &[osi::Lane]) -> osi::SensorView {
    let objects = scene
        .agents
        .iter()
        .map(|a| osi::MovingObject {
            id: Some(osi::Identifier { value: Some(a.id) }),
            base: Some(osi::BaseMoving {
                position: Some(vector(a.s_m - 0.5 * a.length_m, a.d_m)),
                velocity: Some(vector(a.v_mps, 0.0)),
                dimension: Some(osi::Dimension3d {
                    length: Some(a.length_m),
                    width: Some(a.width_m),
                    height: Some(1.5),
                }),
                ..Default::default()
            }),
            ..Default::default()
        })
        .collect();
    osi::SensorView {
        global_ground_truth: Some(osi::GroundTruth {
            lane: lanes.to_vec(),
            moving_object: objects,
            ..Default::default()
        }),
        ..Default::default()
    }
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
    let resources = tempfile::tempdir().unwrap();
    std::fs::write(resources.path().join("mrldm.toml"), mrldm::engine::ServiceConfig::default().to_toml().unwrap())
        .unwrap();
    println!("| agents | path | p50 µs | p99 µs | max µs | steps | TrafficUpdate bytes |");
    println!("| ---: | --- | ---: | ---: | ---: | ---: | ---: |");
    for &n in &agents_list {
        let mut scene = SyntheticScene::new(n);
        let road = lanes(&scene);
        let driven: Vec<String> = scene
            .agents
            .iter()
            .filter(|a| a.agent_flags().contains(AgentFlags::CONTROLLED))
            .map(|a| a.id.to_string())
            .collect();
        let mut fmu = Instance::new("bench", resources.path());
        fmu.params.driven_ids = driven.join(",");
        fmu.initialise().unwrap();
        let (mut step_h, mut exchange_h) = (mrldm::service::latency_histogram(), mrldm::service::latency_histogram());
        let mut size = 0;
        let mut t = 0.0;
        for k in 0..warmup + steps {
            scene.advance();
            let t0 = Instant::now();
            let bytes = view(&scene, &road).encode_to_vec();
            let t1 = Instant::now();
            let notes = fmu.step(t, 0.05, Input::Bytes(&bytes));
            let t2 = Instant::now();
            let (address, len) = fmu.output();
            // SAFETY: the instance's output buffer, valid until its next step.
            let out = unsafe { std::slice::from_raw_parts(address as usize as *const u8, len as usize) };
            let update = osi::TrafficUpdate::decode(out).unwrap();
            let t3 = Instant::now();
            assert!(notes.is_empty(), "{notes:?}");
            assert_eq!(update.update.len(), driven.len(), "an update per driven vehicle");
            size = len;
            t += 0.05;
            if k >= warmup {
                step_h.record((t2 - t1).as_nanos().max(1) as u64).unwrap();
                exchange_h.record((t3 - t0).as_nanos().max(1) as u64).unwrap();
            }
        }
        for (name, h) in [("OSMP: doStep", &step_h), ("OSMP: exchange (encode, doStep, decode)", &exchange_h)] {
            let us = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
            println!(
                "| {n} | {name} | {:.1} | {:.1} | {:.1} | {} | {size} |",
                us(0.5),
                us(0.99),
                h.max() as f64 / 1000.0,
                h.len()
            );
        }
    }
}
