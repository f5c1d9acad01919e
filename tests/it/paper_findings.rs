//! The paper's findings, checked on the model as built: the four Figure 4
//! parameter sets give four behaviours, and the Results section's parameter
//! effects hold over a grid of plausible merge states.

use mrldm::lag::{LagAction, MergerSpacing, MrLdm, MrLdmParams};
use mrldm::scenario::grid::merge_states;
use mrldm::scenario::report::{figure4, figure4_profile, FIGURE4_PROFILES};
use mrldm::scenario::{Agent, MergeScene};

const SPACING: MergerSpacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };

/// Over all states: P(action) never falls by more than round-off when the
/// parameter moves as the paper says, and rises on average by `min_mean`.
fn assert_effect(change: fn(&mut MrLdmParams), action: LagAction, min_mean: f64) {
    let base = MrLdmParams { beta: 0.02, ..MrLdmParams::default() };
    let mut moved = base;
    change(&mut moved);
    let (m0, m1) = (MrLdm::new(base).unwrap(), MrLdm::new(moved).unwrap());
    let states = merge_states();
    let mut total = 0.0;
    for st in &states {
        let q0 = m0.solve(st, &SPACING, None).qre[action.index()];
        let q1 = m1.solve(st, &SPACING, None).qre[action.index()];
        assert!(q1 >= q0 - 1e-9, "{action:?} fell from {q0} to {q1} in {st:?}");
        total += q1 - q0;
    }
    let mean = total / states.len() as f64;
    assert!(mean >= min_mean, "{action:?}: mean rise {mean} < {min_mean}");
}

#[test]
fn higher_phi6_more_do_nothing() {
    assert_effect(|p| p.phi6 += 0.1, LagAction::DoNothing, 0.05);
}

#[test]
fn lower_phi1_more_yield_behind() {
    assert_effect(|p| p.phi1 = 1.5, LagAction::YieldBehind, 0.05);
}

#[test]
fn lower_phi7_more_block() {
    assert_effect(|p| p.phi7 = 2.0, LagAction::Block, 0.05);
}

#[test]
fn lower_phi2_more_yield_ahead() {
    assert_effect(|p| p.phi2 = 1.5, LagAction::YieldAhead, 0.05);
}

#[test]
fn figure4_sets_give_four_different_behaviours() {
    let scene = MergeScene::default();
    let expected = [LagAction::YieldBehind, LagAction::YieldAhead, LagAction::Block, LagAction::DoNothing];
    for seed in [1, 2, 3, 17, 99] {
        let runs = figure4(&scene, seed).unwrap();
        let modes: Vec<_> = runs.iter().map(|(_, r)| r.mode_decision().unwrap()).collect();
        assert_eq!(modes, expected, "seed {seed}: {:?}", FIGURE4_PROFILES);
    }
}

#[test]
fn figure4_runs_are_safe_and_merge() {
    let scene = MergeScene::default();
    for seed in 1..=20 {
        for (name, run) in figure4(&scene, seed).unwrap() {
            assert_eq!(run.collisions, 0, "{name} seed {seed}");
            assert!(run.merged_at_s.is_some(), "{name} seed {seed}: the merger never merged");
            for s in &run.samples {
                assert!(s.v >= 0.0 && s.v.is_finite() && s.a.is_finite() && s.s.is_finite(), "{name}: {s:?}");
            }
        }
    }
}

#[test]
fn yield_behind_lets_the_merger_in_ahead_and_yield_ahead_behind() {
    let scene = MergeScene::default();
    let runs = figure4(&scene, 1).unwrap();
    let ahead_at_merge = |name: &str| {
        let run = &runs.iter().find(|(n, _)| *n == name).unwrap().1;
        let last = |agent| run.samples.iter().rev().find(|s| s.agent == agent).unwrap().s;
        last(Agent::Merger) - last(Agent::Lag)
    };
    assert!(ahead_at_merge("polite") > 0.0, "yield behind: merger should end ahead");
    assert!(ahead_at_merge("cooperative") < 0.0, "yield ahead: merger should end behind");
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let scene = MergeScene::default();
    let mut p = figure4_profile("polite", &scene).unwrap();
    p.mrldm.beta = 1.0;
    p.mrldm.sigma_s = 0.5;
    let a = scene.run(&p, 5).unwrap();
    let b = scene.run(&p, 5).unwrap();
    let bits = |r: &mrldm::scenario::Run| {
        r.samples.iter().map(|s| (s.s.to_bits(), s.v.to_bits(), s.a.to_bits(), s.decision)).collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    let c = scene.run(&p, 6).unwrap();
    assert_ne!(bits(&a), bits(&c), "a different seed should change a beta = 1 run");
}
