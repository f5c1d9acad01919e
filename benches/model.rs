//! In-process costs of the model's pieces (criterion).
//!
//! Run: `cargo bench --bench model`. Results and machine: BENCHMARKS.md.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};

use mrldm::dynamics::{integrate, ExecutionState, FollowingInput, IdmParams, LeaderGap, MergerView};
use mrldm::lag::nash::equilibria;
use mrldm::lag::usmht::Usmht;
use mrldm::lag::{GameState, Kinematics, LagAction, LagDecision, MergerSpacing};
use mrldm::profile::Profile;
use mrldm::rglc::{LeaderGaps, Rglc, RglcHistory, RglcParams, RglcState};

const SPACING: MergerSpacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };

fn state(k: u32) -> GameState {
    // Vary the state a little per call so nothing is constant-folded.
    let dx = 10.0 + f64::from(k % 40);
    GameState {
        lag: Kinematics { s: 0.0, d: 0.0, v: 25.0 },
        merger: Kinematics { s: dx, d: -3.5, v: 22.0 },
        leader: Some(Kinematics { s: dx + 50.0, d: 0.0, v: 25.0 }),
        ramp_end_s: 250.0,
    }
}

/// Every benchmark of the model. Longer than 80 lines: one block per
/// measured function, read top to bottom as the table they make.
#[allow(clippy::too_many_lines)]
fn bench(c: &mut Criterion) {
    let profile = Profile::builtin("default").unwrap();
    let (model, executor) = profile.prepare().unwrap();

    let f = Usmht::new(2.0, 1.0).unwrap();
    let mut x = 0.0_f64;
    c.bench_function("usmht eval", |b| {
        b.iter(|| {
            x += 0.001;
            f.eval(black_box(x), 1.0)
        })
    });

    c.bench_function("usmht shift solve (per parameter set, not per step)", |b| {
        b.iter(|| Usmht::new(black_box(2.5), black_box(1000.0)).unwrap())
    });

    let mut k = 0;
    c.bench_function("payoffs (PTH, Psi, s_lat, s_ramp, Q*, P*)", |b| {
        b.iter(|| {
            k += 1;
            model.payoff_model().evaluate(black_box(&state(k)), &SPACING)
        })
    });

    let game = model.solve(&state(3), &SPACING, None).game;
    c.bench_function("all equilibria of the 2x4 game", |b| b.iter(|| equilibria(black_box(&game))));

    c.bench_function("solve: payoffs + equilibria + selection + QRE", |b| {
        b.iter(|| {
            k += 1;
            model.solve(black_box(&state(k)), &SPACING, None).qre
        })
    });

    // The window is zero so every step resamples: the worst case.
    let mut params = profile.mrldm;
    params.window_s = 0.0;
    let resampling = mrldm::lag::MrLdm::new(params).unwrap();
    let mut decision = LagDecision::new(1, 1);
    c.bench_function("one lag decision (payoffs, equilibria, QRE, sampling)", |b| {
        b.iter(|| {
            k += 1;
            decision.step(&resampling, black_box(&state(k)), &SPACING, 0.1).unwrap().action
        })
    });

    let rglc = Rglc::new(RglcParams::default()).unwrap();
    let mut history = RglcHistory::default();
    let mut t = 0.0;
    c.bench_function("one RGLC decision (stage game, accumulation, equilibria)", |b| {
        b.iter(|| {
            k += 1;
            t += 0.1;
            let g = state(k);
            let s = RglcState {
                lag_v: g.lag.v,
                merger_v: g.merger.v,
                lag_gap_m: g.merger.s - 4.8 - g.lag.s,
                leader: g.leader.map(|l| LeaderGaps {
                    v: l.v,
                    merger_gap_m: l.s - 4.8 - g.merger.s,
                    lag_gap_m: l.s - 4.8,
                }),
                remaining_m: g.ramp_end_s - g.merger.s,
            };
            rglc.step(t, black_box(&s), &mut history).unwrap()
        })
    });

    let idm = IdmParams::default();
    let (mut s, mut v) = (0.0, 20.0);
    c.bench_function("IDM step (acceleration + ballistic update)", |b| {
        b.iter(|| {
            let a = idm.acceleration(black_box(v), Some(LeaderGap::new(black_box(30.0), 19.0)));
            (s, v) = integrate(s, v, a, 0.01);
            if v < 1.0 {
                v = 20.0;
            }
            a
        })
    });

    let input = FollowingInput {
        v_mps: 25.0,
        leader: Some(LeaderGap { gap_m: 55.0, v_mps: 25.0 }),
        merger: Some(MergerView { gap_m: 15.0, v_mps: 22.0, dy_m: 3.5, dx_ramp_m: 200.0, room_ahead_m: Some(35.0) }),
    };
    let mut exec = ExecutionState::default();
    let mut i = 0usize;
    c.bench_function("execution (MR-IDM, one decision)", |b| {
        b.iter(|| {
            i += 1;
            executor.acceleration(&mut exec, LagAction::ALL[i % 4], black_box(&input))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
