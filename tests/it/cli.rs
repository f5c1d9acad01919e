//! The `mrldm` binary as a user runs it: eval, simulate, bad input.

use std::path::Path;
use std::process::Output;

use crate::common::mrldm;

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "failed: {}", stderr(o));
    serde_json::from_str(&stdout(o)).unwrap()
}

#[test]
fn eval_usmht_analytic_values() {
    let o = mrldm(["model", "usmht", "--c", "2", "--d", "1", "--r", "1", "0", "-0.1", "1e6", "-1e6"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Vec<f64> = stdout(&o).lines().map(|l| l.parse().unwrap()).collect();
    assert_eq!(v.len(), 4);
    assert!((v[0] - 1.0 / 3.0).abs() < 1e-15);
    assert!(v[1] < v[0]);
    assert!(v[2].abs() < 1e-300 && v[3] == -1.0);
    // r = -1 mirrors.
    let o = mrldm(["model", "usmht", "--c", "2", "--d", "1", "--r", "-1", "0.1"], None);
    let m: f64 = stdout(&o).trim().parse().unwrap();
    assert_eq!(m, v[1]);
}

#[test]
fn eval_usmht_rejects_bad_shapes_by_name() {
    for (args, name) in [
        (vec!["--c", "1", "--d", "1", "--r", "1", "0"], "c = 1"),
        (vec!["--c", "2", "--d", "0", "--r", "1", "0"], "d = 0"),
        (vec!["--c", "2", "--d", "1", "--r", "0.5", "0"], "--r"),
        (vec!["--c", "2", "--d", "1", "--r", "1", "NaN"], "X[0]"),
    ] {
        let mut full = vec!["model", "usmht"];
        full.extend(args);
        let o = mrldm(&full, None);
        assert!(!o.status.success());
        assert!(stderr(&o).contains(name), "{name}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"));
    }
}

#[test]
fn eval_game_matching_pennies() {
    let o = mrldm(["model", "game"], Some(r#"{"P": [[1,-1,0,0],[-1,1,0,0]], "Q": [[-1,1,-5,-5],[1,-1,-5,-5]]}"#));
    let v = json(&o);
    let eqs = v["equilibria"].as_array().unwrap();
    assert_eq!(eqs.len(), 1);
    assert_eq!(eqs[0]["p"], serde_json::json!([0.5, 0.5]));
    assert_eq!(eqs[0]["q"], serde_json::json!([0.5, 0.5, 0.0, 0.0]));
    assert_eq!(v["selected"], 0);
}

#[test]
fn eval_game_bad_input() {
    for (input, needle) in [
        ("{\"P\": [[1,2,3,4],[1,2,3]], \"Q\": [[0,0,0,0],[0,0,0,0]]}", "length"),
        ("{\"P\": [[1,2,3,4],[1,2,3,4]]}", "Q"),
        ("not json", "parsing"),
        ("{\"P\": [[1,2,3,4],[1,2,3,1e999]], \"Q\": [[0,0,0,0],[0,0,0,0]]}", "parsing"),
    ] {
        let o = mrldm(["model", "game"], Some(input));
        assert!(!o.status.success(), "{input}");
        assert!(stderr(&o).contains(needle), "{input}: {}", stderr(&o));
    }
}

const STATE: &str = r#""state": {"lag": {"s": 0, "d": 0, "v": 25}, "merger": {"s": 30, "d": -3.5, "v": 22},
    "leader": {"s": 90, "d": 0, "v": 25}, "ramp_end_s": 250}"#;

#[test]
fn eval_decide_prints_every_stage() {
    let o = mrldm(["model", "decide"], Some(&format!("{{\"params\": {{\"phi1\": 1.2}}, {STATE}}}")));
    let v = json(&o);
    for key in ["pth", "psi", "s_lat", "s_ramp", "payoffs", "P", "Q", "equilibria", "selected", "qre"] {
        assert!(!v[key].is_null(), "missing {key}");
    }
    let q = &v["qre"];
    let sum: f64 = ["yield_behind", "yield_ahead", "block", "do_nothing"].iter().map(|k| q[k].as_f64().unwrap()).sum();
    assert!((sum - 1.0).abs() < 1e-12);
    // PTH lag->merger = (30 + tau (22 - 25)) / 25 with the default tau = 2.
    assert!((v["pth"]["lag_merger"].as_f64().unwrap() - 0.96).abs() < 1e-12);
    // A polite driver yields behind here.
    assert!(q["yield_behind"].as_f64().unwrap() > 0.9, "{q}");
}

#[test]
fn eval_decide_bad_input_names_the_field() {
    let cases = [
        (format!("{{\"params\": {{\"phi1\": 1.0}}, {STATE}}}"), "phi1"),
        (format!("{{\"params\": {{\"beta\": -1}}, {STATE}}}"), "beta"),
        (format!("{{\"params\": {{\"phi9\": 2}}, {STATE}}}"), "phi9"),
        ("{\"params\": {}, \"state\": {\"lag\": {\"s\": 0, \"d\": 0}, \"merger\": {\"s\": 1, \"d\": 0, \"v\": 1}, \"ramp_end_s\": 9}}".into(), "`v`"),
        ("{\"params\": {}}".into(), "state"),
    ];
    for (input, needle) in cases {
        let o = mrldm(["model", "decide"], Some(&input));
        assert!(!o.status.success(), "{input}");
        let err = stderr(&o);
        assert!(err.contains(needle) && !err.contains("panicked"), "{needle}: {err}");
    }
}

#[test]
fn eval_rglc_prints_the_stage_game_and_a_distribution_over_yield_and_block() {
    let state = r#""state": {"lag_v": 25, "merger_v": 22, "lag_gap_m": 2,
        "leader": {"v": 24, "merger_gap_m": 30, "lag_gap_m": 60}, "remaining_m": 20}"#;
    let o = mrldm(["model", "rglc"], Some(&format!("{{\"params\": {{\"memory_s\": 0}}, {state}}}")));
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["stage"]["merger"][1], serde_json::json!([0.0, 0.0]), "waiting is the merger's reference");
    let p = &v["probabilities"];
    let (y, b) = (p["yield"].as_f64().unwrap(), p["block"].as_f64().unwrap());
    assert!((y + b - 1.0).abs() < 1e-12, "{p}");
    // Close behind an urgent merger, the default lag yields.
    assert!(y > 0.5, "{v}");
    for (input, needle) in [
        (format!("{{\"params\": {{\"rear_scale_m\": 0}}, {state}}}"), "rear_scale_m"),
        (format!("{{\"params\": {{\"phi1\": 2}}, {state}}}"), "phi1"),
        ("{\"state\": {\"lag_v\": 1}}".to_string(), "merger_v"),
    ] {
        let o = mrldm(["model", "rglc"], Some(&input));
        assert!(!o.status.success(), "{input}");
        let err = stderr(&o);
        assert!(err.contains(needle) && !err.contains("panicked"), "{needle}: {err}");
    }
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn simulate_writes_csv_and_png_deterministically() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for dir in [&a, &b] {
        let o = mrldm(["model", "simulate", "--seed", "4", "--out", dir.path().to_str().unwrap()], None);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let csv_a = read(&a.path().join("figure4.csv"));
    assert_eq!(csv_a, read(&b.path().join("figure4.csv")), "same seed, different CSV");
    assert_eq!(&read(&a.path().join("figure4.png"))[..8], b"\x89PNG\r\n\x1a\n");

    let mut r = csv::Reader::from_reader(&csv_a[..]);
    let headers = r.headers().unwrap().clone();
    for col in ["run", "t", "agent", "s", "v", "a", "decision"] {
        assert!(headers.iter().any(|h| h == col), "missing column {col}");
    }
    let (ri, ai, di) = (0, 2, headers.iter().position(|h| h == "decision").unwrap());
    let mut modes = std::collections::BTreeMap::<String, std::collections::BTreeMap<String, usize>>::new();
    for row in r.records() {
        let row = row.unwrap();
        if &row[ai] == "lag" {
            assert!(["yield_behind", "yield_ahead", "block", "do_nothing"].contains(&&row[di]));
            *modes.entry(row[ri].to_string()).or_default().entry(row[di].to_string()).or_default() += 1;
        }
    }
    let mode_of =
        |counts: &std::collections::BTreeMap<String, usize>| counts.iter().max_by_key(|(_, c)| **c).unwrap().0.clone();
    let distinct: std::collections::BTreeSet<String> = modes.values().map(mode_of).collect();
    assert_eq!(modes.len(), 4);
    assert_eq!(distinct.len(), 4, "{modes:?}");
}

#[test]
fn simulate_beta_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let o = mrldm(["model", "simulate", "--beta-sweep", "--out", dir.path().to_str().unwrap()], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8(read(&dir.path().join("beta_sweep.csv"))).unwrap();
    let rows: Vec<Vec<String>> = text.lines().skip(1).map(|l| l.split(',').map(String::from).collect()).collect();
    assert_eq!(rows.len(), 9);
    for r in &rows {
        assert_eq!(r[1], "50");
    }
    // Rational drivers agree across runs; irrational ones do not.
    let share = |r: &Vec<String>| r[3..7].iter().map(|x| x.parse::<usize>().unwrap()).max().unwrap();
    assert_eq!(share(&rows[0]), 50);
    assert!(share(rows.last().unwrap()) < 50);
    assert_eq!(&read(&dir.path().join("beta_sweep.png"))[..4], b"\x89PNG");
}

#[test]
fn simulate_rejects_a_bad_scene_file() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.toml");
    std::fs::write(&scene, "dt_s = -1.0\n").unwrap();
    let o =
        mrldm(["model", "simulate", "--scene", scene.to_str().unwrap(), "--out", dir.path().to_str().unwrap()], None);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("dt_s"), "{}", stderr(&o));
    std::fs::write(&scene, "dt_s = 0.1\nbogus = 3\n").unwrap();
    let o =
        mrldm(["model", "simulate", "--scene", scene.to_str().unwrap(), "--out", dir.path().to_str().unwrap()], None);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bogus"), "{}", stderr(&o));
}

const DATA_HEADER: &str = "interaction_id,t,lag_s,lag_d,lag_v,lag_len,merger_s,merger_d,merger_v,merger_len,leader_s,leader_d,leader_v,leader_len,ramp_end_s";

/// An interaction at 10 Hz whose lag-leader time gap follows `gap(t)`.
fn data_rows(id: &str, seconds: f64, gap: impl Fn(f64) -> f64) -> String {
    let mut out = String::new();
    for k in 0..=(seconds * 10.0) as usize {
        let t = k as f64 * 0.1;
        let lag_s = 20.0 * t;
        let leader_s = lag_s + 4.8 + gap(t) * 20.0;
        out += &format!("{id},{t},{lag_s},0,20,4.8,{},-3.5,20,4.8,{leader_s},0,20,4.8,400\n", lag_s + 10.0);
    }
    out
}

#[test]
fn label_and_evaluate_a_hand_built_data_file() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data.csv");
    let text = format!(
        "{DATA_HEADER}\n{}{}{}",
        data_rows("steady", 8.0, |_| 2.0),
        data_rows("opening", 8.0, |t| 1.5 + 0.3 * (t - 1.0).clamp(0.0, 6.0)),
        data_rows("short", 2.0, |_| 2.0)
    );
    std::fs::write(&data, text).unwrap();
    let labels = dir.path().join("labels.csv");
    let o = mrldm(["data", "label", data.to_str().unwrap(), "--out", labels.to_str().unwrap()], None);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("2 interactions labelled, 1 dropped"), "{}", stdout(&o));
    let rows = std::fs::read_to_string(&labels).unwrap();
    let of =
        |id: &str, label: &str| rows.lines().filter(|l| l.starts_with(&format!("{id},")) && l.ends_with(label)).count();
    assert_eq!(of("steady", "do_nothing"), 81);
    assert!(of("opening", "yield_behind") > 40, "{rows}");

    let params = dir.path().join("p.toml");
    std::fs::write(&params, "phi1 = 1.2\n").unwrap();
    let v = json(&mrldm(
        [
            "calibrate",
            "evaluate",
            data.to_str().unwrap(),
            "--params",
            params.to_str().unwrap(),
            "--labels",
            labels.to_str().unwrap(),
        ],
        None,
    ));
    assert_eq!(v["observations"], 162);
    let mae = v["mae"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&mae));
    assert!(v["per_label"]["yield_behind"]["observations"].as_u64().unwrap() > 40);
}

#[test]
fn malformed_data_names_file_line_and_column_or_is_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("bad.csv");
    let mut text = format!("{DATA_HEADER}\n{}", data_rows("a", 5.0, |_| 2.0));
    text += "a,9.0,0,0,NaN,4.8,10,-3.5,20,4.8,60,0,20,4.8,400\n";
    std::fs::write(&data, text).unwrap();
    let out = dir.path().join("l.csv");
    let o = mrldm(["data", "label", data.to_str().unwrap(), "--out", out.to_str().unwrap()], None);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("bad.csv:53: column lag_v"), "{}", stderr(&o));
    let o = mrldm(["data", "label", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--skip-invalid"], None);
    assert!(o.status.success() && stdout(&o).contains("1 rows skipped"), "{}", stdout(&o));
}

#[test]
fn version_names_the_commit_built_from() {
    let o = mrldm(["--version"], None);
    assert!(o.status.success(), "{}", stderr(&o));
    let line = stdout(&o);
    let want = format!("mrldm {} (commit ", env!("CARGO_PKG_VERSION"));
    assert!(line.starts_with(&want), "{line}");
    // In a git checkout (CI's clone is one), its HEAD.
    let head = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output();
    if let Some(head) = head.ok().filter(|h| h.status.success()) {
        let head = String::from_utf8_lossy(&head.stdout).trim().to_string();
        assert_eq!(line.trim(), format!("{want}{head})"), "built from HEAD");
    }
}
