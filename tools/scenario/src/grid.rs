//! A grid of plausible merge states, for checking the model's findings and
//! comparing design choices over many situations at once.

use mrldm_model::lag::{GameState, Kinematics};

/// Merge states a lag meets: lag at 15 or 25 m/s; merger from 20 m behind to
/// 60 m ahead (front to front, 5 m steps), 5 m/s slower, level or 3 m/s
/// faster, on the ramp (3.5 m to the side) or half way over (1.75 m), 50, 150
/// or 300 m before the ramp end; with no leader or one 40 m ahead of the
/// merger at the lag's speed. 1224 states.
pub fn merge_states() -> Vec<GameState> {
    let mut out = Vec::new();
    for v_lag in [15.0, 25.0] {
        for dx in (-20..=60).step_by(5) {
            for dv in [-5.0, 0.0, 3.0] {
                for dy in [3.5, 1.75] {
                    for ramp in [50.0, 150.0, 300.0] {
                        for leader in [None, Some(40.0)] {
                            let merger = Kinematics { s: f64::from(dx), d: -dy, v: v_lag + dv };
                            out.push(GameState {
                                lag: Kinematics { s: 0.0, d: 0.0, v: v_lag },
                                merger,
                                leader: leader.map(|g: f64| Kinematics { s: merger.s + g, d: 0.0, v: v_lag }),
                                ramp_end_s: merger.s + ramp,
                            });
                        }
                    }
                }
            }
        }
    }
    out
}
