//! After warm-up, a lag decision, its execution, an IDM step and a whole
//! service step allocate nothing, and a host-client step and the service
//! endpoint's receive-step-respond allocate only the one block iceoryx2
//! 0.10 allocates per loaned sample: a counting global allocator proves it.

use crate::common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use mrldm::dynamics::{integrate, ExecutionState, FollowingInput, LeaderGap, MergerView};
use mrldm::lag::{GameState, Kinematics, LagDecision, MergerSpacing};
use mrldm::profile::Profile;

struct Counting;

// Both per thread: the tests of this file run in parallel, and each counts
// only what its own thread allocates while it counts (a shared counter
// would add another test's allocations to this one's).
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
    /// Bytes allocated minus bytes freed while counting.
    static NET_BYTES: Cell<isize> = const { Cell::new(0) };
}

/// Set in a process of its own (see
/// `a_threaded_service_step_allocates_nothing_on_any_thread`): then every
/// thread's allocations count, the workers' included.
static COUNT_EVERY_THREAD: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
static EVERY_THREAD_ALLOCATIONS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

fn count_one(grown: isize) {
    if COUNT_EVERY_THREAD.load(std::sync::atomic::Ordering::Relaxed) {
        EVERY_THREAD_ALLOCATIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    }
    if COUNTING.with(|c| c.get()) {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        NET_BYTES.with(|n| n.set(n.get() + grown));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one(layout.size() as isize);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if COUNTING.with(|c| c.get()) {
            NET_BYTES.with(|n| n.set(n.get() - layout.size() as isize));
        }
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one(new_size as isize - layout.size() as isize);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn counted<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.with(|n| n.get());
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.with(|n| n.get()) - before)
}

#[test]
fn decision_execution_and_idm_do_not_allocate() {
    let profile = Profile::builtin("aggressive").unwrap();
    let (model, executor) = profile.prepare().unwrap();
    let spacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };
    let mut decision = LagDecision::new(9, 3);
    let mut exec = ExecutionState::default();
    let mut lag = Kinematics { s: 0.0, d: 0.0, v: 25.0 };
    let merger = Kinematics { s: 30.0, d: -3.5, v: 21.0 };
    let leader = Kinematics { s: 90.0, d: 0.0, v: 25.0 };

    let mut step = |lag: &mut Kinematics, k: usize| {
        let merger = Kinematics { s: merger.s + 21.0 * 0.1 * k as f64, ..merger };
        let leader = Kinematics { s: leader.s + 25.0 * 0.1 * k as f64, ..leader };
        let state = GameState { lag: *lag, merger, leader: Some(leader), ramp_end_s: 400.0 };
        let out = decision.step(&model, &state, &spacing, 0.1).unwrap();
        let input = FollowingInput {
            v_mps: lag.v,
            leader: Some(LeaderGap { gap_m: leader.s - 4.8 - lag.s, v_mps: leader.v }),
            merger: Some(MergerView {
                gap_m: merger.s - 4.8 - lag.s,
                v_mps: merger.v,
                dy_m: 3.5,
                dx_ramp_m: 400.0 - merger.s,
                room_ahead_m: Some(leader.s - 4.8 - merger.s),
            }),
        };
        let a = executor.acceleration(&mut exec, out.action, &input);
        (lag.s, lag.v) = integrate(lag.s, lag.v, a, 0.1);
        a
    };
    for k in 0..10 {
        step(&mut lag, k);
    }
    let (sum, allocations) = counted(|| (10..200).map(|k| step(&mut lag, k)).sum::<f64>());
    assert!(sum.is_finite());
    assert_eq!(allocations, 0, "the model step allocated {allocations} times");
    // The counter itself works: a Vec allocates.
    let (_, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert!(n >= 1);
}

/// The stepper's memory per agent of capacity (docs/SERVICE.md quotes it):
/// what `Stepper::new` and 300 steps of the synthetic scene leave allocated
/// grows by the same bytes per agent from size to size (a few KB are fixed:
/// the road's cache), and the steps add nothing.
#[test]
fn a_steppers_memory_is_linear_in_its_capacity() {
    use mrldm::bench::synthetic::SyntheticScene;
    use mrldm::service::{ServiceConfig, Stepper};

    let config = ServiceConfig::default();
    let mut created_at = Vec::new();
    let sizes = [1000usize, 4000, 16000];
    for n in sizes {
        let mut scene = SyntheticScene::new(n);
        let before = NET_BYTES.with(|b| b.get());
        let (stepper, _) = counted(|| Stepper::new(n, &config.profiles, 1).unwrap());
        let created = NET_BYTES.with(|b| b.get()) - before;
        let mut stepper = stepper;
        let (lags, allocations) = counted(|| {
            let mut lags = 0;
            for _ in 0..300 {
                scene.advance();
                lags += stepper.step(&scene.header, &scene.agents).1.iter().filter(|c| c.decision != 0).count();
            }
            lags
        });
        assert!(lags > 300 * n / 20, "{n} agents: the scene should have lags ({lags} lag steps)");
        assert_eq!(allocations, 0, "{n} agents: 300 steps allocated {allocations} times");
        created_at.push(created as f64);
    }
    // Bytes per agent between consecutive sizes, and what is left fixed.
    let per_agent: Vec<f64> =
        (1..sizes.len()).map(|k| (created_at[k] - created_at[k - 1]) / (sizes[k] - sizes[k - 1]) as f64).collect();
    let fixed = created_at[0] - per_agent[0] * sizes[0] as f64;
    println!(
        "stepper memory per agent of capacity from 1000 to 4000 to 16000: {per_agent:.0?} bytes, fixed {fixed:.0}"
    );
    for b in &per_agent {
        assert!((b - per_agent[0]).abs() < 8.0 && *b < 750.0, "bytes per agent: {per_agent:?}");
    }
    assert!(fixed.abs() < 64.0 * 1024.0, "fixed bytes: {fixed}");
}

#[test]
fn a_service_step_does_not_allocate_after_warm_up() {
    use mrldm::mock::traffic::{RoadLayout, Traffic, TrafficConfig};
    use mrldm::service::{ServiceConfig, Stepper};
    use mrldm_wire::{SnapshotHeader, PROTOCOL_VERSION};

    let config = ServiceConfig::default();
    let mut stepper = Stepper::new(256, &config.profiles, 1).unwrap();
    let layout = RoadLayout::default();
    let mut traffic = Traffic::new(layout, TrafficConfig { max_agents: 60, ..Default::default() });
    let (lanes, lane_count) = layout.lanes();
    // Record 300 steps of real traffic first, so that only the stepper runs counted.
    let mut snapshots = Vec::new();
    for k in 0..300u64 {
        let mut agents = Vec::new();
        traffic.snapshot(&mut agents);
        let header = SnapshotHeader {
            protocol_version: PROTOCOL_VERSION,
            lane_count,
            session: 1,
            sequence: k + 1,
            time_s: k as f64 * 0.1,
            dt_s: 0.1,
            lanes,
        };
        traffic.advance(k as f64 * 0.1, 0.1, None);
        snapshots.push((header, agents));
    }
    let mut lags = 0;
    for (h, a) in &snapshots[..50] {
        stepper.step(h, a);
    }
    let (_, allocations) = counted(|| {
        for (h, a) in &snapshots[50..] {
            let (_, cmds, _) = stepper.step(h, a);
            lags += cmds.iter().filter(|c| c.decision != 0).count();
        }
    });
    assert!(lags > 50, "the run should exercise the lag path ({lags} lag steps)");
    assert_eq!(allocations, 0, "250 service steps allocated {allocations} times");

    // The same steps through the in-process transport.
    use mrldm::engine::in_process::InProcess;
    use mrldm_wire::{Answer, Transport};
    let mut transport = InProcess::new(256, &config.profiles, 1, 1).unwrap();
    for (h, a) in &snapshots[..50] {
        transport.step(h, a, std::time::Instant::now()).unwrap();
    }
    let mut lags = 0;
    let (_, allocations) = counted(|| {
        for (h, a) in &snapshots[50..] {
            let answer = transport.step(h, a, std::time::Instant::now()).unwrap();
            lags += answer.agents().iter().filter(|c| c.decision != 0).count();
        }
    });
    assert!(lags > 50, "the in-process run should exercise the lag path ({lags} lag steps)");
    assert_eq!(allocations, 0, "250 in-process transport steps allocated {allocations} times");
}

#[test]
fn the_service_endpoint_answers_without_allocating_after_warm_up() {
    use mrldm::bench::synthetic::SyntheticScene;
    use mrldm::service::{ServiceConfig, Stepper};
    use mrldm_shm::{ClientOptions, EndpointOptions, HostClient, ServiceEndpoint};
    use mrldm_wire::WaitMode;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    // The service side in this thread (the one counted), a host in another.
    let prefix = format!("mrldmtest_allocsvc_{}", std::process::id());
    let options = EndpointOptions { capacity: 64, wait: WaitMode::Spin, hybrid_spin: Duration::ZERO, force: false };
    let (mut endpoint, _) = ServiceEndpoint::open(&prefix, options).unwrap();
    let mut stepper = Stepper::new(64, &ServiceConfig::default().profiles, 1).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let host = {
        let (prefix, stop) = (prefix.clone(), Arc::clone(&stop));
        std::thread::spawn(move || {
            let mut scene = SyntheticScene::new(40);
            let options = ClientOptions { max_agents: 64, wait: WaitMode::Spin, ..Default::default() };
            let mut client = HostClient::connect(&prefix, options).unwrap();
            client.wait_for_service(Duration::from_secs(20)).unwrap();
            while !stop.load(Ordering::Relaxed) {
                scene.advance();
                let _ = client.step(&scene.header, &scene.agents, Instant::now() + Duration::from_millis(500));
            }
        })
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut serve_one = || loop {
            let received = endpoint.receive_latest();
            if let Some(snapshot) = received.snapshot {
                let agents = snapshot.agents().expect("an honest host");
                let (header, commands, _) = stepper.step(snapshot.header(), agents);
                endpoint.respond(&header, commands).expect("responding");
                return commands.len();
            }
            assert!(received.error.is_none(), "{:?}", received.error);
            std::hint::spin_loop();
        };
        for _ in 0..200 {
            serve_one();
        }
        let (answered, allocations) = counted(|| (0..1000).map(|_| serve_one()).sum::<usize>());
        assert!(answered > 30_000, "only {answered} commands in 1000 steps");
        // As on the host side, iceoryx2 0.10 allocates one block per loaned
        // sample; receiving, checking, stepping and responding add nothing.
        assert!(allocations <= 1000, "1000 service steps allocated {allocations} times (iceoryx2's loan: 1000)");
    }));
    stop.store(true, Ordering::Relaxed);
    host.join().unwrap();
    drop(endpoint);
    let _ = mrldm_shm::channels::release_prefix(&prefix);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

#[test]
fn a_host_client_step_does_not_allocate_after_warm_up() {
    use mrldm::bench::synthetic::SyntheticScene;
    use mrldm_shm::{ClientOptions, HostClient};
    use mrldm_wire::WaitMode;
    use std::time::{Duration, Instant};

    let service = common::Served::start("alloc");
    let prefix = service.prefix.clone();
    let result = std::panic::catch_unwind(|| {
        let mut scene = SyntheticScene::new(40);
        let options = ClientOptions { max_agents: 64, wait: WaitMode::Spin, ..Default::default() };
        let mut client = HostClient::connect(&prefix, options).unwrap();
        client.wait_for_service(Duration::from_secs(20)).unwrap();
        let mut step = |client: &mut HostClient| {
            scene.advance();
            let r = client.step(&scene.header, &scene.agents, Instant::now() + Duration::from_millis(500));
            r.map(|r| r.agents().len()).unwrap_or(0)
        };
        for _ in 0..200 {
            step(&mut client);
        }
        let (answered, allocations) = counted(|| (0..1000).map(|_| step(&mut client)).sum::<usize>());
        assert!(answered > 30_000, "only {answered} commands in 1000 steps");
        // iceoryx2 0.10 allocates one reference-counted block per loaned
        // sample (ChunkMutSharedState::new); mrldm's own code adds nothing.
        assert!(
            allocations <= 1000,
            "1000 host client steps allocated {allocations} times (iceoryx2's loan accounts for 1000)"
        );
    });
    drop(service);
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}

#[test]
fn an_embedded_fmu_step_does_not_allocate_after_warm_up() {
    use mrldm::mock::traffic::{RoadLayout, Traffic, TrafficConfig};
    use mrldm_fmu::fmi3;
    use mrldm_fmu::variables::Mode;
    use mrldm_wire::SnapshotHeader;

    let layout = RoadLayout::default();
    let mut traffic = Traffic::new(layout, TrafficConfig { max_agents: 40, ..Default::default() });
    let (mut lanes, lane_count) = layout.lanes();
    for l in &mut lanes {
        if l.end_s_m.is_nan() {
            l.end_s_m = 0.0;
        }
    }
    let mut snapshots = Vec::new();
    for k in 0..300u64 {
        let mut agents = Vec::new();
        traffic.snapshot(&mut agents);
        snapshots.push((SnapshotHeader { lane_count, lanes, ..Default::default() }, agents));
        traffic.advance(k as f64 * 0.05, 0.05, None);
    }
    let mut fmu = common::fmu::Fmu::initialised(64, Mode::Embedded as i64, "unused", 0.001);
    let mut out = common::fmu::Outputs::default();
    let mut t = 0.0;
    let mut step = |fmu: &mut common::fmu::Fmu, (h, a): &(SnapshotHeader, Vec<mrldm_wire::AgentState>)| {
        assert_eq!(fmu.set_snapshot(h, a), fmi3::OK);
        assert_eq!(fmu.step(t, 0.05), fmi3::OK);
        t += 0.05;
        fmu.outputs_into(&mut out);
        out.decision.iter().filter(|&&d| d != 0).count()
    };
    for s in &snapshots[..50] {
        step(&mut fmu, s);
    }
    let (lags, allocations) = counted(|| snapshots[50..].iter().map(|s| step(&mut fmu, s)).sum::<usize>());
    assert!(lags > 50, "the run should exercise the lag path ({lags} lag steps)");
    assert_eq!(allocations, 0, "250 embedded FMU steps (setters, fmi3DoStep, getters) allocated {allocations} times");
}

/// Set for the child process of `a_threaded_service_step_allocates_nothing_on_any_thread`.
const CHILD: &str = "MRLDM_NO_ALLOC_CHILD";

/// The child of `a_threaded_service_step_allocates_nothing_on_any_thread`:
/// it runs alone in its process, so every allocation counted is a step's.
#[test]
fn threaded_steps_counted_on_every_thread() {
    // Only in that process (it sets the variable): a test run of its own
    // (and the integration tier, which runs the ignored tests) skips it.
    if std::env::var_os(CHILD).is_none() {
        return;
    }
    use mrldm::bench::synthetic::SyntheticScene;
    use mrldm::service::{ServiceConfig, Stepper};
    use std::sync::atomic::Ordering;
    const N: usize = 2000;
    const { assert!(N >= mrldm::engine::stepper::PARALLEL_MIN_AGENTS) };
    let n = N;
    let mut stepper = Stepper::new(n, &ServiceConfig::default().profiles, 1).unwrap();
    stepper.set_threads(3).unwrap();
    let mut scene = SyntheticScene::new(n);
    for _ in 0..100 {
        scene.advance();
        stepper.step(&scene.header, &scene.agents);
    }
    // The scene's own advance allocates nothing either, but is kept out.
    let mut snapshots = Vec::new();
    for _ in 0..100 {
        scene.advance();
        snapshots.push((scene.header, scene.agents.clone()));
    }
    let mut lags = 0;
    COUNT_EVERY_THREAD.store(true, Ordering::SeqCst);
    for (h, a) in &snapshots {
        let (_, cmds, _) = stepper.step(h, a);
        lags += cmds.iter().filter(|c| c.decision != 0).count();
    }
    COUNT_EVERY_THREAD.store(false, Ordering::SeqCst);
    let allocations = EVERY_THREAD_ALLOCATIONS.load(Ordering::SeqCst);
    assert!(lags > 1000, "the lags' games are played ({lags})");
    println!("allocations on every thread: {allocations}");
    assert_eq!(allocations, 0, "100 steps on 3 threads allocated {allocations} times");
}

#[test]
fn a_threaded_service_step_allocates_nothing_on_any_thread() {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "no_alloc::threaded_steps_counted_on_every_thread", "--test-threads=1"])
        .env(CHILD, "1")
        .args(["--nocapture"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("allocations on every thread: 0"), "the child ran the count: {text}");
}
