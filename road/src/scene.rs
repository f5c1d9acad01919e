//! A snapshot seen as a road: which lane each vehicle occupies, who follows
//! whom, which main-lane vehicle lags which merger.
//!
//! One sort per step (vehicles by lane and front), then linear scans and
//! binary searches: O(n log n) in the number of vehicles, however many of
//! them merge. The buffers are reused,
//! so after warm-up a step allocates nothing. Pure: no I/O, no clock.

use mrldm_wire::bytes::as_bytes;
use mrldm_wire::{AgentFlags, AgentState, Lane, LaneKind, MAX_LANES};

/// No agent.
pub const NONE: u32 = u32::MAX;

/// The relations of one agent this step (indices into the snapshot).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Relations {
    /// Nearest vehicle ahead in the agent's own lane, including a merger
    /// that has begun to enter it: the car-following leader.
    pub leader: u32,
    /// For a lag: the merger it lags.
    pub merger: u32,
    /// For a lag: the vehicle ahead in its lane other than its merger (the
    /// game's "leader", docs/MODEL.md section 4).
    pub game_leader: u32,
}

impl Default for Relations {
    fn default() -> Self {
        Self { leader: NONE, merger: NONE, game_leader: NONE }
    }
}

/// A sorted entry's fields, unpacked from its key.
#[derive(Debug, Clone, Copy)]
struct Entry {
    lane_slot: u32,
    agent: u32,
}

/// A sort key of (lane slot, position, agent index): the position's bits
/// made order-preserving, so that one integer compare sorts. Keys are
/// unique (an agent has one entry per lane), so any sort gives one order.
fn sort_key(lane_slot: usize, s: f64, agent: usize) -> u128 {
    let bits = s.to_bits();
    let s_key = if bits >> 63 == 0 { bits | (1 << 63) } else { !bits };
    ((lane_slot as u128) << 96) | (u128::from(s_key) << 32) | agent as u128
}

fn unpack(key: u128) -> Entry {
    Entry { lane_slot: (key >> 96) as u32, agent: key as u32 }
}

/// Sorts `order` (indices into `keys`) by key with insertion sort, which is
/// linear on an order that is almost right. Gives up after `budget` moves
/// and returns false, `order` still a permutation.
fn insertion_sort_within(order: &mut [u32], keys: &[u128], budget: usize) -> bool {
    let mut moves = 0;
    for i in 1..order.len() {
        let x = order[i];
        let key = keys[x as usize];
        let mut j = i;
        while j > 0 && keys[order[j - 1] as usize] > key {
            order[j] = order[j - 1];
            j -= 1;
            moves += 1;
            if moves > budget {
                order[j] = x;
                return false;
            }
        }
        order[j] = x;
    }
    true
}

/// A possible lag: a vehicle in its own lane that is not merging, in the
/// order of the sorted entries (lane, front, agent index).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    agent: u32,
    /// The smallest rear position, m, of this candidate and those after it
    /// in its lane (a suffix minimum: non-decreasing along the run).
    min_rear_from_here: f64,
}

/// Reusable neighbour search over a snapshot.
#[derive(Debug)]
pub struct Scene {
    /// The entries' keys in snapshot order (each agent's own lane, then the
    /// lanes a merging vehicle also overlaps).
    keys: Vec<u128>,
    /// The sorting permutation of `keys`, kept from the last build: hosts
    /// send their agents in the same order and they move little in a step,
    /// so last step's order is almost this step's.
    order: Vec<u32>,
    /// The keys, sorted.
    entries: Vec<u128>,
    /// Start of each lane slot's run in `entries`, plus one end marker.
    lane_start: [usize; MAX_LANES + 1],
    relations: Vec<Relations>,
    /// Lane slot of each agent, or `NONE` when it is not on the road.
    slot: Vec<u32>,
    /// Lag candidates by (lane, front, agent index).
    candidates: Vec<Candidate>,
    /// Start of each lane slot's run in `candidates`, plus one end marker.
    candidate_start: [usize; MAX_LANES + 1],
    /// Each agent's entry in its own lane, or `NONE`.
    own_entry: Vec<u32>,
    /// The agents that lag a merger this step, each once.
    lags: Vec<u32>,
    /// The road the lateral order below was made for (its lanes).
    lanes_seen: Vec<Lane>,
    /// Lane slots by lateral centre, and the widest half width: a merging
    /// vehicle is checked against the lanes near it only.
    by_d: Vec<(f64, u32)>,
    max_half_width: f64,
}

/// The road of a snapshot: its valid lanes.
#[derive(Debug, Clone, Copy)]
pub struct Road<'a> {
    /// The lanes; at most [`MAX_LANES`].
    pub lanes: &'a [Lane],
}

/// A road's lanes by id, for a lookup in one probe instead of a scan: the
/// service looks every agent's lane up once per step. Ids are placed in a
/// direct table by their low bits; ids that share a place are found by
/// binary search instead.
#[derive(Debug, Clone, Copy)]
pub struct LaneIndex {
    /// (id, slot), sorted by id.
    by_id: [(i32, u32); MAX_LANES],
    len: usize,
    /// Per low byte of an id: (id, slot), or `EMPTY` / `SHARED` as the slot.
    direct: [(i32, u32); DIRECT],
}

/// Places in [`LaneIndex`]'s direct table.
const DIRECT: usize = 256;
/// No id has this place.
const EMPTY: u32 = u32::MAX;
/// Several ids have this place.
const SHARED: u32 = u32::MAX - 1;

impl LaneIndex {
    /// The index of `lanes` (the first [`MAX_LANES`]; the first of a
    /// repeated id wins, as in [`Road::slot_of`]).
    pub fn new(lanes: &[Lane]) -> Self {
        let mut by_id = [(0, 0); MAX_LANES];
        let mut len = 0;
        for (slot, l) in lanes.iter().take(MAX_LANES).enumerate() {
            if !by_id[..len].iter().any(|&(id, _)| id == l.id) {
                by_id[len] = (l.id, slot as u32);
                len += 1;
            }
        }
        by_id[..len].sort_unstable();
        let mut direct = [(0, EMPTY); DIRECT];
        for &(id, slot) in &by_id[..len] {
            let place = &mut direct[id as u32 as usize % DIRECT];
            place.1 = if place.1 == EMPTY { slot } else { SHARED };
            place.0 = id;
        }
        Self { by_id, len, direct }
    }

    /// The slot of lane `id`, if the road has it.
    #[inline]
    pub fn slot(&self, id: i32) -> Option<usize> {
        match self.direct[id as u32 as usize % DIRECT] {
            (_, EMPTY) => None,
            (_, SHARED) => {
                let ids = &self.by_id[..self.len];
                ids.binary_search_by_key(&id, |&(i, _)| i).ok().map(|k| ids[k].1 as usize)
            }
            (known, slot) => (known == id).then_some(slot as usize),
        }
    }
}

impl Road<'_> {
    /// The slot (index) of lane `id`, if the road has it.
    pub fn slot_of(&self, id: i32) -> Option<usize> {
        self.lanes.iter().position(|l| l.id == id)
    }

    /// True when vehicle `a` overlaps lane `slot`: laterally, and for a
    /// ramp or an auxiliary lane also along the road (the vehicle, from
    /// rear to front, meets the lane's extent), so that a merger never
    /// occupies another ramp on its side of the road.
    pub fn overlaps(&self, slot: usize, a: &AgentState) -> bool {
        let lane = &self.lanes[slot];
        let across = (a.d_m - lane.center_d_m).abs() < 0.5 * (lane.width_m + a.width_m);
        let along =
            lane.lane_kind() == Some(LaneKind::Main) || (a.s_m >= lane.start_s_m && a.s_m - a.length_m <= lane.end_s_m);
        across && along
    }

    /// The main lane a merger in lane `slot` merges into: the target of a
    /// ramp or an auxiliary lane; none for a main lane (lane changes between
    /// main lanes are not modelled, so a vehicle merging from a main lane
    /// gets no lag).
    pub fn target_of(&self, slot: usize) -> Option<usize> {
        let lane = &self.lanes[slot];
        match lane.lane_kind() {
            Some(kind) if kind.merges() => self.slot_of(lane.merges_into),
            _ => None,
        }
    }

    /// Where ramp or auxiliary lane `slot` ends, m: a merger must be in its
    /// main lane by then. `None` for a main lane.
    pub fn ramp_end(&self, slot: usize) -> Option<f64> {
        let lane = &self.lanes[slot];
        lane.lane_kind().is_some_and(LaneKind::merges).then_some(lane.end_s_m)
    }

    /// Where a vehicle in lane `slot` must stop if it has not left the
    /// lane: the end of a ramp for every vehicle on it, the end of an
    /// auxiliary lane only for a merging one (the others drive on to the
    /// off-ramp). `None` for a main lane.
    pub fn stop_at(&self, slot: usize, merging: bool) -> Option<f64> {
        let lane = &self.lanes[slot];
        match lane.lane_kind() {
            Some(LaneKind::Ramp) => Some(lane.end_s_m),
            Some(LaneKind::Auxiliary) if merging => Some(lane.end_s_m),
            _ => None,
        }
    }
}

impl Default for Scene {
    fn default() -> Self {
        Self::with_capacity(0)
    }
}

impl Scene {
    /// Buffers for up to `capacity` agents.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            keys: Vec::with_capacity(2 * capacity),
            order: Vec::with_capacity(2 * capacity),
            entries: Vec::with_capacity(2 * capacity),
            lane_start: [0; MAX_LANES + 1],
            relations: Vec::with_capacity(capacity),
            slot: Vec::with_capacity(capacity),
            candidates: Vec::with_capacity(capacity),
            candidate_start: [0; MAX_LANES + 1],
            own_entry: Vec::with_capacity(capacity),
            lags: Vec::with_capacity(capacity),
            lanes_seen: Vec::with_capacity(MAX_LANES),
            by_d: Vec::with_capacity(MAX_LANES),
            max_half_width: 0.0,
        }
    }

    /// Builds the relations of `agents`; `on_road[i]` says whether agent `i`
    /// is valid and takes part (others are invisible to everyone).
    pub fn build(&mut self, road: &Road<'_>, agents: &[AgentState], on_road: impl Fn(usize) -> bool) {
        self.slot.clear();
        self.slot.extend(agents.iter().enumerate().map(|(i, a)| match on_road(i) {
            true => road.slot_of(a.lane).map_or(NONE, |s| s as u32),
            false => NONE,
        }));
        self.build_from_slots(road, agents);
    }

    /// [`Scene::build`] with each agent's lane slot already known (`NONE`:
    /// not on the road), as the service's validation finds it.
    pub fn build_in_lanes(&mut self, road: &Road<'_>, agents: &[AgentState], lane_slots: &[u32]) {
        self.slot.clear();
        self.slot.extend_from_slice(&lane_slots[..agents.len()]);
        self.build_from_slots(road, agents);
    }

    /// The lanes in lateral order, made again when the road changed.
    fn lateral_order(&mut self, road: &Road<'_>) {
        if as_bytes(&self.lanes_seen) == as_bytes(road.lanes) {
            return;
        }
        self.lanes_seen.clear();
        self.lanes_seen.extend_from_slice(road.lanes);
        self.by_d.clear();
        self.by_d.extend(road.lanes.iter().enumerate().map(|(k, l)| (l.center_d_m, k as u32)));
        self.by_d.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        self.max_half_width = road.lanes.iter().map(|l| 0.5 * l.width_m).fold(0.0, f64::max);
    }

    fn build_from_slots(&mut self, road: &Road<'_>, agents: &[AgentState]) {
        self.lateral_order(road);
        self.keys.clear();
        self.relations.clear();
        self.relations.resize(agents.len(), Relations::default());
        for (i, a) in agents.iter().enumerate() {
            let slot = self.slot[i];
            if slot == NONE {
                continue;
            }
            self.keys.push(sort_key(slot as usize, a.s_m, i));
            if a.agent_flags().contains(AgentFlags::MERGING) {
                // A merging vehicle also occupies every other lane it
                // overlaps; only lanes whose centre is within reach can.
                let reach = 0.5 * a.width_m + self.max_half_width;
                let first = self.by_d.partition_point(|&(c, _)| c < a.d_m - reach);
                for &(c, other) in &self.by_d[first..] {
                    if c > a.d_m + reach {
                        break;
                    }
                    if other != slot && road.overlaps(other as usize, a) {
                        self.keys.push(sort_key(other as usize, a.s_m, i));
                    }
                }
            }
        }
        self.sort_entries();
        run_starts(&mut self.lane_start, self.entries.len(), |k| self.entries[k]);
        self.leaders_and_candidates(agents);
        self.find_lags(road, agents);

        // Game leaders: the next vehicle ahead of each lag, its merger
        // skipped (a lane has one entry per agent, so at most one skip).
        for &lag in &self.lags {
            let rel = &mut self.relations[lag as usize];
            let k = self.own_entry[lag as usize] as usize;
            let end = self.lane_start[self.slot[lag as usize] as usize + 1];
            let mut ahead = self.entries[k + 1..end].iter().map(|&n| unpack(n).agent);
            if let Some(next) = ahead.find(|&n| n != rel.merger) {
                rel.game_leader = next;
            }
        }
    }

    /// One pass over the sorted entries: each vehicle's car-following leader
    /// (the next entry of its own lane: a lane has one entry per agent), the
    /// place of its own entry, and the lag candidates (vehicles in their own
    /// lane, not merging) by lane in front order.
    fn leaders_and_candidates(&mut self, agents: &[AgentState]) {
        self.own_entry.clear();
        self.own_entry.resize(agents.len(), NONE);
        self.candidates.clear();
        let mut lane_of_candidate = 0;
        for (k, &key) in self.entries.iter().enumerate() {
            let e = unpack(key);
            if self.slot[e.agent as usize] != e.lane_slot {
                continue;
            }
            self.own_entry[e.agent as usize] = k as u32;
            if k + 1 < self.lane_start[e.lane_slot as usize + 1] {
                self.relations[e.agent as usize].leader = unpack(self.entries[k + 1]).agent;
            }
            let a = &agents[e.agent as usize];
            if !a.agent_flags().contains(AgentFlags::MERGING) {
                while lane_of_candidate < e.lane_slot as usize {
                    lane_of_candidate += 1;
                    self.candidate_start[lane_of_candidate] = self.candidates.len();
                }
                self.candidates.push(Candidate { agent: e.agent, min_rear_from_here: a.s_m - a.length_m });
            }
        }
        while lane_of_candidate < MAX_LANES {
            lane_of_candidate += 1;
            self.candidate_start[lane_of_candidate] = self.candidates.len();
        }
        self.candidate_start[0] = 0;
        for lane in 0..MAX_LANES {
            let (start, end) = (self.candidate_start[lane], self.candidate_start[lane + 1]);
            for k in (start..end.saturating_sub(1)).rev() {
                let after = self.candidates[k + 1].min_rear_from_here;
                let c = &mut self.candidates[k];
                c.min_rear_from_here = c.min_rear_from_here.min(after);
            }
        }
    }

    /// Sorts `keys` into `entries`, starting from last build's order when
    /// it has as many entries (then usually a few moves), else from scratch.
    fn sort_entries(&mut self) {
        let n = self.keys.len();
        if self.order.len() != n {
            self.order.clear();
            self.order.extend(0..n as u32);
        }
        if !insertion_sort_within(&mut self.order, &self.keys, 4 * n + 64) {
            let keys = &self.keys;
            self.order.sort_unstable_by_key(|&k| keys[k as usize]);
        }
        self.entries.clear();
        self.entries.extend(self.order.iter().map(|&k| self.keys[k as usize]));
    }

    /// Lags: for each merger, the vehicle of its target lane nearest behind
    /// it (largest front, then agent index) whose rear has not passed the
    /// merger's front, and that is not merging itself. A lag claimed by
    /// several mergers lags the nearest (the first in snapshot order on a
    /// tie). No limit on vehicle length: the candidates are in front order,
    /// and the last one whose rear is at or behind `x` is the last whose
    /// suffix minimum of rears is at or behind `x`, one binary search per
    /// merger.
    fn find_lags(&mut self, road: &Road<'_>, agents: &[AgentState]) {
        self.lags.clear();
        for (m, a) in agents.iter().enumerate() {
            let slot = self.slot[m];
            if slot == NONE || !a.agent_flags().contains(AgentFlags::MERGING) {
                continue;
            }
            let Some(target) = road.target_of(slot as usize) else { continue };
            let (start, end) = (self.candidate_start[target], self.candidate_start[target + 1]);
            let behind = self.candidates[start..end].partition_point(|c| c.min_rear_from_here <= a.s_m);
            if behind == 0 {
                continue;
            }
            let lag = self.candidates[start + behind - 1].agent as usize;
            let rel = &mut self.relations[lag];
            let nearer = rel.merger == NONE || {
                let current = &agents[rel.merger as usize];
                (a.s_m - agents[lag].s_m).abs() < (current.s_m - agents[lag].s_m).abs()
            };
            if rel.merger == NONE {
                self.lags.push(lag as u32);
            }
            if nearer {
                rel.merger = m as u32;
            }
        }
    }

    /// The relations of agent `i` (after [`Scene::build`]).
    pub fn relations(&self, i: usize) -> Relations {
        self.relations[i]
    }

    /// The lane slot of agent `i`, if it is on the road.
    pub fn slot(&self, i: usize) -> Option<usize> {
        let s = self.slot[i];
        (s != NONE).then_some(s as usize)
    }
}

/// Fills `start[lane]` with the index of the first of `len` sorted items
/// whose key (lane slot in the top 32 bits) is in `lane` or later.
fn run_starts(start: &mut [usize; MAX_LANES + 1], len: usize, key: impl Fn(usize) -> u128) {
    let mut k = 0;
    for (lane, at) in start.iter_mut().enumerate() {
        while k < len && ((key(k) >> 96) as usize) < lane {
            k += 1;
        }
        *at = k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lanes() -> [Lane; 3] {
        [Lane::main(0, 0.0, 3.5), Lane::main(1, 3.5, 3.5), Lane::ramp(9, 0, -3.5, 3.5, 0.0, 400.0)]
    }

    fn agent(id: u64, lane: i32, s: f64, d: f64, merging: bool) -> AgentState {
        let flags = if merging { AgentFlags::CONTROLLED | AgentFlags::MERGING } else { AgentFlags::CONTROLLED };
        AgentState::new(id, lane, s, 20.0).with_flags(flags).with_d(d).with_size(5.0, 1.9)
    }

    #[test]
    fn leaders_lags_and_game_leaders() {
        let lanes = lanes();
        let road = Road { lanes: &lanes };
        let agents = [
            agent(1, 0, 0.0, 0.0, false),   // 0: lag of merger 4
            agent(2, 0, 60.0, 0.0, false),  // 1: leader of 0
            agent(3, 1, 30.0, 3.5, false),  // 2: other main lane
            agent(4, 9, 20.0, -3.5, true),  // 3: merger on the ramp
            agent(5, 0, -40.0, 0.0, false), // 4: behind the lag
        ];
        let mut scene = Scene::with_capacity(8);
        scene.build(&road, &agents, |_| true);
        assert_eq!(scene.relations(0), Relations { leader: 1, merger: 3, game_leader: 1 });
        assert_eq!(scene.relations(4).leader, 0);
        assert_eq!(scene.relations(4).merger, NONE);
        assert_eq!(scene.relations(2).leader, NONE);
        assert_eq!(scene.relations(1).merger, NONE);
    }

    #[test]
    fn an_entering_merger_leads_but_is_not_the_game_leader() {
        let lanes = lanes();
        let road = Road { lanes: &lanes };
        let agents = [agent(1, 0, 0.0, 0.0, false), agent(2, 0, 60.0, 0.0, false), agent(4, 9, 20.0, -1.5, true)];
        let mut scene = Scene::with_capacity(8);
        scene.build(&road, &agents, |_| true);
        let r = scene.relations(0);
        assert_eq!((r.leader, r.merger, r.game_leader), (2, 2, 1));
    }

    #[test]
    fn several_mergers_each_get_their_lag_and_invalid_agents_are_invisible() {
        let lanes = lanes();
        let road = Road { lanes: &lanes };
        let agents = [
            agent(1, 0, 0.0, 0.0, false),
            agent(2, 0, 100.0, 0.0, false),
            agent(10, 9, 30.0, -3.5, true),
            agent(11, 9, 130.0, -3.5, true),
            agent(3, 0, 50.0, 0.0, false),
        ];
        let mut scene = Scene::with_capacity(8);
        scene.build(&road, &agents, |_| true);
        assert_eq!(scene.relations(0).merger, 2);
        assert_eq!(scene.relations(1).merger, 3);
        assert_eq!(scene.relations(0).leader, 4);
        // Agent 4 (s = 50) invalid: the lag's leader is then agent 1.
        scene.build(&road, &agents, |i| i != 4);
        assert_eq!(scene.relations(0).leader, 1);
        assert_eq!(scene.slot(4), None);
    }

    /// A corridor: two main lanes, an acceleration lane and a weave on the
    /// right of lane 0, a ramp on the left of lane 1.
    fn corridor() -> [Lane; 5] {
        [
            Lane::main(0, 0.0, 3.5),
            Lane::main(1, 3.5, 3.5),
            Lane::ramp(100, 0, -3.5, 3.5, 0.0, 300.0),
            Lane::auxiliary(101, 0, -3.5, 3.5, 1000.0, 1600.0),
            Lane::ramp(102, 1, 7.0, 3.5, 500.0, 800.0),
        ]
    }

    #[test]
    fn every_ramp_of_a_corridor_gets_its_lags() {
        let lanes = corridor();
        let road = Road { lanes: &lanes };
        let agents = [
            agent(1, 0, 100.0, 0.0, false),     // 0: lag of the first ramp's merger
            agent(2, 100, 120.0, -2.0, true),   // 1: entering lane 0 from the first ramp
            agent(3, 0, 1190.0, 0.0, false),    // 2: lag of the weave's merger
            agent(4, 101, 1200.0, -3.5, true),  // 3: on the weave
            agent(5, 101, 1300.0, -3.5, false), // 4: on the weave, bound for the exit
            agent(6, 1, 600.0, 3.5, false),     // 5: lag of the left ramp's merger
            agent(7, 102, 610.0, 7.0, true),    // 6: on the left ramp
        ];
        let mut scene = Scene::with_capacity(8);
        scene.build(&road, &agents, |_| true);
        assert_eq!(scene.relations(0).merger, 1);
        assert_eq!(scene.relations(0).leader, 1, "the entering merger leads its lag");
        assert_eq!(scene.relations(2).merger, 3);
        assert_eq!(scene.relations(5).merger, 6);
        assert_eq!(scene.relations(4).merger, NONE, "an exiting vehicle lags no one");
        assert_eq!(scene.relations(3).leader, 4, "a weave's merger follows the exiting vehicle ahead");
    }

    #[test]
    fn a_merger_occupies_no_other_ramp_on_its_side() {
        // Two ramps on the right of lane 0 at the same d; a merger of the
        // first, at the second's lateral place, is nowhere near it.
        let lanes = [
            Lane::main(0, 0.0, 3.5),
            Lane::ramp(100, 0, -3.5, 3.5, 0.0, 300.0),
            Lane::ramp(101, 0, -3.5, 3.5, 900.0, 1200.0),
        ];
        let road = Road { lanes: &lanes };
        let agents =
            [agent(1, 100, 200.0, -3.5, true), agent(2, 101, 150.0, -3.5, false), agent(3, 101, 950.0, -3.5, false)];
        let mut scene = Scene::with_capacity(8);
        scene.build(&road, &agents, |_| true);
        assert_eq!(scene.relations(1).leader, 2, "the second ramp's vehicles follow each other, not the merger");
        assert!(road.overlaps(1, &agents[0]) && !road.overlaps(2, &agents[0]));
        assert_eq!(road.stop_at(1, false), Some(300.0));
        let weave = corridor();
        let road = Road { lanes: &weave };
        assert_eq!(
            (road.stop_at(3, false), road.stop_at(3, true), road.ramp_end(3)),
            (None, Some(1600.0), Some(1600.0))
        );
        assert_eq!((road.stop_at(0, true), road.target_of(3), road.target_of(4)), (None, Some(0), Some(1)));
    }

    #[test]
    fn the_lane_index_finds_what_a_scan_finds() {
        let lanes = corridor();
        let road = Road { lanes: &lanes };
        let index = LaneIndex::new(&lanes);
        for id in [-1, 0, 1, 2, 99, 100, 101, 102, 103, i32::MIN, i32::MAX] {
            assert_eq!(index.slot(id), road.slot_of(id), "{id}");
        }
        let repeated = [Lane::main(5, 0.0, 3.5), Lane::main(5, 3.5, 3.5)];
        assert_eq!(LaneIndex::new(&repeated).slot(5), Some(0));
        // Ids that share a place in the direct table, and negative ones.
        let shared = [Lane::main(7, 0.0, 3.5), Lane::main(7 + 256, 3.5, 3.5), Lane::main(-249, 7.0, 3.5)];
        let index = LaneIndex::new(&shared);
        for (k, l) in shared.iter().enumerate() {
            assert_eq!(index.slot(l.id), Some(k), "{}", l.id);
        }
        assert_eq!((index.slot(7 + 512), index.slot(8)), (None, None));
    }

    #[test]
    fn a_lag_alongside_still_lags_until_its_rear_passes() {
        let lanes = lanes();
        let road = Road { lanes: &lanes };
        let mut agents = [agent(1, 0, 23.0, 0.0, false), agent(4, 9, 20.0, -3.5, true)];
        let mut scene = Scene::with_capacity(4);
        scene.build(&road, &agents, |_| true);
        assert_eq!(scene.relations(0).merger, 1);
        agents[0].s_m = 25.5; // rear at 20.5, past the merger's front
        scene.build(&road, &agents, |_| true);
        assert_eq!(scene.relations(0).merger, NONE);
    }

    /// The lag rule written out directly, quadratic: for each merger the
    /// non-merging vehicle of its target lane with the largest (front, index)
    /// among those whose rear has not passed the merger's front; a lag
    /// claimed twice lags the nearer merger (the first on a tie).
    fn lags_by_brute_force(road: &Road<'_>, agents: &[AgentState]) -> Vec<u32> {
        let mut merger = vec![NONE; agents.len()];
        for (m, a) in agents.iter().enumerate() {
            let Some(slot) = road.slot_of(a.lane) else { continue };
            if !a.agent_flags().contains(AgentFlags::MERGING) {
                continue;
            }
            let Some(target) = road.target_of(slot) else { continue };
            let lag = (0..agents.len())
                .filter(|&j| {
                    let l = &agents[j];
                    road.slot_of(l.lane) == Some(target)
                        && !l.agent_flags().contains(AgentFlags::MERGING)
                        && l.s_m - l.length_m <= a.s_m
                })
                .max_by(|&x, &y| agents[x].s_m.total_cmp(&agents[y].s_m).then(x.cmp(&y)));
            let Some(lag) = lag else { continue };
            let nearer = merger[lag] == NONE || {
                let current = &agents[merger[lag] as usize];
                (a.s_m - agents[lag].s_m).abs() < (current.s_m - agents[lag].s_m).abs()
            };
            if nearer {
                merger[lag] = m as u32;
            }
        }
        merger
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        fn arb_agent() -> impl Strategy<Value = AgentState> {
            // Few distinct positions and lengths, so ties and overlaps happen.
            (0..3i32, 0..40u32, 1..30u32, prop::bool::weighted(0.4), 0..3u32).prop_map(|(lane, s, len, merging, dd)| {
                let lane = if lane == 2 { 9 } else { lane };
                let d = match lane {
                    0 => 0.0,
                    1 => 3.5,
                    _ => -3.5 + dd as f64,
                };
                AgentState::new(0, lane, s as f64 * 5.0, 20.0)
                    .with_flags(if merging { AgentFlags::MERGING } else { AgentFlags::empty() })
                    .with_d(d)
                    .with_size(len as f64 * 2.0, 1.9)
            })
        }

        proptest! {
            #[test]
            fn lag_search_matches_the_rule(agents in prop::collection::vec(arb_agent(), 0..40)) {
                let lanes = lanes();
                let road = Road { lanes: &lanes };
                let mut agents = agents;
                for (k, a) in agents.iter_mut().enumerate() {
                    a.id = k as u64;
                }
                let mut scene = Scene::with_capacity(4);
                scene.build(&road, &agents, |_| true);
                let expected = lags_by_brute_force(&road, &agents);
                for (i, e) in expected.iter().enumerate() {
                    prop_assert_eq!(scene.relations(i).merger, *e, "agent {}", i);
                }
            }

            /// A scene reused across snapshots (its sort starts from last
            /// build's order) finds what a fresh one finds, whatever moved,
            /// joined, left or was reordered in between.
            #[test]
            fn a_reused_scene_finds_what_a_fresh_one_finds(
                first in prop::collection::vec(arb_agent(), 0..40),
                moves in prop::collection::vec((0usize..40, -30i32..30), 0..20),
                swap in prop::option::of((0usize..40, 0usize..40)),
                drop_last in any::<bool>(),
            ) {
                let lanes = lanes();
                let road = Road { lanes: &lanes };
                let mut agents = first;
                let mut reused = Scene::with_capacity(4);
                for step in 0..3 {
                    if step > 0 {
                        for &(k, ds) in &moves {
                            if let Some(a) = agents.get_mut(k) {
                                a.s_m += f64::from(ds) * step as f64;
                            }
                        }
                        if let Some((i, j)) = swap.filter(|&(i, j)| i < agents.len() && j < agents.len()) {
                            agents.swap(i, j);
                        }
                        if drop_last && step == 2 {
                            agents.pop();
                        }
                    }
                    reused.build(&road, &agents, |i| i % 7 != 3);
                    let mut fresh = Scene::with_capacity(4);
                    fresh.build(&road, &agents, |i| i % 7 != 3);
                    for i in 0..agents.len() {
                        prop_assert_eq!(reused.relations(i), fresh.relations(i), "step {}, agent {}", step, i);
                    }
                }
            }
        }
    }
}
