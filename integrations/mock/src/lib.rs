//! The mock vehicle-dynamics host: it stands in for CarMaker or CARLA in
//! tests and demos. It drives an on-ramp merge ([`traffic`]), publishes a
//! snapshot per step through the host client, integrates the controlled
//! vehicles with the accelerations it gets back, injects faults on request
//! ([`faults`]), writes its trajectory ([`trajectory`]) and counts what
//! happened. Also here: the same closed loop without a transport
//! ([`in_process`]). Its figures are drawn by `mrldm-plot`.
//!
//! What it may depend on: the model (its drivers), ipc (its client), the
//! service (the in-process loop), CSV, serde and histograms; not
//! on calibration (`mrldm data extract` turns its trajectories into
//! calibration data). It is a tool,
//! not part of the service: nothing in the model or the service depends on
//! it.

#![warn(missing_docs)]

pub mod faults;
pub mod in_process;
pub mod traffic;
pub mod trajectory;

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::Serialize;

use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{
    AgentCommand, AgentFlags, AgentState, AgentStatus, Answer, Decision, ResponseHeader, SnapshotHeader,
    SnapshotStatus, StepError, Transport, WaitMode,
};

use faults::{Expected, Fault};
pub use traffic::Scene;
use traffic::{RoadLayout, Traffic, TrafficConfig};

/// How a mock-host run is set up.
#[derive(Debug, Clone)]
pub struct MockHostOptions {
    /// The service's prefix.
    pub prefix: String,
    /// Steps to run.
    pub steps: u64,
    /// Most vehicles at once.
    pub agents: usize,
    /// Step length, s.
    pub dt_s: f64,
    /// Seed of the demand.
    pub seed: u64,
    /// Pace the steps at `dt` of wall-clock time.
    pub realtime: bool,
    /// How long each step waits for its response.
    pub deadline: Duration,
    /// Faults to inject, in turn, every [`FAULT_EVERY`] steps.
    pub faults: Vec<Fault>,
    /// Where to write the trajectory CSV.
    pub csv: Option<PathBuf>,
    /// Where to write the JSON summary.
    pub summary: Option<PathBuf>,
    /// How the client waits.
    pub wait_mode: WaitMode,
    /// Number of the service's driver profiles (vehicles take `id % profiles`).
    pub profiles: u32,
    /// How long to wait for the service at start.
    pub connect_timeout: Duration,
    /// The road: one merge or a corridor of three.
    pub scene: Scene,
}

impl Default for MockHostOptions {
    fn default() -> Self {
        Self {
            prefix: "mrldm".into(),
            steps: 600,
            agents: 40,
            dt_s: 0.1,
            seed: 1,
            realtime: false,
            deadline: Duration::from_millis(1),
            faults: Vec::new(),
            csv: None,
            summary: None,
            wait_mode: WaitMode::Spin,
            profiles: 5,
            connect_timeout: Duration::from_secs(10),
            scene: Scene::Merge,
        }
    }
}

/// After a timeout, how often at most the host checks whether the service died.
const SERVICE_CHECK_INTERVAL: Duration = Duration::from_millis(100);

/// A fault is injected every this many steps (the first at this step).
pub const FAULT_EVERY: u64 = 20;

/// Percentiles of a latency, µs.
#[derive(Debug, Clone, Default, Serialize)]
pub struct LatencyUs {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl LatencyUs {
    fn of(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1e3;
        if h.is_empty() {
            return Self::default();
        }
        Self { p50: us(h.value_at_quantile(0.5)), p99: us(h.value_at_quantile(0.99)), max: us(h.max()) }
    }
}

/// What a run did: the JSON summary.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Summary {
    /// Steps run.
    pub steps: u64,
    /// Steps answered in time.
    pub responses: u64,
    /// Steps without a response by the deadline.
    pub timeouts: u64,
    /// Steps that found no service connected.
    pub service_gone: u64,
    /// Responses whose sequence or session differed from the snapshot's (0
    /// unless the client is broken).
    pub mismatched_responses: u64,
    /// Distinct collision events (two vehicles overlapping in a lane).
    pub collisions: u64,
    /// Faults injected, in all.
    pub faults_injected: u64,
    /// Responses reporting any non-OK snapshot or agent status.
    pub faults_reported: u64,
    /// Per fault kind: injected and answered with the documented status.
    pub faults: BTreeMap<String, FaultCount>,
    /// Lag decisions in force, per decision, summed over agents and steps.
    pub decisions: BTreeMap<String, u64>,
    /// Mergers that entered the ramp.
    pub mergers: u64,
    /// Mergers that completed their lane change.
    pub merged: u64,
    /// ... of them by ramp (its lane id).
    pub merged_by_ramp: BTreeMap<String, u64>,
    /// Vehicles that left by a weave's exit.
    pub exited: u64,
    /// The longest any merger stood on the ramp (below 1 m/s) without a
    /// break, s.
    pub merger_longest_standing_s: f64,
    /// Courtesy lane changes of main-lane vehicles out of the lane a ramp merges into.
    pub main_lane_changes: u64,
    /// Mergers that, while merging, were at some step the nearest merger of
    /// a controlled main-lane vehicle behind them (a lag for the service to
    /// find; [`traffic::Traffic::lag_pairs`]).
    pub mergers_with_lag_candidate: u64,
    /// Of those, mergers some lag made a decision about.
    pub mergers_with_lag_decision: u64,
    /// Ids of the mergers with a lag candidate but no lag decision.
    pub mergers_without_lag_decision: Vec<u64>,
    /// Round trip per answered step, host publish to response received.
    pub round_trip_us: LatencyUs,
    /// The service's own compute time per answered step.
    pub service_compute_us: LatencyUs,
    /// Most vehicles at once.
    pub agents_max: usize,
}

/// Injections and detections of one fault kind.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct FaultCount {
    /// Times injected.
    pub injected: u64,
    /// Times the service answered with the documented status.
    pub detected: u64,
}

/// Why a mock-host run failed.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// Connecting failed.
    #[error(transparent)]
    Ipc(#[from] mrldm_shm::IpcError),
    /// The in-process stepper's profiles could not be prepared.
    #[error(transparent)]
    Profile(#[from] mrldm_model::profile::ProfileError),
    /// No service appeared.
    #[error("no mrldm service answered under prefix {0:?} (is one running under that prefix?)")]
    NoService(String),
    /// The client failed.
    #[error("host client: {0}")]
    Step(StepError),
    /// Writing the trajectory failed.
    #[error("writing the trajectory: {0}")]
    Trajectory(#[from] trajectory::TrajectoryError),
    /// Writing the summary failed.
    #[error("writing {}: {source}", path.display())]
    Summary {
        /// The file.
        path: PathBuf,
        /// The system's error.
        #[source]
        source: std::io::Error,
    },
    /// The options are impossible.
    #[error("{field} = {value}: {rule}")]
    Options {
        /// The option ([`MockHostOptions`] field).
        field: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        rule: &'static str,
    },
}

fn decision_name(code: u32) -> Option<&'static str> {
    Decision::try_from(code).ok().filter(|d| *d != Decision::None).map(Decision::name)
}

/// One step's fault: which, and where to look for its answer.
struct Injection {
    fault: Fault,
    /// Index of the faulty agent among the controlled agents.
    command: Option<usize>,
}

/// Mutates the outgoing snapshot (never the host's own traffic) to inject `fault`.
fn inject(
    fault: Fault,
    header: &mut SnapshotHeader,
    agents: &mut Vec<AgentState>,
    last: (u64, f64),
    capacity: Option<u32>,
) -> Option<Injection> {
    let controlled: Vec<usize> =
        (0..agents.len()).filter(|&i| agents[i].agent_flags().contains(AgentFlags::CONTROLLED)).collect();
    let first = *controlled.first()?;
    let position = |i: usize| controlled.iter().position(|&c| c == i);
    let command = match fault {
        Fault::Nan => {
            agents[first].s_m = f64::NAN;
            position(first)
        }
        Fault::Inf => {
            agents[first].v_mps = f64::INFINITY;
            position(first)
        }
        Fault::NegativeSpeed => {
            agents[first].v_mps = -3.0;
            position(first)
        }
        Fault::UnknownLane => {
            agents[first].lane = 999;
            position(first)
        }
        Fault::DuplicateId => {
            let second = *controlled.get(1)?;
            agents[second].id = agents[first].id;
            position(second)
        }
        Fault::OverCapacity => {
            let capacity = capacity? as usize;
            let template = agents[first];
            let mut k = 0;
            while agents.len() <= capacity {
                k += 1;
                agents.push(AgentState { id: u64::MAX - k, flags: 0, s_m: -1e4 - 10.0 * k as f64, ..template });
            }
            None
        }
        Fault::TimeBackwards => {
            header.time_s = last.1 - header.dt_s;
            None
        }
        Fault::RepeatSeq => {
            header.sequence = last.0;
            None
        }
    };
    Some(Injection { fault, command })
}

/// Runs the mock host against a service over shared memory. `progress` is
/// called every 100 steps with the summary so far.
pub fn run(options: &MockHostOptions, progress: impl FnMut(&Summary)) -> Result<Summary, HostError> {
    check(options)?;
    let client_options =
        ClientOptions { max_agents: options.agents + 1, wait: options.wait_mode, ..ClientOptions::default() };
    let mut client = HostClient::connect(&options.prefix, client_options)?;
    run_with(&mut client, options, progress)
}

/// Runs the mock host over any transport (for example `mrldm-zenoh`'s
/// `RemoteClient`, for a service on another machine).
pub fn run_with<C: Transport>(
    client: &mut C,
    options: &MockHostOptions,
    progress: impl FnMut(&Summary),
) -> Result<Summary, HostError> {
    check(options)?;
    let layout = options.scene.layout();
    let traffic_config = options.scene.traffic(TrafficConfig {
        max_agents: options.agents,
        seed: options.seed,
        profiles: options.profiles,
        ..Default::default()
    });
    let traffic = Traffic::new(layout, traffic_config);
    drive(client, options, layout, traffic, progress)
}

/// Refuses options no run can use.
fn check(options: &MockHostOptions) -> Result<(), HostError> {
    if !(options.dt_s > 0.0 && options.dt_s <= 1.0) {
        return Err(HostError::Options { field: "dt_s", value: options.dt_s.to_string(), rule: "in (0, 1] s" });
    }
    if options.agents < 2 {
        return Err(HostError::Options { field: "agents", value: options.agents.to_string(), rule: "at least 2" });
    }
    Ok(())
}

/// The run itself, over any transport.
pub(crate) fn drive<C: Transport>(
    client: &mut C,
    options: &MockHostOptions,
    layout: RoadLayout,
    mut traffic: Traffic,
    mut progress: impl FnMut(&Summary),
) -> Result<Summary, HostError> {
    client.wait_for_service(options.connect_timeout).map_err(|_| HostError::NoService(options.prefix.clone()))?;
    let session = client.session();

    let mut csv = options.csv.as_deref().map(trajectory::TrajectoryWriter::create).transpose()?;

    let (lanes, lane_count) = layout.lanes();
    let mut tally = Tally::new(traffic.mergers_spawned);
    let mut agents: Vec<AgentState> = Vec::with_capacity(options.agents + 1);
    let mut faults = Injector::default();
    let mut last_check: Option<Instant> = None;
    let started = Instant::now();

    for step in 0..options.steps {
        if mrldm_shm::signals::termination_requested() {
            break;
        }
        let t = step as f64 * options.dt_s;
        if options.realtime {
            let due = started + Duration::from_secs_f64(t);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        agents.clear();
        traffic.snapshot(&mut agents);
        tally.candidates.extend(traffic.lag_pairs().into_iter().map(|(_, merger)| merger));
        let mut header = SnapshotHeader {
            lane_count,
            sequence: step + 1,
            time_s: t,
            dt_s: options.dt_s,
            lanes,
            ..SnapshotHeader::default()
        };
        let injection = faults.next(step, &options.faults, &mut header, &mut agents, &mut tally.summary);

        tally.sent(traffic.vehicles.len());
        let sent = Instant::now();
        // The response may borrow the client: it is used up inside this match.
        let failed = match client.step(&header, &agents, sent + options.deadline) {
            Ok(response) => {
                tally.round_trip(sent.elapsed());
                let h = *response.header();
                faults.capacity = Some(h.capacity);
                tally.response(&h, response.agents(), &header, session, injection.as_ref());
                traffic.advance(t, options.dt_s, Some(response.agents()));
                None
            }
            Err(e) => Some(e),
        };
        match failed {
            None => {}
            Some(StepError::Timeout) => {
                tally.summary.timeouts += 1;
                // Off the deadline: find out whether the service died.
                if last_check.is_none_or(|c: Instant| c.elapsed() >= SERVICE_CHECK_INTERVAL) {
                    client.check_service();
                    last_check = Some(Instant::now());
                }
                traffic.advance(t, options.dt_s, None);
            }
            Some(StepError::ServiceGone) => {
                tally.summary.service_gone += 1;
                traffic.advance(t, options.dt_s, None);
            }
            Some(e) => return Err(HostError::Step(e)),
        }
        tally.traffic(&traffic);
        if let Some(w) = csv.as_mut() {
            for v in &traffic.vehicles {
                w.write(&trajectory::TrajectoryRow::of(step, t + options.dt_s, v))?;
            }
        }
        if (step + 1) % 100 == 0 {
            progress(tally.finish());
        }
    }
    let summary = tally.finish().clone();
    if let Some(mut w) = csv {
        w.flush()?;
    }
    if let Some(p) = &options.summary {
        // Plain numbers, strings and maps with string keys: it serialises.
        let text = serde_json::to_string_pretty(&summary).unwrap_or_default();
        std::fs::write(p, text + "\n").map_err(|source| HostError::Summary { path: p.clone(), source })?;
    }
    Ok(summary)
}

/// The faults injected in turn, every [`FAULT_EVERY`] steps, and what they
/// need to know of the run so far.
#[derive(Default)]
struct Injector {
    turn: usize,
    /// The largest sequence and time sent.
    last: Option<(u64, f64)>,
    /// The service's capacity, once a response said it.
    capacity: Option<u32>,
}

impl Injector {
    /// The fault of this step, if it is a fault step and one applies,
    /// injected into the outgoing snapshot and counted.
    fn next(
        &mut self,
        step: u64,
        faults: &[Fault],
        header: &mut SnapshotHeader,
        agents: &mut Vec<AgentState>,
        summary: &mut Summary,
    ) -> Option<Injection> {
        let last = self.last.unwrap_or((0, f64::NEG_INFINITY));
        let injection = if !faults.is_empty() && step >= FAULT_EVERY && step % FAULT_EVERY == 0 {
            let fault = faults[self.turn % faults.len()];
            let inj = inject(fault, header, agents, last, self.capacity);
            if inj.is_some() {
                self.turn += 1;
                summary.faults_injected += 1;
                summary.faults.entry(fault.name().into()).or_default().injected += 1;
            }
            inj
        } else {
            None
        };
        self.last = Some((header.sequence.max(last.0), header.time_s.max(last.1)));
        injection
    }
}

/// What a run counts: the summary and the sets and histograms behind it.
struct Tally {
    summary: Summary,
    round_trip: Histogram<u64>,
    compute: Histogram<u64>,
    colliding: BTreeSet<(u64, u64)>,
    candidates: BTreeSet<u64>,
    decided: BTreeSet<u64>,
}

impl Tally {
    fn new(mergers: u64) -> Self {
        let round_trip = mrldm_shm::latency_histogram();
        Self {
            summary: Summary { mergers, ..Summary::default() },
            compute: round_trip.clone(),
            round_trip,
            colliding: BTreeSet::new(),
            candidates: BTreeSet::new(),
            decided: BTreeSet::new(),
        }
    }

    /// A snapshot of `vehicles` sent.
    fn sent(&mut self, vehicles: usize) {
        self.summary.steps += 1;
        self.summary.agents_max = self.summary.agents_max.max(vehicles);
    }

    fn round_trip(&mut self, elapsed: Duration) {
        let _ = self.round_trip.record(elapsed.as_nanos().max(1) as u64);
    }

    /// One response to `sent`: its compute time, faults, the injected fault
    /// seen or not, and the decisions.
    fn response(
        &mut self,
        h: &ResponseHeader,
        cmds: &[AgentCommand],
        sent: &SnapshotHeader,
        session: u64,
        injection: Option<&Injection>,
    ) {
        let summary = &mut self.summary;
        let _ = self.compute.record(h.compute_ns.max(1));
        summary.responses += 1;
        if h.sequence != sent.sequence || h.session != session {
            summary.mismatched_responses += 1;
        }
        if h.status != SnapshotStatus::empty().bits() || cmds.iter().any(|c| c.status != AgentStatus::Ok.code()) {
            summary.faults_reported += 1;
        }
        if let Some(inj) = injection {
            let seen = match inj.fault.expected() {
                Expected::Snapshot(bit) => h.status_bits().contains(bit),
                Expected::Agent(status) => {
                    inj.command.and_then(|k| cmds.get(k)).is_some_and(|c| c.agent_status() == Some(status))
                }
            };
            if seen {
                summary.faults.entry(inj.fault.name().into()).or_default().detected += 1;
            }
        }
        for c in cmds {
            if let Some(name) = decision_name(c.decision) {
                *summary.decisions.entry(name.into()).or_default() += 1;
                self.decided.insert(c.merger_id);
            }
        }
    }

    /// The traffic's counts after a step, and collisions by onset.
    fn traffic(&mut self, traffic: &Traffic) {
        let summary = &mut self.summary;
        summary.mergers = traffic.mergers_spawned;
        summary.merged = traffic.merged;
        for (r, n) in traffic.layout.ramps().iter().zip(traffic.merged_by_ramp) {
            *summary.merged_by_ramp.entry(r.id.to_string()).or_default() = n;
        }
        summary.exited = traffic.exited;
        summary.merger_longest_standing_s = traffic.longest_standing_s;
        summary.main_lane_changes = traffic.main_lane_changes;
        let now_colliding: BTreeSet<(u64, u64)> = traffic.collisions().into_iter().collect();
        summary.collisions += now_colliding.difference(&self.colliding).count() as u64;
        self.colliding = now_colliding;
    }

    /// The summary with the percentiles and merger sets filled in.
    fn finish(&mut self) -> &Summary {
        let s = &mut self.summary;
        s.round_trip_us = LatencyUs::of(&self.round_trip);
        s.service_compute_us = LatencyUs::of(&self.compute);
        s.mergers_with_lag_candidate = self.candidates.len() as u64;
        s.mergers_with_lag_decision = self.candidates.intersection(&self.decided).count() as u64;
        s.mergers_without_lag_decision = self.candidates.difference(&self.decided).copied().collect();
        for d in [Decision::YieldBehind, Decision::YieldAhead, Decision::Block, Decision::DoNothing] {
            s.decisions.entry(d.name().into()).or_default();
        }
        s
    }
}
