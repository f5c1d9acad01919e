//! The OSMP traffic-participant FMU (`mrldm_osmp.fmu`): FMPy's validation
//! and the OSMP annotations; an OSMP master in Python (the official OSI
//! bindings and FMPy) on a straight 2-lane and a curved, rotated 3-lane
//! on-ramp, and with bad input; and the same OSI scene through the FMU's
//! instance and through a running `mrldm serve`, step by step.

use crate::common;

use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use mrldm_osmp::instance::{Input, Instance};
use mrldm_osmp::osi;
use mrldm_osmp::road::Road;
use mrldm_osmp::variables::{self, GUID};
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{AgentCommand, SnapshotHeader, MAX_LANES};
use prost::Message;

/// Packs the FMU from the shared object cargo built for this test binary.
fn packed() -> &'static PathBuf {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| {
        let so = common::built_library("mrldm_osmp", "so");
        let fmu = common::scratch("osmp").join("mrldm_osmp.fmu");
        mrldm_osmp::pack::pack(&so, &fmu).expect("the FMU packs");
        fmu
    })
}

fn python(args: &[&str]) -> String {
    let out = Command::new(common::python()).args(args).output().expect("python runs");
    assert!(out.status.success(), "python failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn fmpy_validates_the_fmu_and_the_osmp_annotations_are_there() {
    let fmu = packed();
    let script = r#"
import json, sys
from fmpy import read_model_description
from fmpy.validation import validate_fmu
md = read_model_description(sys.argv[1], validate=True)
print(json.dumps(dict(problems=validate_fmu(sys.argv[1]), version=md.fmiVersion, guid=md.guid,
    identifier=md.coSimulation.modelIdentifier, step=md.defaultExperiment.stepSize,
    variables={v.name: [v.valueReference, v.causality, v.variability, v.type] for v in md.modelVariables})))
"#;
    let v: serde_json::Value =
        serde_json::from_str(&python(&["-c", script, fmu.to_str().unwrap()])).expect("JSON from the script");
    assert_eq!(v["problems"], serde_json::json!([]), "FMPy's validation");
    assert_eq!(v["version"], "2.0");
    assert_eq!(v["guid"], GUID);
    assert_eq!(v["identifier"], variables::MODEL_IDENTIFIER);
    for (prefix, causality) in [("OSMPSensorViewIn", "input"), ("OSMPTrafficUpdateOut", "output")] {
        for role in ["base.lo", "base.hi", "size"] {
            let var = &v["variables"][format!("{prefix}.{role}")];
            assert_eq!(var[1], causality, "{prefix}.{role}");
            assert_eq!(var[2], "discrete", "{prefix}.{role}");
            assert_eq!(var[3], "Integer", "{prefix}.{role}");
        }
    }
    // The annotations, as OSMP 1.5.0 writes them.
    let md = variables::model_description();
    let tool = r#"<Tool name="net.pmsf.osmp" xmlns:osmp="http://xsd.pmsf.net/OSISensorModelPackaging">"#;
    assert!(md.contains(&format!(r#"{tool}<osmp:osmp version="1.5.0" osi-version="3.8.0"/></Tool>"#)), "{md}");
    for (prefix, message) in [("OSMPSensorViewIn", "SensorView"), ("OSMPTrafficUpdateOut", "TrafficUpdate")] {
        for role in ["base.lo", "base.hi", "size"] {
            let annotation = format!(
                r#"{tool}<osmp:osmp-binary-variable name="{prefix}" role="{role}" mime-type="application/x-open-simulation-interface; type={message}; version=3.8.0"/></Tool>"#
            );
            assert_eq!(md.matches(&annotation).count(), 1, "{prefix}.{role}");
        }
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_shared_object_exports_the_fmi2_co_simulation_functions_and_nothing_else() {
    let header = python(&[
        "-c",
        "import fmpy, os; print(open(os.path.join(os.path.dirname(fmpy.__file__), 'c-code', 'fmi2Functions.h')).read())",
    ]);
    // Model exchange's functions: a co-simulation FMU does not have them.
    let model_exchange = [
        "EnterEventMode",
        "NewDiscreteStates",
        "EnterContinuousTimeMode",
        "CompletedIntegratorStep",
        "SetTime",
        "SetContinuousStates",
        "GetDerivatives",
        "GetEventIndicators",
        "GetContinuousStates",
        "GetNominalsOfContinuousStates",
    ];
    let mut want: Vec<String> = header
        .lines()
        .filter_map(|l| l.strip_prefix("#define fmi2"))
        .filter(|l| l.contains("fmi2FullName(fmi2"))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| !model_exchange.contains(n))
        .map(|n| format!("fmi2{n}"))
        .collect();
    assert!(want.len() > 30, "{} functions in the header", want.len());
    // Nothing else: the FMU links no transport (iceoryx2 would add its
    // logger hook, a Rust-ABI symbol every cdylib linking it exports).
    want.sort();
    let so = common::built_library("mrldm_osmp", "so");
    let nm = Command::new("nm").args(["-D", "--defined-only"]).arg(&so).output().expect("nm (binutils) is installed");
    let mut exported: Vec<String> = String::from_utf8_lossy(&nm.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2).map(str::to_string))
        .collect();
    exported.sort();
    assert_eq!(exported, want);
}

/// Runs the OSMP master on `scene`; its JSON report.
fn master(scene: &str, extra: &[&str]) -> serde_json::Value {
    let out = common::scratch("osmp").join(format!("{scene}{}.json", extra.join("_")));
    let script = common::root().join("tests/python/osmp_master.py");
    let mut args = vec![script.to_str().unwrap(), packed().to_str().unwrap(), scene, out.to_str().unwrap()];
    args.extend_from_slice(extra);
    python(&args);
    serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn an_osmp_master_drives_the_lag_for_20_s_on_a_straight_and_a_curved_road() {
    for scene in ["straight", "curved"] {
        let r = master(scene, &["--steps", "200"]);
        let steps = r["steps"].as_array().unwrap();
        assert_eq!(steps.len(), 200, "{scene}: a TrafficUpdate for the host vehicle at every step");
        assert!(r["decisions"].as_array().unwrap().iter().any(|d| d == "yield_behind"), "{scene}: {}", r["decisions"]);
        // The pose follows the acceleration along the lane: to 1 cm, on the lane.
        assert!(r["worst_s"].as_f64().unwrap() < 0.01, "{scene}: along {}", r["worst_s"]);
        assert!(r["worst_d"].as_f64().unwrap() < 0.01, "{scene}: across {}", r["worst_d"]);
        assert!(r["worst_v"].as_f64().unwrap() < 1e-3, "{scene}: speed {}", r["worst_v"]);
        // The lag reacts: it brakes for the merger, then follows freely.
        let accel: Vec<f64> = steps.iter().map(|s| s["accel"].as_f64().unwrap()).collect();
        assert!(accel[..30].iter().any(|&a| a < -0.5), "{scene}: {accel:?}");
        assert!(steps.last().unwrap()["decision"] == "none", "{scene}: the merger is in, no lag decision");
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn bad_input_gives_an_empty_update_or_a_fallback_and_the_run_goes_on() {
    // A buffer that is absent or does not decode: an empty TrafficUpdate,
    // then the next step as usual. A merger at NaN is left out; no ramp or
    // a vehicle off every lane: the host vehicle still gets its update.
    let cases =
        [("empty", 0), ("negative", 0), ("truncated", 0), ("garbage", 0), ("nan", 1), ("no_ramp", 1), ("off_lane", 1)];
    for (bad, updates) in cases {
        let r = master("straight", &["--steps", "80", "--bad", bad]);
        assert_eq!(r["bad"]["updates"], updates, "{bad}: {}", r["bad"]);
        assert_eq!(r["steps"].as_array().unwrap().len(), 80 - (1 - updates), "{bad}: every other step answered");
        assert!(r["worst_s"].as_f64().unwrap() < 0.01, "{bad}");
    }
}

// --- the same scene through the FMU's instance and the service ----------

fn vector(x: f64, y: f64) -> osi::Vector3d {
    osi::Vector3d { x: Some(x), y: Some(y), z: Some(0.0) }
}

/// A straight on-ramp: main lanes 1 (target) and 2, the entry lane 100.
fn road() -> Vec<osi::Lane> {
    use osi::lane::classification::{Subtype, Type};
    let lane = |id: u64, y: f64, from: f64, to: f64, subtype: Subtype, left: Option<u64>| osi::Lane {
        id: Some(osi::Identifier { value: Some(id) }),
        classification: Some(osi::lane::Classification {
            r#type: Some(Type::Driving as i32),
            subtype: Some(subtype as i32),
            centerline: (0..=((to - from) / 10.0) as usize).map(|k| vector(from + 10.0 * k as f64, y)).collect(),
            left_adjacent_lane_id: left.map(|l| osi::Identifier { value: Some(l) }).into_iter().collect(),
            ..Default::default()
        }),
        ..Default::default()
    };
    vec![
        lane(1, 0.0, -200.0, 800.0, Subtype::Normal, Some(2)),
        lane(2, 3.5, -200.0, 800.0, Subtype::Normal, None),
        lane(100, -3.5, 0.0, 250.0, Subtype::Entry, Some(1)),
    ]
}

fn vehicle(id: u64, x_front: f64, y: f64, v: f64) -> osi::MovingObject {
    osi::MovingObject {
        id: Some(osi::Identifier { value: Some(id) }),
        base: Some(osi::BaseMoving {
            position: Some(vector(x_front - 2.25, y)),
            velocity: Some(vector(v, 0.0)),
            dimension: Some(osi::Dimension3d { length: Some(4.5), width: Some(1.8), height: Some(1.5) }),
            orientation: Some(osi::Orientation3d { roll: Some(0.0), pitch: Some(0.0), yaw: Some(0.0) }),
            ..Default::default()
        }),
        ..Default::default()
    }
}

fn view(t: f64, lag: (f64, f64), merger: (f64, f64)) -> osi::SensorView {
    osi::SensorView {
        host_vehicle_id: Some(osi::Identifier { value: Some(1) }),
        global_ground_truth: Some(osi::GroundTruth {
            timestamp: Some(mrldm_osmp::instance::timestamp(t)),
            lane: road(),
            moving_object: vec![
                vehicle(1, lag.0, 0.0, lag.1),
                vehicle(2, 200.0 + 24.0 * t, 0.0, 24.0),
                vehicle(3, merger.0, merger.1, 23.0),
                vehicle(4, 120.0 + 26.0 * t, 3.5, 26.0),
            ],
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The accel and decision the FMU's TrafficUpdate gives the host vehicle.
fn from_update(bytes: &[u8]) -> (f64, String, f64, f64) {
    let update = osi::TrafficUpdate::decode(bytes).expect("the TrafficUpdate decodes");
    let u = update.update.iter().find(|u| u.id.as_ref().and_then(|i| i.value) == Some(1)).expect("the host's update");
    let fields: std::collections::HashMap<&str, &str> =
        u.source_reference[0].identifier.iter().filter_map(|i| i.split_once('=')).collect();
    let base = u.base.as_ref().unwrap();
    let p = base.position.as_ref().unwrap();
    let v = base.velocity.as_ref().unwrap();
    (fields["accel"].parse().unwrap(), fields["decision"].to_string(), p.x.unwrap() + 2.25, v.x.unwrap())
}

#[test]
fn the_fmu_and_the_shared_memory_service_answer_the_same_scene_alike() {
    let served = common::Served::start("osmp_same");
    let mut client =
        HostClient::connect(&served.prefix, ClientOptions { max_agents: 64, ..ClientOptions::default() }).unwrap();
    client.wait_for_service(Duration::from_secs(10)).expect("the service answers");
    let resources = common::scratch("osmp-resources");
    std::fs::write(resources.join("mrldm.toml"), mrldm_engine::ServiceConfig::default().to_toml().unwrap()).unwrap();
    let mut fmu = Instance::new("same", &resources);
    fmu.initialise().expect("the default profiles load");

    let road = Road::from_lanes(&road(), None).unwrap();
    let (mut lag, mut merger, dt) = ((90.0, 25.0), (110.0, -3.5), 0.1);
    let (mut header, mut agents, mut placed, mut skipped) = (SnapshotHeader::default(), vec![], vec![], vec![]);
    let mut decisions = std::collections::BTreeSet::new();
    for k in 0..150 {
        let t = k as f64 * dt;
        let v = view(t, lag, merger);
        // The FMU: decode, decide, encode.
        let bytes = v.encode_to_vec();
        fmu.step(t, dt, Input::Bytes(&bytes));
        let (address, size) = fmu.output();
        // SAFETY: the instance's output buffer, valid until its next step.
        let out = unsafe { std::slice::from_raw_parts(address as usize as *const u8, size as usize) };
        let (accel, decision, x_front, speed) = from_update(out);
        // The service: the same snapshot over shared memory.
        mrldm_osmp::scene::observe(&v, &road, &[1], 0, &mut agents, &mut placed, &mut skipped);
        header.sequence = k + 1;
        header.session = 1;
        header.time_s = t;
        header.dt_s = dt;
        header.lane_count = road.lanes.len() as u32;
        header.lanes[..road.lanes.len()].copy_from_slice(&road.lanes);
        assert!(road.lanes.len() <= MAX_LANES);
        let response = client.step(&header, &agents, Instant::now() + Duration::from_secs(2)).expect("answered");
        let c: &AgentCommand = response.agents().iter().find(|c| c.id == 1).expect("the lag's command");
        assert_eq!(c.accel_mps2.to_bits(), accel.to_bits(), "step {k}: the acceleration, bit for bit");
        let want = mrldm_wire::Decision::try_from(c.decision).unwrap().name();
        assert_eq!(decision, want, "step {k}");
        decisions.insert(decision);
        // The host follows the update; the merger moves over from t = 3 s.
        lag = (x_front, speed);
        merger.0 += 23.0 * dt;
        if t >= 3.0 {
            merger.1 = (merger.1 + 3.5 * dt / 3.0).min(0.0);
        }
    }
    assert!(decisions.contains("yield_behind"), "{decisions:?}");
}

/// Two on-ramps in one view: a straight entry lane on the right of lane 1,
/// and an on-ramp on the left of lane 2 that curves in (named by its right
/// neighbour only). Lanes 1 and 2 run on as lanes 11 and 12 (paired).
fn two_ramps() -> Vec<osi::Lane> {
    use osi::lane::classification::{Subtype, Type};
    let ident = |i: u64| osi::Identifier { value: Some(i) };
    let lane =
        |id: u64, points: Vec<osi::Vector3d>, subtype: Subtype, left: Option<u64>, right: Option<u64>| osi::Lane {
            id: Some(ident(id)),
            classification: Some(osi::lane::Classification {
                r#type: Some(Type::Driving as i32),
                subtype: Some(subtype as i32),
                centerline: points,
                left_adjacent_lane_id: left.map(ident).into_iter().collect(),
                right_adjacent_lane_id: right.map(ident).into_iter().collect(),
                ..Default::default()
            }),
            ..Default::default()
        };
    let straight = |y: f64, from: f64, to: f64| {
        (0..=((to - from) / 10.0) as usize).map(|k| vector(from + 10.0 * k as f64, y)).collect()
    };
    // The left ramp comes in along a parabola and runs beside lane 2 at y = 7.
    let curved = (0..=50).map(|k| {
        let x = 600.0 + 8.0 * f64::from(k);
        let y = if x < 800.0 { 7.0 + 30.0 * ((800.0 - x) / 200.0).powi(2) } else { 7.0 };
        vector(x, y)
    });
    let pair = |l: &mut osi::Lane, succ: u64| {
        l.classification.as_mut().unwrap().lane_pairing = vec![osi::lane::classification::LanePairing {
            antecessor_lane_id: None,
            successor_lane_id: Some(ident(succ)),
        }];
    };
    let mut lanes = vec![
        lane(1, straight(0.0, -200.0, 500.0), Subtype::Normal, Some(2), None),
        lane(2, straight(3.5, -200.0, 500.0), Subtype::Normal, None, Some(1)),
        lane(11, straight(0.0, 500.0, 1400.0), Subtype::Normal, Some(12), None),
        lane(12, straight(3.5, 500.0, 1400.0), Subtype::Normal, None, Some(11)),
        lane(100, straight(-3.5, 0.0, 250.0), Subtype::Entry, Some(1), None),
        lane(200, curved.collect(), Subtype::Onramp, None, Some(12)),
    ];
    pair(&mut lanes[0], 11);
    pair(&mut lanes[1], 12);
    lanes
}

#[test]
fn a_view_with_two_on_ramps_gets_both_merges_decided() {
    let road = Road::from_lanes(&two_ramps(), None).unwrap();
    let ids: Vec<(i32, u32, i32)> = road.lanes.iter().map(|l| (l.id, l.kind, l.merges_into)).collect();
    assert_eq!(ids, [(0, 0, -1), (1, 0, -1), (100, 1, 0), (101, 1, 1)]);
    let (right, left) = (&road.lanes[2], &road.lanes[3]);
    assert!(right.center_d_m < 0.0 && left.center_d_m > road.lanes[1].center_d_m, "{right:?} {left:?}");
    assert!((right.start_s_m - 200.0).abs() < 1e-6 && (right.end_s_m - 450.0).abs() < 1e-6, "{right:?}");
    // The left ramp curves in: it lies beside lane 2 from x = 768 m (within 1 m of y = 7).
    assert!((left.center_d_m - 7.0).abs() < 1e-9 && (left.width_m - 3.5).abs() < 1e-9, "{left:?}");
    assert!((left.start_s_m - 968.0).abs() < 1e-6 && (left.end_s_m - 1200.0).abs() < 1e-6, "{left:?}");

    let resources = common::scratch("osmp-resources-two");
    std::fs::write(resources.join("mrldm.toml"), mrldm_engine::ServiceConfig::default().to_toml().unwrap()).unwrap();
    let mut fmu = Instance::new("two", &resources);
    fmu.params.driven_ids = "1, 5".into();
    fmu.initialise().expect("the ids parse");
    // Lag 1 behind merger 3 on the right ramp; lag 5 behind merger 6 on the left one.
    let (mut lag1, mut lag5, dt) = ((90.0, 25.0), (590.0, 25.0), 0.1);
    let mut decided: std::collections::BTreeMap<u64, std::collections::BTreeSet<String>> = Default::default();
    for k in 0..100 {
        let t = k as f64 * dt;
        let (m3, m6) = (110.0 + 23.0 * t, 610.0 + 23.0 * t);
        let m6_y = if m6 < 800.0 { 7.0 + 30.0 * ((800.0 - m6) / 200.0).powi(2) } else { 7.0 };
        let view = osi::SensorView {
            host_vehicle_id: Some(osi::Identifier { value: Some(1) }),
            global_ground_truth: Some(osi::GroundTruth {
                timestamp: Some(mrldm_osmp::instance::timestamp(t)),
                lane: two_ramps(),
                moving_object: vec![
                    vehicle(1, lag1.0, 0.0, lag1.1),
                    vehicle(3, m3, -3.5, 23.0),
                    vehicle(5, lag5.0, 3.5, lag5.1),
                    vehicle(6, m6, m6_y, 23.0),
                ],
                ..Default::default()
            }),
            ..Default::default()
        };
        assert!(fmu.step(t, dt, Input::Bytes(&view.encode_to_vec())).is_empty(), "step {k}");
        let (address, size) = fmu.output();
        // SAFETY: the instance's output buffer, valid until its next step.
        let out = unsafe { std::slice::from_raw_parts(address as usize as *const u8, size as usize) };
        let update = osi::TrafficUpdate::decode(out).unwrap();
        let mut seen = Vec::new();
        for u in &update.update {
            let vid = u.id.as_ref().and_then(|i| i.value).unwrap();
            let fields: std::collections::HashMap<&str, &str> =
                u.source_reference[0].identifier.iter().filter_map(|i| i.split_once('=')).collect();
            let base = u.base.as_ref().unwrap();
            let (p, v) = (base.position.as_ref().unwrap(), base.velocity.as_ref().unwrap());
            assert!(p.x.unwrap().is_finite() && v.x.unwrap().is_finite(), "step {k}: {u:?}");
            // Each lag plays against its own ramp's merger.
            let want_merger = if vid == 1 { "3" } else { "6" };
            if fields["decision"] != "none" {
                assert_eq!(fields["merger_id"], want_merger, "step {k}, vehicle {vid}");
                decided.entry(vid).or_default().insert(fields["decision"].to_string());
            }
            let next = (p.x.unwrap() + 2.25, v.x.unwrap());
            if vid == 1 {
                lag1 = next;
            } else {
                lag5 = next;
            }
            seen.push(vid);
        }
        seen.sort_unstable();
        assert_eq!(seen, [1, 5], "step {k}: an update per driven vehicle");
    }
    assert_eq!(decided.keys().copied().collect::<Vec<_>>(), [1, 5], "both lags decided: {decided:?}");
}

#[test]
fn one_instance_drives_the_vehicles_it_is_given_and_writes_no_other() {
    let resources = common::scratch("osmp-resources-many");
    std::fs::write(resources.join("mrldm.toml"), mrldm_engine::ServiceConfig::default().to_toml().unwrap()).unwrap();
    let mut fmu = Instance::new("many", &resources);
    fmu.params.driven_ids = "4, 1".into();
    fmu.initialise().expect("the ids parse");
    let bytes = view(0.0, (90.0, 25.0), (110.0, -3.5)).encode_to_vec();
    assert!(fmu.step(0.0, 0.1, Input::Bytes(&bytes)).is_empty());
    let (address, size) = fmu.output();
    // SAFETY: the instance's output buffer, valid until its next step.
    let out = unsafe { std::slice::from_raw_parts(address as usize as *const u8, size as usize) };
    let update = osi::TrafficUpdate::decode(out).unwrap();
    let ids: Vec<u64> = update.update.iter().filter_map(|u| u.id.and_then(|i| i.value)).collect();
    assert_eq!(ids, [1, 4], "the driven vehicles, in the view's order; the leader and the merger are not written");
    assert!(fmu.answered.is_some(), "the scalar outputs show the first id given (4)");
    let mut bad = Instance::new("bad", &resources);
    bad.params.driven_ids = "1, x".into();
    assert!(bad.initialise().unwrap_err().0.contains("\"x\" is not an OSI id"));
}

// --- a hostile importer ----------------------------------------------------

/// Runs tests/python/osmp_hostile.py for each case, in its own process and
/// all at once; the report of each. A crash of the FMU is a crash of its
/// importer: the test fails with the signal.
fn hostile(cases: &[&str]) -> Vec<serde_json::Value> {
    let script = common::root().join("tests/python/osmp_hostile.py");
    let children: Vec<_> = cases
        .iter()
        .map(|case| {
            Command::new(common::python())
                .args([script.to_str().unwrap(), packed().to_str().unwrap(), case])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("python starts")
        })
        .collect();
    children
        .into_iter()
        .zip(cases)
        .map(|(child, case)| {
            let out = child.wait_with_output().unwrap();
            assert!(
                out.status.success(),
                "{case}: the importer died ({:?}):\n{}",
                out.status,
                String::from_utf8_lossy(&out.stderr)
            );
            let text = String::from_utf8(out.stdout).unwrap();
            serde_json::from_str(text.lines().last().unwrap_or_default()).expect("JSON from the script")
        })
        .collect()
}

const FMI2_OK: i64 = 0;
const FMI2_WARNING: i64 = 1;
const FMI2_ERROR: i64 = 3;

/// The steps after the bad one are answered as usual.
fn recovers(case: &str, steps: &[serde_json::Value]) {
    for s in &steps[21..] {
        assert_eq!(s["ids"], serde_json::json!([1]), "{case}: step {} after the bad one: {s}", s["k"]);
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn pointers_that_lie_give_a_warning_and_an_empty_update_never_a_crash() {
    let cases = ["prot_none", "address_1", "address_4096", "deadbeef", "stale_lo", "negative", "huge_size"];
    for (case, r) in cases.iter().zip(hostile(&cases)) {
        let steps = r["steps"].as_array().unwrap();
        assert_eq!(steps.len(), 30, "{case}");
        assert_eq!(steps[19]["status"], FMI2_OK, "{case}: a good step before");
        assert_eq!(steps[20]["status"], FMI2_WARNING, "{case}: {}", steps[20]);
        assert_eq!(steps[20]["updates"], 0, "{case}: an empty TrafficUpdate");
        recovers(case, steps);
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn impossible_poses_and_geometry_give_finite_poses_from_the_last_good_state() {
    let cases = ["nan_pose", "nan_speed", "lane_1e308", "self_intersecting", "duplicate_ids"];
    for (case, r) in cases.iter().zip(hostile(&cases)) {
        let steps = r["steps"].as_array().unwrap();
        let (before, bad) = (&steps[19], &steps[20]);
        assert_eq!(bad["ids"], serde_json::json!([1]), "{case}: one update for the driven vehicle: {bad}");
        let pose: Vec<f64> = bad["pose"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let prev: Vec<f64> = before["pose"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert!(pose.iter().all(|x| x.is_finite()), "{case}: {bad}");
        // Never teleported: about one step's travel on from the last pose,
        // facing forwards, the speed kept.
        let moved = (pose[0] - prev[0]).hypot(pose[1] - prev[1]);
        let speed = before["speed"].as_f64().unwrap();
        assert!((moved - speed * 0.1).abs() < 0.5, "{case}: moved {moved} m at {speed} m/s");
        assert!(pose[2].cos() > 0.99, "{case}: yaw {}", pose[2]);
        if case != &"duplicate_ids" {
            assert_eq!(bad["status"], FMI2_WARNING, "{case}: {bad}");
            assert!(bad["reference"].as_array().unwrap().iter().any(|i| i == "status=fallback"), "{case}: {bad}");
            assert!((bad["speed"].as_f64().unwrap() - speed).abs() < 1e-9, "{case}: the speed kept");
        }
        recovers(case, steps);
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn timestamps_are_checked_against_the_communication_point() {
    let cases = ["time_backwards", "nanos_out_of_range", "far_future"];
    let r = hostile(&cases);
    for (case, r) in cases.iter().zip(&r) {
        let bad = &r["steps"][20];
        assert_eq!(bad["status"], FMI2_WARNING, "{case}: {bad}");
        let answered = if case == &"far_future" { 1 } else { 0 };
        assert_eq!(bad["updates"], answered, "{case}: {bad}");
        recovers(case, r["steps"].as_array().unwrap());
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn what_fmi_forbids_is_refused() {
    let r = hostile(&["null_callbacks", "debug_logging_null"]);
    assert_eq!(r[0]["instance"], 0, "fmi2Instantiate with NULL callbacks gives no instance");
    assert_eq!(r[1]["status"], FMI2_ERROR, "nCategories 5 with NULL categories");
    assert_eq!(r[1]["unknown_category"], FMI2_ERROR);
    assert_eq!(r[1]["known_category"], FMI2_OK);
}

/// A view whose target lane has `points` centre-line points over 800 m.
fn dense_view(points: usize) -> Vec<u8> {
    let mut v = view(0.0, (90.0, 25.0), (110.0, -3.5));
    let truth = v.global_ground_truth.as_mut().unwrap();
    let line = &mut truth.lane[0].classification.as_mut().unwrap().centerline;
    *line = (0..points).map(|k| vector(-200.0 + 1000.0 * k as f64 / (points - 1) as f64, 0.0)).collect();
    v.encode_to_vec()
}

#[test]
fn a_lanes_cost_follows_its_points_linearly() {
    let resources = common::scratch("osmp-resources-dense");
    std::fs::write(resources.join("mrldm.toml"), mrldm_engine::ServiceConfig::default().to_toml().unwrap()).unwrap();
    // The first step of a fresh instance (the road built), the median of
    // five, for 10,000 and 100,000 points: linear is 10 times, the
    // quadratic cost this replaced was 100 times and more.
    let first_step = |bytes: &[u8]| {
        let mut times: Vec<f64> = (0..5)
            .map(|_| {
                let mut fmu = Instance::new("dense", &resources);
                fmu.initialise().unwrap();
                let started = Instant::now();
                let notes = fmu.step(0.0, 0.1, Input::Bytes(bytes));
                let took = started.elapsed().as_secs_f64();
                assert!(notes.is_empty(), "{notes:?}");
                assert!(fmu.answered.is_some());
                took
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[2]
    };
    let (small, large) = (dense_view(10_000), dense_view(100_000));
    let (mut t_small, mut t_large) = (0.0, 0.0);
    for _ in 0..2 {
        t_small = first_step(&small);
        t_large = first_step(&large);
    }
    let ratio = t_large / t_small;
    eprintln!("first step: 10k points {:.2} ms, 100k points {:.2} ms, ratio {ratio:.1}", t_small * 1e3, t_large * 1e3);
    assert!(ratio < 30.0, "10x the points cost {ratio:.1}x the time");
}
