//! The mock host's road and traffic: two main lanes with one on-ramp (the
//! default scene) or a corridor of three (an acceleration lane, a ramp on
//! the left, a weave), seeded demand, host-driven mergers and an external
//! ego; controlled vehicles move by the accelerations the service returns.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use mrldm_wire::{AgentCommand, AgentFlags, AgentState, Decision, Lane, LaneKind, MAX_LANES};

use mrldm_model::dynamics::{
    integrate, lateral_progress, Body, Gap, GapAcceptance, GapSeeking, IdmParams, LeaderGap, MergerDriver,
    MergerSituation, Urgency,
};
use mrldm_model::lag::decision::mix64;

/// Lane ids of the mock road.
pub const MAIN_RIGHT: i32 = 0;
/// The left main lane.
pub const MAIN_LEFT: i32 = 1;
/// The on-ramp of the default scene (acceleration lane), right of
/// `MAIN_RIGHT`; a corridor's ramps are numbered from it.
pub const RAMP: i32 = mrldm_wire::FIRST_RAMP_LANE_ID;
/// Most ramps and auxiliary lanes a mock road has.
pub const MAX_RAMPS: usize = 4;

/// A ramp or an auxiliary lane of the mock road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RampLayout {
    /// Its lane id.
    pub id: i32,
    /// [`LaneKind::Ramp`] or [`LaneKind::Auxiliary`] (a weave).
    pub kind: LaneKind,
    /// The main lane it merges into: [`MAIN_RIGHT`] (the ramp lies on the
    /// right) or [`MAIN_LEFT`] (on the left).
    pub target: i32,
    /// Where it begins beside its main lane: mergers may change lanes from
    /// here, m.
    pub gore_s: f64,
    /// Where it ends, m.
    pub end_s: f64,
    /// The share of its arrivals that leave by the exit at its end instead
    /// of merging (an auxiliary lane's; 0 for a ramp).
    pub exit_share: f64,
}

/// The road's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoadLayout {
    /// Lane width, m.
    pub lane_width_m: f64,
    /// Where vehicles leave the road, m.
    pub length_m: f64,
    /// The ramps and auxiliary lanes, the first `ramp_count` of them, in
    /// order along the road.
    pub ramps: [RampLayout; MAX_RAMPS],
    /// How many of `ramps` the road has.
    pub ramp_count: usize,
}

impl Default for RoadLayout {
    /// The default scene: one acceleration lane.
    fn default() -> Self {
        let ramp = RampLayout {
            id: RAMP,
            kind: LaneKind::Ramp,
            target: MAIN_RIGHT,
            gore_s: 120.0,
            end_s: 420.0,
            exit_share: 0.0,
        };
        Self { lane_width_m: 3.5, length_m: 900.0, ramps: [ramp; MAX_RAMPS], ramp_count: 1 }
    }
}

/// The other of the two main lanes.
fn other_main_lane(lane: i32) -> i32 {
    if lane == MAIN_LEFT {
        MAIN_RIGHT
    } else {
        MAIN_LEFT
    }
}

/// The mock host's scenes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum), value(rename_all = "snake_case"))]
#[serde(rename_all = "snake_case")]
pub enum Scene {
    /// Two main lanes and one acceleration lane ([`RoadLayout::default`]).
    #[default]
    Merge,
    /// A corridor of three ramps, one a weave ([`RoadLayout::corridor`]).
    Corridor,
}

impl Scene {
    /// Its road.
    pub fn layout(self) -> RoadLayout {
        match self {
            Scene::Merge => RoadLayout::default(),
            Scene::Corridor => RoadLayout::corridor(),
        }
    }

    /// Its demand, from `base` (whose limits and seed it keeps): the
    /// corridor's three ramps feed the main lanes less densely than the
    /// single merge does, about 2,400 vehicles an hour on the two main
    /// lanes and 450 on each ramp, with an even lane split, as the lanes
    /// of a corridor with ramps on both sides carry it.
    pub fn traffic(self, base: TrafficConfig) -> TrafficConfig {
        match self {
            Scene::Merge => base,
            Scene::Corridor => {
                TrafficConfig { main_headway_s: 3.0, right_lane_share: 0.5, ramp_headway_s: 8.0, ..base }
            }
        }
    }
}

/// Upstream of its gore, a ramp's approach is this long, m: vehicles enter
/// it there.
pub const APPROACH_M: f64 = 120.0;

impl RoadLayout {
    /// A corridor of three: an acceleration lane on the right, a ramp on
    /// the left, and a weave (an on-ramp running into an auxiliary lane
    /// that ends at an exit) on the right.
    pub fn corridor() -> Self {
        let ramp =
            |id, kind, target, gore_s, end_s, exit_share| RampLayout { id, kind, target, gore_s, end_s, exit_share };
        let ramps = [
            ramp(RAMP, LaneKind::Ramp, MAIN_RIGHT, 150.0, 450.0, 0.0),
            ramp(RAMP + 1, LaneKind::Ramp, MAIN_LEFT, 700.0, 1000.0, 0.0),
            ramp(RAMP + 2, LaneKind::Auxiliary, MAIN_RIGHT, 1300.0, 1800.0, 0.3),
            ramp(RAMP + 3, LaneKind::Ramp, MAIN_RIGHT, 0.0, 0.0, 0.0),
        ];
        Self { lane_width_m: 3.5, length_m: 2100.0, ramps, ramp_count: 3 }
    }

    /// The ramps and auxiliary lanes.
    pub fn ramps(&self) -> &[RampLayout] {
        &self.ramps[..self.ramp_count.min(MAX_RAMPS)]
    }

    /// Ramp or auxiliary lane `id`.
    pub fn ramp(&self, id: i32) -> Option<&RampLayout> {
        self.ramps().iter().find(|r| r.id == id)
    }

    /// Lateral centre of a lane: main lanes at 0 and one width left of it;
    /// a ramp beside its main lane, on the outside.
    pub fn center_d(&self, lane: i32) -> f64 {
        let w = self.lane_width_m;
        match lane {
            MAIN_RIGHT => 0.0,
            MAIN_LEFT => w,
            _ => match self.ramp(lane) {
                Some(r) if r.target == MAIN_LEFT => 2.0 * w,
                _ => -w,
            },
        }
    }

    /// The road description sent in every snapshot.
    pub fn lanes(&self) -> ([Lane; MAX_LANES], u32) {
        let mut lanes = [Lane::default(); MAX_LANES];
        let w = self.lane_width_m;
        lanes[0] = Lane::main(MAIN_RIGHT, self.center_d(MAIN_RIGHT), w);
        lanes[1] = Lane::main(MAIN_LEFT, self.center_d(MAIN_LEFT), w);
        for (k, r) in self.ramps().iter().enumerate() {
            let d = self.center_d(r.id);
            lanes[2 + k] = match r.kind {
                LaneKind::Auxiliary => Lane::auxiliary(r.id, r.target, d, w, r.gore_s, r.end_s),
                _ => Lane::ramp(r.id, r.target, d, w, r.gore_s, r.end_s),
            };
        }
        (lanes, 2 + self.ramps().len() as u32)
    }

    /// The lanes vehicles enter on: the main lanes, then each ramp's approach.
    fn spawn_lanes(&self) -> impl Iterator<Item = i32> + '_ {
        [MAIN_RIGHT, MAIN_LEFT].into_iter().chain(self.ramps().iter().map(|r| r.id))
    }
}

/// Who drives a vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// The service (controlled).
    Controlled,
    /// The host, as the vehicle under test: external to the service.
    Ego,
    /// The host: a merging vehicle on the ramp.
    Merger,
    /// The service (controlled): on an auxiliary lane, bound for its exit.
    Exiting,
}

impl Kind {
    /// The name in CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Controlled => "controlled",
            Kind::Ego => "ego",
            Kind::Merger => "merger",
            Kind::Exiting => "exiting",
        }
    }
}

/// One vehicle of the mock host.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    /// Unique id.
    pub id: u64,
    /// Who drives it.
    pub kind: Kind,
    /// Lane id.
    pub lane: i32,
    /// Front-bumper position, m.
    pub s: f64,
    /// Lateral centre, m.
    pub d: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Acceleration of the last step, m/s^2.
    pub a: f64,
    /// Length, m.
    pub length: f64,
    /// Width, m.
    pub width: f64,
    /// Driver profile index.
    pub profile: u32,
    /// When a merger began its lane change, or a main-lane vehicle its
    /// change to the left lane.
    pub lane_change_at: Option<f64>,
    /// For a main-lane vehicle changing lanes: the lane it left.
    pub from_lane: i32,
    /// The last decision the service reported for it.
    pub decision: u32,
    /// The last status the service reported for it.
    pub status: u32,
    /// The merger it lagged at the last response.
    pub merger_id: u64,
    /// For a merger: how long it has been standing (below
    /// [`STANDING_MPS`]) without a break, s.
    pub standing_s: f64,
}

impl Vehicle {
    /// Its extent on the road.
    pub fn body(&self) -> Body {
        Body { s_m: self.s, d_m: self.d, v_mps: self.v, length_m: self.length, width_m: self.width }
    }
}

/// A merger slower than this is standing, m/s.
pub const STANDING_MPS: f64 = 1.0;

/// Traffic settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrafficConfig {
    /// Most vehicles at once.
    pub max_agents: usize,
    /// Seed of the demand.
    pub seed: u64,
    /// Number of driver profiles the service has; controlled vehicles take
    /// `id % profiles`.
    pub profiles: u32,
    /// Mean time between arrivals per main lane, s: the two main lanes
    /// together receive `2 / main_headway_s` vehicles per second.
    pub main_headway_s: f64,
    /// The right lane's share of the main-lane arrivals (0.5: an even
    /// split). Below one half, as upstream of a real on-ramp, where drivers
    /// keep the lane the ramp merges into free.
    pub right_lane_share: f64,
    /// Mean time between arrivals on the ramp, s.
    pub ramp_headway_s: f64,
    /// Duration of a lane change, s.
    pub lane_change_s: f64,
}

impl Default for TrafficConfig {
    fn default() -> Self {
        Self {
            max_agents: 40,
            seed: 1,
            profiles: 5,
            main_headway_s: 2.5,
            right_lane_share: 0.4,
            ramp_headway_s: 5.0,
            lane_change_s: 3.0,
        }
    }
}

/// The road and its vehicles.
#[derive(Debug, Clone)]
pub struct Traffic {
    /// Every vehicle, in the order of the snapshot.
    pub vehicles: Vec<Vehicle>,
    /// Geometry.
    pub layout: RoadLayout,
    config: TrafficConfig,
    rng: ChaCha8Rng,
    next_id: u64,
    next_arrival_s: [f64; 2 + MAX_RAMPS],
    host_idm: IdmParams,
    merger: MergerDriver,
    gap_seeking: GapSeeking,
    /// Vehicles that merged (lane change completed) so far.
    pub merged: u64,
    /// ... of them, by ramp (the order of [`RoadLayout::ramps`]).
    pub merged_by_ramp: [u64; MAX_RAMPS],
    /// Vehicles that left by a weave's exit so far.
    pub exited: u64,
    /// Mergers that entered so far.
    pub mergers_spawned: u64,
    /// The longest a merger stood on the ramp without a break, s.
    pub longest_standing_s: f64,
    /// Courtesy lane changes from the right to the left main lane completed.
    pub main_lane_changes: u64,
}

/// Near the end of the ramp, a follower this close behind a merger that
/// keeps up with it is taken to block the gap, m.
const BLOCKED_WITHIN_M: f64 = 20.0;
/// Courtesy lane changes happen from this far upstream of the gore, m (and
/// never before [`COURTESY_FROM_M`] along the road, where vehicles enter).
const COURTESY_UPSTREAM_M: f64 = 150.0;
/// ... into a left lane whose leader is at most this much slower, m/s.
const COURTESY_SLOWER_MPS: f64 = 3.0;
/// No courtesy lane change before this position, m.
const COURTESY_FROM_M: f64 = 50.0;
/// ... for a merger at most this far ahead of the vehicle, m,
const COURTESY_MERGER_AHEAD_M: f64 = 120.0;
/// ... or this far behind it, m.
const COURTESY_MERGER_BEHIND_M: f64 = 20.0;
const SPAWN_CLEARANCE_M: f64 = 30.0;
const LENGTH_M: f64 = 4.8;
const WIDTH_M: f64 = 1.9;

impl Traffic {
    /// A road already filled with traffic, from `config.seed`.
    pub fn new(layout: RoadLayout, config: TrafficConfig) -> Self {
        let host_idm = IdmParams { v0_mps: 28.0, ..IdmParams::default() };
        // Mergers want the main lane's speed (the service's drivers have
        // IDM's 30 m/s): slower, every gap would close on them.
        let merger_idm = IdmParams::default();
        let mut t = Self {
            vehicles: Vec::with_capacity(config.max_agents + 1),
            layout,
            config,
            rng: ChaCha8Rng::seed_from_u64(mix64(config.seed)),
            next_id: 1,
            next_arrival_s: [0.0; 2 + MAX_RAMPS],
            host_idm,
            merger: MergerDriver {
                idm: merger_idm,
                gap_rule: GapAcceptance { merger: merger_idm, follower: IdmParams::default(), safe_decel_mps2: 3.0 },
                urgency: Urgency::default(),
            },
            gap_seeking: GapSeeking::default(),
            merged: 0,
            merged_by_ramp: [0; MAX_RAMPS],
            exited: 0,
            mergers_spawned: 0,
            longest_standing_s: 0.0,
            main_lane_changes: 0,
        };
        t.prefill();
        let lanes: Vec<i32> = t.layout.spawn_lanes().collect();
        for (i, lane) in lanes.into_iter().enumerate() {
            t.next_arrival_s[i] = t.arrival_gap(lane);
        }
        t
    }

    fn arrival_gap(&mut self, lane: i32) -> f64 {
        // The main lanes share 2 / main_headway_s vehicles per second: the
        // right lane, which the ramp merges into, its right_lane_share.
        let share = if lane == MAIN_RIGHT { self.config.right_lane_share } else { 1.0 - self.config.right_lane_share };
        let on_ramp = self.layout.ramp(lane).is_some();
        let mean = if on_ramp { self.config.ramp_headway_s } else { self.config.main_headway_s / (2.0 * share) };
        let u: f64 = self.rng.random();
        (-mean * (1.0 - u).ln()).max(1.2)
    }

    fn add(&mut self, kind: Kind, lane: i32, s: f64, v: f64) {
        let id = self.next_id;
        self.next_id += 1;
        if kind == Kind::Merger {
            self.mergers_spawned += 1;
        }
        self.vehicles.push(Vehicle {
            id,
            kind,
            lane,
            s,
            d: self.layout.center_d(lane),
            v,
            a: 0.0,
            length: LENGTH_M,
            width: WIDTH_M,
            profile: (id % u64::from(self.config.profiles.max(1))) as u32,
            lane_change_at: None,
            from_lane: lane,
            decision: Decision::None.code(),
            status: 0,
            merger_id: mrldm_wire::NO_MERGER,
            standing_s: 0.0,
        });
    }

    fn prefill(&mut self) {
        let max = self.config.max_agents;
        if max == 0 {
            return;
        }
        self.add(Kind::Ego, MAIN_LEFT, 0.35 * self.layout.length_m, 26.0);
        let mut s = [40.0, 60.0];
        'fill: loop {
            for (k, lane) in [MAIN_RIGHT, MAIN_LEFT].into_iter().enumerate() {
                if self.vehicles.len() + 2 > max || s[k] > 0.8 * self.layout.length_m {
                    break 'fill;
                }
                let v = self.rng.random_range(24.0..28.0);
                let at = s[k];
                if self.vehicles.iter().all(|x| x.lane != lane || (x.s - at).abs() > SPAWN_CLEARANCE_M) {
                    self.add(Kind::Controlled, lane, at, v);
                }
                s[k] += self.rng.random_range(45.0..80.0);
            }
        }
        for k in 0..self.layout.ramps().len() {
            let r = self.layout.ramps()[k];
            if self.vehicles.len() < max {
                self.add(Kind::Merger, r.id, r.gore_s - 90.0, 21.0);
            }
        }
    }

    /// Appends every vehicle as an [`AgentState`].
    pub fn snapshot(&self, agents: &mut Vec<AgentState>) {
        agents.extend(self.vehicles.iter().map(|v| AgentState {
            id: v.id,
            lane: v.lane,
            flags: match v.kind {
                Kind::Controlled | Kind::Exiting => AgentFlags::CONTROLLED.bits(),
                Kind::Ego => 0,
                Kind::Merger => AgentFlags::MERGING.bits(),
            },
            profile: v.profile,
            reserved: 0,
            s_m: v.s,
            d_m: v.d,
            v_mps: v.v,
            a_mps2: v.a,
            length_m: v.length,
            width_m: v.width,
        }));
    }

    /// True when `o` occupies `lane`: it drives in it, or, for a main lane,
    /// overlaps it laterally (no main-lane vehicle changes into a ramp, and
    /// ramps on one side of the road share their lateral place).
    fn occupies(&self, o: &Vehicle, lane: i32) -> bool {
        o.lane == lane
            || (self.layout.ramp(lane).is_none()
                && (o.d - self.layout.center_d(lane)).abs() < 0.5 * (self.layout.lane_width_m + o.width))
    }

    /// The ramp of merger or exiting vehicle `v` (the default scene's ramp
    /// for a vehicle on none, which does not happen).
    fn ramp_of(&self, v: &Vehicle) -> RampLayout {
        self.layout.ramp(v.lane).copied().unwrap_or(self.layout.ramps[0])
    }

    /// The nearest vehicle ahead of `me` occupying `lane`.
    fn ahead_in(&self, me: usize, lane: i32) -> Option<LeaderGap> {
        let v = &self.vehicles[me];
        self.vehicles
            .iter()
            .enumerate()
            .filter(|(j, o)| *j != me && o.s > v.s && self.occupies(o, lane))
            .min_by(|a, b| a.1.s.total_cmp(&b.1.s))
            .map(|(_, o)| v.body().gap_to(&o.body()))
    }

    /// The nearest vehicle at or behind `me`'s front occupying `lane`: the
    /// gap from its front to `me`'s rear, and its speed.
    fn behind_in(&self, me: usize, lane: i32) -> Option<LeaderGap> {
        let v = &self.vehicles[me];
        self.vehicles
            .iter()
            .enumerate()
            .filter(|(j, o)| *j != me && o.s <= v.s && self.occupies(o, lane))
            .max_by(|a, b| a.1.s.total_cmp(&b.1.s))
            .map(|(_, o)| LeaderGap::new(o.body().gap_to(&v.body()).gap_m, o.v))
    }

    /// The lag pairs `(lag id, merger id)` of this moment, found by brute
    /// force as an oracle for the service: a merger's lag is the controlled
    /// vehicle of its ramp's main lane nearest behind it (its rear not past
    /// the merger's front); a vehicle that is the lag of several mergers
    /// plays against the nearest.
    pub fn lag_pairs(&self) -> Vec<(u64, u64)> {
        let mut best: Vec<(u64, u64, f64)> = Vec::new();
        for m in self.vehicles.iter().filter(|v| v.kind == Kind::Merger) {
            let target = self.ramp_of(m).target;
            let lag = self
                .vehicles
                .iter()
                .filter(|o| {
                    o.kind == Kind::Controlled
                        && o.lane == target
                        && o.lane_change_at.is_none()
                        && o.s - o.length <= m.s
                })
                .max_by(|a, b| a.s.total_cmp(&b.s));
            if let Some(l) = lag {
                let dist = (m.s - l.s).abs();
                match best.iter_mut().find(|(id, _, _)| *id == l.id) {
                    Some(entry) if dist < entry.2 => *entry = (l.id, m.id, dist),
                    Some(_) => {}
                    None => best.push((l.id, m.id, dist)),
                }
            }
        }
        best.into_iter().map(|(l, m, _)| (l, m)).collect()
    }

    /// One step of `dt_s` at time `t_s`: `commands` are the service's, one per
    /// controlled vehicle in snapshot order, or `None` after a timeout (the
    /// host then drives controlled vehicles with its own IDM).
    pub fn advance(&mut self, t_s: f64, dt_s: f64, commands: Option<&[AgentCommand]>) {
        let n = self.vehicles.len();
        let mut accel = vec![0.0; n];
        let mut next_command = commands.map(|c| c.iter());
        for (i, a) in accel.iter_mut().enumerate() {
            let v = self.vehicles[i];
            *a = match v.kind {
                Kind::Controlled | Kind::Exiting => match next_command.as_mut().and_then(|it| it.next()) {
                    Some(cmd) => {
                        let vm = &mut self.vehicles[i];
                        vm.decision = cmd.decision;
                        vm.status = cmd.status;
                        vm.merger_id = cmd.merger_id;
                        cmd.accel_mps2
                    }
                    None => self.host_idm.acceleration(v.v, self.ahead_in(i, v.lane)),
                },
                Kind::Ego => self.host_idm.acceleration(v.v, self.ahead_in(i, v.lane)),
                Kind::Merger => self.merger_accel(i, t_s),
            };
        }
        for (v, a) in self.vehicles.iter_mut().zip(&accel) {
            // A fallback or a fault may return a non-finite value: never integrate it.
            let a = if a.is_finite() { *a } else { -self.host_idm.b_mps2 };
            v.a = a;
            (v.s, v.v) = integrate(v.s, v.v, a, dt_s);
        }
        // Lateral motion and completed merges.
        let t_next = t_s + dt_s;
        let layout = self.layout;
        for v in self.vehicles.iter_mut() {
            if v.kind == Kind::Merger {
                v.standing_s = if v.v < STANDING_MPS { v.standing_s + dt_s } else { 0.0 };
                self.longest_standing_s = self.longest_standing_s.max(v.standing_s);
            }
            if let (Kind::Controlled, Some(t0)) = (v.kind, v.lane_change_at) {
                let p = lateral_progress(t_next - t0, self.config.lane_change_s);
                let into = other_main_lane(v.from_lane);
                let (from, to) = (self.layout.center_d(v.from_lane), self.layout.center_d(into));
                v.d = from + (to - from) * p;
                // Half way across it is in the new lane (as SUMO does it).
                if p >= 0.5 {
                    v.lane = into;
                }
                if p >= 1.0 {
                    v.lane_change_at = None;
                    v.d = to;
                    self.main_lane_changes += 1;
                }
            }
            if let (Kind::Merger, Some(t0)) = (v.kind, v.lane_change_at) {
                let target = layout.ramp(v.lane).map_or(MAIN_RIGHT, |r| r.target);
                let (d_ramp, d_main) = (layout.center_d(v.lane), layout.center_d(target));
                let p = lateral_progress(t_next - t0, self.config.lane_change_s);
                v.d = d_ramp + (d_main - d_ramp) * p;
                if p >= 1.0 {
                    // Merged: a main-lane vehicle now, handed to the service.
                    if let Some(k) = layout.ramps().iter().position(|r| r.id == v.lane) {
                        self.merged_by_ramp[k] += 1;
                    }
                    v.kind = Kind::Controlled;
                    v.lane = target;
                    v.d = d_main;
                    v.lane_change_at = None;
                    self.merged += 1;
                }
            }
        }
        self.courtesy_lane_changes(t_next);
        let length = self.layout.length_m;
        // Off the road's end, or by a weave's exit.
        let exits = |v: &Vehicle| v.kind == Kind::Exiting && layout.ramp(v.lane).is_some_and(|r| v.s > r.end_s);
        self.exited += self.vehicles.iter().filter(|v| exits(v)).count() as u64;
        self.vehicles.retain(|v| v.s <= length && !exits(v));
        self.spawn(t_next);
    }

    fn merger_accel(&mut self, i: usize, t_s: f64) -> f64 {
        let v = self.vehicles[i];
        let ramp = self.ramp_of(&v);
        let situation = MergerSituation {
            v_mps: v.v,
            to_ramp_end_m: ramp.end_s - v.s,
            past_gore: v.s >= ramp.gore_s,
            main_lead: self.ahead_in(i, ramp.target),
            main_follower: self.behind_in(i, ramp.target),
            ramp_lead: self.ahead_in(i, v.lane),
        };
        if v.lane_change_at.is_none() && self.merger.takes_gap(&situation) {
            self.vehicles[i].lane_change_at = Some(t_s);
        }
        match self.vehicles[i].lane_change_at {
            Some(_) => self.merger.changing(&situation),
            // On the ramp: at about the main lane's speed (gap seeking).
            None => self.merger.on_ramp(&situation, self.gap_seeking_speed(i)),
        }
    }

    /// The speed a merger on the ramp aims for: gap seeking
    /// ([`GapSeeking`]) over the gaps between the vehicles that occupy the
    /// main lane its ramp merges into.
    fn gap_seeking_speed(&self, i: usize) -> f64 {
        let me = &self.vehicles[i];
        let ramp = self.ramp_of(me);
        let mut occupants: Vec<(f64, f64, f64)> = self
            .vehicles
            .iter()
            .enumerate()
            .filter(|(j, o)| *j != i && self.occupies(o, ramp.target))
            .map(|(_, o)| (o.s - o.length, o.s, o.v))
            .collect();
        occupants.sort_by(|a, b| a.1.total_cmp(&b.1));
        let bounds = |k: usize| occupants.get(k).copied();
        // A gap whose follower is alongside the merger and keeps up with it
        // cannot be taken (both would want the same space: a lag yielding
        // ahead, or blocking); near the end of the ramp neither can one whose
        // follower sits close behind and keeps up. Give such a gap up and aim
        // behind that follower instead.
        let urgent = ramp.end_s - me.s < self.merger.urgency.within_m;
        let blocked = |follower: Option<(f64, f64, f64)>| {
            follower.is_some_and(|(_, front, v)| {
                let behind = me.s - me.length - front;
                let alongside = behind < 0.0 && v >= me.v - 1.0;
                let closing = urgent && (0.0..BLOCKED_WITHIN_M).contains(&behind) && v >= me.v;
                alongside || closing
            })
        };
        let gaps = (0..=occupants.len()).filter_map(|k| {
            let follower = k.checked_sub(1).and_then(bounds);
            (!blocked(follower)).then(|| Gap {
                lead: bounds(k).map(|(rear, _, v)| (rear, v)),
                follower: follower.map(|(_, front, v)| (front, v)),
            })
        });
        let v0 = self.merger.idm.v0_mps;
        self.gap_seeking.aim(me.s, me.length, v0, gaps).map_or(v0, |(_, v)| v)
    }

    /// Courtesy lane changes: a controlled vehicle in the main lane a ramp
    /// merges into, near the ramp, with a merger on it beside it or just
    /// ahead, moves to the other main lane when the gap rule accepts it and
    /// that lane is not much slower, as drivers near an on-ramp do. The lane
    /// that receives the mergers then keeps room for them.
    fn courtesy_lane_changes(&mut self, t_s: f64) {
        let zone = |r: &RampLayout| (r.gore_s - COURTESY_UPSTREAM_M).max(COURTESY_FROM_M)..r.end_s;
        for i in 0..self.vehicles.len() {
            let v = self.vehicles[i];
            let near_ramp = |r: &&RampLayout| r.target == v.lane && zone(r).contains(&v.s);
            let Some(ramp) = self.layout.ramps().iter().find(near_ramp).map(|r| r.id) else { continue };
            if v.kind != Kind::Controlled || v.lane_change_at.is_some() {
                continue;
            }
            let into = other_main_lane(v.lane);
            let merger_near = self.vehicles.iter().any(|m| {
                m.kind == Kind::Merger
                    && m.lane == ramp
                    && m.lane_change_at.is_none()
                    && (-COURTESY_MERGER_BEHIND_M..COURTESY_MERGER_AHEAD_M).contains(&(m.s - v.s))
            });
            if !merger_near {
                continue;
            }
            let (lead, follower) = (self.ahead_in(i, into), self.behind_in(i, into));
            let not_much_slower = lead.is_none_or(|l| l.v_mps >= v.v - COURTESY_SLOWER_MPS);
            if not_much_slower && self.merger.gap_rule.accepts(v.v, lead, follower) {
                let vm = &mut self.vehicles[i];
                vm.lane_change_at = Some(t_s);
                vm.from_lane = v.lane;
            }
        }
    }

    fn spawn(&mut self, t_s: f64) {
        let lanes: [Option<i32>; 2 + MAX_RAMPS] = {
            let mut out = [None; 2 + MAX_RAMPS];
            for (o, lane) in out.iter_mut().zip(self.layout.spawn_lanes()) {
                *o = Some(lane);
            }
            out
        };
        for (k, lane) in lanes.into_iter().enumerate() {
            let Some(lane) = lane else { continue };
            if t_s < self.next_arrival_s[k] || self.vehicles.len() >= self.config.max_agents {
                continue;
            }
            let ramp = self.layout.ramp(lane).copied();
            let entry_s = ramp.map_or(0.0, |r| r.gore_s - APPROACH_M);
            // Vehicles changing into the lane count too.
            let first = self
                .vehicles
                .iter()
                .filter(|v| self.occupies(v, lane) && v.s >= entry_s)
                .min_by(|a, b| a.s.total_cmp(&b.s))
                .copied();
            if first.is_some_and(|f| f.s - f.length - entry_s < SPAWN_CLEARANCE_M) {
                continue; // blocked: try again next step
            }
            let (lo, hi) = if ramp.is_some() { (18.0, 23.0) } else { (24.0, 29.0) };
            let mut v: f64 = self.rng.random_range(lo..hi);
            if let Some(f) = first {
                v = v.min(f.v + 2.0);
            }
            let kind = match ramp {
                None => Kind::Controlled,
                Some(r) if r.exit_share > 0.0 && self.rng.random::<f64>() < r.exit_share => Kind::Exiting,
                Some(_) => Kind::Merger,
            };
            self.add(kind, lane, entry_s, v);
            self.next_arrival_s[k] = t_s + self.arrival_gap(lane);
        }
    }

    /// Pairs of vehicles overlapping in a lane (own lane or lateral overlap).
    pub fn collisions(&self) -> Vec<(u64, u64)> {
        let mut out = Vec::new();
        for lane in self.layout.spawn_lanes() {
            let d = self.layout.center_d(lane);
            let main = self.layout.ramp(lane).is_none();
            let mut occ: Vec<&Vehicle> = self
                .vehicles
                .iter()
                .filter(|o| {
                    o.lane == lane || (main && (o.d - d).abs() < 0.5 * (self.layout.lane_width_m + o.width) - 0.5)
                })
                .collect();
            occ.sort_by(|a, b| a.s.total_cmp(&b.s).then(a.id.cmp(&b.id)));
            for w in occ.windows(2) {
                let (back, front) = (w[0], w[1]);
                if back.body().overlaps(&front.body()) {
                    out.push((back.id.min(front.id), back.id.max(front.id)));
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prefilled_road_respects_the_limit_and_has_every_kind() {
        let t = Traffic::new(RoadLayout::default(), TrafficConfig { max_agents: 30, ..Default::default() });
        assert!(t.vehicles.len() <= 30 && t.vehicles.len() > 10);
        for kind in [Kind::Controlled, Kind::Ego, Kind::Merger] {
            assert!(t.vehicles.iter().any(|v| v.kind == kind), "{kind:?}");
        }
        assert!(t.collisions().is_empty());
    }

    #[test]
    fn host_only_traffic_flows_merges_and_does_not_collide() {
        let mut t =
            Traffic::new(RoadLayout::default(), TrafficConfig { max_agents: 40, seed: 3, ..Default::default() });
        for k in 0..1500 {
            t.advance(k as f64 * 0.1, 0.1, None);
            assert!(t.collisions().is_empty(), "step {k}: {:?}", t.collisions());
            assert!(t.vehicles.iter().all(|v| v.v >= 0.0 && v.s.is_finite()));
        }
        assert!(t.merged >= 3, "only {} merges", t.merged);
        assert!(t.mergers_spawned >= t.merged);
    }

    #[test]
    fn a_corridor_merges_on_every_ramp_exits_by_the_weave_and_does_not_collide() {
        let layout = RoadLayout::corridor();
        let (lanes, count) = layout.lanes();
        assert_eq!(mrldm_road::check_road(&lanes[..count as usize]), Ok(()));
        let config = Scene::Corridor.traffic(TrafficConfig { max_agents: 80, seed: 2, ..Default::default() });
        let mut t = Traffic::new(layout, config);
        for k in 0..3000 {
            t.advance(k as f64 * 0.1, 0.1, None);
            assert!(t.collisions().is_empty(), "step {k}: {:?}", t.collisions());
            assert!(t.vehicles.iter().all(|v| v.v >= 0.0 && v.s.is_finite()));
            // A merger is on its own ramp, a merged vehicle on that ramp's main lane.
            for v in t.vehicles.iter().filter(|v| matches!(v.kind, Kind::Merger | Kind::Exiting)) {
                assert!(layout.ramp(v.lane).is_some(), "{v:?}");
            }
        }
        for (k, r) in layout.ramps().iter().enumerate() {
            assert!(t.merged_by_ramp[k] >= 3, "ramp {}: {} merges", r.id, t.merged_by_ramp[k]);
        }
        assert!(t.exited >= 3, "{} left by the exit", t.exited);
        assert_eq!(t.merged, t.merged_by_ramp.iter().sum::<u64>());
    }

    #[test]
    fn same_seed_same_traffic() {
        let run = |seed| {
            let mut t = Traffic::new(RoadLayout::default(), TrafficConfig { seed, ..Default::default() });
            for k in 0..300 {
                t.advance(k as f64 * 0.1, 0.1, None);
            }
            t.vehicles.iter().map(|v| (v.id, v.s.to_bits())).collect::<Vec<_>>()
        };
        assert_eq!(run(4), run(4));
        assert_ne!(run(4), run(5));
    }
}
