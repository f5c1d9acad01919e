//! The highway-env integration (`integrations/highway`, `mrldm-merge-v0`): the
//! frame against highway-env's own lanes, closed-loop episodes against a
//! real `mrldm serve` with highway-env's IDM/MOBIL ego on the ramp, and the
//! IDM fallback while the service is frozen, and the planner benchmark on
//! a few episodes.

use crate::common;

use std::process::Command;

/// The venv's Python on the repository's sources (not an installed copy
/// that may be older), finding this build's `mrldm`.
fn python_cmd() -> Command {
    let root = common::root();
    let pythonpath = ["kits/python", "integrations/highway", "integrations/sumo"]
        .map(|p| root.join(p).display().to_string())
        .join(":");
    let mut c = Command::new(common::python());
    c.env("PYTHONPATH", pythonpath).env("MRLDM_BIN", env!("CARGO_BIN_EXE_mrldm"));
    c
}

fn check(args: &[&str]) -> serde_json::Value {
    let out = common::scratch("highway").join(format!("{}.json", args.join("_").replace('/', "_")));
    let script = common::root().join("tests/python/highway_check.py");
    let run = python_cmd().arg(script).arg(args[0]).arg(&out).args(&args[1..]).output().expect("python runs");
    assert!(run.status.success(), "highway_check.py {args:?} failed:\n{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_frame_matches_highway_envs_lanes_straight_and_ramp_segments() {
    let v = check(&["frame"]);
    assert!(v["rows"].as_u64().unwrap() > 300, "{v}");
    assert!(v["worst"].as_f64().unwrap() < 1e-9, "every sampled point at its lane's wire offset: {v}");
    assert_eq!(v["sine_from"], -10.5, "the straight ramp lies 10.5 m right of the target lane");
    assert_eq!(v["sine_to"], -4.0, "the acceleration lane is the target lane's right neighbour");
    assert_eq!(v["monotone"], true, "the sine segment converges without turning back");
    assert_eq!(v["ramp_end_s"], 310.0);
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn closed_loop_episodes_have_no_collision_decide_as_their_profile_and_repeat() {
    let served = common::Served::start("highway_loop");
    let default = check(&["episodes", &served.prefix, "default", "5"]);
    let aggressive = check(&["episodes", &served.prefix, "aggressive", "5"]);
    for (name, v) in [("default", &default), ("aggressive", &aggressive)] {
        assert_eq!(v["crashes"], 0, "{name}: {v}");
        assert_eq!(v["counts"]["timeouts"], 0, "{name}: {v}");
        assert_eq!(v["counts"]["fallback_vehicle_frames"], 0, "{name}: {v}");
        assert!(v["counts"]["answered"].as_u64().unwrap() > 1000, "{name}: {v}");
    }
    // The same seeds give the same episodes: the lags' wire ids, and so
    // their random streams, follow the order vehicles are first seen.
    let again = check(&["episodes", &served.prefix, "default", "5"]);
    for key in ["decisions", "crashes", "merged"] {
        assert_eq!(again[key], default[key], "{key}: {again} against {default}");
    }
    assert_eq!(again["counts"]["answered"], default["counts"]["answered"]);
    let kinds = |v: &serde_json::Value| v["decisions"].as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    assert!(kinds(&default).len() >= 2, "default lags yield ahead and behind: {default}");
    assert!(kinds(&aggressive).contains(&"block".to_string()), "aggressive lags block: {aggressive}");
    assert!(!kinds(&default).contains(&"block".to_string()), "{default}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_frozen_service_means_idm_fallbacks_counted_and_answers_after() {
    let served = common::Served::start("highway_frozen");
    let v = check(&["frozen", &served.prefix, &served.pid().to_string()]);
    let phases = v.as_array().unwrap();
    assert_eq!(phases[0]["fallback_vehicle_frames"], 0, "{v}");
    assert!(phases[1]["timeouts"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(phases[1]["answered"], 0, "{v}");
    assert!(phases[1]["fallback_vehicle_frames"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(phases[2]["timeouts"], 0, "answered again after the thaw: {v}");
    assert!(phases[2]["answered"].as_u64().unwrap() > 0, "{v}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_planner_benchmark_measures_each_pair_on_the_same_seeds_and_repeats() {
    let served = common::Served::start("highway_planners");
    let v = check(&["planners", &served.prefix, "2"]);
    let accepts = &v["accepts"];
    for (gap, want) in [
        ("open road", true),
        ("lead 30 m", true),
        ("lead 10 m", false),
        ("lag 40 m, same speed", true),
        ("lag 40 m, 10 m/s faster", false),
        ("standing, lag 8 m at 5 m/s", false),
    ] {
        assert_eq!(accepts[gap], want, "gap rule, {gap}: {accepts}");
    }
    // highway-env splits a main lane into segments; a lag on the segment
    // before the merger's is its lag all the same: 10 m between centres,
    // 5 m long vehicles, a 5 m gap.
    assert_eq!(v["segments"]["lead"], serde_json::Value::Null, "{}", v["segments"]);
    let lag_gap = v["segments"]["lag"][0].as_f64().expect("the lag on the previous segment is seen");
    assert!((lag_gap - 5.0).abs() < 1e-9, "{}", v["segments"]);
    let episodes = v["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 8, "2 planners x 2 traffics x 2 episodes: {v}");
    for pair in episodes.chunks(2) {
        let seeds: Vec<_> = pair.iter().map(|e| e["seed"].as_u64().unwrap()).collect();
        assert_eq!(seeds, [0, 1], "every pair on the same seeds: {v}");
    }
    assert_eq!(v["same"], true, "a second run gives the same episodes: {v}");
    for e in episodes {
        assert_eq!(e["crashed"], false, "{e}");
        assert_eq!(e["fallbacks"], 0, "every frame answered: {e}");
        let merged = e["merged"].as_bool().unwrap();
        let t = e["time_to_merge_s"].as_f64();
        assert_eq!(merged, t.is_some_and(|t| t > 3.0 && t < 40.0), "time to merge only when merged: {e}");
    }
    let gap_merges = episodes.iter().filter(|e| e["planner"] == "gap" && e["merged"] == true).count();
    assert_eq!(gap_merges, 4, "the gap-acceptance merger merges in every episode here: {v}");
    let blocks = episodes
        .iter()
        .filter(|e| e["traffic"] == "aggressive")
        .any(|e| e["lag_decisions"].as_str().unwrap().contains("block"));
    assert!(blocks, "aggressive lags block in some episode: {v}");
    assert!(episodes.iter().filter(|e| e["traffic"] == "idm").all(|e| e["lag_decisions"] == ""), "{v}");
    assert_eq!(v["summaries"].as_array().unwrap().len(), 4, "{v}");
}

// --- how a script ends, and what its service does then --------------------

fn lifecycle(args: &[&str], out: &std::path::Path) -> std::process::Output {
    let script = common::root().join("tests/python/highway_lifecycle.py");
    python_cmd().arg(script).args(args).arg(out).output().expect("python runs")
}

fn alive(pid: u32) -> bool {
    // A zombie is gone for this purpose: its state is Z.
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| s.rsplit_once(") ").is_some_and(|(_, rest)| !rest.starts_with('Z')))
        .unwrap_or(false)
}

fn shm_files(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter(|n| n.starts_with(&format!("{prefix}_")))
                .collect()
        })
        .unwrap_or_default()
}

/// Waits (at most `limit`) until `done`; whether it came.
fn eventually(limit: std::time::Duration, done: impl Fn() -> bool) -> bool {
    let end = std::time::Instant::now() + limit;
    while std::time::Instant::now() < end {
        if done() {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    done()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_script_that_ends_any_way_takes_its_service_and_shared_memory_with_it() {
    let dir = common::scratch("highway-exit");
    let ways = ["return", "frozen_close", "exception", "sys_exit", "os_exit", "sigint", "sigterm", "sighup", "sigkill"];
    let runs: Vec<_> = ways
        .iter()
        .map(|how| {
            let out = dir.join(format!("{how}.json"));
            let script = common::root().join("tests/python/highway_lifecycle.py");
            let child = python_cmd()
                .arg(script)
                .args(["exit", how])
                .arg(&out)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("python starts");
            (how, out, child)
        })
        .collect();
    for (how, out, child) in runs {
        let mut child = mrldm::process::ChildGuard::new(child);
        // A limit for a hang (a signal the script did not get), not a timing.
        let exited = child.wait_for(std::time::Duration::from_secs(120)).unwrap();
        assert!(exited.is_some(), "{how}: the script did not end");
        let mut stderr = String::new();
        if let Some(mut e) = child.child_mut().stderr.take() {
            std::io::Read::read_to_string(&mut e, &mut stderr).unwrap();
        }
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap_or_default())
            .unwrap_or_else(|_| panic!("{how}: no report: {stderr}"));
        let pid = v["pid"].as_u64().unwrap() as u32;
        let prefix = v["prefix"].as_str().unwrap().to_string();
        // The limit is for a hang, not a timing: the service stops within
        // its 50 ms parent poll and a clean shutdown.
        assert!(eventually(std::time::Duration::from_secs(10), || !alive(pid)), "{how}: service {pid} still runs");
        assert!(
            eventually(std::time::Duration::from_secs(5), || shm_files(&prefix).is_empty()),
            "{how}: left in /dev/shm: {:?}",
            shm_files(&prefix)
        );
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_killed_service_is_warned_about_counted_and_restarted_at_reset() {
    let out = common::scratch("highway-killed").join("killed.json");
    let run = lifecycle(&["killed"], &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(v["during"]["service_lost_frames"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(v["alive_during"], false, "{v}");
    let warnings = v["warnings"].as_array().unwrap();
    assert!(warnings.iter().any(|w| w.as_str().unwrap().contains("IDM until the next reset")), "{v}");
    assert!(warnings.iter().any(|w| w.as_str().unwrap().contains("starting a new service")), "{v}");
    assert_eq!(v["restarts"], 1, "{v}");
    assert_ne!(v["new_pid"], v["first_pid"], "{v}");
    // Answered again after the reset (a frame may still miss its deadline
    // on a loaded machine; none is sent to a dead service).
    assert_eq!(v["after"]["service_lost_frames"], 0, "{v}");
    assert!(v["after"]["answered"].as_u64().unwrap() > 0, "answered again after the reset: {v}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn each_environment_has_its_own_service_unless_shared_on_purpose() {
    let out = common::scratch("highway-two").join("two.json");
    let run = lifecycle(&["two"], &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_ne!(v["prefixes"][0], v["prefixes"][1], "{v}");
    for key in ["own", "shared"] {
        // Closing one environment leaves the other's service alive and
        // answering (a frame may miss its deadline on a loaded machine).
        assert_eq!(v[key]["service_lost_frames"], 0, "{key}: closing one environment stopped the other's service: {v}");
        assert!(v[key]["answered"].as_u64().unwrap() > 0, "{key}: {v}");
    }
    assert_eq!(v["same_service"], true, "{v}");
    let pid = v["shared_pid"].as_u64().unwrap() as u32;
    assert!(eventually(std::time::Duration::from_secs(10), || !alive(pid)), "the last close stops the shared service");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn misuse_gets_a_message_that_says_what_happened() {
    let out = common::scratch("highway-misuse").join("misuse.json");
    let run = lifecycle(&["misuse"], &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(v["after_close"].as_str().unwrap().contains("after close()"), "{v}");
    let bad = v["bad_prefix"].as_str().unwrap();
    assert!(bad.starts_with("ServiceError") && bad.contains("a.b"), "the service's own reason: {bad}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_lag_lag_crash_of_seed_6_is_prevented_and_every_crash_would_count() {
    let out = common::scratch("highway-collision").join("collision.json");
    let run = lifecycle(&["collision"], &out);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    // The benchmark's count is every crashed vehicle but the ego.
    let others = v["crashed_ids"].as_array().unwrap().len() as u64 - u64::from(v["crashed"] == true);
    assert_eq!(v["collisions"].as_u64().unwrap(), others, "{v}");
    assert_eq!(v["collisions"], 0, "commands clipped to highway-env's limits, lane changes seen as they start: {v}");
}
