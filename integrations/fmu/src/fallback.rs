//! IDM fallback accelerations for controlled agents the model did not
//! answer: each follows the nearest agent ahead in its lane. Sorting an
//! index buffer reserved at initialisation allocates nothing.

use mrldm_model::dynamics::{IdmParams, LeaderGap};
use mrldm_wire::AgentState;

/// The order buffer, reserved for `capacity` agents.
#[derive(Debug)]
pub struct Fallback {
    order: Vec<u32>,
}

impl Fallback {
    /// A fallback for up to `capacity` agents.
    pub fn new(capacity: usize) -> Self {
        Self { order: Vec::with_capacity(capacity) }
    }

    /// For each agent `i` with `wanted(i)`, calls `out(i, a)` with its IDM
    /// acceleration (parameters `idm(profile)`) behind the nearest agent
    /// ahead in its lane (the front bumper furthest back among those ahead),
    /// or on a free road.
    pub fn accelerations(
        &mut self,
        agents: &[AgentState],
        idm: impl Fn(u32) -> IdmParams,
        wanted: impl Fn(usize) -> bool,
        mut out: impl FnMut(usize, f64),
    ) {
        self.order.clear();
        self.order.extend(0..agents.len() as u32);
        self.order.sort_unstable_by(|&a, &b| {
            let (a, b) = (&agents[a as usize], &agents[b as usize]);
            a.lane.cmp(&b.lane).then(a.s_m.total_cmp(&b.s_m))
        });
        for (k, &i) in self.order.iter().enumerate() {
            let i = i as usize;
            if !wanted(i) {
                continue;
            }
            let me = &agents[i];
            let leader = self.order[k + 1..]
                .first()
                .map(|&j| &agents[j as usize])
                .filter(|l| l.lane == me.lane)
                .map(|l| LeaderGap::new(l.s_m - l.length_m - me.s_m, l.v_mps));
            out(i, idm(me.profile).acceleration(me.v_mps.max(0.0), leader));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn agent(id: u64, lane: i32, s_m: f64, v_mps: f64) -> AgentState {
        AgentState::new(id, lane, s_m, v_mps).with_size(5.0, 2.0)
    }

    #[test]
    fn each_follows_the_nearest_agent_ahead_in_its_own_lane() {
        let idm = IdmParams::default();
        // Out of order in the slice; lane 1 has a car just ahead of 0's s.
        let agents =
            [agent(1, 0, 100.0, 20.0), agent(2, 0, 130.0, 10.0), agent(3, 1, 101.0, 0.0), agent(4, 0, 300.0, 20.0)];
        let mut got = [f64::NAN; 4];
        Fallback::new(4).accelerations(&agents, |_| idm, |_| true, |i, a| got[i] = a);
        assert_eq!(got[0], idm.acceleration(20.0, Some(LeaderGap::new(25.0, 10.0))));
        assert_eq!(got[1], idm.acceleration(10.0, Some(LeaderGap::new(165.0, 20.0))));
        assert_eq!(got[2], idm.acceleration(0.0, None));
        assert_eq!(got[3], idm.acceleration(20.0, None));
        assert!(got[0] < 0.0, "closing on a slower leader 25 m ahead brakes");
    }

    #[test]
    fn only_wanted_agents_are_computed() {
        let agents = [agent(1, 0, 0.0, 10.0), agent(2, 0, 50.0, 10.0)];
        let mut seen = Vec::new();
        Fallback::new(2).accelerations(&agents, |_| IdmParams::default(), |i| i == 1, |i, _| seen.push(i));
        assert_eq!(seen, [1]);
    }
}
