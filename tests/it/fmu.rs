//! The FMI 3.0 FMU: its C API driven here as an importer would (state
//! machine, bad input, timeouts, fallbacks), and the packed `mrldm.fmu`
//! through FMPy: validation, the model description read back, the symbol
//! table, and a co-simulation in both modes that matches the Rust host
//! client step for step.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::fmu::{instantiate, resources, Fmu, Outputs};
use mrldm::mock::traffic::{RoadLayout, Traffic, TrafficConfig};
use mrldm_fmu::fmi3;
use mrldm_fmu::variables::{self, vr, Mode, StepStatus, INSTANTIATION_TOKEN, STATUS_NOT_SERVED};
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{AgentState, AgentStatus, Lane, SnapshotHeader, MAX_LANES};

const EMBEDDED: i64 = Mode::Embedded as i64;
const SERVICE: i64 = Mode::Service as i64;

/// `steps` snapshots of the mock host's traffic (its own IDM drives it).
fn traffic(steps: usize, agents: usize) -> Vec<(SnapshotHeader, Vec<AgentState>)> {
    let layout = RoadLayout::default();
    let mut traffic = Traffic::new(layout, TrafficConfig { max_agents: agents, ..Default::default() });
    let (lanes, lane_count) = layout.lanes();
    let mut out = Vec::new();
    for k in 0..steps {
        let mut a = Vec::new();
        traffic.snapshot(&mut a);
        let header = SnapshotHeader {
            lane_count,
            sequence: k as u64,
            time_s: k as f64 * 0.05,
            dt_s: 0.05,
            lanes,
            ..Default::default()
        };
        traffic.advance(k as f64 * 0.05, 0.05, None);
        out.push((header, a));
    }
    out
}

#[test]
fn calls_out_of_order_are_refused_with_a_message() {
    let fmu = Fmu::new(4);
    assert_eq!(fmu.step(0.0, 0.1), fmi3::ERROR);
    assert!(fmu.last().contains("fmi3DoStep: not allowed in Instantiated"), "{}", fmu.last());
    assert_eq!(unsafe { fmi3::fmi3ExitInitializationMode(fmu.instance) }, fmi3::ERROR);
    assert_eq!(unsafe { fmi3::fmi3ExitConfigurationMode(fmu.instance) }, fmi3::ERROR);
    assert_eq!(fmu.set_u32(&[vr::CAPACITY], &[8]), fmi3::ERROR, "capacity outside configuration mode");
    assert!(fmu.last().contains("capacity (StructuralParameter) cannot be set in Instantiated"), "{}", fmu.last());
    assert_eq!(fmu.init(), fmi3::OK);
    assert_eq!(unsafe { fmi3::fmi3EnterInitializationMode(fmu.instance, false, 0.0, 0.0, false, 0.0) }, fmi3::ERROR);
    assert_eq!(fmu.set_f64(&[vr::DEADLINE], &[0.01]), fmi3::ERROR, "a parameter after initialisation");
    assert_eq!(unsafe { fmi3::fmi3Terminate(fmu.instance) }, fmi3::OK);
    assert_eq!(fmu.step(0.0, 0.1), fmi3::ERROR);
    assert!(fmu.last().contains("not allowed in Terminated"));
    // Capabilities it does not declare.
    assert_eq!(unsafe { fmi3::fmi3EnterEventMode(fmu.instance) }, fmi3::ERROR);
    assert!(fmu.last().contains("fmi3EnterEventMode: not supported"), "{}", fmu.last());
    let mut state = std::ptr::null_mut();
    assert_eq!(unsafe { fmi3::fmi3GetFMUState(fmu.instance, &mut state) }, fmi3::ERROR);
    // Reset: back to instantiated, stepping again after initialisation (with
    // no road set the snapshot is held: a warning, not an error).
    assert_eq!(unsafe { fmi3::fmi3Reset(fmu.instance) }, fmi3::OK);
    assert_eq!(fmu.init(), fmi3::OK);
    assert_eq!(fmu.step(0.0, 0.1), fmi3::WARNING);
    // A NULL instance is refused, not dereferenced.
    assert_eq!(
        unsafe {
            fmi3::fmi3DoStep(
                std::ptr::null_mut(),
                0.0,
                0.1,
                true,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            )
        },
        fmi3::ERROR
    );
}

#[test]
fn bad_values_are_refused_and_change_nothing() {
    let fmu = Fmu::new(4);
    let s = [1.0, 2.0, 3.0, 4.0];
    assert_eq!(fmu.set_f64(&[vr::S], &s), fmi3::OK);
    for (bad, why) in [(f64::NAN, "s[2] = NaN"), (f64::INFINITY, "s[2] = inf"), (f64::NEG_INFINITY, "s[2] = -inf")] {
        assert_eq!(fmu.set_f64(&[vr::S], &[9.0, 9.0, bad, 9.0]), fmi3::ERROR);
        assert!(fmu.last().contains(why), "{}", fmu.last());
    }
    // Two variables in one call: the bad second one keeps the first unchanged too.
    assert_eq!(fmu.set_f64(&[vr::S, vr::V], &[7.0, 7.0, 7.0, 7.0, 1.0, f64::NAN, 1.0, 1.0]), fmi3::ERROR);
    let mut got = [0.0; 4];
    assert_eq!(fmu.get_f64(&[vr::S], &mut got), fmi3::OK);
    assert_eq!(got, s, "a refused call changed the values");
    // Sizes: nValues must be the sum of the variables' sizes.
    assert_eq!(fmu.set_f64(&[vr::S], &[1.0; 3]), fmi3::ERROR);
    assert!(fmu.last().contains("nValues = 3, but the 1 variables hold 4 values"), "{}", fmu.last());
    assert_eq!(fmu.get_f64(&[vr::S, vr::DEADLINE], &mut [0.0; 4]), fmi3::ERROR);
    // Unknown references, wrong types, outputs.
    assert_eq!(fmu.set_f64(&[999], &[1.0]), fmi3::ERROR);
    assert!(fmu.last().contains("no variable has value reference 999"));
    assert_eq!(fmu.set_f64(&[vr::AGENT_COUNT], &[1.0]), fmi3::ERROR);
    assert!(fmu.last().contains("agent_count (value reference 20) is a UInt32 variable"), "{}", fmu.last());
    assert_eq!(fmu.set_f64(&[vr::ACCELERATION], &[0.0; 4]), fmi3::ERROR);
    assert!(fmu.last().contains("acceleration is Output and cannot be set"), "{}", fmu.last());
    // Ranges.
    assert_eq!(fmu.set_u32(&[vr::AGENT_COUNT], &[5]), fmi3::ERROR);
    assert!(fmu.last().contains("agent_count = 5: more than capacity 4"));
    assert_eq!(fmu.set_u32(&[vr::LANE_COUNT], &[MAX_LANES as u32 + 1]), fmi3::ERROR);
    assert_eq!(fmu.set_f64(&[vr::DEADLINE], &[0.0]), fmi3::ERROR);
    assert_eq!(fmu.set_f64(&[vr::DEADLINE], &[f64::NAN]), fmi3::ERROR);
    assert_eq!(fmu.set_i64(&[vr::MODE], &[7]), fmi3::ERROR);
    assert!(fmu.last().contains("mode = 7 is not a Mode (1 service, 2 embedded)"), "{}", fmu.last());
    let mut kinds = [0i64; MAX_LANES];
    (kinds[1], kinds[7]) = (1, 5);
    assert_eq!(fmu.set_i64(&[vr::LANE_KIND], &kinds), fmi3::ERROR);
    assert!(fmu.last().contains("lane_kind[7] = 5"), "{}", fmu.last());
    assert_eq!(fmu.set_string(vr::PREFIX, "no/slashes"), fmi3::ERROR);
    // Main lanes may end at infinity; a ramp's end is checked by the model.
    assert_eq!(fmu.set_f64(&[vr::LANE_END_S], &[f64::INFINITY; MAX_LANES]), fmi3::OK);
    // Every refusal was logged as an error.
    assert!(fmu.log().iter().filter(|(s, _)| *s == fmi3::ERROR).count() >= 15);
}

#[test]
fn a_config_that_is_not_a_regular_file_is_refused_without_blocking() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("config.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success(), "mkfifo");
    for (path, why) in [(fifo.as_path(), "not a regular file"), (dir.path(), "not a regular file")] {
        let fmu = Fmu::new(4);
        assert_eq!(fmu.set_i64(&[vr::MODE], &[EMBEDDED]), fmi3::OK);
        assert_eq!(fmu.set_string(vr::CONFIG, path.to_str().unwrap()), fmi3::OK);
        let started = Instant::now();
        assert_eq!(fmu.init(), fmi3::ERROR, "{:?}", fmu.log());
        assert!(started.elapsed() < Duration::from_secs(2), "initialisation blocked on {}", path.display());
        assert!(
            fmu.last().contains("fmi3ExitInitializationMode: config") && fmu.last().contains(why),
            "{}",
            fmu.last()
        );
    }
}

#[test]
fn set_debug_logging_refuses_a_null_category_array_of_non_zero_length() {
    let fmu = Fmu::new(4);
    assert_eq!(unsafe { fmi3::fmi3SetDebugLogging(fmu.instance, true, 5, std::ptr::null()) }, fmi3::ERROR);
    assert!(fmu.last().contains("a NULL category array of length 5"), "{}", fmu.last());
    assert_eq!(unsafe { fmi3::fmi3SetDebugLogging(fmu.instance, true, 0, std::ptr::null()) }, fmi3::OK);
    let category = c"logStatusError".as_ptr();
    assert_eq!(unsafe { fmi3::fmi3SetDebugLogging(fmu.instance, false, 1, &category) }, fmi3::OK);
}

#[test]
fn do_step_checks_time_and_step_size() {
    let fmu = Fmu::new(4);
    assert_eq!(fmu.set_f64(&[vr::STEP_SIZE], &[0.05]), fmi3::OK);
    assert_eq!(fmu.init(), fmi3::OK);
    // No road is set: each accepted step is held by the stepper, a warning.
    assert_eq!(fmu.step(0.0, 0.1), fmi3::ERROR);
    assert!(fmu.last().contains("communicationStepSize 0.1 is not the step_size parameter 0.05"), "{}", fmu.last());
    assert_eq!(fmu.step(0.0, f64::NAN), fmi3::ERROR);
    assert_eq!(fmu.step(0.0, -0.05), fmi3::ERROR);
    assert_eq!(fmu.step(0.0, 0.05), fmi3::WARNING);
    assert_eq!(fmu.step(0.0, 0.05), fmi3::ERROR, "the same communication point twice");
    assert!(fmu.last().contains("currentCommunicationPoint 0 is not the FMU's time 0.05"), "{}", fmu.last());
    assert_eq!(fmu.step(0.05, 0.05), fmi3::WARNING);
    let mut t = [0.0];
    assert_eq!(fmu.get_f64(&[vr::TIME], &mut t), fmi3::OK);
    assert!((t[0] - 0.1).abs() < 1e-12);
}

#[test]
fn instantiation_needs_this_builds_token_and_the_resources() {
    let dir = tempfile::tempdir().unwrap();
    let (none, log) = instantiate(Some(dir.path()), INSTANTIATION_TOKEN);
    assert!(none.is_null(), "no mrldm.toml in the resources");
    let message = log.0.lock().unwrap().last().cloned().unwrap();
    assert_eq!(message.0, fmi3::ERROR);
    assert!(message.1.contains("have no mrldm.toml"), "{}", message.1);
    let (none, _) = instantiate(None, INSTANTIATION_TOKEN);
    assert!(none.is_null(), "no resource path");
    resources(dir.path());
    let (none, log) = instantiate(Some(dir.path()), "{another-build}");
    assert!(none.is_null());
    assert!(log.0.lock().unwrap()[0].1.contains("instantiation token"));
    let (ok, _) = instantiate(Some(dir.path()), INSTANTIATION_TOKEN);
    assert!(!ok.is_null());
    unsafe { fmi3::fmi3FreeInstance(ok) };
    // A missing configuration file fails initialisation, with its path.
    let fmu = Fmu::new(2);
    assert_eq!(fmu.set_string(vr::CONFIG, "/nonexistent/profiles.toml"), fmi3::OK);
    assert_eq!(fmu.init(), fmi3::ERROR);
    assert!(fmu.last().contains("/nonexistent/profiles.toml"), "{}", fmu.last());
}

#[test]
fn capacity_sets_the_array_sizes() {
    let fmu = Fmu::new(3);
    let mut acc = [1.0; 3];
    assert_eq!(fmu.get_f64(&[vr::ACCELERATION], &mut acc), fmi3::OK);
    assert_eq!(acc, [0.0; 3]);
    let mut status = [0; 3];
    assert_eq!(fmu.get_i64(&[vr::STATUS], &mut status), fmi3::OK);
    assert_eq!(status, [STATUS_NOT_SERVED; 3]);
    assert_eq!(fmu.get_f64(&[vr::ACCELERATION], &mut [0.0; 32]), fmi3::ERROR, "the default size after reconfiguring");
    let mut lanes = [0.0; MAX_LANES];
    assert_eq!(fmu.get_f64(&[vr::LANE_WIDTH], &mut lanes), fmi3::OK);
}

/// The road of the traffic snapshots, with the main lanes' end as the FMU takes it.
fn fmu_lanes(mut header: SnapshotHeader) -> SnapshotHeader {
    for l in &mut header.lanes {
        if l.end_s_m.is_nan() {
            l.end_s_m = 0.0;
        }
    }
    header
}

#[test]
fn embedded_steps_match_the_stepper_on_mock_traffic() {
    use mrldm::service::{ServiceConfig, Stepper};
    let snapshots = traffic(200, 24);
    let config = ServiceConfig::default();
    let mut stepper = Stepper::new(32, &config.profiles, 0).unwrap();
    let mut fmu = Fmu::initialised(32, EMBEDDED, "unused", 0.001);
    let mut out = Outputs::default();
    let mut lags = 0;
    for (k, (header, agents)) in snapshots.iter().enumerate() {
        let header = fmu_lanes(*header);
        assert_eq!(fmu.set_snapshot(&header, agents), fmi3::OK, "{:?}", fmu.last());
        assert_eq!(fmu.step(k as f64 * 0.05, 0.05), fmi3::OK, "{}", fmu.last());
        fmu.outputs_into(&mut out);
        let h = SnapshotHeader { session: 1, protocol_version: mrldm_wire::PROTOCOL_VERSION, ..header };
        let (_, commands, _) = stepper.step(&h, agents);
        let mut c = commands.iter();
        for (i, a) in agents.iter().enumerate() {
            if a.agent_flags().contains(mrldm_wire::AgentFlags::CONTROLLED) {
                let cmd = c.next().unwrap();
                assert_eq!(out.acceleration[i].to_bits(), cmd.accel_mps2.to_bits(), "step {k} slot {i}");
                assert_eq!(out.decision[i], i64::from(cmd.decision));
                assert_eq!(out.status[i], i64::from(cmd.status));
                assert_eq!(out.merger_id[i], cmd.merger_id);
                lags += usize::from(cmd.decision != 0);
            } else {
                assert_eq!(out.status[i], STATUS_NOT_SERVED);
            }
        }
        assert!(out.status[agents.len()..].iter().all(|&s| s == STATUS_NOT_SERVED));
    }
    assert!(lags > 20, "the traffic should hold lags ({lags})");
}

#[test]
fn a_step_whose_snapshot_was_held_says_so_and_a_long_step_is_followed() {
    let mut fmu = Fmu::initialised(8, EMBEDDED, "unused", 0.001);
    let mut lanes = [Lane::default(); MAX_LANES];
    lanes[0] = Lane::main(0, 0.0, 3.5);
    let header = SnapshotHeader { lane_count: 1, lanes, ..Default::default() };
    let car =
        |id, s_m| AgentState::new(id, 0, s_m, 20.0).with_flags(mrldm_wire::AgentFlags::CONTROLLED).with_size(5.0, 1.8);
    assert_eq!(fmu.set_snapshot(&header, &[car(1, 100.0), car(2, 140.0)]), fmi3::OK);
    let held = StepStatus::Held as i64;
    let mut snapshot_status = [0u32];
    let mut t = 0.0;
    let mut statuses = Vec::new();
    // Five ordinary steps, one of 4000 s, then ordinary ones again.
    for h in [0.05, 0.05, 0.05, 0.05, 0.05, 4000.0, 0.05, 0.05, 0.05, 0.05] {
        let returned = fmu.step(t, h);
        assert_eq!(fmu.get_u32(&[vr::SNAPSHOT_STATUS], &mut snapshot_status), fmi3::OK);
        statuses.push((returned, fmu.step_status(), snapshot_status[0]));
        t += h;
    }
    let ok = (fmi3::OK, StepStatus::Ok as i64, 0);
    assert!(statuses[..6].iter().all(|&s| s == ok), "{statuses:?}");
    // The step after the long one starts 4000 s later: held once, then followed.
    assert_eq!(statuses[6], (fmi3::WARNING, held, mrldm_wire::SnapshotStatus::INVALID_HEADER.bits()), "{statuses:?}");
    assert!(statuses[7..].iter().all(|&s| s == ok), "{statuses:?}");
    let warnings: Vec<_> = fmu.log().into_iter().filter(|(s, _)| *s == fmi3::WARNING).collect();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(warnings[0].1.contains("held (INVALID_HEADER)"), "{warnings:?}");
}

#[test]
fn service_mode_without_a_service_fails_initialisation_in_time() {
    let fmu = Fmu::new(2);
    assert_eq!(fmu.set_i64(&[vr::MODE], &[SERVICE]), fmi3::OK);
    assert_eq!(fmu.set_string(vr::PREFIX, &format!("mrldmtest_fmunone_{}", std::process::id())), fmi3::OK);
    assert_eq!(fmu.set_f64(&[vr::CONNECT_TIMEOUT], &[0.3]), fmi3::OK);
    let started = Instant::now();
    assert_eq!(fmu.init(), fmi3::ERROR);
    assert!(started.elapsed() < Duration::from_secs(3), "{:?}", started.elapsed());
    assert!(fmu.last().contains("no mrldm service under prefix"), "{}", fmu.last());
    drop(fmu);
    let _ = mrldm_shm::channels::release_prefix(&format!("mrldmtest_fmunone_{}", std::process::id()));
}

#[test]
fn service_mode_falls_back_to_idm_at_the_deadline_and_recovers() {
    use mrldm::dynamics::LeaderGap;
    let mut service = common::Served::start("fmufall");
    let deadline = 0.05;
    let fmu = {
        let f = Fmu::new(8);
        assert_eq!(f.set_i64(&[vr::MODE], &[SERVICE]), fmi3::OK);
        assert_eq!(f.set_string(vr::PREFIX, &service.prefix), fmi3::OK);
        assert_eq!(f.set_f64(&[vr::DEADLINE], &[deadline]), fmi3::OK);
        assert_eq!(f.init(), fmi3::OK, "{:?}", f.log());
        f
    };
    let mut fmu = fmu;
    // Two controlled cars in one lane, no merger: plain car-following.
    let mut lanes = [Lane::default(); MAX_LANES];
    lanes[0] = Lane::main(0, 0.0, 3.5);
    let header = SnapshotHeader { lane_count: 1, lanes, ..Default::default() };
    let car = |id, s_m, v_mps| {
        AgentState::new(id, 0, s_m, v_mps).with_flags(mrldm_wire::AgentFlags::CONTROLLED).with_size(5.0, 1.8)
    };
    let agents = [car(1, 100.0, 20.0), car(2, 130.0, 12.0)];
    assert_eq!(fmu.set_snapshot(&header, &agents), fmi3::OK);
    let mut t = 0.0;
    let mut out = Outputs::default();
    // Answered while the service runs (allow a first step to settle).
    let mut ok = false;
    for _ in 0..20 {
        let s = fmu.step(t, 0.05);
        t += 0.05;
        if s == fmi3::OK {
            ok = true;
            break;
        }
    }
    assert!(ok, "no answer from the service: {:?}", fmu.log());
    fmu.outputs_into(&mut out);
    assert_eq!(out.status[..2], [0, 0]);
    // Frozen service: each step returns at its deadline with IDM fallbacks.
    // (Count only this run's warnings: on a loaded machine a settling step
    // above may have timed out and warned too.)
    let logged_before = fmu.log().len();
    let fallback_steps = |fmu: &Fmu| {
        let mut steps = [0u64];
        let s = unsafe { fmi3::fmi3GetUInt64(fmu.instance, &vr::FALLBACK_STEPS, 1, steps.as_mut_ptr(), 1) };
        assert_eq!(s, fmi3::OK);
        steps[0]
    };
    let fallbacks_before = fallback_steps(&fmu);
    let pid = service.pid().to_string();
    assert!(Command::new("kill").args(["-STOP", &pid]).status().unwrap().success());
    let idm = mrldm::profile::Profile::builtin("default").unwrap().mr_idm.idm;
    let mut kept = common::DeadlineCheck::new(Duration::from_secs_f64(deadline));
    for _ in 0..3 {
        let started = Instant::now();
        let s = fmu.step(t, 0.05);
        let took = started.elapsed();
        t += 0.05;
        assert_eq!(s, fmi3::WARNING, "{:?}", fmu.log());
        kept.check("a fallback step", took, false);
        assert_eq!(fmu.step_status(), StepStatus::Timeout as i64);
        fmu.outputs_into(&mut out);
        assert_eq!(out.status[..2], [i64::from(AgentStatus::Fallback.code()); 2]);
        assert_eq!(out.acceleration[0], idm.acceleration(20.0, Some(LeaderGap::new(25.0, 12.0))));
        assert_eq!(out.acceleration[1], idm.acceleration(12.0, None));
    }
    let warnings: Vec<_> = fmu.log().into_iter().skip(logged_before).filter(|(s, _)| *s == fmi3::WARNING).collect();
    assert_eq!(warnings.len(), 1, "one warning for a run of fallback steps: {warnings:?}");
    assert_eq!(fallback_steps(&fmu) - fallbacks_before, 3);
    // Thawed: answered again.
    assert!(Command::new("kill").args(["-CONT", &pid]).status().unwrap().success());
    let mut recovered = false;
    for _ in 0..20 {
        if fmu.step(t, 0.05) == fmi3::OK {
            recovered = true;
            break;
        }
        t += 0.05;
    }
    assert!(recovered, "{:?}", fmu.log());
    drop(fmu);
    assert!(service.stop().success());
}

#[test]
fn the_docs_have_the_variables_table_of_this_build() {
    let docs = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/FMU.md")).unwrap();
    assert!(
        docs.contains(&variables::markdown_table()),
        "docs/FMU.md: replace the variables table with `mrldm-fmu-pack --table`"
    );
}

// --- the packed FMU, through FMPy ------------------------------------------

/// Packs the FMU from the shared object cargo built for this test binary
/// (the package's dev-dependency on `mrldm-fmu`): the path of `mrldm.fmu`
/// and of the shared object.
fn packed() -> &'static (PathBuf, PathBuf) {
    static FMU: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    FMU.get_or_init(|| {
        let so = common::built_library("mrldm_fmu", "so");
        let fmu = common::scratch("fmu").join("mrldm.fmu");
        mrldm_fmu::pack::pack(&so, &fmu).expect("the FMU packs");
        (fmu, so)
    })
}

fn python(script: &str, args: &[&str]) -> String {
    let out = Command::new(common::python()).arg("-c").arg(script).args(args).output().expect("python runs");
    assert!(out.status.success(), "python failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn fmpy_validates_the_fmu_and_reads_back_every_variable() {
    let (fmu, _) = packed();
    let script = r#"
import json, sys
from fmpy import read_model_description
from fmpy.validation import validate_fmu
md = read_model_description(sys.argv[1], validate=True)
print(json.dumps(dict(problems=validate_fmu(sys.argv[1]), version=md.fmiVersion, token=md.guid,
    identifier=md.coSimulation.modelIdentifier,
    variables=[[v.name, v.valueReference, v.causality, v.type, v.unit or (v.declaredType.unit if v.declaredType is not None and v.type == 'Float64' else None), [d.start if d.variable is None else d.variable.name for d in v.dimensions]] for v in md.modelVariables],
    outputs=sorted(u.variable.name for u in md.outputs))))
"#;
    let v: serde_json::Value = serde_json::from_str(&python(script, &[fmu.to_str().unwrap()])).unwrap();
    assert_eq!(v["problems"], serde_json::json!([]), "FMPy's validation");
    assert_eq!(v["version"], "3.0");
    assert_eq!(v["token"], INSTANTIATION_TOKEN);
    assert_eq!(v["identifier"], "mrldm");
    let vars = v["variables"].as_array().unwrap();
    assert_eq!(vars.len(), variables::VARIABLES.len());
    for (read, ours) in vars.iter().zip(variables::VARIABLES) {
        assert_eq!(read[0], ours.name);
        assert_eq!(read[1], ours.vr);
        let kind = match ours.kind {
            variables::Kind::Enum(_) => "Enumeration",
            k => k.api(),
        };
        assert_eq!(read[3], kind, "{}", ours.name);
        assert_eq!(read[4].as_str(), ours.unit, "{}", ours.name);
        let dims: Vec<String> =
            read[5].as_array().unwrap().iter().map(|d| d.to_string().trim_matches('"').to_string()).collect();
        let expected: Vec<String> = match ours.shape {
            variables::Shape::Scalar => vec![],
            variables::Shape::Lanes => vec![MAX_LANES.to_string()],
            variables::Shape::Slots => vec!["capacity".into()],
        };
        assert_eq!(dims, expected, "{}", ours.name);
    }
    let outputs = variables::VARIABLES.iter().filter(|v| v.causality == variables::Causality::Output).count();
    assert_eq!(v["outputs"].as_array().unwrap().len(), outputs);
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_shared_object_exports_the_fmi3_functions_and_nothing_else() {
    let (_, so) = packed();
    let header = python(
        "import fmpy, os; print(open(os.path.join(os.path.dirname(fmpy.__file__), 'c-code', 'fmi3Functions.h')).read())",
        &[],
    );
    let mut expected: Vec<&str> = header
        .lines()
        .filter_map(|l| l.strip_prefix("#define fmi3"))
        .filter(|l| l.contains("fmi3FullName"))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert!(expected.len() > 60, "{} functions in the header", expected.len());
    let nm = Command::new("nm").args(["-D", "--defined-only"]).arg(so).output().expect("nm (binutils) is installed");
    let mut exported: Vec<String> = String::from_utf8_lossy(&nm.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2).map(str::to_string))
        .collect();
    exported.sort();
    let mut want: Vec<String> = expected.drain(..).map(|n| format!("fmi3{n}")).collect();
    // iceoryx2's logger hook: a Rust-ABI symbol every cdylib linking it exports.
    want.push("__internal_default_logger".into());
    want.sort();
    assert_eq!(exported, want);
}

fn master(fmu: &Path, out: &Path, mode: &str, prefix: &str) -> serde_json::Value {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/python/fmu_master.py");
    let run = Command::new(common::python())
        .arg(script)
        .arg(fmu)
        .arg(out)
        .args(["--mode", mode, "--prefix", prefix, "--deadline", "1.0", "--steps", "160"])
        .output()
        .expect("python runs");
    assert!(run.status.success(), "the FMPy master failed:\n{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}

fn f64s(v: &serde_json::Value) -> Vec<u64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap().to_bits()).collect()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn fmpy_master_in_both_modes_matches_the_rust_host_client() {
    let (fmu, _) = packed();
    let dir = tempfile::tempdir().unwrap();
    let mut service = common::Served::start("fmumaster");
    let embedded = master(fmu, &dir.path().join("embedded.json"), "embedded", &service.prefix);
    let served = master(fmu, &dir.path().join("service.json"), "service", &service.prefix);

    // The Rust host client, fed the inputs the FMPy master fed the FMU.
    let mut client =
        HostClient::connect(&service.prefix, ClientOptions { max_agents: 16, ..Default::default() }).unwrap();
    client.wait_for_service(Duration::from_secs(10)).unwrap();
    let mut lanes = [Lane::default(); MAX_LANES];
    for (l, j) in lanes.iter_mut().zip(embedded["lanes"].as_array().unwrap()) {
        *l = Lane {
            id: j["id"].as_i64().unwrap() as i32,
            kind: j["kind"].as_u64().unwrap() as u32,
            merges_into: j["merges_into"].as_i64().unwrap() as i32,
            center_d_m: j["center"].as_f64().unwrap(),
            width_m: j["width"].as_f64().unwrap(),
            start_s_m: j["start"].as_f64().unwrap_or(0.0),
            end_s_m: j["end"].as_f64().unwrap_or(f64::INFINITY),
            reserved: 0,
        };
    }
    let steps = embedded["steps"].as_array().unwrap();
    let mut decided = std::collections::BTreeSet::new();
    for (k, (e, s)) in steps.iter().zip(served["steps"].as_array().unwrap()).enumerate() {
        assert_eq!(e["step_status"], 0, "embedded step {k}");
        assert_eq!(s["step_status"], 0, "service step {k} fell back");
        assert_eq!(e["agents"], s["agents"], "step {k}: the two runs diverged");
        for field in ["acceleration", "decision", "status", "merger_id"] {
            assert_eq!(e[field], s[field], "step {k}: {field}");
        }
        for p in 0..4 {
            assert_eq!(f64s(&e["probabilities"][p]), f64s(&s["probabilities"][p]), "step {k}");
        }
        assert_eq!(f64s(&e["acceleration"]), f64s(&s["acceleration"]), "step {k}");
        let agents = common::agents_from_json(&e["agents"]);
        let header = SnapshotHeader {
            lane_count: 2,
            sequence: k as u64,
            time_s: e["t"].as_f64().unwrap(),
            dt_s: e["dt"].as_f64().unwrap(),
            lanes,
            ..Default::default()
        };
        let response = client.step(&header, &agents, Instant::now() + Duration::from_secs(1)).unwrap();
        let mut commands = response.agents().iter();
        for (i, a) in agents.iter().enumerate() {
            if a.flags & 1 == 0 {
                assert_eq!(e["status"][i], STATUS_NOT_SERVED);
                continue;
            }
            let c = commands.next().unwrap();
            assert_eq!(e["acceleration"][i].as_f64().unwrap().to_bits(), c.accel_mps2.to_bits(), "step {k} agent {i}");
            assert_eq!(e["decision"][i], c.decision, "step {k} agent {i}");
            for p in 0..4 {
                assert_eq!(e["probabilities"][p][i].as_f64().unwrap().to_bits(), c.probabilities[p].to_bits());
            }
            decided.insert(c.decision);
        }
    }
    assert!(decided.len() >= 2, "the scene should make lag decisions: {decided:?}");
    drop(client);
    assert!(service.stop().success());
}
