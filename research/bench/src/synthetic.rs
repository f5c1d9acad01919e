//! A dense merge scene of any size, for benchmarks: three main lanes and an
//! acceleration lane (or a corridor of many ramps on both sides), vehicles
//! at constant speeds, one merger in ten. Cheap to advance, so that a
//! benchmark measures the service, not the host.

use mrldm_wire::{AgentFlags, AgentState, Lane, SnapshotHeader, MAX_LANES, PROTOCOL_VERSION};

/// Spacing of main-lane vehicles, m.
const MAIN_SPACING_M: f64 = 30.0;
/// One agent in this many is a merger on the ramp.
const MERGER_EVERY: usize = 10;

/// A snapshot that moves.
#[derive(Debug, Clone)]
pub struct SyntheticScene {
    /// The header of the next snapshot.
    pub header: SnapshotHeader,
    /// The agents of the next snapshot.
    pub agents: Vec<AgentState>,
}

impl SyntheticScene {
    /// `n` agents, one in ten merging, the rest controlled on three main
    /// lanes; speeds vary a little with the index so that gaps and lag
    /// relations change over time.
    pub fn new(n: usize) -> Self {
        let mut lanes = [Lane::default(); MAX_LANES];
        for (i, lane) in lanes.iter_mut().take(3).enumerate() {
            *lane = Lane::main(i as i32, 3.5 * i as f64, 3.5);
        }
        let mergers = n / MERGER_EVERY;
        let main = n - mergers;
        let road_m = (main as f64 / 3.0).ceil() * MAIN_SPACING_M + 200.0;
        lanes[3] = Lane::ramp(10, 0, -3.5, 3.5, 0.0, road_m);
        let header = SnapshotHeader {
            protocol_version: PROTOCOL_VERSION,
            lane_count: 4,
            sequence: 0,
            time_s: 0.0,
            dt_s: 0.001,
            lanes,
            ..Default::default()
        };
        let mut agents = Vec::with_capacity(n);
        for k in 0..main {
            let lane = (k % 3) as i32;
            let s_m = (k / 3) as f64 * MAIN_SPACING_M + 7.0 * lane as f64;
            let car = AgentState::new(k as u64 + 1, lane, s_m, 24.0 + (k % 7) as f64 * 0.5);
            agents.push(
                car.with_flags(AgentFlags::CONTROLLED)
                    .with_profile((k % 5) as u32)
                    .with_d(3.5 * lane as f64)
                    .with_size(4.8, 1.9),
            );
        }
        let spacing = road_m / (mergers.max(1) as f64);
        for k in 0..mergers {
            let car = AgentState::new((main + k) as u64 + 1, 10, 15.0 + k as f64 * spacing, 22.0);
            agents.push(car.with_flags(AgentFlags::MERGING).with_d(-3.5).with_size(4.8, 1.9));
        }
        Self { header, agents }
    }

    /// The same agents on a corridor of `ramps` ramps (at most
    /// `MAX_LANES - 3`) instead of one: the road cut into as many stretches,
    /// each with a ramp over its first four fifths, on the right (into lane
    /// 0) and the left (into lane 2) in turn; each merger on the ramp of
    /// its stretch, at that ramp's side.
    pub fn corridor(n: usize, ramps: usize) -> Self {
        let ramps = ramps.clamp(1, MAX_LANES - 3);
        let mut scene = Self::new(n);
        let road_m = scene.header.lanes[3].end_s_m;
        let stretch = road_m / ramps as f64;
        for k in 0..ramps {
            let (target, d) = if k % 2 == 0 { (0, -3.5) } else { (2, 10.5) };
            let start = k as f64 * stretch;
            scene.header.lanes[3 + k] = Lane::ramp(10 + k as i32, target, d, 3.5, start, start + stretch);
        }
        scene.header.lane_count = 3 + ramps as u32;
        for a in scene.agents.iter_mut().filter(|a| a.agent_flags().contains(AgentFlags::MERGING)) {
            let k = ((a.s_m / stretch) as usize).min(ramps - 1);
            a.lane = 10 + k as i32;
            a.d_m = if k % 2 == 0 { -3.5 } else { 10.5 };
        }
        scene
    }

    /// Moves every agent on at its speed by one step and advances the clock.
    pub fn advance(&mut self) {
        let dt = self.header.dt_s;
        self.header.sequence += 1;
        self.header.time_s += dt;
        for a in &mut self.agents {
            a.s_m += a.v_mps * dt;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_roles() {
        let s = SyntheticScene::new(1000);
        assert_eq!(s.agents.len(), 1000);
        assert_eq!(s.agents.iter().filter(|a| a.agent_flags().contains(AgentFlags::MERGING)).count(), 100);
        let mut ids: Vec<_> = s.agents.iter().map(|a| a.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 1000);
    }

    #[test]
    fn a_corridor_is_a_sound_road_with_mergers_on_every_ramp() {
        let s = SyntheticScene::corridor(1000, 24);
        let lanes = &s.header.lanes[..s.header.lane_count as usize];
        assert_eq!(lanes.len(), MAX_LANES - 5);
        for (k, l) in lanes[3..].iter().enumerate() {
            let on = s.agents.iter().filter(|a| a.lane == l.id).count();
            assert!(on >= 3, "ramp {k}: {on} mergers");
        }
        let mut st = mrldm_engine::Stepper::new(1000, &mrldm_engine::ServiceConfig::default().profiles, 1).unwrap();
        let (rh, cmds, _) = st.step(&s.header, &s.agents);
        assert_eq!(rh.status, 0, "a sound road, every agent served");
        assert!(cmds.iter().filter(|c| c.merger_id != mrldm_wire::NO_MERGER).count() >= 24);
    }
}
