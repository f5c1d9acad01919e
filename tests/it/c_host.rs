//! The C host kit end to end: take the static library cargo built, compile
//! `examples/c-host/main.c` with the system C compiler against the checked-in
//! header, and run it against a real `mrldm serve`.

use crate::common;

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// Compiles `source` with the system C compiler against the C host
/// library that cargo built for this test binary (the package's
/// dev-dependency on `mrldm-c`, in debug: Rust's precondition checks
/// are on, so undefined behaviour such as a NULL slice pointer aborts) and
/// the checked-in header; returns the executable.
fn compile_against_kit(source: &str, name: &str, extra_flags: &[&str]) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let target = common::scratch("c-kit");
    let lib = common::built_library("mrldm_host", "a");
    let exe = target.join(name);
    let cc = Command::new("cc")
        .args(["-O1", "-Wall", "-Werror"])
        .args(extra_flags)
        .arg("-I")
        .arg(root.join("kits/c/include"))
        .arg(root.join(source))
        .arg(&lib)
        .args(["-lpthread", "-ldl", "-lm", "-o"])
        .arg(&exe)
        .output()
        .expect("a C compiler (cc) is installed");
    assert!(cc.status.success(), "cc failed:\n{}", String::from_utf8_lossy(&cc.stderr));
    exe
}

/// The checked-in header names every code with the Rust value: a header
/// that cbindgen was not rerun for fails here.
#[test]
fn the_c_header_has_every_code_with_its_rust_value() {
    use mrldm_wire::{AgentStatus, Decision, LaneKind};
    use strum::IntoEnumIterator;
    let header = std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("kits/c/include/mrldm_host.h"))
        .expect("the C header");
    let has = |name: String, code: u32| {
        assert!(header.contains(&format!("  {name} = {code},")), "the C header lacks {name} = {code}: regenerate it");
    };
    for d in Decision::iter() {
        has(format!("MRLDM_DECISION_{}", d.name().to_uppercase()), d.code());
    }
    for s in AgentStatus::iter() {
        has(format!("MRLDM_AGENT_STATUS_{}", s.name().to_uppercase()), s.code());
    }
    for k in LaneKind::iter() {
        has(format!("MRLDM_LANE_KIND_{}", k.name().to_uppercase()), k.code());
    }
    // One entry per code, none left over from a removed one.
    let entries = header.lines().filter(|l| l.trim_start().starts_with("MRLDM_AGENT_STATUS_")).count();
    assert_eq!(entries, AgentStatus::iter().count());
}

#[test]
fn null_arrays_of_length_zero_and_bad_pointers_from_c() {
    // The C side under UBSan, the Rust side with its debug precondition checks.
    let exe = compile_against_kit(
        "kits/c/tests/edge_cases.c",
        "c-edge-cases",
        &["-fsanitize=undefined", "-fno-sanitize-recover=all"],
    );
    let mut service = common::Served::start("cedge");
    let out = Command::new(&exe).arg(&service.prefix).output().unwrap();
    let status = service.stop();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("0 failures"), "{text}");
    assert!(status.success(), "mrldm serve exited with {status}");
}

#[test]
fn the_c_example_host_drives_a_real_service() {
    let exe = compile_against_kit("examples/c-host/main.c", "c-host", &[]);
    let mut service = common::Served::start("chost");
    let prefix = service.prefix.clone();
    let started = Instant::now();
    // A generous deadline: tests share two cores with each other.
    let out = Command::new(&exe).args([&prefix, "200", "200000"]).output().unwrap();
    let status = service.stop();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(out.status.success(), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(status.success(), "mrldm serve exited with {status}");
    // "answered N timeouts T lag_decisions D protocol 2"
    let field = |name: &str| -> u64 {
        let words: Vec<&str> = text.split_whitespace().collect();
        let i = words.iter().position(|w| *w == name).unwrap_or_else(|| panic!("no {name} in {text:?}"));
        words[i + 1].parse().unwrap()
    };
    assert_eq!(field("protocol"), u64::from(mrldm_wire::PROTOCOL_VERSION));
    assert!(field("answered") + field("timeouts") == 200 && field("answered") >= 190, "{text}");
    assert!(field("lag_decisions") > 0, "the lag behind the merger never decided: {text}");
    assert!(started.elapsed() < Duration::from_secs(60));
}
