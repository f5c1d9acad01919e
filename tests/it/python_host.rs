//! The Python host kit: its ctypes structures have the Rust layout, and the
//! example host drives a real `mrldm serve` for a few hundred steps.
//!
//! Python comes from the test venv (`common::python`).

use crate::common;

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn python() -> &'static PathBuf {
    common::python()
}

/// `call` (a function of the kit, such as `layout()`) as the kit returns
/// it, through JSON.
fn kit<T: serde::de::DeserializeOwned>(call: &str) -> T {
    let script = format!("import json, mrldm; print(json.dumps(mrldm.{call}))");
    let out = Command::new(python()).args(["-c", &script]).output().unwrap();
    assert!(out.status.success(), "{call}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn python_structures_have_the_rust_layout() {
    let py: Vec<(String, usize, usize)> = kit("layout()");
    let rust: Vec<(String, usize, usize)> =
        mrldm_wire::layout().into_iter().map(|(n, o, s)| (n.to_string(), o, s)).collect();
    assert_eq!(py, rust);
    assert_eq!(kit::<u32>("PROTOCOL_VERSION"), mrldm_wire::PROTOCOL_VERSION);
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn python_limits_are_the_rust_limits() {
    use mrldm_shm::channels;
    let py: serde_json::Value = kit("limits()");
    let rust = serde_json::json!({
        "snapshot_service": channels::SNAPSHOT_SERVICE,
        "response_service": channels::RESPONSE_SERVICE,
        "snapshot_event": channels::SNAPSHOT_EVENT,
        "max_prefix_len": channels::MAX_PREFIX_LEN,
        "max_ports": channels::MAX_PORTS,
        "buffer_size": channels::BUFFER_SIZE,
        "max_nodes": channels::MAX_NODES,
    });
    assert_eq!(py, rust);
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn python_codes_are_the_rust_codes() {
    use mrldm_wire::{AgentFlags, AgentStatus, Decision, LaneKind, SnapshotStatus};
    use std::collections::BTreeMap;
    use strum::IntoEnumIterator;
    let py: BTreeMap<String, BTreeMap<String, String>> = kit("codes()");
    let table = |rows: Vec<(u32, &str)>| rows.into_iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let mut rust: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    rust.insert("decision".into(), table(Decision::iter().map(|d| (d.code(), d.name())).collect()));
    rust.insert("agent_status".into(), table(AgentStatus::iter().map(|s| (s.code(), s.name())).collect()));
    rust.insert("lane_kind".into(), table(LaneKind::iter().map(|k| (k.code(), k.name())).collect()));
    rust.insert(
        "snapshot_status".into(),
        table(SnapshotStatus::all().iter_names().map(|(n, b)| (b.bits(), n)).collect()),
    );
    rust.insert("agent_flags".into(), table(AgentFlags::all().iter_names().map(|(n, b)| (b.bits(), n)).collect()));
    assert_eq!(py, rust);
    let held: u32 = kit("HELD_SNAPSHOT");
    assert_eq!(held, SnapshotStatus::HELD.bits(), "the held set");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn python_profile_names_and_colours_are_the_rust_ones() {
    use mrldm_wire::Decision;
    use strum::IntoEnumIterator;
    let script = "import json; from mrldm.service import BUILTIN_PROFILES; from mrldm import DECISION_RGB; \
                  print(json.dumps([BUILTIN_PROFILES, DECISION_RGB]))";
    let out = Command::new(python()).args(["-c", script]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (names, colours): (Vec<String>, std::collections::BTreeMap<String, [u8; 3]>) =
        serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(names, mrldm_model::profile::BUILTIN, "the kit's profile names");
    let rust: std::collections::BTreeMap<String, [u8; 3]> =
        Decision::iter().map(|d| (d.name().to_string(), d.rgb())).collect();
    assert_eq!(colours, rust, "the kit's decision colours");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_python_example_host_drives_a_real_service() {
    let mut service = common::Served::start("pyhost");
    let out =
        Command::new(python()).arg(root().join("examples/python-host/host.py")).args([&service.prefix, "300"]).output();
    let status = service.stop();
    let out = out.unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(status.success(), "mrldm serve exited with {status}");
    let words: Vec<&str> = text.split_whitespace().collect();
    let field = |name: &str| -> u64 {
        let i = words.iter().position(|w| *w == name).unwrap_or_else(|| panic!("no {name} in {text:?}"));
        words[i + 1].parse().unwrap()
    };
    assert!(field("answered") >= 290 && field("answered") + field("timeouts") == 300, "{text}");
    assert!(field("lag_decisions") > 0, "{text}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_python_host_sends_more_agents_than_it_announced_and_cleans_up_after_the_service() {
    let mut service = common::Served::start("pyedge");
    let out = Command::new(python())
        .arg(root().join("tests/python/edge_cases.py"))
        .args([&service.prefix, &service.pid().to_string()])
        .output()
        .unwrap();
    let status = service.wait();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(status.success(), "mrldm serve exited with {status}");
    assert!(text.contains("no file left under the prefix"), "{text}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_python_kit_releases_only_its_prefix_on_close_drop_and_exit_and_names_the_fifth_host() {
    let prefix = format!("mrldmtest_pykit_{}", std::process::id());
    let out = Command::new(python()).arg(root().join("tests/python/kit_lifecycle.py")).arg(&prefix).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("kit lifecycle: all checks passed"), "{text}");
    for p in [prefix.clone(), format!("{prefix}_b")] {
        let _ = mrldm_shm::channels::release_prefix(&p);
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_python_host_lying_about_its_slice_length_is_refused_and_the_service_stays_up() {
    for capacity in ["1024", "4096", "65536"] {
        let mut service = common::Served::start_with(&format!("pylen{capacity}"), &["--capacity", capacity]);
        let claims = [capacity, "1000000", "18446744073709551615"];
        let out = Command::new(python())
            .arg(root().join("tests/python/lying_length.py"))
            .arg(&service.prefix)
            .args(claims)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "capacity {capacity}: {text}\n{}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(text.matches("INVALID_LENGTH, then the honest snapshot served").count(), claims.len(), "{text}");
        let status = service.stop();
        assert!(status.success(), "capacity {capacity}: mrldm serve exited with {status} (alive until stopped)");
    }
}

/// One version, the workspace's: every Python package takes it from
/// Cargo.toml (none writes its own), and the packages installed in the
/// test venv from this checkout say it, as the C library and the FMUs do.
#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn every_package_has_the_workspace_version_and_none_writes_its_own() {
    let version = env!("CARGO_PKG_VERSION");
    for dir in ["kits/python", "kits/bin", "integrations/sumo", "integrations/highway"] {
        let text = std::fs::read_to_string(root().join(dir).join("pyproject.toml")).unwrap();
        let project: toml::Table = toml::from_str::<toml::Table>(&text).unwrap()["project"].as_table().unwrap().clone();
        assert!(project.get("version").is_none(), "{dir}/pyproject.toml writes a version of its own");
        let dynamic = project["dynamic"].as_array().unwrap();
        assert!(dynamic.iter().any(|d| d.as_str() == Some("version")), "{dir}: the version is not dynamic");
    }
    let script = "import json, importlib.metadata as m, mrldm; \
                  print(json.dumps([mrldm.__version__] + [m.version(d) for d in ('mrldm-sumo', 'mrldm-highway')]))";
    let out = Command::new(python()).args(["-c", script]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let installed: Vec<String> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(installed, vec![version; 3]);
    // SAFETY: a static NUL-terminated string.
    let c = unsafe { std::ffi::CStr::from_ptr(mrldm_host::mrldm_version()) };
    assert_eq!(c.to_str().unwrap(), version);
}
