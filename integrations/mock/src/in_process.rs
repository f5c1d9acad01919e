//! The mock host's traffic against the service's logic in the same process:
//! the mock host's own driver over the in-process transport
//! ([`mrldm_engine::in_process::InProcess`]), no shared memory, no
//! deadline, so a run depends on its seed only. For measurements and tests
//! of the traffic itself (the service over shared memory is `host::run`).

use std::time::Duration;

use mrldm_engine::in_process::InProcess;
use mrldm_engine::ServiceConfig;

use crate::traffic::{Traffic, TrafficConfig};
use crate::{HostError, MockHostOptions};

/// What an in-process run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InProcessRun {
    /// Mergers that entered the ramp.
    pub mergers: u64,
    /// Mergers that completed their lane change.
    pub merged: u64,
    /// The longest a merger stood on the ramp without a break, s.
    pub longest_standing_s: f64,
    /// Collisions: pairs of vehicles that began to overlap.
    pub collisions: u64,
    /// Courtesy lane changes of main-lane vehicles.
    pub main_lane_changes: u64,
}

/// Runs `steps` steps of 0.1 s of the mock host's traffic (`traffic`, the
/// demo's by default) against a stepper with the default profiles and `seed`.
pub fn run(traffic: TrafficConfig, seed: u64, steps: u64) -> Result<InProcessRun, HostError> {
    let config = ServiceConfig::default();
    let mut transport = InProcess::new(traffic.max_agents + 8, &config.profiles, seed, 1)?;
    let options = MockHostOptions {
        prefix: "in-process".into(),
        steps,
        agents: traffic.max_agents,
        dt_s: 0.1,
        seed: traffic.seed,
        realtime: false,
        deadline: Duration::from_secs(1),
        ..MockHostOptions::default()
    };
    let layout = options.scene.layout();
    let s = crate::drive(&mut transport, &options, layout, Traffic::new(layout, traffic), |_| {})?;
    Ok(InProcessRun {
        mergers: s.mergers,
        merged: s.merged,
        longest_standing_s: s.merger_longest_standing_s,
        collisions: s.collisions,
        main_lane_changes: s.main_lane_changes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_merger_stands_long_at_the_demos_demand() {
        let demo = |seed| run(TrafficConfig { seed, ..TrafficConfig::default() }, seed, 1200).unwrap();
        let runs: Vec<InProcessRun> = (1..=10).map(demo).collect();
        assert!(runs.iter().all(|r| r.collisions == 0), "collisions: {runs:?}");
        assert!(runs.iter().all(|r| r.merged >= 12), "too few merges: {runs:?}");
        // The demo's own seed within 10 s, and most seeds (7 of these 10
        // when this was written; docs/SERVICE.md has the table).
        assert!(runs[0].longest_standing_s <= 10.0, "seed 1: {:?}", runs[0]);
        let within = runs.iter().filter(|r| r.longest_standing_s <= 10.0).count();
        assert!(within >= 6, "only {within} of 10 seeds keep every merger's stand within 10 s: {runs:?}");
    }

    #[test]
    fn the_same_seed_gives_the_same_run() {
        let demo = || run(TrafficConfig { seed: 4, ..TrafficConfig::default() }, 4, 600).unwrap();
        assert_eq!(demo(), demo());
    }
}
