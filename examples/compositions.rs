//! Compares the game compositions on the paper's findings (docs/MODEL.md).
//!
//! Run: `cargo run --release --example compositions`
//!
//! 1. Parameter effects over a grid of merge states: for each finding
//!    (phi6 up -> more do nothing; phi1, phi7, phi2 down -> more yield
//!    behind, block, yield ahead) the share of states where the QRE
//!    probability of that action does not fall, and its mean change.
//! 2. The Figure 4 scene: for each target behaviour, whether some parameter
//!    set on a small grid makes it the lag's mode decision.

use mrldm::lag::{Composition, LagAction, MergerSpacing, MrLdm, MrLdmParams};
use mrldm::scenario::grid::merge_states;
use mrldm::scenario::report::figure4_profile;
use mrldm::scenario::MergeScene;

const SPACING: MergerSpacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };

fn main() {
    let base = MrLdmParams { beta: 0.02, ..MrLdmParams::default() };
    let states = merge_states();
    type Finding = (&'static str, LagAction, fn(&mut MrLdmParams));
    let findings: [Finding; 4] = [
        ("phi6 up", LagAction::DoNothing, |p| p.phi6 += 0.1),
        ("phi1 down", LagAction::YieldBehind, |p| p.phi1 = 1.0 + (p.phi1 - 1.0) * 0.5),
        ("phi7 down", LagAction::Block, |p| p.phi7 = 1.0 + (p.phi7 - 1.0) * 0.5),
        ("phi2 down", LagAction::YieldAhead, |p| p.phi2 = 1.0 + (p.phi2 - 1.0) * 0.5),
    ];
    println!("Parameter effects over {} states (share not falling, mean change of P(action)):", states.len());
    for comp in Composition::ALL {
        let mut line = format!("  {comp:<10?}");
        for (name, action, change) in &findings {
            let p0 = MrLdmParams { composition: comp, ..base };
            let mut p1 = p0;
            change(&mut p1);
            let (m0, m1) = (MrLdm::new(p0).unwrap(), MrLdm::new(p1).unwrap());
            let (mut ok, mut sum) = (0usize, 0.0);
            for st in &states {
                let d =
                    m1.solve(st, &SPACING, None).qre[action.index()] - m0.solve(st, &SPACING, None).qre[action.index()];
                ok += usize::from(d >= -1e-12);
                sum += d;
            }
            line += &format!(
                " | {name}: {:5.1} % {:+.3}",
                100.0 * ok as f64 / states.len() as f64,
                sum / states.len() as f64
            );
        }
        println!("{line}");
    }

    println!("\nFigure 4 scene: best share of the target decision over a parameter grid (seed 1):");
    let scene = MergeScene::default();
    for comp in Composition::ALL {
        let mut best: [(f64, String); 4] = Default::default();
        for phi1 in [1.05, 1.2, 1.5, 2.0, 3.0] {
            for phi2 in [1.05, 1.2, 1.5, 2.0, 3.0] {
                for phi6 in [0.0, 0.1, 0.2, 0.4] {
                    for phi7 in [1.05, 1.2, 1.5, 2.0, 3.0] {
                        let mut profile = figure4_profile("default", &scene).expect("built in");
                        profile.mrldm = MrLdmParams { phi1, phi2, phi6, phi7, composition: comp, ..base };
                        let run = scene.run(&profile, 1).unwrap();
                        let lag: Vec<_> = run.lag().collect();
                        for a in LagAction::ALL {
                            let share = lag.iter().filter(|s| s.decision == Some(a)).count() as f64 / lag.len() as f64;
                            if share > best[a.index()].0 {
                                best[a.index()] = (share, format!("phi1={phi1} phi2={phi2} phi6={phi6} phi7={phi7}"));
                            }
                        }
                    }
                }
            }
        }
        for a in LagAction::ALL {
            println!("  {comp:<10?} {:<13} {:5.1} %  ({})", a.name(), 100.0 * best[a.index()].0, best[a.index()].1);
        }
    }
}
