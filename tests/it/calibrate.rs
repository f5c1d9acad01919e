//! Calibration on synthetic data with known parameters.

use mrldm::calibrate::fit::{self, Calibrated};
use mrldm::calibrate::labels::{self, Label};
use mrldm::calibrate::objective::{self, Scoring};
use mrldm::calibrate::synth;
use mrldm::dynamics::Closing;
use mrldm::engine::ServiceConfig;
use mrldm::lag::{MergerSpacing, MrLdm, MrLdmParams};
use mrldm::profile::Profile;
use mrldm::rglc::RglcParams;

const SPACING: MergerSpacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn global_calibration_reaches_the_generating_parameters_mae() {
    let truth = Profile::builtin("polite").unwrap();
    let data = synth::interactions(&truth, 40, 11, 0.0).unwrap();
    let labelled: Vec<_> = data.iter().filter_map(|i| labels::label(i).map(|l| (i, l))).collect();
    assert!(labelled.len() >= 30, "{} of 40 labelled", labelled.len());
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let truth_mae = objective::score(&MrLdm::new(truth.mrldm).unwrap(), &SPACING, &refs).mae;
    let start = Profile::default().mrldm;
    let start_mae = objective::score(&MrLdm::new(start).unwrap(), &SPACING, &refs).mae;
    let search = fit::Search { starts: 2, seed: 5, max_iters: 120, ..Default::default() };
    let setup = fit::MrLdmSetup::new(start, SPACING);
    let f = fit::calibrate(&refs, setup, search, &fit::silent()).unwrap();
    assert!(f.score.mae <= truth_mae + 0.02, "calibrated {} vs generating {truth_mae}", f.score.mae);
    assert!(f.score.mae < start_mae - 0.1, "calibrated {} barely improves on the start {start_mae}", f.score.mae);
    for (i, v) in f.params.values().iter().enumerate() {
        assert!((fit::LOWER[i]..=fit::UPPER[i]).contains(v), "{} = {v} out of bounds", fit::NAMES[i]);
    }
    // Deterministic for a seed.
    let again = fit::calibrate(&refs, setup, search, &fit::silent()).unwrap();
    assert_eq!(bits(&f.params.values()), bits(&again.params.values()));
}

#[test]
fn every_search_method_improves_on_its_start_within_bounds_and_is_seeded() {
    let truth = Profile::builtin("polite").unwrap();
    let data = synth::interactions(&truth, 24, 4, 0.0).unwrap();
    let labelled: Vec<_> = data.iter().filter_map(|i| labels::label(i).map(|l| (i, l))).collect();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let start = Profile::default().mrldm;
    let start_mae = objective::score(&MrLdm::new(start).unwrap(), &SPACING, &refs).mae;
    let setup = fit::MrLdmSetup::new(start, SPACING);
    for (method, starts) in [(fit::Method::NelderMead, 2), (fit::Method::Lbfgs, 2), (fit::Method::ParticleSwarm, 12)] {
        let mut search = fit::Search { starts, seed: 8, max_iters: 25, method, ..Default::default() };
        search.fix::<fit::MrLdmSetup>("tau", 1.2).unwrap();
        let f = fit::calibrate(&refs, setup, search, &fit::silent()).unwrap();
        // Every method keeps the best point it evaluated, and the start is one.
        assert!(f.score.mae <= start_mae, "{method:?}: {} above the start's {start_mae}", f.score.mae);
        assert!(f.evaluations > starts as u64, "{method:?}: {} evaluations", f.evaluations);
        let values = f.params.values();
        assert_eq!(values[8], 1.2, "{method:?} moved a fixed tau");
        for (i, v) in values.iter().enumerate() {
            assert!((fit::LOWER[i]..=fit::UPPER[i]).contains(v), "{method:?}: {} = {v} out of bounds", fit::NAMES[i]);
        }
        let again = fit::calibrate(&refs, setup, search, &fit::silent()).unwrap();
        assert_eq!(bits(&values), bits(&again.params.values()), "{method:?} is not seeded");
    }
    // The swarm explores: from the defaults it must find better parameters
    // on data from another profile.
    let swarm =
        fit::Search { starts: 16, seed: 3, max_iters: 20, method: fit::Method::ParticleSwarm, ..Default::default() };
    let f = fit::calibrate(&refs, setup, swarm, &fit::silent()).unwrap();
    assert!(f.score.mae < start_mae - 0.05, "swarm {} vs start {start_mae}", f.score.mae);
    // Restarted Nelder-Mead goes on from where a run stopped: never worse,
    // more evaluations, seeded.
    for loss in [fit::Loss::Mae, fit::Loss::LogLoss] {
        let once = fit::Search { starts: 1, seed: 8, max_iters: 40, loss, ..Default::default() };
        let restarted = fit::Search { restarts: 3, ..once };
        let (a, b) = (
            fit::calibrate(&refs, setup, once, &fit::silent()).unwrap(),
            fit::calibrate(&refs, setup, restarted, &fit::silent()).unwrap(),
        );
        assert!(
            loss.of(&b.score) <= loss.of(&a.score),
            "{loss:?}: {} after restarts, {} before",
            loss.of(&b.score),
            loss.of(&a.score)
        );
        assert!(b.evaluations > a.evaluations, "{loss:?}");
        let again = fit::calibrate(&refs, setup, restarted, &fit::silent()).unwrap();
        assert_eq!(bits(&b.params.values()), bits(&again.params.values()));
    }
}

#[test]
fn the_calibrated_profile_loads_in_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (gen, data, cal, per_lag, report_dir) =
        (p("gen.toml"), p("syn.csv"), p("cal.toml"), p("per_lag.csv"), p("report"));
    std::fs::write(&gen, "phi1 = 1.3\n").unwrap();
    mrldm([
        "data",
        "synth",
        "--interactions",
        "15",
        "--seed",
        "2",
        "--noise",
        "0.05",
        "--params",
        &gen,
        "--out",
        &data,
    ])
    .unwrap();
    let out = mrldm(["calibrate", "global", "--starts", "1", "--max-iters", "20", &data, "--out", &cal]).unwrap();
    let report: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert!(report["observations"].as_u64().unwrap() > 0);
    let config = ServiceConfig::from_toml(&std::fs::read_to_string(&cal).unwrap()).unwrap();
    assert_eq!(config.profiles[0].name, "calibrated");
    let cal_json = p("cal.json");
    assert!(std::fs::read_to_string(&cal_json).unwrap().contains("\"mae\""));

    mrldm(["calibrate", "per-lag", "--starts", "1", "--max-iters", "20", &data, "--out", &per_lag]).unwrap();
    let rows = std::fs::read_to_string(&per_lag).unwrap();
    assert!(
        rows.starts_with("interaction_id,phi1,phi2,phi3,phi4,phi5,phi6,phi7,phi8,tau,mae,observations,dominant_label")
    );
    assert!(rows.lines().count() > 5);
    mrldm(["calibrate", "report", "--global", &cal_json, "--per-lag", &per_lag, "--out", &report_dir]).unwrap();
    let md = std::fs::read_to_string(dir.path().join("report/report.md")).unwrap();
    assert!(md.contains("| MR-LDM |") && md.contains("| 9 |"), "{md}");
    assert_eq!(&std::fs::read(dir.path().join("report/per_lag_params.png")).unwrap()[..4], b"\x89PNG");
}

#[test]
fn per_lag_calibration_separates_two_driver_populations() {
    let fit_population = |name: &str| {
        let data = synth::interactions(&Profile::builtin(name).unwrap(), 25, 50, 0.0).unwrap();
        let labelled: Vec<_> = data.iter().filter_map(|i| labels::label(i).map(|l| (i, l))).collect();
        let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
        let setup = fit::MrLdmSetup::new(Profile::default().mrldm, SPACING);
        let search = fit::Search { starts: 1, seed: 3, max_iters: 100, ..Default::default() };
        let fits = fit::calibrate_per_lag(&refs, setup, search, &fit::silent()).unwrap();
        assert_eq!(fits.len(), refs.len());
        let mean = |k: usize| fits.iter().map(|f| f.fit.params.values()[k]).sum::<f64>() / fits.len() as f64;
        (mean(5), mean(0))
    };
    let (phi6_passive, phi1_passive) = fit_population("passive");
    let (phi6_polite, phi1_polite) = fit_population("polite");
    // The paper's Figure 6: do-nothing drivers have higher phi6, yielding drivers lower phi1.
    assert!(phi6_passive > phi6_polite + 0.2, "phi6: passive {phi6_passive} vs polite {phi6_polite}");
    assert!(phi1_polite < phi1_passive, "phi1: polite {phi1_polite} vs passive {phi1_passive}");
}

#[test]
fn rglc_calibrates_with_the_same_tool_and_cannot_predict_do_nothing() {
    let profiles: Vec<Profile> = ["polite", "aggressive", "passive"].map(|n| Profile::builtin(n).unwrap()).to_vec();
    let data = synth::population(&profiles, 30, 7, 0.05).unwrap();
    let labelled: Vec<_> = data.iter().filter_map(|i| labels::label(i).map(|l| (i, l))).collect();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let start = RglcParams::default();
    let before = start.score(&refs).unwrap();
    let search = fit::Search { starts: 2, seed: 9, max_iters: 150, ..Default::default() };
    let f = fit::calibrate(&refs, start, search, &fit::silent()).unwrap();
    let after = f.params.score(&refs).unwrap();
    assert_eq!(after.mae, f.score.mae);
    assert!(f.score.mae < before.mae - 0.01, "calibrated {} vs default {}", f.score.mae, before.mae);
    for (i, v) in f.params.values().iter().enumerate() {
        assert!((RglcParams::LOWER[i]..=RglcParams::UPPER[i]).contains(v), "{} = {v}", RglcParams::NAMES[i]);
    }
    // Do nothing is outside RGLC's action set: every such observation is an
    // error of 1, and the MAE with it included is the weighted mean.
    let dn = &after.per_label["do_nothing"];
    assert!(dn.observations > 0);
    assert_eq!(dn.mae, 1.0);
    let others = after.observations - dn.observations;
    let weighted = (after.mae_without_do_nothing * others as f64 + dn.observations as f64) / after.observations as f64;
    assert!((weighted - after.mae).abs() < 1e-12, "{weighted} vs {}", after.mae);
    let again = fit::calibrate(&refs, start, search, &fit::silent()).unwrap();
    assert_eq!(bits(&f.params.values()), bits(&again.params.values()));
}

/// `mrldm synth` of `interactions` lags of `profiles` (in turn) into `out`.
fn synth_mix(out: &str, profiles: &[&str], interactions: usize, seed: u64) {
    let mut args: Vec<String> = vec!["data".into(), "synth".into()];
    for p in profiles {
        args.extend(["--profile".into(), p.to_string()]);
    }
    args.extend(
        ["--interactions", &interactions.to_string(), "--seed", &seed.to_string(), "--out", out].map(String::from),
    );
    mrldm(args).unwrap();
}

use crate::common::mrldm_result as mrldm;

#[test]
fn rglc_from_the_command_line_calibrate_evaluate_report() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (data, labels) = (p("mix.csv"), p("labels.csv"));
    let json = |out: Vec<u8>| serde_json::from_slice::<serde_json::Value>(&out).unwrap();
    mrldm(["data", "synth", "--profile", "polite", "--profile", "aggressive", "--interactions", "12", "--out", &data])
        .unwrap();
    mrldm(["data", "label", &data, "--out", &labels]).unwrap();
    let fast = ["--starts", "1", "--max-iters", "15"];
    let rglc = p("rglc.toml");
    let cal = json(
        mrldm(["calibrate", "global", "--rglc", &data, "--labels", &labels, "--out", &rglc].iter().chain(&fast))
            .unwrap(),
    );
    assert_eq!(cal["parameters"], 26);
    assert_eq!(cal["model"], "rglc");
    assert!(cal["us_per_decision"].as_f64().unwrap() > 0.0);
    let ev = json(mrldm(["calibrate", "evaluate", "--rglc", "--params", &rglc, &data, "--labels", &labels]).unwrap());
    assert_eq!(ev["mae"], cal["mae"]);
    assert_eq!(ev["mae_without_do_nothing"], cal["mae_without_do_nothing"]);
    assert_eq!(ev["per_label"]["do_nothing"]["mae"], 1.0);

    let mr = p("mr.toml");
    mrldm(["calibrate", "global", &data, "--out", &mr].iter().chain(&fast)).unwrap();
    let (mr_json, rglc_json, report) = (p("mr.json"), p("rglc.json"), p("report"));
    mrldm(["calibrate", "report", "--global", &mr_json, "--rglc", &rglc_json, "--out", &report]).unwrap();
    let md = std::fs::read_to_string(dir.path().join("report/report.md")).unwrap();
    let row = md.lines().find(|l| l.starts_with("| RGLC")).unwrap_or_else(|| panic!("{md}"));
    assert!(row.contains("| 26 |") && row.contains(" µs |"), "{row}");
    assert!(md.lines().any(|l| l.starts_with("| MR-LDM |") && l.contains("| 9 |")), "{md}");

    // The wrong file for the model, and an unknown profile, are refused clearly.
    let err = mrldm(["calibrate", "report", "--global", &rglc_json, "--rglc", &mr_json, "--out", &report]).unwrap_err();
    assert!(err.contains("a calibration of rglc, where one of mrldm was expected"), "{err}");
    let err = mrldm(["calibrate", "evaluate", "--rglc", "--params", &mr, &data]).unwrap_err();
    assert!(err.contains("profile"), "{err}");
    let err = mrldm(["data", "synth", "--profile", "reckless", "--out", &p("x.csv")]).unwrap_err();
    assert!(err.contains("reckless"), "{err}");
    let err = mrldm(["data", "synth", "--profile", "polite", "--closing", "fast", "--out", &p("x.csv")]).unwrap_err();
    assert!(err.contains("--closing fast: must be equilibrium or target"), "{err}");
    let err = mrldm(["data", "synth", "--profile", "polite", "--scenes", "city", "--out", &p("x.csv")]).unwrap_err();
    assert!(err.contains("--scenes city: must be figure4, ramp or merger-ahead"), "{err}");
}

#[test]
fn label_compares_the_labels_with_the_generating_decisions() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (data, decisions, labels) = (p("polite.csv"), p("decisions.csv"), p("labels.csv"));
    mrldm([
        "data",
        "synth",
        "--profile",
        "polite",
        "--interactions",
        "30",
        "--seed",
        "2",
        "--out",
        &data,
        "--decisions",
        &decisions,
    ])
    .unwrap();
    let rows = std::fs::read_to_string(&decisions).unwrap();
    assert!(rows.starts_with("interaction_id,t,decision\n"), "{rows}");
    assert_eq!(rows.lines().count(), std::fs::read_to_string(&data).unwrap().lines().count());
    let out = String::from_utf8(mrldm(["data", "label", &data, "--out", &labels, "--decisions", &decisions]).unwrap())
        .unwrap();
    assert!(out.contains("labels against the generating decisions"), "{out}");
    // The polite lags mostly yield behind, and the labels see it.
    let share: f64 = out
        .lines()
        .find(|l| l.contains("% of"))
        .and_then(|l| l.split_whitespace().next())
        .and_then(|x| x.parse().ok())
        .unwrap_or_else(|| panic!("{out}"));
    assert!(share > 50.0, "{out}");
    // Aggressive lags in ramp scenes with the target closing: their blocks
    // are seen as gap closing, each decision's row has its share.
    let (agg, agg_decisions) = (p("aggressive.csv"), p("aggressive-decisions.csv"));
    let mut synth = vec!["data", "synth", "--profile", "aggressive", "--interactions", "30", "--seed", "2"];
    synth.extend(["--scenes", "ramp", "--closing", "target", "--out", &agg, "--decisions", &agg_decisions]);
    mrldm(synth).unwrap();
    let out =
        String::from_utf8(mrldm(["data", "label", &agg, "--out", &labels, "--decisions", &agg_decisions]).unwrap())
            .unwrap();
    let block = out.lines().find(|l| l.trim_start().starts_with("block")).unwrap_or_else(|| panic!("{out}"));
    let cells: Vec<&str> = block.split_whitespace().collect();
    let block_share: f64 = cells[cells.len() - 2].parse().unwrap_or_else(|_| panic!("{block}"));
    assert!(block_share >= 50.0, "{out}");
    // A configuration given to --params drives the lag whole: the same
    // aggressive profile with the target closing, from a file, is the same data.
    let config = p("aggressive.toml");
    let text = "[[profile]]\nname = \"x\"\nbase = \"aggressive\"\n[profile.execution]\nclosing = \"target\"\n";
    std::fs::write(&config, text).unwrap();
    let from_file = p("from-file.csv");
    let args = ["data", "synth", "--params", &config, "--interactions", "30", "--seed", "2", "--scenes", "ramp"];
    mrldm(args.iter().copied().chain(["--out", from_file.as_str()])).unwrap();
    assert!(std::fs::read(&from_file).unwrap() == std::fs::read(&agg).unwrap(), "--params dropped part of the profile");
    // With --from-decisions every label is its sample's decision's.
    let decided = p("decided.csv");
    let out =
        mrldm(["data", "label", &agg, "--out", &decided, "--decisions", &agg_decisions, "--from-decisions"]).unwrap();
    assert!(String::from_utf8(out).unwrap().contains("--from-decisions"));
    let rows = |path: &str| -> Vec<Vec<String>> {
        let text = std::fs::read_to_string(path).unwrap();
        text.lines().skip(1).map(|l| l.split(',').map(str::to_string).collect()).collect()
    };
    let by_sample: std::collections::HashMap<(String, String), String> =
        rows(&agg_decisions).into_iter().map(|r| ((r[0].clone(), r[1].clone()), r[2].clone())).collect();
    let (labelled, rule) = (rows(&decided), rows(&labels));
    assert_eq!(labelled.len(), rule.len(), "the same samples as the rule's");
    let mut closing = 0;
    for r in &labelled {
        let want = match by_sample[&(r[0].clone(), r[1].clone())].as_str() {
            "yield_behind" => "yield_behind",
            "yield_ahead" | "block" => "gap_closing",
            _ => "do_nothing",
        };
        assert_eq!(r[2], want, "{r:?}");
        closing += usize::from(want == "gap_closing");
    }
    assert!(closing > 0);
    let err = mrldm(["data", "label", &agg, "--out", &decided, "--from-decisions"]).unwrap_err();
    assert!(err.contains("--decisions"), "{err}");
    // A decisions file that does not cover the data is an error, not a silent gap.
    std::fs::write(&decisions, "interaction_id,t,decision\nsynth-0,0,block\n").unwrap();
    let err = mrldm(["data", "label", &data, "--out", &labels, "--decisions", &decisions]).unwrap_err();
    assert!(err.contains("no decision for interaction"), "{err}");
    std::fs::write(&decisions, "interaction_id,t,decision\nsynth-0,0,swerve\n").unwrap();
    let err = mrldm(["data", "label", &data, "--out", &labels, "--decisions", &decisions]).unwrap_err();
    assert!(err.contains("unknown decision \"swerve\""), "{err}");
}

#[test]
fn baselines_folds_and_annealing_from_the_command_line_are_seeded() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("mix.csv");
    synth_mix(&data, &["polite", "passive"], 24, 4);
    let run = |out: &str| -> serde_json::Value {
        let args = ["calibrate", "global", "--starts", "2", "--max-iters", "25", "--folds", "3", "--anneal", "1,0.02"];
        let text = mrldm(args.iter().copied().chain([data.as_str(), "--out", out])).unwrap();
        serde_json::from_slice(&text).unwrap()
    };
    let (a, b) = (run(&p("a.toml")), run(&p("b.toml")));
    // Everything but the wall times is the same for the same seed.
    let strip = |mut v: serde_json::Value| {
        for k in ["time_s", "us_per_decision", "data"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(strip(a.clone()), strip(b));
    let base = &a["baselines"];
    let prior = base["prior_mae"].as_f64().unwrap();
    assert_eq!(a["beats_prior"], serde_json::json!(a["mae"].as_f64().unwrap() < prior - 1e-12));
    // The label prior is one minus the majority label's share.
    let shares = base["frequencies"].as_object().unwrap();
    let top = shares.values().map(|v| v.as_f64().unwrap()).fold(0.0, f64::max);
    assert!((prior - (1.0 - top)).abs() < 1e-12, "{base}");
    let cv = &a["held_out"];
    assert_eq!(cv["per_fold"].as_array().unwrap().len(), 3);
    let held: u64 = cv["per_fold"].as_array().unwrap().iter().map(|f| f["test_interactions"].as_u64().unwrap()).sum();
    assert_eq!(held, a["interactions"].as_u64().unwrap(), "every interaction held out once");
    let stages = a["anneal"].as_array().unwrap();
    assert_eq!(stages.iter().map(|s| s["beta"].as_f64().unwrap()).collect::<Vec<_>>(), [1.0, 0.02]);
    assert_eq!(stages[1]["mae"], a["mae"], "the result is the last stage's");
    assert!(mrldm(["calibrate", "global", "--anneal", "0", &data, "--out", &p("c.toml")]).is_err());
}

#[test]
fn the_log_loss_search_is_seeded_and_lowers_the_log_loss() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("mix.csv");
    synth_mix(&data, &["polite", "passive"], 24, 4);
    let run = |loss: &str, out: &str| -> serde_json::Value {
        let args = ["calibrate", "global", "--starts", "2", "--max-iters", "40", "--loss", loss];
        serde_json::from_slice(&mrldm(args.iter().copied().chain([data.as_str(), "--out", out])).unwrap()).unwrap()
    };
    let (a, b, mae) = (run("log-loss", &p("a.toml")), run("log-loss", &p("b.toml")), run("mae", &p("m.toml")));
    assert_eq!((a["loss"].as_str(), mae["loss"].as_str()), (Some("log_loss"), Some("mae")));
    assert_eq!(a["params"], b["params"], "seeded");
    let ll = |v: &serde_json::Value| v["log_loss"].as_f64().unwrap();
    assert!(ll(&a) < ll(&mae), "searching the log-loss: {}, searching the MAE: {}", ll(&a), ll(&mae));
    // The JSON's log-loss is what evaluate gives the written parameters.
    let eval: serde_json::Value =
        serde_json::from_slice(&mrldm(["calibrate", "evaluate", "--params", &p("a.toml"), &data]).unwrap()).unwrap();
    assert!((ll(&eval) - ll(&a)).abs() < 1e-9, "{} vs {}", ll(&eval), ll(&a));
    assert!((eval["mae"].as_f64().unwrap() - a["mae"].as_f64().unwrap()).abs() < 1e-9);
}

#[test]
fn a_fixed_parameter_keeps_its_value_and_bad_fixes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("syn.csv");
    synth_mix(&data, &["polite"], 12, 6);
    let base = ["calibrate", "global", "--starts", "2", "--max-iters", "30", "--design", "lhs"];
    let out =
        mrldm(base.iter().copied().chain(["--fix", "tau=1.5,phi6=0.2", data.as_str(), "--out", &p("f.toml")])).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(v["params"]["tau"], 1.5);
    assert_eq!(v["params"]["phi6"], 0.2);
    let free = mrldm(base.iter().copied().chain([data.as_str(), "--out", &p("g.toml")])).unwrap();
    let w: serde_json::Value = serde_json::from_slice(&free).unwrap();
    assert_ne!(w["params"]["tau"], 1.5, "without --fix tau is calibrated");
    for bad in ["tau", "beta=0.1", "tau=99", "phi1=x"] {
        let err = mrldm(base.iter().copied().chain(["--fix", bad, data.as_str(), "--out", &p("h.toml")])).unwrap_err();
        assert!(err.contains("--fix"), "{bad}: {err}");
    }
}

#[test]
fn a_per_lag_calibration_becomes_a_population_the_service_loads() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (data, lags) = (p("syn.csv"), p("lags.csv"));
    synth_mix(&data, &["polite", "passive"], 10, 3);
    mrldm(["calibrate", "per-lag", "--starts", "1", "--max-iters", "15", &data, "--out", &lags]).unwrap();
    let text = std::fs::read_to_string(p("lags.population.toml")).unwrap();
    let config = ServiceConfig::from_toml(&text).unwrap();
    assert_eq!(config.profiles.len(), 1);
    let members = &config.profiles[0].members;
    let mut rows = csv::Reader::from_path(&lags).unwrap();
    let headers = rows.headers().unwrap().clone();
    let col = |n: &str| headers.iter().position(|h| h == n).unwrap();
    let records: Vec<csv::StringRecord> = rows.records().map(|r| r.unwrap()).collect();
    assert_eq!(members.len(), records.len(), "one member per calibrated lag");
    for (m, r) in members.iter().zip(&records) {
        assert_eq!(m.phi1, r[col("phi1")].parse::<f64>().unwrap());
        assert_eq!(m.phi6, r[col("phi6")].parse::<f64>().unwrap());
        assert_eq!(m.tau, r[col("tau")].parse::<f64>().unwrap());
    }
    // The service starts with it.
    mrldm::engine::Stepper::new(16, &config.profiles, config.seed).unwrap();
}

/// Label shares (do nothing, yield behind, gap closing) of labelled data.
fn shares(data: &[mrldm::calibrate::data::Interaction]) -> ([f64; 3], usize) {
    let mut counts = [0usize; 3];
    for it in data {
        for l in labels::label(it).unwrap_or_default() {
            counts[match l {
                labels::Label::DoNothing => 0,
                labels::Label::YieldBehind => 1,
                labels::Label::GapClosing => 2,
            }] += 1;
        }
    }
    let n: usize = counts.iter().sum();
    (counts.map(|c| c as f64 / n.max(1) as f64), n)
}

#[test]
fn on_a_synthetic_mixed_population_the_population_reproduces_the_label_shares() {
    let truth: Vec<Profile> = ["polite", "passive", "aggressive"].map(|n| Profile::builtin(n).unwrap()).to_vec();
    let data = synth::population(&truth, 90, 21, 0.05).unwrap();
    let labelled: Vec<_> = data.iter().filter_map(|i| labels::label(i).map(|l| (i, l))).collect();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let setup = fit::MrLdmSetup::new(Profile::default().mrldm, SPACING);
    // A population from per-lag fits, driven through the same scenes.
    let lags = fit::calibrate_per_lag(
        &refs,
        setup,
        fit::Search { starts: 1, seed: 2, max_iters: 60, ..Default::default() },
        &fit::silent(),
    )
    .unwrap();
    let members: Vec<Profile> =
        lags.iter().map(|f| Profile { mrldm: f.fit.params.params, ..Profile::default() }).collect();
    let simulated = synth::population(&members, 90, 22, 0.05).unwrap();
    let ((want, n_data), (got, n_sim)) = (shares(&data), shares(&simulated));
    println!("data {want:?} ({n_data}), population {got:?} ({n_sim})");
    for k in 0..3 {
        assert!((want[k] - got[k]).abs() < 0.05, "label {k}: data {want:?}, population {got:?}");
    }
}

#[test]
fn on_a_synthetic_mixed_population_the_leader_rate_fit_beats_the_prior_held_out() {
    // Polite, passive and aggressive lags in ramp scenes with the target
    // closing, labelled by the paper's rule: one global set of the paper's
    // payoffs stays on the prior here (docs/CALIBRATION.md), the leader-rate
    // extension does not (measured: 0.2037 held out over 3 folds, the
    // prior 0.3354).
    let mut truth: Vec<Profile> = ["polite", "passive", "aggressive"].map(|n| Profile::builtin(n).unwrap()).to_vec();
    for t in &mut truth {
        t.execution.closing = Closing::Target;
    }
    let data = synth::population_in(synth::Scenes::Ramp, &truth, 90, 21, 0.05).unwrap();
    let labelled: Vec<_> = data.iter().filter_map(|(i, _)| labels::label(i).map(|l| (i, l))).collect();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let setup = fit::MrLdmSetup::new(Profile::default().mrldm, SPACING);
    let search = fit::Search { starts: 2, seed: 1, max_iters: 120, ..Default::default() };
    let cv = fit::cross_validate(&refs, fit::MrLdmLeaderRate::new(setup), search, 3, 1, &fit::silent()).unwrap();
    println!("held out {} against the prior's {}", cv.mae, cv.prior_mae);
    assert!(cv.mae < cv.prior_mae - 0.1, "held out {} against the prior's {}", cv.mae, cv.prior_mae);
}

#[test]
fn both_extensions_calibrate_and_load_in_the_service() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("syn.csv");
    synth_mix(&data, &["polite", "passive"], 12, 8);
    for (extension, field) in [("ramp-yield", "ramp_yield"), ("leader-rate", "leader_rate")] {
        let args = ["calibrate", "global", "--starts", "2", "--max-iters", "30", "--extension", extension];
        let out = mrldm(args.iter().copied().chain([data.as_str(), "--out", &p("ext.toml")])).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert_eq!(v["parameters"], 10);
        let r = v["params"][field].as_f64().unwrap();
        assert!((0.0..=3.0).contains(&r), "{v}");
        let config = ServiceConfig::from_toml(&std::fs::read_to_string(p("ext.toml")).unwrap()).unwrap();
        let params = config.profiles[0].profile.mrldm;
        assert_eq!(if field == "ramp_yield" { params.ramp_yield } else { params.leader_rate }, r);
        let rglc = ["calibrate", "global", "--extension", extension, "--rglc", &data, "--out", &p("x.toml")];
        let err = mrldm(rglc).unwrap_err();
        assert!(err.contains("'--extension <EXTENSION>' cannot be used with '--rglc'"), "{err}");
    }
}

/// Synthetic data labelled with the decisions that generated it (what
/// `mrldm label --from-decisions` writes), from a set no built-in profile
/// uses, in ramp scenes with the target closing and noise.
fn decision_labelled(
    truth: MrLdmParams,
    n: usize,
    seed: u64,
) -> Vec<(mrldm::calibrate::data::Interaction, Vec<Label>)> {
    let mut profile = Profile { mrldm: truth, ..Profile::default() };
    profile.execution.closing = Closing::Target;
    synth::population_in(synth::Scenes::Ramp, &[profile], n, seed, 0.05)
        .unwrap()
        .into_iter()
        .filter(|(it, _)| labels::label(it).is_some())
        .map(|(it, d)| (it, d.iter().map(|d| d.map_or(Label::DoNothing, Label::of_decision)).collect()))
        .collect()
}

#[test]
fn the_log_loss_gives_back_what_the_decisions_identify() {
    let set = |p: [f64; 9], window_s: f64| MrLdmParams {
        phi1: p[0],
        phi2: p[1],
        phi3: p[2],
        phi4: p[3],
        phi5: p[4],
        phi6: p[5],
        phi7: p[6],
        phi8: p[7],
        tau: p[8],
        window_s,
        ..MrLdmParams::default()
    };
    // The two sets of docs/results/CALIBRATION.md, "Recovering a generating set", 100
    // interactions each: A with the default 2-s decision window (every
    // decision but block common), B deciding every step (mostly do nothing
    // and yield ahead), and B with the 2-s window scored as the lag holds
    // its decisions; for each, the parameters its decisions pin down and
    // the tolerance.
    let a = set([1.6, 1.25, 2.5, 2.0, 2.5, 0.15, 1.8, 2.0, 1.5], 2.0);
    let b = |window_s| set([2.2, 1.6, 2.0, 2.5, 1.8, 0.35, 2.4, 1.5, 1.2], window_s);
    let b_identified: &[(usize, f64)] = &[(1, 0.2), (2, 0.15), (5, 0.1), (8, 0.2)];
    // A held decision is one draw a window: with the 2-s window the
    // parameters wander along a valley of equal likelihood (docs/CALIBRATION.md),
    // so the held-window case checks the likelihood and the MAE only, and A
    // scored sample by sample pins only phi2 on 100 interactions: phi1, phi6
    // and phi7 came back within the tolerances below (0.3, 0.1, 0.5) on 1 of
    // 6 independent datasets of the lags' counter-based stream and 2 of 3 of
    // the ChaCha8 stream before it; at 400 interactions, on 1 of 2 of this
    // stream's (the other stalled the search short of the generating set's
    // likelihood) and both of the old stream's in docs/results/CALIBRATION.md,
    // "Recovering a generating set".
    type Case<'a> = (MrLdmParams, Scoring, &'a [(usize, f64)]);
    let cases: [Case; 3] = [
        (a, Scoring::EachSample, &[(1, 0.2)]),
        (b(0.0), Scoring::EachSample, b_identified),
        (b(2.0), Scoring::HeldWindow, &[]),
    ];
    for (truth, scoring, identified) in cases {
        let data = decision_labelled(truth, 100, 300);
        let refs: Vec<_> = data.iter().map(|(i, l)| (i, l.as_slice())).collect();
        let paper = mrldm::calibrate::label_model::LabelModel::paper();
        let truth_score = objective::score_through(&MrLdm::new(truth).unwrap(), &SPACING, &refs, &paper, scoring);
        if scoring == Scoring::HeldWindow {
            // Scored as the lag decided, the generating set explains its
            // decisions far better than sample by sample.
            let each = objective::score(&MrLdm::new(truth).unwrap(), &SPACING, &refs).log_loss;
            assert!(truth_score.log_loss < 0.5 * each, "held {} against each sample {each}", truth_score.log_loss);
        }
        // From the defaults, with the generating window (not searched).
        let start = MrLdmParams { window_s: truth.window_s, ..Profile::default().mrldm };
        let setup = fit::MrLdmSetup { scoring, ..fit::MrLdmSetup::new(start, SPACING) };
        let search = fit::Search { loss: fit::Loss::LogLoss, ..Default::default() };
        let f = fit::calibrate(&refs, setup, search, &fit::silent()).unwrap();
        // The search reaches the generating set's likelihood, and its MAE
        // is within 0.02 of the generating set's.
        let (got, want) = (f.score.log_loss, truth_score.log_loss);
        assert!(got <= want + 0.005, "{scoring:?}: log-loss {got} against the generating set's {want}");
        assert!(f.score.mae <= truth_score.mae + 0.02, "MAE {} against {}", f.score.mae, truth_score.mae);
        let (got, want) = (f.params.values(), fit::MrLdmSetup::new(truth, SPACING).values());
        for &(i, tol) in identified {
            let name = fit::NAMES[i];
            assert!(
                (got[i] - want[i]).abs() <= tol,
                "{scoring:?}: {name} = {}, generated with {} (tolerance {tol})",
                got[i],
                want[i]
            );
        }
    }
}

#[test]
fn beta_can_be_calibrated_as_a_tenth_parameter() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("syn.csv");
    synth_mix(&data, &["polite"], 12, 9);
    let args = ["calibrate", "global", "--starts", "3", "--max-iters", "30", "--calibrate-beta"];
    let v: serde_json::Value =
        serde_json::from_slice(&mrldm(args.iter().copied().chain([data.as_str(), "--out", &p("b.toml")])).unwrap())
            .unwrap();
    assert_eq!(v["parameters"], 10);
    let beta = v["params"]["beta"].as_f64().unwrap();
    assert!((0.001..=1.0).contains(&beta), "{v}");
    let config = ServiceConfig::from_toml(&std::fs::read_to_string(p("b.toml")).unwrap()).unwrap();
    assert_eq!(config.profiles[0].profile.mrldm.beta, beta);
    // Held at a value, it stays there.
    let fixed: serde_json::Value = serde_json::from_slice(
        &mrldm(args.iter().copied().chain(["--fix", "beta=0.05", data.as_str(), "--out", &p("c.toml")])).unwrap(),
    )
    .unwrap();
    assert_eq!(fixed["params"]["beta"], 0.05);
    assert!(mrldm(args.iter().copied().chain(["--beta", "0.1", data.as_str(), "--out", &p("d.toml")])).is_err());
}

#[test]
fn the_report_draws_a_population() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("syn.csv");
    synth_mix(&data, &["polite", "passive"], 8, 5);
    mrldm(["calibrate", "global", "--starts", "1", "--max-iters", "10", &data, "--out", &p("g.toml")]).unwrap();
    mrldm(["calibrate", "per-lag", "--starts", "1", "--max-iters", "10", &data, "--out", &p("lags.csv")]).unwrap();
    let out = String::from_utf8(
        mrldm([
            "calibrate",
            "report",
            "--global",
            &p("g.json"),
            "--population",
            &p("lags.population.toml"),
            "--out",
            &p("r"),
        ])
        .unwrap(),
    )
    .unwrap();
    let members =
        ServiceConfig::from_toml(&std::fs::read_to_string(p("lags.population.toml")).unwrap()).unwrap().profiles[0]
            .members
            .len();
    assert!(out.contains(&format!("{members} members")), "{out}");
    assert_eq!(&std::fs::read(dir.path().join("r/population_params.png")).unwrap()[..4], b"\x89PNG");
    // A configuration without a population is refused with its name.
    std::fs::write(p("plain.toml"), "capacity = 8\n").unwrap();
    let err =
        mrldm(["calibrate", "report", "--global", &p("g.json"), "--population", &p("plain.toml"), "--out", &p("r2")])
            .unwrap_err();
    assert!(err.contains("no population"), "{err}");
}

#[test]
fn a_label_model_is_measured_from_the_decisions_and_the_log_likelihood_goes_through_it() {
    use mrldm::calibrate::label_model::LabelModel;
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (data, decisions, labels, model) = (p("agg.csv"), p("agg.dec.csv"), p("agg.lab.csv"), p("m.toml"));
    let mut synth = vec!["data", "synth", "--profile", "aggressive", "--interactions", "30", "--seed", "2"];
    synth.extend(["--scenes", "ramp", "--closing", "target", "--out", &data, "--decisions", &decisions]);
    mrldm(synth).unwrap();
    mrldm(["data", "label", &data, "--out", &labels, "--decisions", &decisions, "--label-model", &model]).unwrap();
    // The file holds each decision's label shares as counted in process.
    let mut target = Profile::builtin("aggressive").unwrap();
    target.execution.closing = Closing::Target;
    let agreement = synth::agreement(synth::Scenes::Ramp, &target, 30, 2).unwrap();
    let (want, samples) = LabelModel::measured(&agreement);
    let got = LabelModel::read(std::path::Path::new(&model)).unwrap();
    assert_eq!(got, want);
    assert!(!got.is_paper() && samples.iter().any(|n| *n >= 200), "{samples:?}");
    // A log-likelihood fit through it: seeded, reported with the file, and
    // its log-loss is the one the model gives the written parameters.
    let run = |extra: &[&str], out: &str| -> Result<serde_json::Value, String> {
        let mut args = vec!["calibrate", "global", "--starts", "2", "--max-iters", "40", "--labels", &labels];
        args.extend_from_slice(extra);
        args.extend([data.as_str(), "--out", out]);
        mrldm(args).map(|o| serde_json::from_slice(&o).unwrap())
    };
    let through = ["--loss", "log-loss", "--label-model", model.as_str()];
    let (a, b) = (run(&through, &p("a.toml")).unwrap(), run(&through, &p("b.toml")).unwrap());
    assert_eq!(a["params"], b["params"], "seeded");
    assert_eq!(a["label_model"].as_str(), Some(model.as_str()));
    let plain = run(&["--loss", "log-loss"], &p("c.toml")).unwrap();
    assert!(plain.get("label_model").is_none());
    let (params, spacing) = mrldm::calibrate::params::read(std::path::Path::new(&p("a.toml"))).unwrap();
    let data_read = mrldm::calibrate::data::read(std::path::Path::new(&data), false).unwrap();
    let labelled =
        mrldm::calibrate::samples::labelled(&data_read.interactions, Some(std::path::Path::new(&labels))).unwrap();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let model_ll =
        objective::score_through(&MrLdm::new(params).unwrap(), &spacing, &refs, &got, Scoring::EachSample).log_loss;
    let paper_ll = objective::score(&MrLdm::new(params).unwrap(), &spacing, &refs).log_loss;
    let ll = a["log_loss"].as_f64().unwrap();
    assert!((ll - model_ll).abs() < 1e-9, "{ll} vs {model_ll}");
    assert!((ll - paper_ll).abs() > 1e-6, "the label model changed nothing");
    // The paper's MAE scores one label per decision: no label model there.
    let err = run(&["--label-model", model.as_str()], &p("d.toml")).unwrap_err();
    assert!(err.contains("--loss log-loss"), "{err}");
    let err = mrldm(["data", "label", &data, "--out", &labels, "--label-model", &model]).unwrap_err();
    assert!(err.contains("--decisions"), "{err}");
}

#[test]
fn shrinkage_holds_a_fit_of_few_observations_near_its_base() {
    let data = synth::interactions(&Profile::builtin("polite").unwrap(), 2, 3, 0.05).unwrap();
    let labelled: Vec<_> = data.iter().filter_map(|it| labels::label(it).map(|l| (it, l))).collect();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let setup = fit::MrLdmSetup::new(Profile::default().mrldm, SPACING);
    let base = setup.values();
    let search = fit::Search { starts: 1, seed: 2, max_iters: 80, loss: fit::Loss::LogLoss, ..Default::default() };
    let distance = |shrink: f64| {
        let f = fit::calibrate(&refs, setup, fit::Search { shrink, ..search }, &fit::silent()).unwrap();
        let d: f64 = f.params.values().iter().zip(&base).map(|(a, b)| (a - b).abs()).sum();
        (d, f.score.log_loss)
    };
    let (free, free_ll) = distance(0.0);
    let (some, some_ll) = distance(30.0);
    let (held, _) = distance(1e9);
    assert!(free > 0.1, "the free fit moves: {free}");
    assert!(some < free, "shrinkage pulls towards the base: {some} vs {free}");
    assert!(free_ll <= some_ll + 1e-12, "the free fit fits its data at least as well");
    assert!(held < 1e-3, "a huge weight holds the base: {held}");
    for bad in ["-1", "nan", "inf"] {
        let arg = format!("--shrink={bad}");
        let err = mrldm(["calibrate", "global", &arg, "never.csv", "--out", "never.toml"]).unwrap_err();
        assert!(err.contains("--shrink") && err.contains("finite weight"), "{bad}: {err}");
    }
}

#[test]
fn held_window_scoring_is_chosen_on_the_command_line_and_named_in_the_json() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (data, decisions, labels) = (p("d.csv"), p("d.dec.csv"), p("d.lab.csv"));
    let synth = ["data", "synth", "--profile", "default", "--interactions", "12", "--seed", "4", "--scenes", "ramp"];
    mrldm(synth.iter().copied().chain(["--out", &data, "--decisions", &decisions])).unwrap();
    mrldm(["data", "label", &data, "--out", &labels, "--decisions", &decisions, "--from-decisions"]).unwrap();
    std::fs::write(p("default.toml"), "window_s = 2.0\n").unwrap();
    let evaluate = |scoring: &str| -> serde_json::Value {
        let args =
            ["calibrate", "evaluate", "--params", &p("default.toml"), &data, "--labels", &labels, "--scoring", scoring];
        serde_json::from_slice(&mrldm(args).unwrap()).unwrap()
    };
    let (held, each) = (evaluate("held-window"), evaluate("each-sample"));
    // The command scores as the library does.
    let data_read = mrldm::calibrate::data::read(std::path::Path::new(&data), false).unwrap();
    let labelled =
        mrldm::calibrate::samples::labelled(&data_read.interactions, Some(std::path::Path::new(&labels))).unwrap();
    let refs: Vec<_> = labelled.iter().map(|(i, l)| (*i, l.as_slice())).collect();
    let paper = mrldm::calibrate::label_model::LabelModel::paper();
    let model = MrLdm::new(Profile::default().mrldm).unwrap();
    let want = objective::score_through(&model, &SPACING, &refs, &paper, Scoring::HeldWindow);
    assert_eq!(held["log_loss"].as_f64().unwrap().to_bits(), want.log_loss.to_bits());
    assert!(held["log_loss"].as_f64().unwrap() < each["log_loss"].as_f64().unwrap(), "{held} {each}");
    // Calibration names it in its JSON (and not otherwise); RGLC refuses it.
    let calibrate = |extra: &[&str], out: &str| {
        let mut args = vec!["calibrate", "global", "--starts", "1", "--max-iters", "20", "--labels", &labels];
        args.extend_from_slice(extra);
        args.extend([data.as_str(), "--out", out]);
        mrldm(args).map(|o| serde_json::from_slice::<serde_json::Value>(&o).unwrap())
    };
    let c = calibrate(&["--scoring", "held-window"], &p("c.toml")).unwrap();
    assert_eq!(c["scoring"].as_str(), Some("held-window"));
    assert!(calibrate(&[], &p("e.toml")).unwrap().get("scoring").is_none());
    let err = calibrate(&["--scoring", "held-window", "--rglc"], &p("r.toml")).unwrap_err();
    assert!(err.contains("'--scoring <SCORING>' cannot be used with '--rglc'"), "{err}");
}

#[test]
fn car_following_calibration_writes_a_loadable_profile_that_replays_the_lags_better() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let data = p("passive.csv");
    let synth = ["data", "synth", "--profile", "passive", "--interactions", "20", "--seed", "6", "--scenes", "ramp"];
    mrldm(synth.iter().copied().chain(["--out", data.as_str()])).unwrap();
    std::fs::write(p("start.toml"), "[[profile]]\nname = \"mine\"\nbase = \"polite\"\n").unwrap();
    let run = |out: &str| -> serde_json::Value {
        let args = ["calibrate", "car-following", &data, "--params", &p("start.toml"), "--starts", "2"];
        serde_json::from_slice(&mrldm(args.iter().copied().chain(["--max-iters", "150", "--out", out])).unwrap())
            .unwrap()
    };
    let (a, b) = (run(&p("a.toml")), run(&p("b.toml")));
    assert_eq!(a["params"], b["params"], "seeded");
    let (fit, start) = (a["score"]["rmse_gap_m"].as_f64().unwrap(), a["start_score"]["rmse_gap_m"].as_f64().unwrap());
    assert!(fit < start, "the fit replays the lags better: {fit} against {start}");
    // The written profile is the starting one with the fitted IDM.
    let config = ServiceConfig::from_toml(&std::fs::read_to_string(p("a.toml")).unwrap()).unwrap();
    let profile = &config.profiles[0].profile;
    assert_eq!(profile.mrldm, Profile::builtin("polite").unwrap().mrldm);
    let idm = profile.mr_idm.idm;
    assert_eq!(a["params"]["time_headway_s"].as_f64().unwrap(), idm.time_headway_s);
    assert_eq!(a["params"]["a_mps2"].as_f64().unwrap(), idm.a_mps2);
    // Not with RGLC, nor with the options of MR-LDM's calibration: the
    // subcommand has none of them.
    let args = ["calibrate", "car-following", "--rglc", data.as_str(), "--out", "never.toml"];
    assert!(mrldm(args).unwrap_err().contains("unexpected argument '--rglc'"));
    for extra in [["--loss", "log-loss"], ["--scoring", "held-window"], ["--fix", "tau=1.5"], ["--method", "pso"]] {
        let args = ["calibrate", "car-following", extra[0], extra[1], data.as_str(), "--out", "never.toml"];
        let err = mrldm(args).unwrap_err();
        assert!(err.contains(&format!("unexpected argument '{}'", extra[0])), "{err}");
    }
}

#[test]
fn a_horizon_scores_each_label_from_an_earlier_state_and_names_itself() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let (data, labels) = (p("d.csv"), p("l.csv"));
    synth_mix(&data, &["polite", "aggressive"], 12, 5);
    mrldm(["data", "label", &data, "--out", &labels]).unwrap();
    std::fs::write(p("default.toml"), "phi1 = 1.6\n").unwrap();
    let evaluate = |h: &str| -> Result<serde_json::Value, String> {
        let horizon = format!("--horizon={h}");
        let args = ["calibrate", "evaluate", "--params", &p("default.toml"), &data, "--labels", &labels, &horizon];
        mrldm(args).map(|o| serde_json::from_slice(&o).unwrap())
    };
    let (now, later) = (evaluate("0").unwrap(), evaluate("1").unwrap());
    assert!(now.get("horizon_s").is_none(), "{now}");
    assert_eq!(later["horizon_s"].as_f64(), Some(1.0));
    // The command scores what the library scores on the shifted pairs.
    let read = mrldm::calibrate::data::read(std::path::Path::new(&data), false).unwrap();
    let labelled =
        mrldm::calibrate::samples::labelled(&read.interactions, Some(std::path::Path::new(&labels))).unwrap();
    let shifted = mrldm::calibrate::samples::ahead(&labelled, 1.0).unwrap();
    let refs: Vec<_> = shifted.iter().map(|(i, l)| (i, l.as_slice())).collect();
    let model = MrLdm::new(mrldm::lag::MrLdmParams { phi1: 1.6, ..Default::default() }).unwrap();
    let want = objective::score(&model, &SPACING, &refs);
    assert_eq!(later["mae"].as_f64().unwrap().to_bits(), want.mae.to_bits());
    // Ten samples per interaction fewer are scored (0.1 s steps), and the
    // baselines are counted on them.
    let n = |v: &serde_json::Value| v["observations"].as_u64().unwrap();
    assert_eq!(n(&now) - n(&later), 10 * labelled.len() as u64);
    assert_eq!(later["baselines"]["prior_mae"].as_f64().unwrap(), want.baselines.prior_mae);
    // A horizon that is no whole number of sample steps, or out of range, is refused.
    let err = evaluate("0.15").unwrap_err();
    assert!(err.contains("not a whole number of its 0.1"), "{err}");
    let err = evaluate("-1").unwrap_err();
    assert!(err.contains("must be a number of seconds in [0, 10]"), "{err}");
    // calibrate global takes it too, and says so in its JSON.
    let args = ["calibrate", "global", "--starts", "1", "--max-iters", "10", "--horizon", "2", &data];
    let fit: serde_json::Value =
        serde_json::from_slice(&mrldm(args.iter().copied().chain(["--out", &p("h.toml")])).unwrap()).unwrap();
    assert_eq!(fit["horizon_s"].as_f64(), Some(2.0));
}
