//! The highway-env integration (`hosts/highway`, `mrldm-merge-v0`): the
//! frame against highway-env's own lanes, closed-loop episodes against a
//! real `mrldm serve` with highway-env's IDM/MOBIL ego on the ramp, and the
//! IDM fallback while the service is frozen.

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
