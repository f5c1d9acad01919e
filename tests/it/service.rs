//! The service and the mock host as separate processes over real shared
//! memory. Every test has its own prefix, so they run in parallel, and a
//! guard kills its processes and removes the prefix's files even when the
//! test fails.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use mrldm::process::ChildGuard;
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{AgentFlags, AgentState, Lane, SnapshotHeader, StepError, WaitMode};
use nix::sys::signal::Signal;

use crate::common::MRLDM as BIN;

/// A test's processes and prefix; cleans up on drop.
struct Rig {
    prefix: String,
    children: Vec<ChildGuard>,
    /// The stderr of each served process, collected as it comes.
    logs: Vec<std::sync::Arc<std::sync::Mutex<String>>>,
    dir: tempfile::TempDir,
}

impl Rig {
    fn new(tag: &str) -> Self {
        let prefix = format!("mrldmtest_{tag}_{}", std::process::id());
        Self { prefix, children: Vec::new(), logs: Vec::new(), dir: tempfile::tempdir().unwrap() }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Starts `mrldm serve` (event wait mode: tests share two cores).
    fn serve(&mut self, extra: &[&str]) -> usize {
        self.serve_waiting("event", extra)
    }

    /// Starts `mrldm serve` with wait mode `mode`.
    fn serve_waiting(&mut self, mode: &str, extra: &[&str]) -> usize {
        let child = Command::new(BIN)
            .args(["serve", "--prefix", &self.prefix, "--wait-mode", mode, "--exit-with-parent"])
            .args(extra)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("mrldm serve starts");
        self.push_with_log(child)
    }

    fn push_with_log(&mut self, child: Child) -> usize {
        let mut child = ChildGuard::new(child);
        let log = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        if let Some(mut err) = child.child_mut().stderr.take() {
            let sink = std::sync::Arc::clone(&log);
            std::thread::spawn(move || {
                let mut buf = [0u8; 4096];
                while let Ok(n) = err.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    sink.lock().unwrap().push_str(&String::from_utf8_lossy(&buf[..n]));
                }
            });
        }
        self.children.push(child);
        while self.logs.len() < self.children.len() - 1 {
            self.logs.push(Default::default());
        }
        self.logs.push(log);
        self.children.len() - 1
    }

    /// Waits until process `i` has logged `needle`.
    fn wait_for_log(&self, i: usize, needle: &str, limit: Duration) {
        let end = Instant::now() + limit;
        while !self.log(i).contains(needle) {
            assert!(Instant::now() < end, "no {needle:?} within {limit:?} in:\n{}", self.log(i));
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn log(&self, i: usize) -> String {
        self.logs.get(i).map(|l| l.lock().unwrap().clone()).unwrap_or_default()
    }

    /// Starts `mrldm mock-host` with a summary file.
    fn host(&mut self, summary: &Path, extra: &[&str]) -> usize {
        self.host_waiting("event", summary, extra)
    }

    /// Starts the mock host with wait mode `mode` and a generous deadline.
    fn host_waiting(&mut self, mode: &str, summary: &Path, extra: &[&str]) -> usize {
        let child = Command::new(BIN)
            .args(["mock-host", "--prefix", &self.prefix, "--wait-mode", mode, "--deadline-us", "200000"])
            .arg("--summary")
            .arg(summary)
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("mrldm mock-host starts");
        self.children.push(ChildGuard::new(child));
        self.logs.push(Default::default());
        self.children.len() - 1
    }

    fn wait(&mut self, i: usize, limit: Duration) -> ExitStatus {
        let status = self.children[i].wait_for(limit).unwrap();
        status.unwrap_or_else(|| panic!("process {i} did not exit within {limit:?}"))
    }

    fn signal(&mut self, i: usize, signal: Signal) {
        self.children[i].signal(signal).unwrap();
    }

    fn shm_files(&self) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
                    .filter(|n| n.starts_with(&format!("{}_", self.prefix)))
                    .collect()
            })
            .unwrap_or_default()
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        for c in &mut self.children {
            let _ = c.kill();
        }
        // Whatever the killed processes left: their nodes, then the prefix.
        if let Ok(node) = mrldm_shm::channels::node(&self.prefix, "mrldm-test-cleanup") {
            mrldm_shm::channels::cleanup_dead_nodes(&node);
        }
        let _ = mrldm_shm::channels::release_prefix(&self.prefix);
        for f in self.shm_files() {
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(f));
        }
    }
}

fn summary(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn n(v: &serde_json::Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or_else(|| panic!("{key} missing in {v}"))
}

#[test]
fn full_merge_run_is_safe_and_shows_every_decision() {
    let mut rig = Rig::new("full");
    let serve = rig.serve(&[]);
    let out = rig.path("summary.json");
    let host = rig.host(&out, &["--steps", "1500", "--agents", "40", "--seed", "2"]);
    assert!(rig.wait(host, Duration::from_secs(120)).success());
    let s = summary(&out);
    assert_eq!(n(&s, "steps"), 1500);
    assert_eq!(n(&s, "responses"), 1500, "{s}");
    assert_eq!(n(&s, "mismatched_responses"), 0);
    assert_eq!(n(&s, "collisions"), 0, "{s}");
    assert!(n(&s, "merged") >= 5, "{s}");
    assert!(n(&s, "mergers_with_lag_candidate") >= 5);
    assert_eq!(n(&s, "mergers_with_lag_decision"), n(&s, "mergers_with_lag_candidate"), "{s}");
    for d in ["yield_behind", "yield_ahead", "block", "do_nothing"] {
        assert!(s["decisions"][d].as_u64().unwrap() > 0, "no {d}: {s}");
    }
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(10)).success());
}

#[test]
fn a_killed_host_is_cleaned_up_and_the_next_host_served() {
    let mut rig = Rig::new("hostkill");
    let serve = rig.serve(&[]);
    let first = rig.host(&rig.path("a.json"), &["--steps", "1000000", "--realtime", "--dt", "0.01"]);
    std::thread::sleep(Duration::from_millis(1500));
    rig.signal(first, Signal::SIGKILL);
    rig.wait(first, Duration::from_secs(5));
    // The service itself finds the dead host (before any new host could).
    rig.wait_for_log(serve, "a peer died", Duration::from_secs(5));
    let out = rig.path("b.json");
    let second = rig.host(&out, &["--steps", "300"]);
    assert!(rig.wait(second, Duration::from_secs(60)).success());
    let s = summary(&out);
    assert_eq!(n(&s, "responses"), 300, "{s}");
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(10)).success());
}

fn road_snapshot(sequence: u64) -> (SnapshotHeader, Vec<AgentState>) {
    let mut h =
        SnapshotHeader { lane_count: 2, sequence, time_s: sequence as f64 * 0.1, dt_s: 0.1, ..Default::default() };
    h.lanes[0] = Lane::main(0, 0.0, 3.5);
    h.lanes[1] = Lane::ramp(10, 0, -3.5, 3.5, 0.0, 400.0);
    let car = |id, lane, s, flags| {
        AgentState::new(id, lane, s, 25.0)
            .with_flags(AgentFlags::from_bits_retain(flags))
            .with_d(if lane == 10 { -3.5 } else { 0.0 })
            .with_size(4.8, 1.9)
    };
    (
        h,
        vec![
            car(1, 0, 0.0, AgentFlags::CONTROLLED.bits()),
            car(2, 0, 80.0, AgentFlags::CONTROLLED.bits()),
            car(3, 10, 30.0, AgentFlags::MERGING.bits()),
        ],
    )
}

#[test]
fn a_killed_service_times_out_at_the_deadline_and_a_restarted_one_serves() {
    let mut rig = Rig::new("svckill");
    let serve = rig.serve(&[]);
    let options = ClientOptions { max_agents: 8, wait: WaitMode::Spin, ..Default::default() };
    let mut client = HostClient::connect(&rig.prefix, options).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let deadline = Duration::from_millis(50);
    let mut seq = 0;
    let mut step_within = |client: &mut HostClient, deadline: Duration| {
        seq += 1;
        let (h, a) = road_snapshot(seq);
        let start = Instant::now();
        let r = client.step(&h, &a, start + deadline).map(|r| (r.header().sequence, r.agents().len()));
        (r, start.elapsed(), seq)
    };
    // The service answers (a generous deadline: the other tests of this file
    // load the two cores meanwhile; what is under test is the kill below).
    for _ in 0..5 {
        let (r, _, s) = step_within(&mut client, Duration::from_secs(2));
        assert_eq!(r.unwrap(), (s, 2));
    }
    let mut step = |client: &mut HostClient| step_within(client, deadline);

    rig.signal(serve, Signal::SIGKILL);
    rig.wait(serve, Duration::from_secs(5));
    let (r, took, _) = step(&mut client);
    assert_eq!(r, Err(StepError::Timeout));
    // A blocking client would never return.
    crate::common::DeadlineCheck::new(deadline).check("a step to a killed service", took, true);

    // Once the dead service is cleaned up, the host learns at once that it is gone.
    assert!(!client.check_service());
    let (r, took, _) = step(&mut client);
    assert_eq!(r, Err(StepError::ServiceGone));
    assert!(took < Duration::from_millis(5), "{took:?}");

    let again = rig.serve(&[]);
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (r, _, s) = step_within(&mut client, Duration::from_secs(2));
    assert_eq!(r.unwrap(), (s, 2), "the restarted service answers");
    drop(client);
    rig.signal(again, Signal::SIGTERM);
    assert!(rig.wait(again, Duration::from_secs(10)).success());
}

#[test]
fn every_injected_fault_gets_its_documented_status_and_the_service_stays_up() {
    let mut rig = Rig::new("faults");
    let serve = rig.serve(&["--capacity", "64"]);
    let out = rig.path("faults.json");
    let all = "nan,inf,negative_speed,duplicate_id,over_capacity,time_backwards,repeat_seq,unknown_lane";
    let host = rig.host(&out, &["--steps", "400", "--inject-faults", all]);
    assert!(rig.wait(host, Duration::from_secs(120)).success());
    let s = summary(&out);
    for fault in all.split(',') {
        let f = &s["faults"][fault];
        let injected = f["injected"].as_u64().unwrap_or(0);
        assert!(injected > 0, "{fault} never injected: {s}");
        assert_eq!(f["detected"].as_u64().unwrap(), injected, "{fault}: {s}");
    }
    assert_eq!(n(&s, "collisions"), 0, "{s}");
    // Still up, and still right: a clean run afterwards.
    let out = rig.path("after.json");
    let host = rig.host(&out, &["--steps", "200"]);
    assert!(rig.wait(host, Duration::from_secs(60)).success());
    let s = summary(&out);
    assert_eq!((n(&s, "responses"), n(&s, "faults_reported")), (200, 0), "{s}");
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(10)).success());
    rig.wait_for_log(serve, "bad input answered with fallbacks", Duration::from_secs(5));
}

#[test]
fn sigterm_exits_zero_and_leaves_no_shared_memory() {
    let mut rig = Rig::new("term");
    let serve = rig.serve(&[]);
    let host = rig.host(&rig.path("s.json"), &["--steps", "50"]);
    assert!(rig.wait(host, Duration::from_secs(60)).success());
    assert!(!rig.shm_files().is_empty(), "the service should hold shared memory while it runs");
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(10)).success());
    assert_eq!(rig.shm_files(), Vec::<String>::new());
}

#[test]
fn services_under_different_prefixes_run_side_by_side() {
    let mut a = Rig::new("sidea");
    let mut b = Rig::new("sideb");
    let (sa, sb) = (a.serve(&[]), b.serve(&[]));
    let (oa, ob) = (a.path("a.json"), b.path("b.json"));
    let (ha, hb) = (a.host(&oa, &["--steps", "300", "--seed", "1"]), b.host(&ob, &["--steps", "300", "--seed", "9"]));
    assert!(a.wait(ha, Duration::from_secs(60)).success());
    assert!(b.wait(hb, Duration::from_secs(60)).success());
    assert_eq!(n(&summary(&oa), "responses"), 300);
    assert_eq!(n(&summary(&ob), "responses"), 300);
    // SIGINT and SIGTERM both stop a service cleanly.
    a.signal(sa, Signal::SIGINT);
    b.signal(sb, Signal::SIGTERM);
    assert!(a.wait(sa, Duration::from_secs(10)).success());
    assert!(b.wait(sb, Duration::from_secs(10)).success());
    assert!(a.shm_files().is_empty() && b.shm_files().is_empty());
}

#[test]
fn a_slow_recording_sink_is_reported_and_sigterm_stops_the_service_in_bounded_time() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let mut rig = Rig::new("slowrec");
    let fifo = rig.path("rec.fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success(), "mkfifo");
    // A sink that reads about 200 kB/s while `reading`, then stalls with the
    // pipe still open, as a stuck disk or consumer would.
    let reading = Arc::new(AtomicBool::new(true));
    let reader = {
        let (fifo, reading) = (fifo.clone(), Arc::clone(&reading));
        std::thread::spawn(move || {
            let mut file = std::fs::File::open(&fifo).unwrap();
            let mut buf = [0u8; 2048];
            while reading.load(Ordering::Relaxed) {
                if matches!(file.read(&mut buf), Ok(0) | Err(_)) {
                    return;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            std::thread::sleep(Duration::from_secs(30));
        })
    };
    let serve = rig.serve(&["--record", fifo.to_str().unwrap(), "--record-buffer-mib", "1"]);
    rig.wait_for_log(serve, "mrldm serve ready", Duration::from_secs(20));
    let out = rig.path("host.json");
    let host = rig.host(&out, &["--steps", "600"]);
    rig.wait_for_log(serve, "recording: the writer is behind", Duration::from_secs(60));
    assert!(rig.wait(host, Duration::from_secs(120)).success());
    assert_eq!(n(&summary(&out), "steps"), 600);
    // The sink stalls for good; SIGTERM still stops the service, saying
    // what the recording lacks.
    reading.store(false, Ordering::Relaxed);
    let asked = Instant::now();
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(20)).success());
    let took = asked.elapsed();
    assert!(took < Duration::from_secs(9), "SIGTERM took {took:?} with a stalled recording");
    let log = rig.log(serve);
    assert!(log.contains("recording stopped: the writer did not finish within 5 s"), "{log}");
    drop(reader);
}

#[test]
fn a_second_service_on_a_prefix_is_refused_unless_forced() {
    let mut rig = Rig::new("second");
    let first = rig.serve(&[]);
    rig.wait_for_log(first, "mrldm serve ready", Duration::from_secs(20));
    let second = rig.serve(&["--seed", "7"]);
    assert!(!rig.wait(second, Duration::from_secs(20)).success(), "a second service started");
    let log = rig.log(second);
    assert!(log.contains("already has a service answering (1 live)") && log.contains("--force"), "{log}");
    // The first one still serves, alone: one answer per snapshot.
    let out = rig.path("alone.json");
    let host = rig.host(&out, &["--steps", "100"]);
    assert!(rig.wait(host, Duration::from_secs(60)).success());
    assert_eq!(n(&summary(&out), "responses"), 100);
    // --force starts it anyway.
    let forced = rig.serve(&["--force"]);
    rig.wait_for_log(forced, "mrldm serve ready", Duration::from_secs(20));
    for i in [forced, first] {
        rig.signal(i, Signal::SIGTERM);
        assert!(rig.wait(i, Duration::from_secs(10)).success());
    }
    assert_eq!(rig.shm_files(), Vec::<String>::new());
}

#[test]
fn a_new_service_cleans_up_after_a_crashed_one() {
    let mut rig = Rig::new("stale");
    let first = rig.serve(&[]);
    rig.wait_for_log(first, "mrldm serve ready", Duration::from_secs(20));
    rig.signal(first, Signal::SIGKILL);
    rig.wait(first, Duration::from_secs(5));
    assert!(!rig.shm_files().is_empty(), "a killed service leaves its shared memory");
    let second = rig.serve(&[]);
    rig.wait_for_log(second, "removed stale resources", Duration::from_secs(20));
    rig.signal(second, Signal::SIGTERM);
    assert!(rig.wait(second, Duration::from_secs(10)).success());
    assert_eq!(rig.shm_files(), Vec::<String>::new());
}

/// `mrldm demo ARGS --out DIR`, which must succeed; its standard output.
fn demo(args: &[&str], dir: &std::path::Path) -> String {
    let out = Command::new(BIN)
        .arg("demo")
        .args(args)
        .arg("--out")
        .arg(dir)
        .stdin(Stdio::null())
        .output()
        .expect("mrldm demo runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    text
}

/// The corridor: every ramp's mergers meet lags that decide, on the left
/// and in the weave too, and the weave's exit is used.
#[test]
fn the_demo_corridor_serves_every_ramp_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let text = demo(&["--scene", "corridor", "--steps", "1500", "--seed", "3"], dir.path());
    assert!(text.contains("merged by ramp: ramp 100: "), "{text}");
    let s = summary(&dir.path().join("demo_summary.json"));
    assert_eq!(n(&s, "collisions"), 0, "{s}");
    assert!(n(&s, "exited") >= 1, "{s}");
    let by_ramp = s["merged_by_ramp"].as_object().unwrap();
    assert_eq!(by_ramp.keys().map(String::as_str).collect::<Vec<_>>(), ["100", "101", "102"], "{s}");
    assert!(by_ramp.values().all(|v| v.as_u64().unwrap() >= 3), "{s}");
    // Per ramp, the kinds of decision its mergers' lags took.
    let mut rows = csv::Reader::from_path(dir.path().join("demo.csv")).unwrap();
    let head = rows.headers().unwrap().clone();
    let col = |name: &str| head.iter().position(|h| h == name).unwrap();
    let (id, kind, lane, decision, merger) = (col("id"), col("kind"), col("lane"), col("decision"), col("merger_id"));
    let mut ramp_of = std::collections::HashMap::new();
    let mut decided: std::collections::BTreeMap<String, std::collections::BTreeSet<String>> = Default::default();
    for r in rows.records() {
        let r = r.unwrap();
        if &r[kind] == "merger" {
            ramp_of.insert(r[id].to_string(), r[lane].to_string());
        }
        if let Some(ramp) = (!r[decision].is_empty()).then(|| ramp_of.get(&r[merger])).flatten() {
            decided.entry(ramp.clone()).or_default().insert(r[decision].to_string());
        }
    }
    for ramp in ["100", "101", "102"] {
        assert!(decided.get(ramp).is_some_and(|d| d.len() >= 2), "ramp {ramp}: {decided:?}");
    }
    let png = std::fs::read(dir.path().join("demo.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
}

#[test]
fn demo_runs_a_service_and_a_host_and_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let text = demo(&["--steps", "400"], dir.path());
    assert!(text.contains("started mrldm serve under prefix"), "{text}");
    let prefix = text.split_whitespace().skip_while(|w| *w != "prefix").nth(1).unwrap().to_string();
    let png = std::fs::read(dir.path().join("demo.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    let s = summary(&dir.path().join("demo_summary.json"));
    // The demo's 5 ms deadline is missed now and then on a loaded machine
    // (tests run in parallel, in debug builds; how often is the machine's,
    // not the demo's): every step is answered or timed out, and answered
    // at all.
    assert_eq!((n(&s, "steps"), n(&s, "responses") + n(&s, "timeouts"), n(&s, "collisions")), (400, 400, 0), "{s}");
    assert!(n(&s, "responses") > 0, "{s}");
    let csv = std::fs::read_to_string(dir.path().join("demo.csv")).unwrap();
    assert!(csv.lines().count() > 400 * 10);
    assert!(std::fs::read_to_string(dir.path().join("serve.log")).unwrap().contains("released the prefix"));

    // The run's trajectories become interaction data, and can be labelled.
    let data = dir.path().join("data.csv");
    let o = Command::new(BIN)
        .args(["data", "extract"])
        .arg(dir.path().join("demo.csv"))
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&data).unwrap();
    assert!(text.starts_with("interaction_id,t,lag_s,"));
    assert!(text.lines().count() > 100, "only {} rows of interactions", text.lines().count());
    let labels = dir.path().join("labels.csv");
    let o = Command::new(BIN).args(["data", "label"]).arg(&data).arg("--out").arg(&labels).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(&format!("{prefix}_")))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn bench_measures_the_service_beside_the_raw_ping_pong() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("bench.json");
    let png = dir.path().join("bench.png");
    let out = Command::new(BIN)
        .args(["bench", "--agents", "5,50", "--steps", "300", "--mode", "event", "--deadline-us", "200000", "--json"])
        .arg(&json)
        .arg("--plot")
        .arg(&png)
        .stdin(Stdio::null())
        .output()
        .expect("mrldm bench runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert!(v["machine"]["cores"].as_u64().unwrap() >= 1);
    let runs = v["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for (r, agents) in runs.iter().zip([5, 50]) {
        assert_eq!((r["agents"].as_u64().unwrap(), r["steps"].as_u64().unwrap()), (agents, 300));
        for side in ["service", "raw"] {
            let p = &r[side];
            let (p50, p99, max) =
                (p["p50_ns"].as_u64().unwrap(), p["p99_ns"].as_u64().unwrap(), p["max_ns"].as_u64().unwrap());
            assert!(0 < p50 && p50 <= p99 && p99 <= max, "{side}: {p}");
            for key in ["p90_ns", "p999_ns", "p9999_ns", "deadline_misses"] {
                assert!(p[key].is_u64(), "{side}.{key}");
            }
        }
        assert!(r["compute_p50_ns"].as_u64().unwrap() > 0);
    }
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
}

#[test]
fn a_recorded_session_replays_bit_for_bit_and_damage_is_reported() {
    use mrldm::service::record;
    let mut rig = Rig::new("record");
    let file = rig.path("session.bin");
    let serve = rig.serve(&["--record", file.to_str().unwrap(), "--seed", "7"]);
    let host = rig.host(&rig.path("s.json"), &["--steps", "300", "--inject-faults", "nan,repeat_seq,time_backwards"]);
    assert!(rig.wait(host, Duration::from_secs(60)).success());
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(10)).success());
    rig.wait_for_log(serve, "recording finished written=300 dropped=0", Duration::from_secs(5));

    let replay = |path: &Path| Command::new(BIN).arg("replay").arg(path).output().unwrap();
    let csv = rig.path("session.csv");
    let o = Command::new(BIN).arg("replay").arg(&file).arg("--csv").arg(&csv).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("300 steps replayed, all responses identical"));
    assert!(std::fs::read_to_string(&csv).unwrap().lines().count() > 300);

    // One changed acceleration is found, with its step, agent and field.
    let record::Recording { header, mut records, .. } = record::read(&file).unwrap();
    let (step, agent) = (records.len() / 2, records[records.len() / 2].commands[0].id);
    records[step].commands[0].accel_mps2 += 1e-9;
    let tampered = rig.path("tampered.bin");
    record::write(&tampered, &header, &records).unwrap();
    let o = replay(&tampered);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("step {step}")) && err.contains(&format!("agent {agent}")) && err.contains("accel_mps2"),
        "{err}"
    );

    // A missing step (as a lossy recording has) is named as a gap, not as a
    // divergence.
    let mut gapped = records.clone();
    gapped[step].commands[0].accel_mps2 -= 1e-9;
    gapped.drain(100..103);
    let with_gap = rig.path("gap.bin");
    record::write(&with_gap, &header, &gapped).unwrap();
    let o = replay(&with_gap);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("steps 100 to 102 (3 steps) are missing") && err.contains("100 steps before it"), "{err}");

    // A file cut mid-write (a killed service) replays what is whole and
    // names the torn tail; a flipped bit is named as damage; a foreign file
    // gets a clear error, never a panic.
    let bytes = std::fs::read(&file).unwrap();
    let truncated = rig.path("truncated.bin");
    std::fs::write(&truncated, &bytes[..bytes.len() - 100]).unwrap();
    let o = replay(&truncated);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("299 steps replayed, all responses identical") && out.contains("torn entry 299"), "{out}");
    let flipped = rig.path("flipped.bin");
    let mut damaged = bytes.clone();
    damaged[bytes.len() / 2] ^= 0x10;
    std::fs::write(&flipped, &damaged).unwrap();
    let o = replay(&flipped);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("of the file is damaged: its checksum does not match"), "{err}");
    let foreign = rig.path("foreign.bin");
    std::fs::write(&foreign, b"this is not a recording at all, just some text").unwrap();
    let o = replay(&foreign);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not an mrldm recording") && !err.contains("panicked"), "{err}");
}

#[test]
fn replay_reads_a_long_recording_in_constant_memory() {
    use mrldm::service::{record, ServiceConfig, Stepper};
    // About 50 MB of real service steps: 600 agents, 700 steps.
    let rig = Rig::new("replaymem");
    let file = rig.path("long.bin");
    let config = ServiceConfig::default();
    let seed = 11;
    let mut stepper = Stepper::new(config.capacity, &config.profiles, seed).unwrap();
    let mut scene = mrldm::bench::synthetic::SyntheticScene::new(600);
    let mut records = Vec::new();
    for k in 0..700 {
        scene.advance();
        let (response, commands, _) = stepper.step(&scene.header, &scene.agents);
        let commands = commands.to_vec();
        let (snapshot, agents) = (scene.header, scene.agents.clone());
        records.push(record::Record { step: k, snapshot, agents, response, commands });
    }
    let header = record::RecordHeader {
        magic: record::MAGIC,
        format_version: record::FORMAT_VERSION,
        config_toml: config.to_toml().unwrap(),
        seed,
        ..Default::default()
    };
    record::write(&file, &header, &records).unwrap();
    drop(records);
    let size = std::fs::metadata(&file).unwrap().len();
    assert!(size > 40 << 20, "{size} bytes");
    // The replay's peak resident memory, read while it runs.
    let mut child = Command::new(BIN).arg("replay").arg(&file).stdout(Stdio::piped()).spawn().unwrap();
    let status_file = format!("/proc/{}/status", child.id());
    let mut peak_kb = 0u64;
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if let Ok(text) = std::fs::read_to_string(&status_file) {
            let hwm = text.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().strip_suffix("kB"));
            peak_kb = peak_kb.max(hwm.and_then(|v| v.trim().parse().ok()).unwrap_or(0));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut out = String::new();
    child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
    assert!(status.success() && out.contains("700 steps replayed, all responses identical"), "{out}");
    assert!(peak_kb > 0, "no reading of the replay's memory");
    assert!(peak_kb * 1024 < size / 2, "replay peaked at {peak_kb} kB for a file of {size} bytes");
}

#[test]
fn recording_on_a_loaded_machine_loses_nothing_and_replays_identically() {
    // The service and the host both spinning, and a third process burning a
    // core: the recorder's thread has to fight for CPU.
    let mut rig = Rig::new("recordload");
    let hog = Command::new("sh").args(["-c", "while :; do :; done"]).spawn().expect("sh runs");
    rig.children.push(ChildGuard::new(hog));
    rig.logs.push(Default::default());
    let file = rig.path("loaded.bin");
    let serve = rig.serve_waiting("spin", &["--record", file.to_str().unwrap(), "--capacity", "64"]);
    let host = rig.host_waiting("spin", &rig.path("s.json"), &["--steps", "5000", "--agents", "60"]);
    assert!(rig.wait(host, Duration::from_secs(240)).success());
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(60)).success());
    rig.wait_for_log(serve, "recording finished", Duration::from_secs(5));
    let log = rig.log(serve);
    let answered: u64 = log
        .lines()
        .find(|l| l.contains("stopping"))
        .and_then(|l| l.split("steps=").nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no step count in:\n{log}"));
    // Every answer the host took was answered and recorded (the host may
    // have given up on a few more that the service still answered).
    let took = n(&summary(&rig.path("s.json")), "responses");
    assert!(took > 0 && answered >= took, "the service answered {answered}, the host took {took}:\n{log}");
    assert!(log.contains(&format!("recording finished written={answered} dropped=0")), "{log}");
    let o = Command::new(BIN).arg("replay").arg(&file).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains(&format!("{answered} steps replayed, all responses identical")), "{out}");
}

/// The service's resident memory, kB (Linux).
fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with("VmRSS:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn a_host_numbering_its_steps_from_zero_gets_decisions() {
    let mut rig = Rig::new("seqzero");
    rig.serve(&[]);
    let options = ClientOptions { max_agents: 8, ..Default::default() };
    let mut client = HostClient::connect(&rig.prefix, options).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    for seq in 0..40 {
        let (h, a) = road_snapshot(seq);
        let r = client.step(&h, &a, Instant::now() + Duration::from_secs(2)).unwrap();
        assert_eq!(r.header().status, mrldm_wire::SnapshotStatus::empty().bits(), "sequence {seq}");
        let lag = r.agents()[0];
        assert_eq!(lag.merger_id, 3);
        assert_ne!(lag.decision, mrldm_wire::Decision::None.code(), "sequence {seq}: the lag never decides");
    }
}

#[test]
fn memory_stays_bounded_whatever_ids_held_snapshots_carry() {
    let mut rig = Rig::new("memheld");
    let serve = rig.serve(&["--capacity", "1024"]);
    let pid = rig.children[serve].id();
    let options = ClientOptions { max_agents: 1024, ..Default::default() };
    let mut client = HostClient::connect(&rig.prefix, options).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (road, _) = road_snapshot(1);
    let mut agents: Vec<AgentState> =
        (0..1000).map(|k| AgentState::new(0, 0, 10.0 * k as f64, 20.0).with_flags(AgentFlags::CONTROLLED)).collect();
    let mut next_id = 0u64;
    let mut send = |client: &mut HostClient, h: &SnapshotHeader| {
        for a in agents.iter_mut() {
            next_id += 1;
            a.id = next_id;
        }
        client.step(h, &agents, Instant::now() + Duration::from_secs(5)).map(|r| r.header().status).unwrap()
    };
    // Warm up with sound steps, then measure.
    let mut h = road;
    for seq in 0..20 {
        h.sequence = seq;
        h.time_s = seq as f64 * 0.1;
        send(&mut client, &h);
    }
    let before = rss_kb(pid);
    // 400 x 1000 fresh ids in held snapshots (about 200 MB of per-agent
    // state if they were registered): dt = 0, then a repeated sequence.
    h.dt_s = 0.0;
    for k in 0..200 {
        h.sequence = 100 + k;
        assert_eq!(send(&mut client, &h), mrldm_wire::SnapshotStatus::INVALID_HEADER.bits());
    }
    h.dt_s = 0.1;
    h.sequence = 19;
    for _ in 0..200 {
        assert_eq!(send(&mut client, &h), mrldm_wire::SnapshotStatus::REPEATED_SEQUENCE.bits());
    }
    let after = rss_kb(pid);
    assert!(after < before + 20_000, "the service grew from {before} kB to {after} kB");
    // And a sound step is answered at once.
    h.sequence = 1000;
    h.time_s = 100.0;
    let started = Instant::now();
    assert_eq!(send(&mut client, &h), mrldm_wire::SnapshotStatus::empty().bits());
    assert!(started.elapsed() < Duration::from_secs(1));
}

#[test]
fn a_host_that_outlives_the_service_leaves_no_file_behind() {
    let mut rig = Rig::new("hostlast");
    let serve = rig.serve(&[]);
    let mut client = HostClient::connect(&rig.prefix, ClientOptions::default()).unwrap();
    client.wait_for_service(Duration::from_secs(20)).unwrap();
    let (h, a) = road_snapshot(0);
    client.step(&h, &a, Instant::now() + Duration::from_secs(2)).unwrap();
    rig.signal(serve, Signal::SIGTERM);
    assert!(rig.wait(serve, Duration::from_secs(10)).success());
    assert!(!rig.shm_files().is_empty(), "the host still holds its files");
    drop(client);
    assert_eq!(rig.shm_files(), Vec::<String>::new());
}

#[test]
fn two_hosts_on_one_prefix_are_warned_about() {
    let mut rig = Rig::new("twohosts");
    let serve = rig.serve(&[]);
    let options = ClientOptions { max_agents: 8, ..Default::default() };
    let mut a = HostClient::connect(&rig.prefix, options).unwrap();
    let mut b = HostClient::connect(&rig.prefix, options).unwrap();
    a.wait_for_service(Duration::from_secs(20)).unwrap();
    for seq in 0..6 {
        let (h, agents) = road_snapshot(seq);
        let client = if seq % 2 == 0 { &mut a } else { &mut b };
        let _ = client.step(&h, &agents, Instant::now() + Duration::from_secs(2));
    }
    rig.wait_for_log(serve, "several hosts are using this prefix", Duration::from_secs(5));
}

/// Whether `pid` runs (a zombie does not).
fn running(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.rsplit_once(") ").is_some_and(|(_, rest)| !rest.starts_with('Z')))
        .unwrap_or(false)
}

#[test]
fn exit_with_parent_stops_the_service_when_its_parent_is_killed() {
    use nix::sys::signal::kill;
    use nix::unistd::Pid;
    // A parent (a shell that starts the service, then becomes `sleep`)
    // killed with SIGKILL: the service with --exit-with-parent follows it;
    // the control without the flag outlives it.
    let rig = Rig::new("orphan");
    let start = |flag: &str| {
        let script = format!("\"$0\" serve --prefix {} --wait-mode event {flag} & echo $!; exec sleep 60", rig.prefix);
        let mut parent =
            Command::new("sh").args(["-c", &script, BIN]).stdout(Stdio::piped()).stderr(Stdio::null()).spawn().unwrap();
        let mut line = String::new();
        let mut out = parent.stdout.take().unwrap();
        let mut byte = [0u8; 1];
        while out.read(&mut byte).unwrap() == 1 && byte[0] != b'\n' {
            line.push(byte[0] as char);
        }
        (ChildGuard::new(parent), line.trim().parse::<i32>().unwrap())
    };
    let (mut control_parent, control) = start("");
    std::thread::sleep(Duration::from_millis(500));
    control_parent.kill().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    assert!(running(control), "without the flag the service outlives its parent");
    kill(Pid::from_raw(control), Signal::SIGTERM).unwrap();
    let end = Instant::now() + Duration::from_secs(10);
    while running(control) && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!running(control));

    let (mut parent, service) = start("--exit-with-parent");
    // Serving: its shared memory is there.
    let end = Instant::now() + Duration::from_secs(20);
    while rig.shm_files().is_empty() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!rig.shm_files().is_empty());
    parent.kill().unwrap();
    let end = Instant::now() + Duration::from_secs(10);
    while (running(service) || !rig.shm_files().is_empty()) && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!running(service), "the service outlived its parent");
    assert_eq!(rig.shm_files(), Vec::<String>::new());
}
