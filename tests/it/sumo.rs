//! The SUMO host (integrations/sumo) against a real `mrldm serve`, on two example
//! networks of different geometry: closed loop, the frame mapping against
//! SUMO's own geometry, and the export into calibration data.
//!
//! Python and SUMO come from the test venv (`common::python`; `.ci/run`
//! installs the pinned `eclipse-sumo` into it).

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `python -m mrldm_sumo ARGS` with the venv's SUMO binaries on PATH.
fn mrldm_sumo(args: &[&str]) -> Output {
    python_cmd().arg("-m").arg("mrldm_sumo").args(args).output().expect("python runs")
}

fn python_cmd() -> Command {
    let py = common::python();
    let bin = py.parent().expect("venv bin");
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    // The repository's sources, not an installed copy that may be older.
    let pythonpath = format!("{}:{}", root().join("integrations/sumo").display(), root().join("kits/python").display());
    let mut c = Command::new(py);
    c.env("PATH", path).env("PYTHONPATH", pythonpath).env("MRLDM_BIN", env!("CARGO_BIN_EXE_mrldm")).current_dir(root());
    c
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn example(name: &str, dir: &Path, end_s: &str) -> String {
    ok(&mrldm_sumo(&["example", name, dir.to_str().unwrap(), "--end-s", end_s])).trim().to_string()
}

/// `python -m mrldm_sumo run CFG ARGS --out OUT`, and its summary.
fn run_summary(cfg: &str, out: &Path, args: &[&str]) -> serde_json::Value {
    let mut all = vec!["run", cfg];
    all.extend_from_slice(args);
    all.extend(["--out", out.to_str().unwrap()]);
    ok(&mrldm_sumo(&all));
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn shm_files(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| d.filter_map(|e| e.ok()?.file_name().into_string().ok()).filter(|n| n.starts_with(prefix)).collect())
        .unwrap_or_default()
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn sumo_with_mrldm_lags_merges_everyone_safely_on_four_networks() {
    // ramp2 and ramp3 end their acceleration lanes; weave2's auxiliary lane
    // ends at an exit (a weave); junction2's ramp joins at the junction. All
    // found without --ramp-lane or --main-lane.
    for name in ["ramp2", "ramp3", "weave2", "junction2"] {
        let dir = tempfile::tempdir().unwrap();
        // Demand stops at 35 s, so every ramp vehicle has time to merge.
        let cfg = example(name, dir.path(), "35");
        let prefix = format!("mrldmtest_sumo_{name}_{}", std::process::id());
        let out = dir.path().join("run");
        // At the junction the ramp's vehicles wait for gaps: 30 s more.
        let steps = if name == "junction2" { "900" } else { "600" };
        let s = run_summary(&cfg, &out, &["--steps", steps, "--deadline-ms", "100", "--prefix", &prefix]);
        let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} in {s}"));
        assert!(n("ramp_vehicles") >= 5, "{name}: {s}");
        assert_eq!(n("merges"), n("ramp_vehicles"), "{name}: every ramp vehicle merges: {s}");
        assert_eq!((n("still_merging_at_end"), n("never_merged")), (0, 0), "{name}: {s}");
        assert_eq!((n("collisions"), n("teleports")), (0, 0), "{name}: {s}");
        assert_eq!((n("timeouts"), n("unanswered_agent_steps"), n("not_ok_agent_steps")), (0, 0, 0), "{name}: {s}");
        assert!(n("commands_applied") > 0, "{name}: {s}");
        let kinds = s["decision_share"].as_object().unwrap();
        assert!(kinds.len() >= 2, "{name}: at least two kinds of lag decision: {s}");
        let csv = std::fs::read_to_string(out.join("controlled.csv")).unwrap();
        assert!(csv.lines().count() > 100 && csv.contains("yield_behind"), "{name}");
        assert_eq!(shm_files(&prefix), Vec::<String>::new(), "{name}: shared memory left behind");
        // Only the weave has vehicles on the ramp lane that leave by an exit
        // (and those are not counted as ramp vehicles that must merge).
        assert_eq!(n("leaving_by_exit") > 0, name == "weave2", "{name}: {s}");
    }
}

/// corridor4: an acceleration lane on the right, one on the left, a weave
/// to an off-ramp and a junction merge along one road, found without a
/// flag and paired in one run; SUMO alone on the same seed beside it.
#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn a_corridor_pairs_every_ramp_in_one_run_and_keeps_sumos_throughput() {
    let dir = tempfile::tempdir().unwrap();
    // Demand for 150 s; 300 s let every vehicle reach the end of the road.
    let cfg = example("corridor4", dir.path(), "150");
    let prefix = format!("mrldmtest_sumo_corridor_{}", std::process::id());
    let common = ["--steps", "3000", "--seed", "4", "--deadline-ms", "100", "--prefix", &prefix];
    let with = run_summary(&cfg, &dir.path().join("mrldm"), &common);
    let alone = run_summary(&cfg, &dir.path().join("sumo"), &[&common[..], &["--sumo-only"]].concat());
    let n = |s: &serde_json::Value, k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} in {s}"));
    assert_eq!((n(&with, "collisions"), n(&with, "teleports")), (0, 0), "{with}");
    assert_eq!((n(&with, "timeouts"), n(&with, "not_ok_agent_steps")), (0, 0), "{with}");
    let ramps = with["ramps"].as_array().unwrap();
    let kinds: Vec<(&str, &str)> =
        ramps.iter().map(|r| (r["kind"].as_str().unwrap(), r["side"].as_str().unwrap())).collect();
    assert_eq!(kinds, [("ramp", "right"), ("ramp", "left"), ("auxiliary", "right"), ("junction", "right")]);
    for r in ramps {
        let m = |k: &str| r[k].as_u64().unwrap();
        assert!(m("ramp_vehicles") >= 5, "{r}");
        assert_eq!((m("merges"), m("never_merged")), (m("ramp_vehicles"), 0), "every ramp vehicle merges: {r}");
        assert!(r["decision_share"].as_object().unwrap().len() >= 2, "two kinds of lag decision: {r}");
    }
    assert!(ramps[2]["leaving_by_exit"].as_u64().unwrap() > 0, "the weave's exit is used: {}", ramps[2]);
    let (a, b) = (with["throughput_veh_per_h"].as_f64().unwrap(), alone["throughput_veh_per_h"].as_f64().unwrap());
    assert!(b > 0.0 && (a - b).abs() <= 0.05 * b, "throughput with mrldm {a} veh/h, SUMO alone {b}");
    assert_eq!(shm_files(&prefix), Vec::<String>::new(), "shared memory left behind");
}

/// The host's lag rule (exports, metrics, plots) names the lag the service
/// names, on constructed rows sent to a real service.
#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_sumo_hosts_lag_is_the_services_on_constructed_rows() {
    let prefix = format!("mrldmtest_sumo_lags_{}", std::process::id());
    let o = python_cmd().arg(root().join("integrations/sumo/tests/lag_check.py")).arg(&prefix).output().unwrap();
    let text = ok(&o);
    let rows: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 7, "{text}");
    assert!(rows.iter().all(|r| r["ok"] == true), "{text}");
    let one = rows.iter().find(|r| r["scene"] == "one lag for two").unwrap();
    assert_eq!(one["service"], serde_json::json!({"near": "l"}), "{text}");
    assert_eq!(shm_files(&prefix), Vec::<String>::new());
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn the_frame_mapping_matches_sumo_geometry() {
    let o = python_cmd().arg(root().join("integrations/sumo/tests/frame_check.py")).output().unwrap();
    let text = ok(&o);
    let rows: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 21, "{text}");
    assert!(rows.iter().all(|r| r["ok"] == true), "{text}");
    for net in ["ramp2", "ramp3", "weave2"] {
        assert!(rows.iter().any(|r| r["network"] == net && r["lane"] == 100), "a ramp probe on {net}");
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn an_exported_run_labels_and_evaluates_and_counts_the_merges_sumo_reports() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = example("ramp3", dir.path(), "60");
    let data = dir.path().join("data.csv");
    let lc = dir.path().join("lanechanges.xml");
    let lc_arg = format!("--lanechange-output {}", lc.display());
    let out = ok(&mrldm_sumo(&[
        "export",
        &cfg,
        "--sumo-only",
        "--steps",
        "900",
        "--sumo-arg",
        &lc_arg,
        "--out",
        data.to_str().unwrap(),
    ]));
    // SUMO may print its warnings first; the result is the last line.
    let e: serde_json::Value = serde_json::from_str(out.trim().lines().last().unwrap()).unwrap();
    let reported = std::fs::read_to_string(&lc).unwrap().matches("from=\"merge_0\" to=\"merge_1\"").count() as u64;
    let (found, without) = (e["interactions"].as_u64().unwrap(), e["merges_without_lag"].as_u64().unwrap());
    assert!(found >= 5, "{e}");
    assert_eq!(found + without, reported, "interactions + merges without a lag = SUMO's merges: {e}");
    let labels = dir.path().join("labels.csv");
    let mrldm = |args: &[&str]| common::mrldm(args, None);
    ok(&mrldm(&["data", "label", data.to_str().unwrap(), "--out", labels.to_str().unwrap()]));
    let params = root().join("examples/serve.toml");
    let ev = ok(&mrldm(&[
        "calibrate",
        "evaluate",
        data.to_str().unwrap(),
        "--params",
        params.to_str().unwrap(),
        "--labels",
        labels.to_str().unwrap(),
    ]));
    let ev: serde_json::Value = serde_json::from_str(&ev).unwrap();
    let mae = ev["mae"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&mae), "{ev}");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn an_export_with_mrldm_lags_writes_their_decisions_for_every_sample() {
    // Two networks: the decisions file covers every sample of the data, the
    // lags decided, and the label model is measured from them.
    // A queue of mergers shares one lag (the service gives a lag to its
    // nearest merger only), so the demand runs long enough for a few
    // merges with a lag of their own.
    for (name, end) in [("ramp2", "100"), ("ramp3", "100")] {
        let dir = tempfile::tempdir().unwrap();
        let cfg = example(name, dir.path(), end);
        let p = |f: &str| dir.path().join(f).to_str().unwrap().to_string();
        let prefix = format!("mrldmtest_sumo_dec_{name}_{}", std::process::id());
        let args = ["export", &cfg, "--steps", "1100", "--deadline-ms", "100", "--prefix", &prefix];
        let out = ok(&mrldm_sumo(
            &args.iter().copied().chain(["--out", &p("d.csv"), "--decisions", &p("dec.csv")]).collect::<Vec<_>>(),
        ));
        let e: serde_json::Value = serde_json::from_str(out.trim().lines().last().unwrap()).unwrap();
        assert!(e["interactions"].as_u64().unwrap() >= 3, "{name}: {e}");
        assert_eq!(shm_files(&prefix), Vec::<String>::new(), "{name}: shared memory left behind");
        let (data, decisions) =
            (std::fs::read_to_string(p("d.csv")).unwrap(), std::fs::read_to_string(p("dec.csv")).unwrap());
        assert_eq!(decisions.lines().next(), Some("interaction_id,t,decision"));
        assert_eq!(data.lines().count(), decisions.lines().count(), "{name}: one decision row per sample");
        for (d, r) in data.lines().zip(decisions.lines()).skip(1) {
            let (d, r): (Vec<&str>, Vec<&str>) = (d.split(',').collect(), r.split(',').collect());
            assert_eq!((d[0], d[1]), (r[0], r[1]), "{name}: the same interaction and time");
        }
        let decided = decisions.lines().skip(1).filter(|l| !l.ends_with(',')).count();
        assert!(decided * 2 > decisions.lines().count(), "{name}: the lags decided ({decided} rows)");
        let label = common::mrldm(
            [
                "data",
                "label",
                &p("d.csv"),
                "--out",
                &p("l.csv"),
                "--decisions",
                &p("dec.csv"),
                "--label-model",
                &p("m.toml"),
            ],
            None,
        );
        let text = ok(&label);
        assert!(text.contains("labels against the generating decisions"), "{text}");
        mrldm::calibrate::label_model::LabelModel::read(Path::new(&p("m.toml"))).unwrap();
    }
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn libsumo_and_traci_give_the_same_run() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = example("ramp2", dir.path(), "30");
    let mut zones = Vec::new();
    for (k, flag) in ["", "--traci"].into_iter().enumerate() {
        let prefix = format!("mrldmtest_sumo_api{k}_{}", std::process::id());
        let out = dir.path().join(format!("run{k}"));
        let mut args = vec!["--steps", "300", "--deadline-ms", "100", "--prefix", &prefix];
        if !flag.is_empty() {
            args.push(flag);
        }
        let s = run_summary(&cfg, &out, &args);
        assert_eq!(s["timeouts"], 0, "{s}");
        zones.push(std::fs::read_to_string(out.join("zone.csv")).unwrap());
        assert_eq!(shm_files(&prefix), Vec::<String>::new());
    }
    assert!(zones[0].lines().count() > 300, "{} zone rows", zones[0].lines().count());
    assert!(zones[0] == zones[1], "the same scenario, seed and answers give the same trajectories");
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn without_an_answer_sumo_drives_and_the_host_counts_it() {
    // A service that is there but answers nothing (frozen with SIGSTOP after
    // it came up): every step times out at its deadline, nothing is
    // commanded, SUMO drives everyone, and the run stays safe.
    let dir = tempfile::tempdir().unwrap();
    let cfg = example("ramp2", dir.path(), "30");
    let mut service = common::Served::start("sumo_late");
    let mut probe = mrldm_shm::HostClient::connect(&service.prefix, Default::default()).unwrap();
    probe.wait_for_service(std::time::Duration::from_secs(20)).expect("the service comes up");
    drop(probe);
    service.freeze();
    let out = dir.path().join("run");
    let started = std::time::Instant::now();
    let s = run_summary(&cfg, &out, &["--steps", "200", "--deadline-ms", "2", "--prefix", &service.prefix]);
    let wall = started.elapsed();
    service.stop();
    let n = |k: &str| s[k].as_u64().unwrap();
    assert_eq!(n("timeouts"), n("steps"), "{s}");
    assert!(n("controlled_agent_steps") > 0, "the ramp had vehicles to command: {s}");
    assert_eq!(n("unanswered_agent_steps"), n("controlled_agent_steps"), "{s}");
    assert_eq!(n("commands_applied"), 0, "{s}");
    assert_eq!((n("collisions"), n("teleports")), (0, 0), "{s}");
    // 200 steps of a 2 ms deadline, and SUMO's own time: the host never
    // waited much past its deadline.
    assert!(wall < std::time::Duration::from_secs(60), "{wall:?}");
    let step_ms = &s["step_ms"]["service"];
    assert!(step_ms["p99"].as_f64().unwrap() < 20.0, "{s}");
    assert_eq!(shm_files(&service.prefix), Vec::<String>::new());
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn decisions_show_in_sumo_outputs_and_a_network_with_routes_runs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = example("ramp3", dir.path(), "30");
    let (net, routes) = (cfg.replace(".sumocfg", ".net.xml"), cfg.replace(".sumocfg", ".rou.xml"));
    let fcd = dir.path().join("fcd.xml");
    let prefix = format!("mrldmtest_sumo_fcd_{}", std::process::id());
    let fcd_arg = format!("--fcd-output {} --fcd-output.params mrldm.decision", fcd.display());
    let out = dir.path().join("run");
    ok(&mrldm_sumo(&[
        "run",
        &net,
        "--routes",
        &routes,
        "--steps",
        "400",
        "--deadline-ms",
        "100",
        "--prefix",
        &prefix,
        "--sumo-arg",
        &fcd_arg,
        "--out",
        out.to_str().unwrap(),
    ]));
    let text = std::fs::read_to_string(&fcd).unwrap();
    let tagged = ["yield_behind", "yield_ahead", "block", "do_nothing"]
        .iter()
        .filter(|d| text.contains(&format!("mrldm.decision=\"{d}\"")))
        .count();
    assert!(tagged >= 1, "SUMO's own output carries the decisions");
}

/// `benches/calibration/commands.py RUN`: (positive commands, of them
/// realised at least 0.1 m/s² lower).
fn capped_positive_commands(run: &Path) -> (u64, u64) {
    let o = python_cmd().arg(root().join("benches/calibration/commands.py")).arg(run).output().unwrap();
    let text = ok(&o);
    // "  positive commands: 871, realised at least 0.1 m/s^2 lower: 445 (51.1 %)"
    let line = text.lines().find(|l| l.trim_start().starts_with("positive commands:")).expect(&text);
    let count_after = |key: &str| -> u64 {
        let rest = line.split(key).nth(1).unwrap_or_else(|| panic!("{key} in {line}"));
        rest.trim_start().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().expect(line)
    };
    (count_after("positive commands:"), count_after("lower:"))
}

#[test]
#[ignore = "integration tier: cargo test --workspace -- --ignored"]
fn without_the_safe_speed_check_sumo_realises_the_lags_commands() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = example("ramp2", dir.path(), "120");
    let prefix = format!("mrldmtest_sumo_speedmode_{}", std::process::id());
    let args = ["--steps", "1500", "--deadline-ms", "100", "--prefix", &prefix, "--profile", "passive"];
    let default = dir.path().join("default");
    let s = run_summary(&cfg, &default, &args);
    assert!(s["speed_mode"].is_null(), "{s}");
    let (positive, capped) = capped_positive_commands(&default);
    assert!(
        positive > 100 && capped > positive / 10,
        "SUMO's safe speed caps the lags' commands: {capped} of {positive}"
    );
    let free = dir.path().join("free");
    let s = run_summary(&cfg, &free, &[&args[..], &["--speed-mode", "30"]].concat());
    assert_eq!(s["speed_mode"], 30, "{s}");
    let (positive, capped) = capped_positive_commands(&free);
    assert!(positive > 100 && capped == 0, "with speed mode 30: {capped} of {positive} capped");
    let o = mrldm_sumo(&["run", &cfg, "--speed-mode", "128", "--out", dir.path().join("x").to_str().unwrap()]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("0-127"), "{o:?}");
    assert_eq!(shm_files(&prefix), Vec::<String>::new(), "shared memory left behind");
}

/// The pids of `mrldm serve` processes whose command line names `prefix`.
fn services_of(prefix: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .filter_map(|e| {
            let pid: u32 = e.ok()?.file_name().to_str()?.parse().ok()?;
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
            let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
            let serve = args.iter().any(|a| *a == b"serve");
            let ours = args.windows(2).any(|w| w[0] == b"--prefix" && w[1] == prefix.as_bytes());
            let zombie = std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .map(|s| s.rsplit_once(") ").is_some_and(|(_, r)| r.starts_with('Z')))
                .unwrap_or(true);
            (serve && ours && !zombie).then_some(pid)
        })
        .collect()
}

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
fn a_signal_stops_a_run_cleanly_with_its_outputs_and_no_service_left() {
    use nix::sys::signal::{kill, Signal};
    use nix::unistd::Pid;
    let dir = tempfile::tempdir().unwrap();
    let cfg = example("ramp2", dir.path(), "3600");
    let cases = [
        ("export", Signal::SIGTERM, 143),
        ("run", Signal::SIGTERM, 143),
        ("run", Signal::SIGINT, 130),
        ("compare", Signal::SIGTERM, 143),
        ("run", Signal::SIGKILL, -9),
    ];
    for (cmd, signal, status) in cases {
        let prefix = format!("mrldmtest_sumo_sig_{cmd}_{}_{}", signal as i32, std::process::id());
        let out = dir.path().join(format!("{cmd}-{}", signal as i32));
        let mut child = python_cmd()
            .args(["-m", "mrldm_sumo", cmd, &cfg, "--steps", "20000", "--prefix", &prefix, "--out"])
            .arg(&out)
            .args(if cmd == "compare" { &["--profiles", "default"][..] } else { &[][..] })
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Under way: its mrldm service runs (compare: after SUMO's own run).
        let limit = std::time::Duration::from_secs(120);
        assert!(eventually(limit, || !services_of(&prefix).is_empty()), "{cmd}: no service started");
        // Time for SUMO to run steps (20,000 of them take far longer).
        std::thread::sleep(std::time::Duration::from_millis(2000));
        let early = child.try_wait().unwrap();
        kill(Pid::from_raw(child.id() as i32), signal).unwrap();
        let done = child.wait().unwrap();
        let mut stderr = String::new();
        std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
        assert!(early.is_none(), "{cmd}: ended ({early:?}) before the signal:\n{stderr}");
        let code = done.code().unwrap_or_else(|| -std::os::unix::process::ExitStatusExt::signal(&done).unwrap());
        assert_eq!(code, status, "{cmd} {signal}: exit status; its standard error:\n{stderr}");
        assert!(
            eventually(std::time::Duration::from_secs(10), || services_of(&prefix).is_empty()),
            "{cmd} {signal}: service left"
        );
        assert!(
            eventually(std::time::Duration::from_secs(5), || shm_files(&prefix).is_empty()),
            "{cmd} {signal}: {:?}",
            shm_files(&prefix)
        );
        if cmd == "export" {
            let data = std::fs::read_to_string(&out).expect("the merges so far are exported");
            assert!(data.starts_with("interaction_id,"), "{data}");
        } else if signal != Signal::SIGKILL {
            let run = if cmd == "compare" { out.join("default") } else { out.clone() };
            let s: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
            assert_eq!(s["stopped_by"], format!("stopped by {signal}"), "{cmd}: {s}");
            assert!(s["steps"].as_u64().unwrap() > 0, "{cmd}: the steps run are in the summary");
            assert!(run.join("zone.csv").exists() && run.join("controlled.csv").exists());
            if cmd == "compare" {
                assert!(out.join("report.md").exists(), "the report of the runs that finished");
            }
        }
    }
}
