//! One service step, without any transport: validate a snapshot, build the
//! scene, run MR-LDM + MR-IDM for every lag and IDM for everyone else, and
//! fill the response. The same code serves live hosts, tests and replays.
//!
//! A step runs in four phases, and only the last changes what the service
//! remembers:
//!
//! 1. **validate**: the header (session, sequence, time, dt, road) decides
//!    whether the snapshot *advances*; each agent gets its status, and the
//!    state it had, if any, is looked up (nothing is registered);
//! 2. **scene**: leaders, lags and mergers among the valid agents;
//! 3. **decide**: every controlled agent's command, computed from copies of
//!    its remembered state; the new state of each lag is kept aside;
//! 4. **commit**, on an advancing snapshot only: the session, sequence and
//!    time references move on, agents absent from the snapshot are
//!    forgotten, new ids are registered and the lags' new state is stored.
//!
//! A snapshot that does not advance (a repeated sequence, time going
//! backwards, a bad header) therefore leaves no trace, and the remembered
//! agents never outnumber the capacity: ids are registered only on an
//! advancing step, after the absent ones were forgotten.

use rustc_hash::{FxHashMap, FxHashSet};

use mrldm_wire::{
    AgentCommand, AgentFlags, AgentState, AgentStatus, Decision, Lane, ResponseHeader, SnapshotHeader, SnapshotStatus,
    AGENT_STATUS_COUNT, MAX_LANES, NO_MERGER, PROTOCOL_VERSION, RESERVED_ID,
};

use crate::pool::Pool;
use mrldm_model::dynamics::{ramp_end_accel, Body, ExecutionState, Executor, FollowingInput, IdmParams, MergerView};
use mrldm_model::lag::{GameState, Kinematics, LagAction, LagDecision, MergerSpacing, MrLdm};
use mrldm_model::profile::{member_of, Profile, ProfileError, ProfileSpec};
use mrldm_road::scene::{Road, Scene, NONE};
use mrldm_road::{LaneIndex, RoadError, SoundRoad};
use mrldm_wire::bytes::as_bytes;

/// Largest accepted |`time_s`|, s (about 31 years): beyond it a value is a
/// glitch, and taking it as the session's time would hold every later snapshot.
pub const MAX_TIME_S: f64 = 1e9;

/// Largest accepted forward jump of `time_s` from the previous advancing
/// snapshot, s. A larger jump is refused once as a bad header (and not taken
/// as the session's time), so one bad value cannot hold the rest of a
/// session; the next snapshot that confirms it (no earlier, and at most this
/// much later) is served, and the session's time moves on.
pub const MAX_TIME_JUMP_S: f64 = 3600.0;

/// What one step saw go wrong, for logging and statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepFaults {
    /// The snapshot status bits.
    pub snapshot: u32,
    /// Agents per status code (index = code; index 0 counts OK agents).
    pub agents: [u32; AGENT_STATUS_COUNT],
    /// The first rule the road description broke (`INVALID_ROAD`).
    pub road: Option<RoadError>,
}

/// A prepared driver profile.
#[derive(Debug, Clone)]
struct Prepared {
    model: MrLdm,
    executor: Executor,
    spacing: MergerSpacing,
    /// A population's decision models (empty: `model` for every agent).
    members: Vec<MrLdm>,
}

impl Prepared {
    /// The decision model agent `id` drives with.
    #[inline]
    fn model_for(&self, seed: u64, id: u64) -> &MrLdm {
        if self.members.is_empty() {
            &self.model
        } else {
            &self.members[member_of(seed, id, self.members.len())]
        }
    }
}

/// The state the service keeps for one agent id between steps.
#[derive(Debug, Clone)]
struct AgentSlot {
    /// The id it belongs to; `RESERVED_ID` once freed (no agent has it).
    id: u64,
    decision: LagDecision,
    execution: ExecutionState,
    /// The merger this agent lagged last step, or `NO_MERGER`.
    merger: u64,
}

/// What the commit does to one agent's remembered state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Change {
    /// Leave it as it is (not a lag, or not served by the model this step).
    Keep,
    /// It lags no merger now: its interaction, if any, ends.
    EndInteraction,
    /// It is a lag: store the new state decided for agent `k` (its entry
    /// of `lag_updates`).
    Lag(u32),
}

/// The new state of one lag, stored at the commit.
#[derive(Debug, Clone)]
struct LagUpdate {
    decision: LagDecision,
    execution: ExecutionState,
    merger: u64,
}

impl Default for LagUpdate {
    fn default() -> Self {
        Self { decision: LagDecision::new(0, 0), execution: ExecutionState::default(), merger: NO_MERGER }
    }
}

/// The last road description checked, by its bytes, and its result.
#[derive(Debug, Clone, Copy)]
struct RoadCache {
    count: u32,
    lanes: [Lane; MAX_LANES],
    road: SoundRoad,
    /// The sound lanes by id.
    index: LaneIndex,
}

impl Default for RoadCache {
    fn default() -> Self {
        let road = SoundRoad::new(&[], 0);
        Self { count: 0, lanes: [Lane::default(); MAX_LANES], road, index: LaneIndex::new(road.lanes()) }
    }
}

impl RoadCache {
    /// `header`'s road checked: from the cache when its lanes are, byte for
    /// byte, those checked last.
    fn check(&mut self, header: &SnapshotHeader) -> &SoundRoad {
        let n = (header.lane_count as usize).min(MAX_LANES);
        let same = header.lane_count == self.count && as_bytes(&header.lanes[..n]) == as_bytes(&self.lanes[..n]);
        if !same {
            self.count = header.lane_count;
            self.lanes[..n].copy_from_slice(&header.lanes[..n]);
            self.road = SoundRoad::of_header(header);
            self.index = LaneIndex::new(self.road.lanes());
        }
        &self.road
    }
}

/// What the header check decided.
struct HeaderCheck {
    /// Snapshot status bits so far.
    bits: SnapshotStatus,
    /// Whether this snapshot advances decisions and is committed.
    advance: bool,
    /// Held only for jumping more than [`MAX_TIME_JUMP_S`] forward.
    jumped: bool,
}

/// The service's logic and per-agent memory.
#[derive(Debug)]
pub struct Stepper {
    capacity: usize,
    seed: u64,
    profiles: Vec<Prepared>,
    /// Per-agent state, in a slab addressed through `index`; never longer
    /// than `capacity`.
    slots: Vec<AgentSlot>,
    /// Agent id -> slot.
    index: FxHashMap<u64, u32>,
    /// Slots free for reuse.
    free: Vec<u32>,
    // Scratch of one step (reused; cleared at its start).
    /// Each agent's remembered slot, `NONE` when it has none yet.
    slot_of: Vec<u32>,
    /// The slot of each snapshot index after the last step: a hint that
    /// saves hashing the id when the host keeps its agents' order (checked
    /// against the slot's id, so a wrong hint costs only the lookup).
    last_slot_of: Vec<u32>,
    /// Whether each agent claims its id (the first occurrence).
    claims: Vec<bool>,
    /// Each agent's lane slot when the model serves it, else `NONE`.
    lane_slot: Vec<u32>,
    /// For each slot, the validation that last saw its id (duplicate
    /// detection of remembered ids without hashing them again).
    marks: Vec<u64>,
    /// This validation's stamp.
    validations: u64,
    /// Ids first seen in this snapshot (duplicates among new ids).
    new_ids: FxHashSet<u64>,
    change: Vec<Change>,
    /// Each agent's result of the decision phase.
    decided: Vec<Decided>,
    /// Each lag's new state, by snapshot index (written for lags only).
    lag_updates: Vec<LagUpdate>,
    /// The worker threads of the decision phase (None: the caller alone).
    pool: Option<Pool>,
    scene: Scene,
    /// The last road description checked and what it came to: hosts send
    /// the same road every step, so it is checked again only when it
    /// changes (a byte-wise compare of its lanes).
    /// (Boxed, so that a step takes it out and puts it back without a copy.)
    road_cache: Option<Box<RoadCache>>,
    status: Vec<AgentStatus>,
    commands: Vec<AgentCommand>,
    // Committed references of the session.
    session: Option<u64>,
    last_sequence: Option<u64>,
    last_time_s: Option<f64>,
    /// The time of the last snapshot held only for a forward jump: the
    /// next one that confirms it is served.
    jumped_to: Option<f64>,
}

/// The comfortable "safe stop" fallback: brake at `b` unless standing.
fn fallback_accel(idm: &IdmParams, v_mps: f64) -> f64 {
    if v_mps.is_finite() && v_mps <= 0.0 {
        0.0
    } else {
        -idm.b_mps2
    }
}

fn decision_of(a: LagAction) -> Decision {
    match a {
        LagAction::YieldBehind => Decision::YieldBehind,
        LagAction::YieldAhead => Decision::YieldAhead,
        LagAction::Block => Decision::Block,
        LagAction::DoNothing => Decision::DoNothing,
    }
}

fn kin(a: &AgentState) -> Kinematics {
    Kinematics { s: a.s_m, d: a.d_m, v: a.v_mps }
}

fn body(a: &AgentState) -> Body {
    Body { s_m: a.s_m, d_m: a.d_m, v_mps: a.v_mps, length_m: a.length_m, width_m: a.width_m }
}

/// Agents the model serves (others are invisible to everyone).
fn on_road(status: AgentStatus) -> bool {
    matches!(status, AgentStatus::Ok | AgentStatus::UnknownProfile | AgentStatus::MainLaneMerge)
}

/// Snapshots of at least this many agents are decided on the worker pool
/// (when the stepper has one, [`Stepper::set_threads`]); smaller ones on
/// the calling thread alone, where waking the workers would cost more than
/// it saves.
pub const PARALLEL_MIN_AGENTS: usize = 512;

/// Agents per chunk of the decision phase.
const CHUNK_AGENTS: usize = 64;

/// What happens to one agent's remembered state at the commit, as decided.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
enum Outcome {
    /// Leave it.
    #[default]
    Keep,
    /// Its interaction ends.
    EndInteraction,
    /// It is a lag: its new state is its entry of `lag_updates`.
    Lag,
}

/// One agent's result of the decision phase, written by the thread that
/// decided its chunk.
#[derive(Debug, Clone, Default)]
struct Decided {
    /// Its car-following acceleration behind its leader (0 off the road).
    following: f64,
    /// Whether it gets a command.
    controlled: bool,
    command: AgentCommand,
    /// Its status, when its decision fell back (to count it).
    status: AgentStatus,
    /// The model could not decide: it fell back to car-following.
    fell_back: bool,
    outcome: Outcome,
}

/// What the decision of any agent reads: the snapshot, the scene and the
/// remembered state, all shared and unchanged while the agents are decided.
struct DecideCtx<'a> {
    agents: &'a [AgentState],
    road: &'a Road<'a>,
    dt_s: f64,
    advance: bool,
    seed: u64,
    status: &'a [AgentStatus],
    scene: &'a Scene,
    profiles: &'a [Prepared],
    slot_of: &'a [u32],
    slots: &'a [AgentSlot],
}

impl DecideCtx<'_> {
    fn profile(&self, a: &AgentState) -> &Prepared {
        &self.profiles[if (a.profile as usize) < self.profiles.len() { a.profile as usize } else { 0 }]
    }

    /// Agent `i`'s IDM acceleration behind its leader, if it is controlled
    /// and on the road; else 0.
    fn following(&self, i: usize) -> f64 {
        let a = &self.agents[i];
        let controlled = a.agent_flags().contains(AgentFlags::CONTROLLED);
        match self.scene.slot(i) {
            Some(_) if controlled && on_road(self.status[i]) => {
                let rel = self.scene.relations(i);
                let leader = (rel.leader != NONE).then(|| body(a).gap_to(&body(&self.agents[rel.leader as usize])));
                self.profile(a).executor.mr_idm.idm.acceleration(a.v_mps, leader)
            }
            _ => 0.0,
        }
    }

    /// Agent `i`'s command and outcome, into `d` (whose `following` is
    /// set), and a lag's new state into `update`.
    ///
    /// Longer than 80 lines on purpose: it is the per-agent body of the hot
    /// path, and its branches (not on the road, not a lag, a lag) share the
    /// agent's relations, profile and command; split into functions they
    /// would pass all of them back and forth.
    #[allow(clippy::too_many_lines)]
    fn decide(&self, i: usize, d: &mut Decided, update: &mut LagUpdate) {
        let a = &self.agents[i];
        d.outcome = Outcome::Keep;
        d.fell_back = false;
        d.controlled = a.agent_flags().contains(AgentFlags::CONTROLLED);
        if !d.controlled {
            return;
        }
        let status = self.status[i];
        let profile = self.profile(a);
        let idm = &profile.executor.mr_idm.idm;
        d.command = AgentCommand {
            id: a.id,
            accel_mps2: 0.0,
            probabilities: [0.0; 4],
            decision: Decision::None.code(),
            status: status.code(),
            merger_id: NO_MERGER,
        };
        let cmd = &mut d.command;
        let lane = self.scene.slot(i);
        let (true, Some(lane)) = (on_road(status), lane) else {
            cmd.accel_mps2 = fallback_accel(idm, a.v_mps);
            return;
        };
        let rel = self.scene.relations(i);
        let me = body(a);
        let leader = (rel.leader != NONE).then(|| me.gap_to(&body(&self.agents[rel.leader as usize])));
        let following = d.following;
        let remembered = (self.slot_of[i] != NONE).then(|| &self.slots[self.slot_of[i] as usize]);
        let merger_slot = if rel.merger == NONE { None } else { self.scene.slot(rel.merger as usize) };
        let (Some(merger_slot), false) = (merger_slot, a.agent_flags().contains(AgentFlags::MERGING)) else {
            // Not a lag: car-following; a controlled merger also stops
            // before the end of its ramp.
            let merging = a.agent_flags().contains(AgentFlags::MERGING);
            let ramp_stop = self.road.stop_at(lane, merging).map(|end| ramp_end_accel(a.v_mps, end - a.s_m, idm.s0_m));
            cmd.accel_mps2 = ramp_stop.map_or(following, |r| following.min(r));
            if remembered.is_some_and(|r| r.merger != NO_MERGER) {
                d.outcome = Outcome::EndInteraction;
            }
            return;
        };

        let m = &self.agents[rel.merger as usize];
        // The remembered interaction goes on only with the same merger.
        let (mut lag_decision, mut execution) = match remembered {
            Some(r) if r.merger == m.id => (r.decision, r.execution),
            Some(r) => {
                let mut d = r.decision;
                d.reset();
                (d, ExecutionState::default())
            }
            None => (LagDecision::new(self.seed, a.id), ExecutionState::default()),
        };
        let ramp_end_s = self.road.ramp_end(merger_slot).unwrap_or(f64::INFINITY);
        let game_leader = (rel.game_leader != NONE).then(|| &self.agents[rel.game_leader as usize]);
        let state = GameState { lag: kin(a), merger: kin(m), leader: game_leader.map(kin), ramp_end_s };
        let view = MergerView::of(&me, &body(m), ramp_end_s, game_leader.map(body).as_ref());
        let input = FollowingInput { v_mps: a.v_mps, leader, merger: Some(view) };
        cmd.merger_id = m.id;
        let model = profile.model_for(self.seed, a.id);
        let decided = if self.advance {
            lag_decision.step(model, &state, &profile.spacing, self.dt_s).ok().map(|d| (d.action, d.probabilities))
        } else {
            // Held, not advanced: the decision in force, fresh probabilities.
            let held = lag_decision.held().unwrap_or(LagAction::DoNothing);
            Some((held, model.respond(&state, &profile.spacing, None).1))
        };
        match decided {
            Some((action, probabilities)) => {
                cmd.decision = decision_of(action).code();
                cmd.probabilities = probabilities;
                cmd.accel_mps2 = profile.executor.acceleration(&mut execution, action, &input);
                if self.advance {
                    d.outcome = Outcome::Lag;
                    *update = LagUpdate { decision: lag_decision, execution, merger: m.id };
                }
            }
            None => {
                d.fell_back = true;
                d.status = status;
                cmd.status = AgentStatus::Fallback.code();
                cmd.accel_mps2 = following;
            }
        }
    }
}

impl Stepper {
    /// A stepper for `capacity` agents with `profiles` (by index) and `seed`.
    /// An agent of a population profile decides with the member its id
    /// picks ([`member_of`]), executing with the profile's MR-IDM.
    pub fn new(capacity: usize, profiles: &[ProfileSpec], seed: u64) -> Result<Self, ProfileError> {
        let mut prepared = Vec::with_capacity(profiles.len());
        for spec in profiles {
            let p = &spec.profile;
            let (model, executor) = p.prepare()?;
            let idm = &p.mr_idm.idm;
            let members = spec.members.iter().map(|m| MrLdm::new(*m)).collect::<Result<Vec<_>, _>>()?;
            prepared.push(Prepared {
                model,
                executor,
                spacing: MergerSpacing { s0_m: idm.s0_m, time_headway_s: idm.time_headway_s },
                members,
            });
        }
        if prepared.is_empty() {
            let (model, executor) = Profile::default().prepare()?;
            let spacing = MergerSpacing { s0_m: 2.0, time_headway_s: 1.5 };
            prepared.push(Prepared { model, executor, spacing, members: Vec::new() });
        }
        Ok(Self {
            capacity,
            seed,
            profiles: prepared,
            slots: Vec::with_capacity(capacity),
            index: FxHashMap::with_capacity_and_hasher(capacity, Default::default()),
            free: Vec::with_capacity(capacity),
            slot_of: Vec::with_capacity(capacity),
            last_slot_of: Vec::with_capacity(capacity),
            claims: Vec::with_capacity(capacity),
            lane_slot: Vec::with_capacity(capacity),
            marks: Vec::with_capacity(capacity),
            validations: 0,
            new_ids: FxHashSet::with_capacity_and_hasher(capacity, Default::default()),
            change: Vec::with_capacity(capacity),
            decided: Vec::with_capacity(capacity),
            lag_updates: Vec::with_capacity(capacity),
            pool: None,
            scene: Scene::with_capacity(capacity),
            road_cache: Some(Box::default()),
            status: Vec::with_capacity(capacity),
            commands: Vec::with_capacity(capacity),
            session: None,
            last_sequence: None,
            last_time_s: None,
            jumped_to: None,
        })
    }

    /// Decides the agents of large snapshots ([`PARALLEL_MIN_AGENTS`] and
    /// more) on `threads` threads in all, the caller included (1: the
    /// caller alone, the default). The outputs are the same for any
    /// number. Fails only if the system refuses a thread.
    pub fn set_threads(&mut self, threads: usize) -> std::io::Result<()> {
        self.pool = if threads > 1 { Some(Pool::new(threads)?) } else { None };
        Ok(())
    }

    /// The threads the decision phase runs on.
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, Pool::threads)
    }

    /// Most agents per snapshot.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Agents the service currently keeps state for (at most the capacity).
    pub fn tracked_agents(&self) -> usize {
        self.index.len()
    }

    /// Per-agent state slots allocated so far (at most the capacity, whatever
    /// the snapshots were).
    pub fn allocated_slots(&self) -> usize {
        self.slots.len()
    }

    /// An OK response header to `header`, with no commands yet.
    fn answer_to(&self, header: &SnapshotHeader) -> ResponseHeader {
        ResponseHeader {
            protocol_version: PROTOCOL_VERSION,
            status: SnapshotStatus::empty().bits(),
            session: header.session,
            sequence: header.sequence,
            compute_ns: 0,
            capacity: self.capacity as u32,
            agent_count: 0,
            invalid_agents: 0,
            dropped_agents: 0,
        }
    }

    /// Answers a snapshot whose agents cannot be read with `status` and no
    /// commands; like a held snapshot, it leaves no trace.
    pub fn refuse(
        &mut self,
        header: &SnapshotHeader,
        status: SnapshotStatus,
    ) -> (ResponseHeader, &[AgentCommand], StepFaults) {
        self.commands.clear();
        let mut response = self.answer_to(header);
        response.status = status.bits();
        let faults = StepFaults { snapshot: response.status, ..StepFaults::default() };
        (response, &self.commands, faults)
    }

    /// The benchmark baseline: answers a snapshot with one zeroed command
    /// per controlled agent (the same payload as [`Stepper::step`]) and no
    /// model work, validation or state.
    pub fn echo(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
    ) -> (ResponseHeader, &[AgentCommand], StepFaults) {
        self.commands.clear();
        let n = agents.len().min(self.capacity);
        for a in agents[..n].iter().filter(|a| a.agent_flags().contains(AgentFlags::CONTROLLED)) {
            self.commands.push(AgentCommand { id: a.id, merger_id: NO_MERGER, ..AgentCommand::default() });
        }
        let response = ResponseHeader {
            agent_count: self.commands.len() as u32,
            dropped_agents: (agents.len() - n) as u32,
            ..self.answer_to(header)
        };
        (response, &self.commands, StepFaults::default())
    }

    /// Serves one snapshot. Returns the response header (with
    /// `compute_ns = 0`: the transport measures it), the commands, one per
    /// controlled agent in snapshot order, and what went wrong.
    pub fn step(
        &mut self,
        header: &SnapshotHeader,
        agents: &[AgentState],
    ) -> (ResponseHeader, &[AgentCommand], StepFaults) {
        self.commands.clear();
        let mut faults = StepFaults::default();
        let mut response = self.answer_to(header);
        if header.protocol_version != PROTOCOL_VERSION {
            response.status = SnapshotStatus::PROTOCOL_MISMATCH.bits();
            faults.snapshot = response.status;
            return (response, &self.commands, faults);
        }
        if agents.len() > self.capacity {
            response.dropped_agents = (agents.len() - self.capacity) as u32;
        }
        let agents = &agents[..agents.len().min(self.capacity)];

        // 1. Validate: the header, then each agent.
        let mut check = self.check_header(header);
        if response.dropped_agents > 0 {
            check.bits |= SnapshotStatus::OVER_CAPACITY;
        }
        // The road, out of the stepper for the step (put back below).
        let cache = self.road_cache.take().unwrap_or_default();
        let road = Road { lanes: cache.road.lanes() };
        self.validate_agents(header.session, &road, &cache.index, agents, &mut faults);

        // 2. The scene, among the agents the model serves.
        self.scene.build_in_lanes(&road, agents, &self.lane_slot);

        // 3. Decide, from copies of the remembered state.
        self.decide(header.dt_s, check.advance, &road, agents, &mut faults);

        // 4. Commit, only when the snapshot advances.
        if check.advance {
            self.commit(header, agents);
        } else if check.jumped {
            self.jumped_to = Some(header.time_s);
        }

        response.invalid_agents = faults.agents[1..].iter().sum();
        if response.invalid_agents > 0 {
            check.bits |= SnapshotStatus::AGENT_FAULTS;
        }
        response.status = check.bits.bits();
        response.agent_count = self.commands.len() as u32;
        faults.snapshot = check.bits.bits();
        faults.road = cache.road.error();
        self.road_cache = Some(cache);
        (response, &self.commands, faults)
    }

    /// Phase 1a: the header. Compares with the committed references of the
    /// same session (a new session has none) and a forward jump it refused,
    /// reads nothing else, writes nothing.
    fn check_header(&mut self, header: &SnapshotHeader) -> HeaderCheck {
        let mut bits = SnapshotStatus::empty();
        let same_session = self.session == Some(header.session);
        let (last_sequence, last_time_s) =
            if same_session { (self.last_sequence, self.last_time_s) } else { (None, None) };

        // The road: its sound lanes, and the first rule it breaks.
        let road_ok = self.road_cache.get_or_insert_with(Box::default).check(header).error().is_none();
        if !road_ok {
            bits |= SnapshotStatus::INVALID_ROAD;
        }

        let dt_ok = header.dt_s.is_finite() && header.dt_s > 0.0;
        let time_sound = header.time_s.is_finite() && header.time_s.abs() <= MAX_TIME_S;
        // A jump is refused once; a snapshot that confirms the jumped-to time
        // (no earlier, at most MAX_TIME_JUMP_S later) is served.
        let within = |t: f64| header.time_s - t <= MAX_TIME_JUMP_S;
        let confirms = same_session && self.jumped_to.is_some_and(|j| header.time_s >= j && within(j));
        let jump = time_sound && !last_time_s.is_none_or(within) && !confirms;
        let time_ok = time_sound && !jump;
        if !dt_ok || !time_ok {
            bits |= SnapshotStatus::INVALID_HEADER;
        }
        if last_sequence.is_some_and(|last| header.sequence <= last) {
            bits |= SnapshotStatus::REPEATED_SEQUENCE;
        } else if time_ok && last_time_s.is_some_and(|t| header.time_s < t) {
            bits |= SnapshotStatus::TIME_BACKWARDS;
        }
        let held = SnapshotStatus::REPEATED_SEQUENCE
            | SnapshotStatus::TIME_BACKWARDS
            | SnapshotStatus::INVALID_HEADER
            | SnapshotStatus::INVALID_ROAD;
        let advance = !bits.intersects(held);
        let jumped = jump && road_ok && dt_ok && !bits.intersects(held - SnapshotStatus::INVALID_HEADER);
        HeaderCheck { bits, advance, jumped }
    }

    /// Phase 1b: each agent's status, which agent claims each id, and the
    /// remembered slot of each claimed id (looked up, never created).
    fn validate_agents(
        &mut self,
        session: u64,
        road: &Road<'_>,
        index: &LaneIndex,
        agents: &[AgentState],
        faults: &mut StepFaults,
    ) {
        let remembered = self.session == Some(session);
        self.status.clear();
        std::mem::swap(&mut self.slot_of, &mut self.last_slot_of);
        self.slot_of.clear();
        self.claims.clear();
        self.lane_slot.clear();
        if !self.new_ids.is_empty() {
            self.new_ids.clear();
        }
        self.validations += 1;
        let stamp = self.validations;
        for (i, a) in agents.iter().enumerate() {
            // x * 0 is 0 for a finite x and NaN for an infinite or NaN one.
            let finite =
                (a.s_m * 0.0 + a.d_m * 0.0 + a.v_mps * 0.0 + a.a_mps2 * 0.0 + a.length_m * 0.0 + a.width_m * 0.0)
                    == 0.0;
            let reserved = a.id == RESERVED_ID;
            let hint =
                self.last_slot_of.get(i).copied().filter(|&k| self.slots.get(k as usize).is_some_and(|s| s.id == a.id));
            let known = match (remembered && !reserved, hint) {
                (false, _) => None,
                (true, Some(k)) => Some(k),
                (true, None) => self.index.get(&a.id).copied(),
            };
            // The first occurrence of an id claims it, valid or not.
            let claims = !reserved
                && match known {
                    Some(k) => std::mem::replace(&mut self.marks[k as usize], stamp) != stamp,
                    None => self.new_ids.insert(a.id),
                };
            let lane = index.slot(a.lane);
            let status = if !finite {
                AgentStatus::NonFinite
            } else if a.v_mps < 0.0 {
                AgentStatus::NegativeSpeed
            } else if a.length_m <= 0.0 || a.width_m <= 0.0 {
                AgentStatus::InvalidSize
            } else if reserved {
                AgentStatus::ReservedId
            } else if !AgentFlags::all().contains(a.agent_flags()) || a.reserved != 0 {
                AgentStatus::InvalidFlags
            } else if !claims {
                AgentStatus::DuplicateId
            } else if lane.is_none() {
                AgentStatus::UnknownLane
            } else if a.agent_flags().contains(AgentFlags::MERGING) && road.ramp_end(lane.unwrap_or(0)).is_none() {
                AgentStatus::MainLaneMerge
            } else if a.profile as usize >= self.profiles.len() {
                AgentStatus::UnknownProfile
            } else {
                AgentStatus::Ok
            };
            let slot = if claims { known.unwrap_or(NONE) } else { NONE };
            faults.agents[status as usize] += 1;
            self.status.push(status);
            self.slot_of.push(slot);
            self.claims.push(claims);
            self.lane_slot.push(match (on_road(status), lane) {
                (true, Some(l)) => l as u32,
                _ => NONE,
            });
        }
    }

    /// Phase 3: one command per controlled agent, in snapshot order. Reads
    /// the remembered state through copies; the new state of each lag goes
    /// stays in its `decided` entry, what happens to everyone's in `change`.
    ///
    /// Each agent's outcome depends only on the snapshot, the scene and its
    /// own remembered state, so the agents are decided in chunks, on the
    /// worker pool when there is one and the snapshot is large enough
    /// ([`PARALLEL_MIN_AGENTS`]), and then gathered in snapshot order: the
    /// same outputs, bit for bit, for any number of threads.
    fn decide(&mut self, dt_s: f64, advance: bool, road: &Road<'_>, agents: &[AgentState], faults: &mut StepFaults) {
        self.change.clear();
        // Sized once to the largest snapshot (within the capacity reserved);
        // each entry is overwritten by its agent's decision, not cleared.
        if self.decided.len() < agents.len() {
            self.decided.resize(agents.len(), Decided::default());
            self.lag_updates.resize(agents.len(), LagUpdate::default());
        }
        let decided = &mut self.decided[..agents.len()];
        let lag_updates = &mut self.lag_updates[..agents.len()];
        let ctx = DecideCtx {
            agents,
            road,
            dt_s,
            advance,
            seed: self.seed,
            status: &self.status,
            scene: &self.scene,
            profiles: &self.profiles,
            slot_of: &self.slot_of,
            slots: &self.slots,
        };
        let decide_chunk = |offset: usize, chunk: &mut [Decided], updates: &mut [LagUpdate]| {
            // Car-following first, in one tight loop: IDM's square root and
            // divisions of consecutive agents overlap.
            for (k, d) in chunk.iter_mut().enumerate() {
                d.following = ctx.following(offset + k);
            }
            for (k, (d, u)) in chunk.iter_mut().zip(updates.iter_mut()).enumerate() {
                ctx.decide(offset + k, d, u);
            }
        };
        match &self.pool {
            Some(pool) if agents.len() >= PARALLEL_MIN_AGENTS => {
                pool.for_each_chunk(decided, lag_updates, CHUNK_AGENTS, decide_chunk);
            }
            _ => decide_chunk(0, decided, lag_updates),
        }
        // Gathered in snapshot order.
        for (i, d) in self.decided[..agents.len()].iter().enumerate() {
            let change = match d.outcome {
                Outcome::Keep => Change::Keep,
                Outcome::EndInteraction => Change::EndInteraction,
                Outcome::Lag => Change::Lag(i as u32),
            };
            self.change.push(change);
            if !d.controlled {
                continue;
            }
            if d.fell_back {
                // Counted once, under the status it ends with.
                faults.agents[d.status as usize] -= 1;
                faults.agents[AgentStatus::Fallback as usize] += 1;
            }
            self.commands.push(d.command);
        }
    }

    /// Phase 4, on an advancing snapshot: the session's references move on,
    /// absent agents are forgotten, then new ids are registered and the
    /// changes of phase 3 stored. Forgetting first keeps the slots within
    /// the capacity.
    fn commit(&mut self, header: &SnapshotHeader, agents: &[AgentState]) {
        if self.session != Some(header.session) {
            self.session = Some(header.session);
            self.slots.clear();
            self.marks.clear();
            self.index.clear();
            self.free.clear();
        }
        self.last_sequence = Some(header.sequence);
        self.last_time_s = Some(header.time_s);
        self.jumped_to = None;
        // The remembered ids present in this snapshot carry this validation's
        // stamp (phase 1); every other remembered id is forgotten.
        let stamp = self.validations;
        let present = self.slot_of.iter().filter(|&&k| k != NONE).count();
        if self.index.len() > present {
            let (marks, free, slots) = (&self.marks, &mut self.free, &mut self.slots);
            self.index.retain(|_, k| {
                let keep = marks[*k as usize] == stamp;
                if !keep {
                    free.push(*k);
                    slots[*k as usize].id = RESERVED_ID;
                }
                keep
            });
        }
        for (i, a) in agents.iter().enumerate() {
            if !self.claims[i] {
                continue;
            }
            let k = match self.slot_of[i] {
                NONE => {
                    let fresh = AgentSlot {
                        id: a.id,
                        decision: LagDecision::new(self.seed, a.id),
                        execution: ExecutionState::default(),
                        merger: NO_MERGER,
                    };
                    let k = match self.free.pop() {
                        Some(k) => {
                            self.slots[k as usize] = fresh;
                            k
                        }
                        None => {
                            self.slots.push(fresh);
                            self.marks.push(0);
                            (self.slots.len() - 1) as u32
                        }
                    };
                    self.index.insert(a.id, k);
                    self.slot_of[i] = k; // the next step's hint
                    k
                }
                // Nothing to store: leave the slot untouched (and uncached).
                _ if self.change[i] == Change::Keep => continue,
                k => k,
            };
            let slot = &mut self.slots[k as usize];
            match self.change[i] {
                Change::Keep => {}
                Change::EndInteraction => {
                    slot.merger = NO_MERGER;
                    slot.decision.reset();
                    slot.execution.reset();
                }
                Change::Lag(u) => {
                    let u = &self.lag_updates[u as usize];
                    slot.decision = u.decision;
                    slot.execution = u.execution;
                    slot.merger = u.merger;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ServiceConfig;
    use mrldm_model::lag::MrLdmParams;

    fn road() -> SnapshotHeader {
        let mut h = SnapshotHeader {
            protocol_version: PROTOCOL_VERSION,
            lane_count: 2,
            session: 7,
            sequence: 1,
            time_s: 0.0,
            dt_s: 0.1,
            ..Default::default()
        };
        h.lanes[0] = Lane::main(0, 0.0, 3.5);
        h.lanes[1] = Lane::ramp(10, 0, -3.5, 3.5, 0.0, 300.0);
        h
    }

    fn agent(id: u64, lane: i32, s: f64, v: f64, flags: u32) -> AgentState {
        AgentState::new(id, lane, s, v)
            .with_flags(AgentFlags::from_bits_retain(flags))
            .with_d(if lane == 10 { -3.5 } else { 0.0 })
            .with_size(4.8, 1.9)
    }

    fn scene() -> Vec<AgentState> {
        vec![
            agent(1, 0, 0.0, 25.0, AgentFlags::CONTROLLED.bits()),
            agent(2, 0, 90.0, 25.0, AgentFlags::CONTROLLED.bits()),
            agent(3, 10, 30.0, 22.0, AgentFlags::MERGING.bits()),
            agent(4, 0, -60.0, 25.0, 0),
        ]
    }

    fn stepper() -> Stepper {
        let c = ServiceConfig::default();
        Stepper::new(8, &c.profiles, 1).unwrap()
    }

    /// Whatever order the host sends its agents in, and however it changes
    /// between steps (ids leaving, returning, taking each other's places),
    /// each id gets the same command: the remembered state is found by id.
    #[test]
    fn the_snapshot_order_changes_no_agents_command() {
        let c = ServiceConfig::default();
        let (mut kept, mut shuffled) =
            (Stepper::new(64, &c.profiles, 3).unwrap(), Stepper::new(64, &c.profiles, 3).unwrap());
        let mut header = road();
        let mut lags = 0;
        for step in 0..60u64 {
            header.sequence = step + 1;
            header.time_s = step as f64 * 0.1;
            // 20 main-lane vehicles and 4 mergers; ids 5 and 6 are away for a while.
            let mut agents: Vec<AgentState> = (0..24u64)
                .filter(|&k| !((5..7).contains(&k) && (20..30).contains(&step)))
                .map(|k| {
                    let t = step as f64 * 0.1;
                    if k < 20 {
                        agent(k + 1, 0, k as f64 * 25.0 + 24.0 * t, 24.0, AgentFlags::CONTROLLED.bits())
                    } else {
                        agent(k + 1, 10, (k - 20) as f64 * 120.0 + 10.0 + 20.0 * t, 20.0, AgentFlags::MERGING.bits())
                    }
                })
                .collect();
            let (_, a, _) = kept.step(&header, &agents);
            let mut a = a.to_vec();
            // The same snapshot, its agents in another order each step.
            match step % 3 {
                0 => agents.reverse(),
                1 => agents.rotate_left(step as usize % 7 + 1),
                _ => agents.swap(0, 3),
            }
            let (_, b, _) = shuffled.step(&header, &agents);
            let mut b = b.to_vec();
            a.sort_by_key(|c| c.id);
            b.sort_by_key(|c| c.id);
            assert_eq!(a, b, "step {step}");
            lags += a.iter().filter(|c| c.merger_id != NO_MERGER).count();
        }
        assert!(lags > 60, "lags decided: {lags}");
        assert_eq!(kept.tracked_agents(), shuffled.tracked_agents());
    }

    #[test]
    fn a_population_gives_each_agent_its_member_by_id() {
        let c = ServiceConfig::default();
        let base = c.profiles[0].profile.mrldm;
        let members = vec![
            MrLdmParams { phi6: -0.5, ..base },
            MrLdmParams { phi6: 1.0, ..base },
            MrLdmParams { phi1: 1.1, ..base },
        ];
        // The lag's probabilities with the population's member for lag id `id`.
        let probabilities = |members: &[MrLdmParams], id: u64| {
            let profiles = [ProfileSpec { members: members.to_vec(), ..c.profiles[0].clone() }];
            let mut st = Stepper::new(8, &profiles, 5).unwrap();
            let mut agents = scene();
            agents[0].id = id;
            let (_, cmds, _) = st.step(&road(), &agents);
            cmds.iter().find(|c| c.id == id).map(|c| c.probabilities).unwrap()
        };
        for id in [11u64, 12, 13, 14, 15, 16] {
            let m = member_of(5, id, members.len());
            // The same as a plain profile with that member's parameters.
            let alone = [ProfileSpec::new("m", Profile { mrldm: members[m], ..c.profiles[0].profile })];
            let mut st = Stepper::new(8, &alone, 5).unwrap();
            let mut agents = scene();
            agents[0].id = id;
            let (_, cmds, _) = st.step(&road(), &agents);
            let plain = cmds.iter().find(|c| c.id == id).unwrap().probabilities;
            assert_eq!(probabilities(&members, id), plain, "id {id} drives with member {m}");
            assert_eq!(probabilities(&members, id), probabilities(&members, id), "reproducible");
        }
        // The members decide differently in this scene, so a wrong member would show.
        let each: Vec<[f64; 4]> = (0..3)
            .map(|m| {
                let id = (11..).find(|id| member_of(5, *id, 3) == m).unwrap();
                probabilities(&members, id)
            })
            .collect();
        assert!(each[0] != each[1] && each[1] != each[2] && each[0] != each[2], "{each:?}");
        let picked: std::collections::BTreeSet<usize> = (11..40).map(|id| member_of(5, id, 3)).collect();
        assert_eq!(picked.len(), 3, "every member is used");
        // No members: the profile itself decides.
        let mut st = Stepper::new(8, &[ProfileSpec::new("p", c.profiles[0].profile)], 5).unwrap();
        let mut agents = scene();
        agents[0].id = 11;
        let (_, cmds, _) = st.step(&road(), &agents);
        assert_eq!(probabilities(&[], 11), cmds.iter().find(|c| c.id == 11).unwrap().probabilities);
    }

    #[test]
    fn lag_actions_map_to_wire_decisions_of_the_same_name() {
        for a in LagAction::ALL {
            assert_eq!(a.name(), decision_of(a).name());
        }
    }

    #[test]
    fn the_lag_decides_and_the_others_follow() {
        let mut st = stepper();
        let (h, cmds, f) = st.step(&road(), &scene());
        assert_eq!(h.status, SnapshotStatus::empty().bits(), "{f:?}");
        assert_eq!(cmds.len(), 2);
        assert_eq!(cmds[0].id, 1);
        assert_eq!(cmds[0].merger_id, 3);
        assert_ne!(cmds[0].decision, Decision::None.code());
        assert!((cmds[0].probabilities.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(cmds[1].decision, Decision::None.code());
        assert!(cmds.iter().all(|c| c.accel_mps2.is_finite() && c.status == AgentStatus::Ok.code()));
    }

    #[test]
    fn each_fault_gets_its_status_and_others_are_still_served() {
        type Inject = fn(&mut [AgentState]);
        let cases: [(Inject, u32); 7] = [
            (|a| a[1].s_m = f64::NAN, AgentStatus::NonFinite.code()),
            (|a| a[1].v_mps = f64::INFINITY, AgentStatus::NonFinite.code()),
            (|a| a[1].v_mps = -2.0, AgentStatus::NegativeSpeed.code()),
            (|a| a[1].id = 1, AgentStatus::DuplicateId.code()),
            (|a| a[1].lane = 99, AgentStatus::UnknownLane.code()),
            (|a| a[1].profile = 99, AgentStatus::UnknownProfile.code()),
            (|a| a[1].length_m = 0.0, AgentStatus::InvalidSize.code()),
        ];
        for (inject, expected) in cases {
            let mut st = stepper();
            let (mut h, mut a) = (road(), scene());
            st.step(&h, &a);
            h.sequence = 2;
            h.time_s = 0.1;
            inject(&mut a);
            let (rh, cmds, _) = st.step(&h, &a);
            assert_eq!(cmds[1].status, expected);
            assert!(cmds[1].accel_mps2.is_finite());
            assert_eq!(cmds[0].status, AgentStatus::Ok.code(), "the other agent is unaffected");
            assert!(rh.status & SnapshotStatus::AGENT_FAULTS.bits() != 0 && rh.invalid_agents == 1);
        }
    }

    #[test]
    fn snapshot_faults_hold_state() {
        let mut st = stepper();
        let (mut h, a) = (road(), scene());
        st.step(&h, &a);
        // Repeated sequence.
        let (rh, _, _) = st.step(&h, &a);
        assert_eq!(rh.status, SnapshotStatus::REPEATED_SEQUENCE.bits());
        // Time backwards.
        h.sequence = 2;
        h.time_s = -1.0;
        let (rh, _, _) = st.step(&h, &a);
        assert_eq!(rh.status, SnapshotStatus::TIME_BACKWARDS.bits());
        // Bad dt.
        h.sequence = 3;
        h.time_s = 0.2;
        h.dt_s = f64::NAN;
        let (rh, cmds, _) = st.step(&h, &a);
        assert_eq!(rh.status, SnapshotStatus::INVALID_HEADER.bits());
        assert!(cmds.iter().all(|c| c.accel_mps2.is_finite()));
        // Protocol.
        h.protocol_version = 99;
        let (rh, cmds, _) = st.step(&h, &a);
        assert_eq!((rh.status, cmds.len()), (SnapshotStatus::PROTOCOL_MISMATCH.bits(), 0));
    }

    #[test]
    fn over_capacity_serves_the_first_agents() {
        let c = ServiceConfig::default();
        let mut st = Stepper::new(2, &c.profiles, 1).unwrap();
        let (rh, cmds, _) = st.step(&road(), &scene());
        assert_eq!(rh.status & SnapshotStatus::OVER_CAPACITY.bits(), SnapshotStatus::OVER_CAPACITY.bits());
        assert_eq!(rh.dropped_agents, 2);
        assert_eq!(cmds.len(), 2);
    }

    #[test]
    fn agents_that_leave_are_forgotten_and_a_new_session_resets() {
        let mut st = stepper();
        let (mut h, mut a) = (road(), scene());
        st.step(&h, &a);
        assert_eq!(st.tracked_agents(), 4);
        a.pop();
        h.sequence = 2;
        h.time_s = 0.1;
        st.step(&h, &a);
        assert_eq!(st.tracked_agents(), 3);
        h.session = 8;
        h.sequence = 1;
        h.time_s = 0.0;
        let (rh, _, _) = st.step(&h, &a);
        assert_eq!(rh.status, SnapshotStatus::empty().bits(), "a new session starts afresh");
    }

    #[test]
    fn same_inputs_same_outputs() {
        let run = || {
            let mut st = stepper();
            let (mut h, mut a) = (road(), scene());
            let mut out = Vec::new();
            for k in 0..100u64 {
                h.sequence = k + 1;
                h.time_s = k as f64 * 0.1;
                for x in a.iter_mut() {
                    x.s_m += x.v_mps * 0.1;
                }
                let (_, cmds, _) = st.step(&h, &a);
                out.extend(cmds.iter().map(|c| (c.accel_mps2.to_bits(), c.decision)));
            }
            out
        };
        assert_eq!(run(), run());
    }

    /// A lag (id 1) behind a merger (id 3), stepped `k` times from sequence
    /// `first`; returns each answer's (status, lag decision, lag accel bits).
    fn run_from(
        first: u64,
        steps: u64,
        mut edit: impl FnMut(u64, &mut SnapshotHeader, &mut Vec<AgentState>),
    ) -> Vec<(u32, u32, u64)> {
        let mut st = stepper();
        let mut out = Vec::new();
        let mut a = scene();
        for k in 0..steps {
            let mut h = road();
            h.sequence = first + k;
            h.time_s = k as f64 * 0.1;
            for x in a.iter_mut() {
                x.s_m += x.v_mps * 0.1;
            }
            let mut agents = a.clone();
            edit(k, &mut h, &mut agents);
            let (rh, cmds, _) = st.step(&h, &agents);
            let lag = cmds.iter().find(|c| c.id == 1).map_or((0, 0), |c| (c.decision, c.accel_mps2.to_bits()));
            out.push((rh.status, lag.0, lag.1));
        }
        out
    }

    #[test]
    fn a_session_may_start_at_sequence_zero() {
        let answers = run_from(0, 30, |_, _, _| {});
        assert!(answers.iter().all(|a| a.0 == SnapshotStatus::empty().bits()), "{answers:?}");
        assert!(answers.iter().all(|a| a.1 != Decision::None.code()), "the lag decides from the first step");
        // The same run numbered from 1 gives the same answers.
        assert_eq!(answers, run_from(1, 30, |_, _, _| {}));
        // And the state advances: one agent gone is forgotten.
        let mut st = stepper();
        let (mut h, mut a) = (road(), scene());
        h.sequence = 0;
        st.step(&h, &a);
        a.pop();
        h.sequence = 1;
        h.time_s = 0.1;
        st.step(&h, &a);
        assert_eq!(st.tracked_agents(), 3);
    }

    #[test]
    fn held_snapshots_register_no_id_and_memory_stays_within_capacity() {
        let c = ServiceConfig::default();
        let mut st = Stepper::new(64, &c.profiles, 1).unwrap();
        let mut h = road();
        let mut next_id = 100;
        let mut fresh = |n: usize| -> Vec<AgentState> {
            (0..n)
                .map(|k| {
                    next_id += 1;
                    agent(next_id, 0, k as f64 * 10.0, 20.0, AgentFlags::CONTROLLED.bits())
                })
                .collect()
        };
        // dt = 0, then repeated sequences, then time going backwards.
        for k in 0..300 {
            h.dt_s = 0.0;
            h.sequence = k + 1;
            let (rh, _, _) = st.step(&h, &fresh(64));
            assert_eq!(rh.status, SnapshotStatus::INVALID_HEADER.bits());
        }
        assert_eq!((st.tracked_agents(), st.allocated_slots()), (0, 0), "nothing registered on held snapshots");
        h.dt_s = 0.1;
        h.sequence = 1;
        h.time_s = 5.0;
        assert_eq!(st.step(&h, &fresh(64)).0.status, SnapshotStatus::empty().bits());
        for _ in 0..300 {
            assert_eq!(st.step(&h, &fresh(64)).0.status, SnapshotStatus::REPEATED_SEQUENCE.bits());
        }
        h.sequence = 2;
        h.time_s = 1.0;
        assert_eq!(st.step(&h, &fresh(64)).0.status, SnapshotStatus::TIME_BACKWARDS.bits());
        assert_eq!(st.tracked_agents(), 64);
        // Advancing steps of fresh ids only: the slots never exceed the capacity.
        for k in 0..50 {
            h.sequence = 3 + k;
            h.time_s = 6.0 + k as f64;
            assert_eq!(st.step(&h, &fresh(64)).0.status, SnapshotStatus::empty().bits());
            assert!(st.allocated_slots() <= 64 && st.tracked_agents() == 64);
        }
        // Over capacity: the dropped agents are not remembered either.
        h.sequence = 100;
        h.time_s = 100.0;
        let (rh, _, _) = st.step(&h, &fresh(1000));
        assert_eq!(rh.status, SnapshotStatus::OVER_CAPACITY.bits());
        assert!(st.allocated_slots() <= 64 && st.tracked_agents() == 64);
    }

    #[test]
    fn a_held_snapshot_changes_no_state() {
        let reference = run_from(1, 60, |_, _, _| {});
        type Hold = fn(&mut SnapshotHeader);
        let holds: [(Hold, u32); 3] = [
            (|h| h.sequence -= 1, SnapshotStatus::REPEATED_SEQUENCE.bits()),
            (|h| h.time_s = -10.0, SnapshotStatus::TIME_BACKWARDS.bits()),
            (|h| h.dt_s = 0.0, SnapshotStatus::INVALID_HEADER.bits()),
        ];
        for (hold, status) in holds {
            // Sequence numbers leave room for an extra snapshot at step 10.
            let answers = run_from(1, 61, |k, h, agents| {
                if k == 10 {
                    hold(h);
                    h.sequence = if status == SnapshotStatus::REPEATED_SEQUENCE.bits() { 10 } else { 11 };
                    // The lag's merger is missing from the held snapshot.
                    agents.retain(|a| a.id != 3);
                    // Fresh ids in it must not be remembered.
                    agents.push(agent(77, 0, -200.0, 20.0, AgentFlags::CONTROLLED.bits()));
                } else if k > 10 {
                    h.sequence -= 1;
                    h.time_s -= 0.1;
                }
            });
            assert_eq!(answers[10].0, status);
            let without_hold: Vec<_> = answers.iter().enumerate().filter(|(k, _)| *k != 10).map(|(_, a)| *a).collect();
            assert_eq!(without_hold, reference, "a held snapshot ({status}) changed later answers");
        }
    }

    #[test]
    fn a_held_first_snapshot_does_not_start_the_session() {
        let mut st = stepper();
        let (mut h, a) = (road(), scene());
        h.dt_s = f64::NAN;
        h.sequence = 5;
        assert_eq!(st.step(&h, &a).0.status, SnapshotStatus::INVALID_HEADER.bits());
        // The corrected retry of the same sequence is accepted.
        h.dt_s = 0.1;
        assert_eq!(st.step(&h, &a).0.status, SnapshotStatus::empty().bits());
    }

    #[test]
    fn a_time_glitch_does_not_hold_the_session() {
        for glitch in [1e300, 1e10, 5000.0, f64::MAX] {
            let answers = run_from(1, 20, |k, h, _| {
                if k == 5 {
                    h.time_s = glitch;
                }
            });
            assert_eq!(answers[5].0, SnapshotStatus::INVALID_HEADER.bits(), "time {glitch}");
            assert!(answers[6..].iter().all(|a| a.0 == SnapshotStatus::empty().bits()), "time {glitch}: {answers:?}");
        }
        // A plausible jump forward is accepted.
        let answers = run_from(1, 5, |k, h, _| h.time_s += if k >= 2 { 1000.0 } else { 0.0 });
        assert!(answers.iter().all(|a| a.0 == SnapshotStatus::empty().bits()));
    }

    #[test]
    fn a_large_jump_forward_is_refused_once_then_followed() {
        let ok = SnapshotStatus::empty().bits();
        for jump in [3600.5, 4000.0, 1e6] {
            // The host's clock really moved on: only the first snapshot past
            // the jump is held.
            let answers = run_from(1, 200, |k, h, _| h.time_s += if k >= 5 { jump } else { 0.0 });
            assert_eq!(answers[5].0, SnapshotStatus::INVALID_HEADER.bits(), "jump {jump}");
            assert!(answers[6..].iter().all(|a| a.0 == ok), "jump {jump}: {:?}", &answers[6..12]);
        }
        // Two glitches in a row that disagree with each other: both held,
        // and the session's own time goes on being served.
        let answers = run_from(1, 20, |k, h, _| {
            h.time_s += match k {
                5 => 5000.0,
                6 => 20000.0,
                _ => 0.0,
            }
        });
        assert_eq!(answers[5].0, SnapshotStatus::INVALID_HEADER.bits());
        assert_eq!(answers[6].0, SnapshotStatus::INVALID_HEADER.bits());
        assert!(answers[7..].iter().all(|a| a.0 == ok), "{answers:?}");
        // A jump held for another reason too (a bad dt) is not remembered.
        let answers = run_from(1, 10, |k, h, _| {
            if k >= 5 {
                h.time_s += 5000.0;
            }
            if k == 5 {
                h.dt_s = f64::NAN;
            }
        });
        assert_eq!(answers[6].0, SnapshotStatus::INVALID_HEADER.bits(), "the jump is first refused at 6");
        assert!(answers[7..].iter().all(|a| a.0 == ok), "{answers:?}");
    }

    #[test]
    fn a_main_lane_merge_gets_its_status_and_no_lag() {
        let mut h = road();
        h.lanes[2] = Lane::main(1, 3.5, 3.5);
        h.lane_count = 3;
        let agents = [
            agent(1, 0, 0.0, 25.0, AgentFlags::CONTROLLED.bits()),
            // Changing from main lane 1 into main lane 0, half way across.
            agent(2, 1, 30.0, 22.0, AgentFlags::CONTROLLED.bits() | AgentFlags::MERGING.bits()).with_d(1.7),
            agent(5, 1, -10.0, 25.0, AgentFlags::CONTROLLED.bits()),
        ];
        let mut st = stepper();
        let alone = idm_alone(&st, 25.0);
        for k in 0..5 {
            h.sequence = k + 1;
            h.time_s = k as f64 * 0.1;
            let (rh, cmds, _) = st.step(&h, &agents);
            assert_eq!(rh.status, SnapshotStatus::AGENT_FAULTS.bits());
            assert_eq!(cmds[1].status, AgentStatus::MainLaneMerge.code());
            assert!(cmds[1].accel_mps2.is_finite() && cmds[1].decision == Decision::None.code());
            // The follower in either lane is served (OK), with no lag decision.
            for c in [&cmds[0], &cmds[2]] {
                assert_eq!(
                    (c.status, c.decision, c.merger_id),
                    (AgentStatus::Ok.code(), Decision::None.code(), NO_MERGER)
                );
            }
            // The main-lane merger overlaps lane 0: the lag there follows it.
            assert!(cmds[0].accel_mps2 < alone, "it is seen in the lane it enters");
        }
    }

    fn idm_alone(st: &Stepper, v: f64) -> f64 {
        st.profiles[0].executor.mr_idm.idm.acceleration(v, None)
    }

    #[test]
    fn reserved_ids_unknown_flags_and_reserved_fields_are_refused() {
        type Inject = fn(&mut AgentState);
        let cases: [(Inject, u32); 4] = [
            (|a| a.id = RESERVED_ID, AgentStatus::ReservedId.code()),
            (|a| a.flags |= 1 << 7, AgentStatus::InvalidFlags.code()),
            (|a| a.flags |= 1 << 31, AgentStatus::InvalidFlags.code()),
            (|a| a.reserved = 1, AgentStatus::InvalidFlags.code()),
        ];
        for (inject, expected) in cases {
            let mut st = stepper();
            let mut a = scene();
            inject(&mut a[2]); // the merger
            a[2].flags |= AgentFlags::CONTROLLED.bits();
            let (rh, cmds, _) = st.step(&road(), &a);
            assert_eq!(rh.invalid_agents, 1);
            let refused = cmds.iter().find(|c| c.status != AgentStatus::Ok.code()).unwrap();
            assert_eq!(refused.status, expected);
            assert!(refused.accel_mps2.is_finite());
            // An invalid merger is invisible: no lag reports it.
            assert!(cmds.iter().all(|c| c.merger_id == NO_MERGER));
        }
    }

    #[test]
    fn a_long_vehicle_alongside_a_merger_is_its_lag() {
        // A 60 m road train whose front is 50 m ahead of the merger's front
        // and whose rear is still behind it.
        let mut a = scene();
        a[0] = AgentState { length_m: 60.0, s_m: 80.0, ..a[0] };
        a[1].s_m = 200.0;
        let mut st = stepper();
        let (_, cmds, _) = st.step(&road(), &a);
        assert_eq!(cmds[0].merger_id, 3);
        assert_ne!(cmds[0].decision, Decision::None.code());
    }

    #[test]
    fn a_corridor_serves_every_ramp_and_lets_a_weave_exit() {
        let mut h = road();
        h.lanes[2] = Lane::auxiliary(11, 0, -3.5, 3.5, 800.0, 1200.0);
        h.lanes[3] = Lane::main(1, 3.5, 3.5);
        h.lanes[4] = Lane::ramp(12, 1, 7.0, 3.5, 400.0, 600.0);
        h.lane_count = 5;
        let c = AgentFlags::CONTROLLED.bits();
        let agents = [
            agent(1, 0, 20.0, 25.0, c),                           // lag of the ramp's merger
            agent(2, 10, 30.0, 22.0, AgentFlags::MERGING.bits()), // on the ramp
            agent(3, 0, 990.0, 25.0, c),                          // lag of the weave's merger
            agent(4, 11, 1000.0, 22.0, AgentFlags::MERGING.bits()).with_d(-3.5), // on the weave
            agent(5, 11, 1190.0, 20.0, c).with_d(-3.5),           // bound for the exit, near the end
            agent(6, 1, 440.0, 25.0, c).with_d(3.5),              // lag of the left ramp's merger
            agent(7, 12, 450.0, 22.0, AgentFlags::MERGING.bits()).with_d(7.0), // on the left ramp
        ];
        let mut st = stepper();
        let (rh, cmds, faults) = st.step(&h, &agents);
        assert_eq!((rh.status, faults.road), (0, None));
        let lagging: Vec<(u64, u64)> = cmds.iter().map(|c| (c.id, c.merger_id)).collect();
        assert!(lagging.contains(&(1, 2)) && lagging.contains(&(3, 4)) && lagging.contains(&(6, 7)), "{lagging:?}");
        let exiting = cmds.iter().find(|c| c.id == 5).unwrap();
        assert!(exiting.accel_mps2 > -1.0, "a vehicle leaving by the exit is not stopped: {}", exiting.accel_mps2);
    }

    #[test]
    fn a_road_that_breaks_a_rule_is_held_and_named() {
        let mut h = road();
        h.lanes[2] = Lane::ramp(11, 0, -3.5, 3.5, 200.0, 500.0); // overlaps ramp 10 (0 to 300)
        h.lane_count = 3;
        let mut st = stepper();
        let (rh, cmds, faults) = st.step(&h, &scene());
        assert_eq!(rh.status & SnapshotStatus::INVALID_ROAD.bits(), SnapshotStatus::INVALID_ROAD.bits());
        assert_eq!(faults.road, Some(RoadError::Overlap { index: 2, id: 11, other: 10 }));
        assert!(cmds.iter().all(|c| c.accel_mps2.is_finite()));
    }

    #[test]
    fn bad_road_descriptions_are_flagged_and_their_lanes_ignored() {
        type Edit = fn(&mut SnapshotHeader);
        let cases: [Edit; 8] = [
            |h| h.lane_count = 0,
            |h| h.lane_count = 33,
            |h| h.lanes[1].merges_into = 42, // no such lane
            |h| h.lanes[1].merges_into = 10, // itself
            |h| h.lanes[0].merges_into = 10, // set on a main lane
            |h| h.lanes[1].kind = 7,         // unknown kind
            |h| h.lanes[0].reserved = 3,     // reserved field
            |h| {
                // A ramp merging into another ramp.
                h.lanes[2] = Lane::ramp(11, 0, -7.0, 3.5, 0.0, 300.0);
                h.lanes[1].merges_into = 11;
                h.lane_count = 3;
            },
        ];
        for (k, edit) in cases.iter().enumerate() {
            let mut h = road();
            edit(&mut h);
            let mut st = stepper();
            let (rh, cmds, _) = st.step(&h, &scene());
            assert!(rh.status & SnapshotStatus::INVALID_ROAD.bits() != 0, "case {k}: {}", rh.status);
            assert!(cmds.iter().all(|c| c.accel_mps2.is_finite()), "case {k}");
        }
    }
}
