//! The highway-env integration (`integrations/highway`, `mrldm-merge-v0`): the
//! frame against highway-env's own lanes, closed-loop episodes against a
//! real `mrldm serve` with highway-env's IDM/MOBIL ego on the ramp, and the
//! IDM fallback while the service is frozen, and the planner benchmark on
//! a few episodes.

use crate::common;

use std::process::Command;

fn check(args: &[&str]) -> serde_json::Value {
    let out = common::scratch("highway").join(format!("{}.json", args.join("_").replace('/', "_")));
    let script = common::root().join("tests/python/highway_check.py");
    let run = Command::new(common::python())
        .arg(script)
        .arg(args[0])
        .arg(&out)
        .args(&args[1..])
        .output()
        .expect("python runs");
    assert!(run.status.success(), "highway_check.py {args:?} failed:\n{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap()
}

#[test]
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
