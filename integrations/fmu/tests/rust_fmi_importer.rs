//! A second, independent importer: the `fmi` crate (rust-fmi) parses the
//! packed FMU's model description with its own schema, loads every FMI 3.0
//! function of the shared object with its own bindings, and co-simulates a
//! merge in embedded mode; the outputs match the service's stepper bit for
//! bit.

use fmi::fmi3::import::Fmi3Import;
use fmi::fmi3::{CoSimulation, Common, Fmi3Model, GetSet};
use fmi::traits::FmiImport;
use mrldm_engine::{ServiceConfig, Stepper};
use mrldm_fmu::variables::{vr, Mode, INSTANTIATION_TOKEN};
use mrldm_wire::{AgentFlags, AgentState, Lane, SnapshotHeader, MAX_LANES, PROTOCOL_VERSION};

/// The cdylib of this package, which cargo builds beside the test binaries
/// (`target/<profile>/deps`; a `cargo build` also copies it one level up).
fn shared_object() -> std::path::PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    let candidates = [deps.join("libmrldm_fmu.so"), deps.parent().unwrap().join("libmrldm_fmu.so")];
    let so = candidates.iter().find(|p| p.exists());
    so.unwrap_or_else(|| panic!("libmrldm_fmu.so not built: looked at {candidates:?}")).clone()
}

/// Longer than 80 lines: one importer session, call by call, as the FMI
/// state machine orders them.
#[test]
#[allow(clippy::too_many_lines)]
fn rust_fmi_imports_the_fmu_and_steps_it_like_the_stepper() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = dir.path().join("mrldm.fmu");
    mrldm_fmu::pack::pack(&shared_object(), &fmu).unwrap();
    let import: Fmi3Import = fmi::import::from_path(&fmu).unwrap();
    let md = import.model_description();
    assert_eq!(md.instantiation_token, INSTANTIATION_TOKEN);
    assert_eq!(md.fmi_version, "3.0");

    let mut inst = import.instantiate_cs("rust-fmi", false, true, false, false, &[]).unwrap();
    let cap = 4usize;
    inst.enter_configuration_mode().unwrap();
    inst.set_uint32(&[vr::CAPACITY], &[cap as u32]).unwrap();
    inst.exit_configuration_mode().unwrap();
    inst.set_int64(&[vr::MODE], &[Mode::Embedded as i64]).unwrap();
    inst.enter_initialization_mode(None, 0.0, None).unwrap();
    inst.exit_initialization_mode().unwrap();

    let mut lanes = [Lane::default(); MAX_LANES];
    lanes[0] = Lane::main(0, 0.0, 3.5);
    lanes[1] = Lane::ramp(1, 0, -3.5, 3.5, 0.0, 250.0);
    inst.set_uint32(&[vr::LANE_COUNT], &[2]).unwrap();
    inst.set_int32(&[vr::LANE_ID], &lanes.map(|l| l.id)).unwrap();
    inst.set_int32(&[vr::LANE_MERGES_INTO], &lanes.map(|l| l.merges_into)).unwrap();
    inst.set_int64(&[vr::LANE_KIND], &lanes.map(|l| i64::from(l.kind))).unwrap();
    inst.set_float64(&[vr::LANE_CENTER_D], &lanes.map(|l| l.center_d_m)).unwrap();
    inst.set_float64(&[vr::LANE_START_S], &lanes.map(|l| l.start_s_m)).unwrap();
    inst.set_float64(&[vr::LANE_END_S], &lanes.map(|l| l.end_s_m)).unwrap();
    inst.set_float64(&[vr::LANE_WIDTH], &[3.5; MAX_LANES]).unwrap();

    let mut agents = vec![
        AgentState::new(1, 0, 120.0, 24.0).with_flags(AgentFlags::CONTROLLED).with_size(4.6, 1.8),
        AgentState::new(2, 0, 95.0, 25.0).with_flags(AgentFlags::CONTROLLED).with_profile(3).with_size(4.6, 1.8),
        AgentState::new(9, 1, 110.0, 21.0).with_flags(AgentFlags::MERGING).with_d(-3.5).with_size(4.4, 1.8),
    ];
    let config = ServiceConfig::default();
    let mut stepper = Stepper::new(cap, &config.profiles, 0).unwrap();
    let header = SnapshotHeader {
        protocol_version: PROTOCOL_VERSION,
        lane_count: 2,
        session: 1,
        dt_s: 0.05,
        lanes,
        ..Default::default()
    };
    let (mut acc, mut dec) = (vec![0.0; cap], vec![0i64; cap]);
    let mut lag_steps = 0;
    for k in 0..80u64 {
        let t = k as f64 * 0.05;
        let pad = |f: &dyn Fn(&AgentState) -> f64, fill: f64| {
            let mut v: Vec<f64> = agents.iter().map(f).collect();
            v.resize(cap, fill);
            v
        };
        inst.set_uint32(&[vr::AGENT_COUNT], &[agents.len() as u32]).unwrap();
        let mut ids: Vec<u64> = agents.iter().map(|a| a.id).collect();
        ids.resize(cap, 0);
        inst.set_uint64(&[vr::ID], &ids).unwrap();
        let mut ints: Vec<i32> = agents.iter().map(|a| a.lane).collect();
        ints.resize(cap, 0);
        inst.set_int32(&[vr::LANE], &ints).unwrap();
        let mut flags: Vec<u32> = agents.iter().map(|a| a.flags).collect();
        flags.resize(cap, 0);
        let mut profiles: Vec<u32> = agents.iter().map(|a| a.profile).collect();
        profiles.resize(cap, 0);
        inst.set_uint32(&[vr::FLAGS, vr::PROFILE], &[flags, profiles].concat()).unwrap();
        let values = [
            pad(&|a| a.s_m, 0.0),
            pad(&|a| a.d_m, 0.0),
            pad(&|a| a.v_mps, 0.0),
            pad(&|a| a.a_mps2, 0.0),
            pad(&|a| a.length_m, 1.0),
            pad(&|a| a.width_m, 1.0),
        ]
        .concat();
        inst.set_float64(&[vr::S, vr::D, vr::V, vr::A, vr::LENGTH, vr::WIDTH], &values).unwrap();
        let (mut e, mut term, mut early, mut last) = (false, false, false, 0.0);
        inst.do_step(t, 0.05, true, &mut e, &mut term, &mut early, &mut last).unwrap();
        assert!((last - (t + 0.05)).abs() < 1e-12);
        inst.get_float64(&[vr::ACCELERATION], &mut acc).unwrap();
        inst.get_int64(&[vr::DECISION], &mut dec).unwrap();

        let h = SnapshotHeader { sequence: k, time_s: t, ..header };
        let (_, commands, _) = stepper.step(&h, &agents);
        let mut c = commands.iter();
        for (i, a) in agents.iter_mut().enumerate() {
            if a.agent_flags().contains(AgentFlags::CONTROLLED) {
                let cmd = c.next().unwrap();
                assert_eq!(acc[i].to_bits(), cmd.accel_mps2.to_bits(), "step {k} agent {i}");
                assert_eq!(dec[i], i64::from(cmd.decision));
                lag_steps += usize::from(cmd.decision != 0);
                a.a_mps2 = acc[i];
                let v = (a.v_mps + acc[i] * 0.05).max(0.0);
                a.s_m += 0.5 * (a.v_mps + v) * 0.05;
                a.v_mps = v;
            } else {
                a.s_m += a.v_mps * 0.05;
                if t > 1.0 {
                    a.d_m = (a.d_m + 0.05).min(0.0);
                    if a.d_m > -1.75 {
                        a.lane = 0;
                    }
                }
            }
        }
    }
    assert!(lag_steps > 10, "the scene should make lags decide ({lag_steps} lag steps)");
    inst.terminate().unwrap();
}
