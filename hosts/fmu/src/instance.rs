//! One FMU instance in safe Rust: the FMI state machine, the variables'
//! storage, and a step in service or embedded mode. The C functions of
//! [`crate::fmi3`] only convert pointers and call in here; every refusal is
//! a [`Refused`] whose message the importer's logger receives.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mrldm_ipc::{
    AgentCommand, AgentFlags, AgentState, AgentStatus, Answer, ClientOptions, Decision, HostClient, Lane,
    SnapshotHeader, SnapshotStatus, StepError, Transport, WaitMode, MAX_LANES, NO_MERGER, PROTOCOL_VERSION,
};
use mrldm_model::dynamics::IdmParams;
use mrldm_service::in_process::InProcess;
use mrldm_service::ServiceConfig;

use crate::fallback::Fallback;
use crate::variables::{self, vr, Causality, Kind, Mode, StepStatus, Variable, MAX_CAPACITY, STATUS_NOT_SERVED};

/// A refused call: the message for the importer's logger. The instance is
/// unchanged by a refused call.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused(pub String);

impl<T: Into<String>> From<T> for Refused {
    fn from(message: T) -> Self {
        Refused(message.into())
    }
}

/// Where an instance is in the FMI 3.0 co-simulation state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// After instantiation or reset: parameters and inputs may be set.
    Instantiated,
    /// Structural parameters (`capacity`) may be set.
    Configuration,
    /// Between fmi3EnterInitializationMode and fmi3ExitInitializationMode.
    Initialization,
    /// Stepping.
    Step,
    /// After fmi3Terminate.
    Terminated,
}

/// What a step computes with.
enum Engine {
    Embedded(Box<InProcess>),
    Service(Box<HostClient>),
}

/// The per-slot outputs.
#[derive(Debug, Default)]
struct Outputs {
    acceleration: Vec<f64>,
    decision: Vec<i64>,
    probabilities: [Vec<f64>; 4],
    status: Vec<i64>,
    merger_id: Vec<u64>,
}

impl Outputs {
    fn new(capacity: usize) -> Self {
        let mut o = Outputs {
            acceleration: vec![0.0; capacity],
            decision: vec![0; capacity],
            probabilities: std::array::from_fn(|_| vec![0.0; capacity]),
            status: vec![0; capacity],
            merger_id: vec![0; capacity],
        };
        for i in 0..capacity {
            o.not_served(i);
        }
        o
    }

    fn not_served(&mut self, i: usize) {
        self.acceleration[i] = 0.0;
        self.decision[i] = i64::from(Decision::None.code());
        for p in &mut self.probabilities {
            p[i] = 0.0;
        }
        self.status[i] = STATUS_NOT_SERVED;
        self.merger_id[i] = NO_MERGER;
    }

    fn answered(&mut self, i: usize, c: &AgentCommand) {
        self.acceleration[i] = c.accel_mps2;
        self.decision[i] = i64::from(c.decision);
        for (p, q) in self.probabilities.iter_mut().zip(c.probabilities) {
            p[i] = q;
        }
        self.status[i] = i64::from(c.status);
        self.merger_id[i] = c.merger_id;
    }

    /// A controlled slot without an answer (its acceleration is set by the
    /// fallback afterwards).
    fn fallback(&mut self, i: usize) {
        self.not_served(i);
        self.status[i] = i64::from(AgentStatus::Fallback.code());
    }
}

/// The parameters, as set.
#[derive(Debug, Clone)]
struct Parameters {
    capacity: usize,
    mode: Mode,
    prefix: std::ffi::CString,
    deadline_s: f64,
    connect_timeout_s: f64,
    config: std::ffi::CString,
    seed: u64,
    step_size_s: f64,
}

impl Default for Parameters {
    fn default() -> Self {
        Parameters {
            capacity: variables::DEFAULT_CAPACITY,
            mode: Mode::Embedded,
            prefix: c"mrldm".into(),
            deadline_s: 0.001,
            connect_timeout_s: 5.0,
            config: c"".into(),
            seed: 0,
            step_size_s: 0.0,
        }
    }
}

/// The configuration file in the FMU's resources used when `config` is empty.
pub const DEFAULT_CONFIG: &str = "mrldm.toml";

/// One instance.
pub struct Instance {
    /// The importer's name for it.
    pub name: String,
    resources: PathBuf,
    phase: Phase,
    params: Parameters,
    header: SnapshotHeader,
    agent_count: usize,
    agents: Vec<AgentState>,
    out: Outputs,
    step_status: StepStatus,
    snapshot_status: u32,
    agents_answered: u32,
    compute_time_s: f64,
    step_time_s: f64,
    fallback_steps: u64,
    time_s: f64,
    engine: Option<Engine>,
    idm: Vec<IdmParams>,
    fallback: Fallback,
}

/// The snapshot statuses of a held snapshot (nothing advanced).
const HELD: SnapshotStatus = SnapshotStatus::TIME_BACKWARDS
    .union(SnapshotStatus::REPEATED_SEQUENCE)
    .union(SnapshotStatus::INVALID_HEADER)
    .union(SnapshotStatus::PROTOCOL_MISMATCH)
    .union(SnapshotStatus::INVALID_LENGTH);

/// What [`Instance::do_step`] reports beside the outputs: a message when
/// the step fell back (the first of a run of fallback steps) or recovered.
#[derive(Debug, Clone, PartialEq)]
pub enum StepNote {
    /// Answered by the model, as the step before.
    Ok,
    /// Answered again after fallback steps.
    Recovered(u64),
    /// Fell back to IDM; the message is set on the first step of a run.
    Fallback(Option<String>),
    /// Answered, but the service held the snapshot (the decisions in force,
    /// nothing advanced); the message is set on the first step of a run.
    Held(Option<String>),
}

impl Instance {
    /// A new instance named `name` whose resources are in `resources`
    /// (which must hold [`DEFAULT_CONFIG`]).
    pub fn new(name: &str, resources: &Path) -> Result<Self, Refused> {
        let config = resources.join(DEFAULT_CONFIG);
        if !config.is_file() {
            return Err(format!(
                "the FMU's resources ({}) have no {DEFAULT_CONFIG}: was the FMU unpacked completely?",
                resources.display()
            )
            .into());
        }
        let params = Parameters::default();
        Ok(Instance {
            name: name.to_string(),
            resources: resources.to_path_buf(),
            phase: Phase::Instantiated,
            header: SnapshotHeader { protocol_version: PROTOCOL_VERSION, ..SnapshotHeader::default() },
            agent_count: 0,
            agents: Self::start_agents(params.capacity),
            out: Outputs::new(params.capacity),
            fallback: Fallback::new(params.capacity),
            params,
            step_status: StepStatus::Ok,
            snapshot_status: 0,
            agents_answered: 0,
            compute_time_s: 0.0,
            step_time_s: 0.0,
            fallback_steps: 0,
            time_s: 0.0,
            engine: None,
            idm: Vec::new(),
        })
    }

    fn start_agents(capacity: usize) -> Vec<AgentState> {
        vec![AgentState { length_m: 4.5, width_m: 1.8, ..AgentState::default() }; capacity]
    }

    /// Its phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// Back to the state after instantiation (fmi3Reset).
    pub fn reset(&mut self) {
        let fresh = Instance::new(&self.name, &self.resources.clone());
        // The resources were there a moment ago; if they vanished, keep the
        // values but still drop the engine and return to Instantiated.
        match fresh {
            Ok(fresh) => *self = fresh,
            Err(_) => {
                self.engine = None;
                self.phase = Phase::Instantiated;
            }
        }
    }

    fn expect(&self, call: &str, phases: &[Phase]) -> Result<(), Refused> {
        if phases.contains(&self.phase) {
            Ok(())
        } else {
            Err(format!("{call}: not allowed in {:?} (allowed in {phases:?})", self.phase).into())
        }
    }

    /// fmi3EnterConfigurationMode.
    pub fn enter_configuration(&mut self) -> Result<(), Refused> {
        self.expect("fmi3EnterConfigurationMode", &[Phase::Instantiated])?;
        self.phase = Phase::Configuration;
        Ok(())
    }

    /// fmi3ExitConfigurationMode: the arrays take the new capacity.
    pub fn exit_configuration(&mut self) -> Result<(), Refused> {
        self.expect("fmi3ExitConfigurationMode", &[Phase::Configuration])?;
        let n = self.params.capacity;
        if self.agents.len() != n {
            self.agents = Self::start_agents(n);
            self.out = Outputs::new(n);
            self.fallback = Fallback::new(n);
            self.agent_count = self.agent_count.min(n);
        }
        self.phase = Phase::Instantiated;
        Ok(())
    }

    /// fmi3EnterInitializationMode at `start_time_s`.
    pub fn enter_initialization(&mut self, start_time_s: f64) -> Result<(), Refused> {
        self.expect("fmi3EnterInitializationMode", &[Phase::Instantiated])?;
        if !start_time_s.is_finite() {
            return Err(format!("fmi3EnterInitializationMode: startTime {start_time_s} is not finite").into());
        }
        self.time_s = start_time_s;
        self.phase = Phase::Initialization;
        Ok(())
    }

    /// The configuration file the parameters name.
    pub fn config_path(&self) -> PathBuf {
        let given = self.params.config.to_string_lossy();
        if given.is_empty() {
            self.resources.join(DEFAULT_CONFIG)
        } else {
            let p = Path::new(given.as_ref());
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                self.resources.join(p)
            }
        }
    }

    /// fmi3ExitInitializationMode: loads the configuration and builds the
    /// stepper (embedded) or connects to the service (service mode, waiting
    /// at most `connect_timeout`). Returns a note for the log.
    pub fn exit_initialization(&mut self) -> Result<String, Refused> {
        self.expect("fmi3ExitInitializationMode", &[Phase::Initialization])?;
        let path = self.config_path();
        let text =
            read_config(&path).map_err(|e| format!("fmi3ExitInitializationMode: config {}: {e}", path.display()))?;
        let config = ServiceConfig::from_toml(&text)
            .map_err(|e| format!("fmi3ExitInitializationMode: config {}: {e}", path.display()))?;
        let idm: Vec<IdmParams> = config.profiles.iter().map(|s| s.profile.mr_idm.idm).collect();
        let capacity = self.params.capacity;
        let (engine, note) = match self.params.mode {
            Mode::Embedded => {
                let stepper = InProcess::new(capacity, &config.profiles, self.params.seed, 1)
                    .map_err(|e| format!("fmi3ExitInitializationMode: config {}: {e}", path.display()))?;
                let note = format!(
                    "embedded: {} profiles from {}, seed {}, capacity {capacity}",
                    config.profiles.len(),
                    path.display(),
                    self.params.seed
                );
                (Engine::Embedded(Box::new(stepper)), note)
            }
            Mode::Service => {
                let prefix = self.params.prefix.to_string_lossy().into_owned();
                let options = ClientOptions { max_agents: capacity, wait: WaitMode::Spin, ..ClientOptions::default() };
                let mut client = HostClient::connect(&prefix, options)
                    .map_err(|e| format!("fmi3ExitInitializationMode: connecting to prefix {prefix:?}: {e}"))?;
                let wait = Duration::from_secs_f64(self.params.connect_timeout_s);
                client.wait_for_service(wait).map_err(|_| {
                    format!(
                        "fmi3ExitInitializationMode: no mrldm service under prefix {prefix:?} within {} s (is `mrldm serve --prefix {prefix}` running?)",
                        self.params.connect_timeout_s
                    )
                })?;
                let note = format!("service: connected to prefix {prefix:?}, deadline {} s", self.params.deadline_s);
                (Engine::Service(Box::new(client)), note)
            }
        };
        self.idm = if idm.is_empty() { vec![IdmParams::default()] } else { idm };
        self.engine = Some(engine);
        self.header.sequence = 0;
        self.header.session = 1;
        self.fallback_steps = 0;
        self.phase = Phase::Step;
        Ok(note)
    }

    /// fmi3Terminate: disconnects from the service.
    pub fn terminate(&mut self) -> Result<(), Refused> {
        self.expect("fmi3Terminate", &[Phase::Step, Phase::Initialization])?;
        self.engine = None;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// fmi3DoStep from `t` over `h`: the agents' states at `t` in, the
    /// commands for `[t, t + h)` out.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<StepNote, Refused> {
        self.expect("fmi3DoStep", &[Phase::Step])?;
        if !(h.is_finite() && h > 0.0) {
            return Err(format!("fmi3DoStep: communicationStepSize {h} is not a positive finite number").into());
        }
        if !t.is_finite() || (t - self.time_s).abs() > 1e-9 * self.time_s.abs().max(1.0) {
            return Err(format!(
                "fmi3DoStep: currentCommunicationPoint {t} is not the FMU's time {} (steps must follow each other)",
                self.time_s
            )
            .into());
        }
        let fixed = self.params.step_size_s;
        if fixed > 0.0 && (h - fixed).abs() > 1e-9 * fixed {
            return Err(format!("fmi3DoStep: communicationStepSize {h} is not the step_size parameter {fixed}").into());
        }
        let started = Instant::now();
        self.header.time_s = t;
        self.header.dt_s = h;
        let n = self.agent_count;
        let before = self.step_status;
        let deadline = started + Duration::from_secs_f64(self.params.deadline_s);
        let (header, agents, out) = (&self.header, &self.agents[..n], &mut self.out);
        let answered = match self.engine.as_mut() {
            Some(Engine::Embedded(stepper)) => answer(stepper.as_mut(), header, agents, deadline, out),
            Some(Engine::Service(client)) => answer(client.as_mut(), header, agents, deadline, out),
            None => return Err("fmi3DoStep: no engine (initialisation did not complete)".into()),
        }
        .map(|(compute_time_s, snapshot_status)| {
            self.compute_time_s = compute_time_s;
            self.snapshot_status = snapshot_status;
        });
        let note =
            match answered {
                Ok(()) => {
                    let held = SnapshotStatus::from_bits_truncate(self.snapshot_status).intersects(HELD);
                    self.step_status = if held { StepStatus::Held } else { StepStatus::Ok };
                    self.agents_answered = self.out.status[..n]
                        .iter()
                        .filter(|&&s| s != STATUS_NOT_SERVED && s != i64::from(AgentStatus::Fallback.code()))
                        .count() as u32;
                    self.apply_fallbacks(|s| s == i64::from(AgentStatus::Fallback.code()));
                    if held {
                        let status = SnapshotStatus::from_bits_truncate(self.snapshot_status);
                        StepNote::Held((before != StepStatus::Held).then(|| {
                            format!(
                            "step at t = {t} s: the snapshot was held ({}): the decisions in force, nothing advanced",
                            status.iter_names().map(|(name, _)| name).collect::<Vec<_>>().join(", ")
                        )
                        }))
                    } else if matches!(before, StepStatus::Ok | StepStatus::Held) {
                        StepNote::Ok
                    } else {
                        StepNote::Recovered(self.fallback_steps)
                    }
                }
                Err(e) => {
                    self.step_status = match e {
                        StepError::Timeout => StepStatus::Timeout,
                        StepError::ServiceGone => StepStatus::ServiceGone,
                        StepError::Transport(_) => StepStatus::TransportError,
                    };
                    self.fallback_steps += 1;
                    self.agents_answered = 0;
                    self.compute_time_s = 0.0;
                    self.snapshot_status = 0;
                    for i in 0..n {
                        if self.agents[i].agent_flags().contains(AgentFlags::CONTROLLED) {
                            self.out.fallback(i);
                        } else {
                            self.out.not_served(i);
                        }
                    }
                    self.apply_fallbacks(|s| s == i64::from(AgentStatus::Fallback.code()));
                    let first = before == StepStatus::Ok || before != self.step_status;
                    StepNote::Fallback(first.then(|| {
                        format!("step at t = {t} s: {e}; IDM fallback accelerations for the controlled agents")
                    }))
                }
            };
        for i in n..self.agents.len() {
            if self.out.status[i] != STATUS_NOT_SERVED {
                self.out.not_served(i);
            }
        }
        self.header.sequence += 1;
        self.time_s = t + h;
        self.step_time_s = started.elapsed().as_secs_f64();
        Ok(note)
    }

    /// IDM accelerations for the slots whose status satisfies `wanted`.
    fn apply_fallbacks(&mut self, wanted: impl Fn(i64) -> bool) {
        let n = self.agent_count;
        let status = &self.out.status;
        if !status[..n].iter().any(|&s| wanted(s)) {
            return;
        }
        let idm = &self.idm;
        let acceleration = &mut self.out.acceleration;
        self.fallback.accelerations(
            &self.agents[..n],
            |k| idm.get(k as usize).copied().unwrap_or(idm[0]),
            |i| wanted(status[i]),
            |i, a| acceleration[i] = a,
        );
    }

    // --- getters and setters -------------------------------------------

    /// The variables `vrs` of API type `api`, checked: known, of that type,
    /// settable now (for `set`), and `n_values` the sum of their sizes.
    fn check(&self, call: &str, api: &str, vrs: &[u32], n_values: usize, set: bool) -> Result<(), Refused> {
        let mut total = 0usize;
        for &r in vrs {
            let v = variables::variable(r).ok_or_else(|| format!("{call}: no variable has value reference {r}"))?;
            if v.kind.api() != api {
                let t = v.kind.api();
                return Err(format!(
                    "{call}: {} (value reference {r}) is a {t} variable (fmi3Get{t}, fmi3Set{t})",
                    v.name
                )
                .into());
            }
            if set {
                self.settable(call, v)?;
            }
            total += v.len(self.params.capacity);
        }
        if total != n_values {
            return Err(format!(
                "{call}: nValues = {n_values}, but the {} variables hold {total} values (capacity {})",
                vrs.len(),
                self.params.capacity
            )
            .into());
        }
        Ok(())
    }

    fn settable(&self, call: &str, v: &Variable) -> Result<(), Refused> {
        let ok = match v.causality {
            Causality::Independent | Causality::Output => {
                return Err(format!("{call}: {} is {:?} and cannot be set", v.name, v.causality).into());
            }
            Causality::StructuralParameter => self.phase == Phase::Configuration,
            Causality::Parameter => matches!(self.phase, Phase::Instantiated | Phase::Initialization),
            Causality::Input => matches!(self.phase, Phase::Instantiated | Phase::Initialization | Phase::Step),
        };
        if ok {
            Ok(())
        } else {
            Err(format!("{call}: {} ({:?}) cannot be set in {:?}", v.name, v.causality, self.phase).into())
        }
    }

    /// fmi3SetFloat64.
    pub fn set_f64(&mut self, vrs: &[u32], values: &[f64]) -> Result<(), Refused> {
        let call = "fmi3SetFloat64";
        self.check(call, "Float64", vrs, values.len(), true)?;
        // Validate everything first: a refused call changes nothing.
        for (r, xs) in each(self.params.capacity, vrs, values) {
            let v = variables::variable(r).expect("checked");
            let n = xs.len();
            for (i, &x) in xs.iter().enumerate() {
                let infinite_ok = r == vr::LANE_END_S && x.is_infinite();
                let ok = match r {
                    vr::DEADLINE => x > 0.0 && x <= 10.0,
                    vr::CONNECT_TIMEOUT => (0.0..=600.0).contains(&x),
                    vr::STEP_SIZE => x.is_finite() && x >= 0.0,
                    _ => x.is_finite() || infinite_ok,
                };
                if !ok {
                    let at = if n > 1 { format!("[{i}]") } else { String::new() };
                    return Err(format!("{call}: {}{at} = {x} is not allowed ({})", v.name, v.description).into());
                }
            }
        }
        for (r, x) in each(self.params.capacity, vrs, values) {
            match r {
                vr::DEADLINE => self.params.deadline_s = x[0],
                vr::CONNECT_TIMEOUT => self.params.connect_timeout_s = x[0],
                vr::STEP_SIZE => self.params.step_size_s = x[0],
                vr::LANE_CENTER_D => set_lanes(&mut self.header.lanes, x, |l, x| l.center_d_m = x),
                vr::LANE_WIDTH => set_lanes(&mut self.header.lanes, x, |l, x| l.width_m = x),
                vr::LANE_END_S => set_lanes(&mut self.header.lanes, x, |l, x| l.end_s_m = x),
                vr::S => set_agents(&mut self.agents, x, |a, x| a.s_m = x),
                vr::D => set_agents(&mut self.agents, x, |a, x| a.d_m = x),
                vr::V => set_agents(&mut self.agents, x, |a, x| a.v_mps = x),
                vr::A => set_agents(&mut self.agents, x, |a, x| a.a_mps2 = x),
                vr::LENGTH => set_agents(&mut self.agents, x, |a, x| a.length_m = x),
                vr::WIDTH => set_agents(&mut self.agents, x, |a, x| a.width_m = x),
                _ => unreachable!("checked: {r} is a settable Float64"),
            }
        }
        Ok(())
    }

    /// fmi3GetFloat64.
    pub fn get_f64(&self, vrs: &[u32], values: &mut [f64]) -> Result<(), Refused> {
        self.check("fmi3GetFloat64", "Float64", vrs, values.len(), false)?;
        for (r, out) in each_mut(self.params.capacity, vrs, values) {
            let lanes = &self.header.lanes;
            match r {
                vr::TIME => out[0] = self.time_s,
                vr::DEADLINE => out[0] = self.params.deadline_s,
                vr::CONNECT_TIMEOUT => out[0] = self.params.connect_timeout_s,
                vr::STEP_SIZE => out[0] = self.params.step_size_s,
                vr::LANE_CENTER_D => get_each(lanes, out, |l| l.center_d_m),
                vr::LANE_WIDTH => get_each(lanes, out, |l| l.width_m),
                vr::LANE_END_S => get_each(lanes, out, |l| l.end_s_m),
                vr::S => get_each(&self.agents, out, |a| a.s_m),
                vr::D => get_each(&self.agents, out, |a| a.d_m),
                vr::V => get_each(&self.agents, out, |a| a.v_mps),
                vr::A => get_each(&self.agents, out, |a| a.a_mps2),
                vr::LENGTH => get_each(&self.agents, out, |a| a.length_m),
                vr::WIDTH => get_each(&self.agents, out, |a| a.width_m),
                vr::ACCELERATION => out.copy_from_slice(&self.out.acceleration),
                vr::P_YIELD_BEHIND => out.copy_from_slice(&self.out.probabilities[0]),
                vr::P_YIELD_AHEAD => out.copy_from_slice(&self.out.probabilities[1]),
                vr::P_BLOCK => out.copy_from_slice(&self.out.probabilities[2]),
                vr::P_DO_NOTHING => out.copy_from_slice(&self.out.probabilities[3]),
                vr::COMPUTE_TIME => out[0] = self.compute_time_s,
                vr::STEP_TIME => out[0] = self.step_time_s,
                _ => unreachable!("checked: {r} is a Float64"),
            }
        }
        Ok(())
    }

    /// fmi3SetInt32.
    pub fn set_i32(&mut self, vrs: &[u32], values: &[i32]) -> Result<(), Refused> {
        self.check("fmi3SetInt32", "Int32", vrs, values.len(), true)?;
        for (r, x) in each(self.params.capacity, vrs, values) {
            match r {
                vr::LANE_ID => set_lanes(&mut self.header.lanes, x, |l, x| l.id = x),
                vr::LANE_MERGES_INTO => set_lanes(&mut self.header.lanes, x, |l, x| l.merges_into = x),
                vr::LANE => set_agents(&mut self.agents, x, |a, x| a.lane = x),
                _ => unreachable!("checked: {r} is a settable Int32"),
            }
        }
        Ok(())
    }

    /// fmi3GetInt32.
    pub fn get_i32(&self, vrs: &[u32], values: &mut [i32]) -> Result<(), Refused> {
        self.check("fmi3GetInt32", "Int32", vrs, values.len(), false)?;
        for (r, out) in each_mut(self.params.capacity, vrs, values) {
            match r {
                vr::LANE_ID => get_each(&self.header.lanes, out, |l| l.id),
                vr::LANE_MERGES_INTO => get_each(&self.header.lanes, out, |l| l.merges_into),
                vr::LANE => get_each(&self.agents, out, |a| a.lane),
                _ => unreachable!("checked: {r} is an Int32"),
            }
        }
        Ok(())
    }

    /// fmi3SetUInt32.
    pub fn set_u32(&mut self, vrs: &[u32], values: &[u32]) -> Result<(), Refused> {
        let call = "fmi3SetUInt32";
        self.check(call, "UInt32", vrs, values.len(), true)?;
        for (r, xs) in each(self.params.capacity, vrs, values) {
            let x = xs[0];
            let bad = match r {
                vr::CAPACITY => (x == 0 || x as usize > MAX_CAPACITY)
                    .then(|| format!("capacity = {x}: must be 1 to {MAX_CAPACITY}")),
                vr::LANE_COUNT => (x as usize > MAX_LANES).then(|| format!("lane_count = {x}: at most {MAX_LANES}")),
                vr::AGENT_COUNT => (x as usize > self.params.capacity)
                    .then(|| format!("agent_count = {x}: more than capacity {}", self.params.capacity)),
                _ => None,
            };
            if let Some(b) = bad {
                return Err(format!("{call}: {b}").into());
            }
        }
        for (r, x) in each(self.params.capacity, vrs, values) {
            match r {
                vr::CAPACITY => self.params.capacity = x[0] as usize,
                vr::LANE_COUNT => self.header.lane_count = x[0],
                vr::AGENT_COUNT => self.agent_count = x[0] as usize,
                vr::FLAGS => set_agents(&mut self.agents, x, |a, x| a.flags = x),
                vr::PROFILE => set_agents(&mut self.agents, x, |a, x| a.profile = x),
                _ => unreachable!("checked: {r} is a settable UInt32"),
            }
        }
        Ok(())
    }

    /// fmi3GetUInt32.
    pub fn get_u32(&self, vrs: &[u32], values: &mut [u32]) -> Result<(), Refused> {
        self.check("fmi3GetUInt32", "UInt32", vrs, values.len(), false)?;
        for (r, out) in each_mut(self.params.capacity, vrs, values) {
            match r {
                vr::CAPACITY => out[0] = self.params.capacity as u32,
                vr::LANE_COUNT => out[0] = self.header.lane_count,
                vr::AGENT_COUNT => out[0] = self.agent_count as u32,
                vr::FLAGS => get_each(&self.agents, out, |a| a.flags),
                vr::PROFILE => get_each(&self.agents, out, |a| a.profile),
                vr::SNAPSHOT_STATUS => out[0] = self.snapshot_status,
                vr::AGENTS_ANSWERED => out[0] = self.agents_answered,
                _ => unreachable!("checked: {r} is a UInt32"),
            }
        }
        Ok(())
    }

    /// fmi3SetUInt64.
    pub fn set_u64(&mut self, vrs: &[u32], values: &[u64]) -> Result<(), Refused> {
        self.check("fmi3SetUInt64", "UInt64", vrs, values.len(), true)?;
        for (r, x) in each(self.params.capacity, vrs, values) {
            match r {
                vr::SEED => self.params.seed = x[0],
                vr::ID => set_agents(&mut self.agents, x, |a, x| a.id = x),
                _ => unreachable!("checked: {r} is a settable UInt64"),
            }
        }
        Ok(())
    }

    /// fmi3GetUInt64.
    pub fn get_u64(&self, vrs: &[u32], values: &mut [u64]) -> Result<(), Refused> {
        self.check("fmi3GetUInt64", "UInt64", vrs, values.len(), false)?;
        for (r, out) in each_mut(self.params.capacity, vrs, values) {
            match r {
                vr::SEED => out[0] = self.params.seed,
                vr::ID => get_each(&self.agents, out, |a| a.id),
                vr::MERGER_ID => out.copy_from_slice(&self.out.merger_id),
                vr::FALLBACK_STEPS => out[0] = self.fallback_steps,
                _ => unreachable!("checked: {r} is a UInt64"),
            }
        }
        Ok(())
    }

    /// fmi3SetInt64 (enumerations).
    pub fn set_i64(&mut self, vrs: &[u32], values: &[i64]) -> Result<(), Refused> {
        let call = "fmi3SetInt64";
        self.check(call, "Int64", vrs, values.len(), true)?;
        for (r, xs) in each(self.params.capacity, vrs, values) {
            let v = variables::variable(r).expect("checked");
            let n = xs.len();
            if let Kind::Enum(t) = v.kind {
                if let Some((i, x)) = xs.iter().enumerate().find(|(_, x)| !t.contains(**x)) {
                    let at = if n > 1 { format!("[{i}]") } else { String::new() };
                    let items: Vec<String> = t.items().iter().map(|(name, v)| format!("{v} {name}")).collect();
                    return Err(
                        format!("{call}: {}{at} = {x} is not a {} ({})", v.name, t.name(), items.join(", ")).into()
                    );
                }
            }
        }
        for (r, x) in each(self.params.capacity, vrs, values) {
            match r {
                vr::MODE => {
                    self.params.mode = if x[0] == Mode::Service as i64 { Mode::Service } else { Mode::Embedded }
                }
                vr::LANE_KIND => set_lanes(&mut self.header.lanes, x, |l, x| l.kind = x as u32),
                _ => unreachable!("checked: {r} is a settable enumeration"),
            }
        }
        Ok(())
    }

    /// fmi3GetInt64 (enumerations).
    pub fn get_i64(&self, vrs: &[u32], values: &mut [i64]) -> Result<(), Refused> {
        self.check("fmi3GetInt64", "Int64", vrs, values.len(), false)?;
        for (r, out) in each_mut(self.params.capacity, vrs, values) {
            match r {
                vr::MODE => out[0] = self.params.mode as i64,
                vr::LANE_KIND => get_each(&self.header.lanes, out, |l| i64::from(l.kind)),
                vr::DECISION => out.copy_from_slice(&self.out.decision),
                vr::STATUS => out.copy_from_slice(&self.out.status),
                vr::STEP_STATUS => out[0] = self.step_status as i64,
                _ => unreachable!("checked: {r} is an enumeration"),
            }
        }
        Ok(())
    }

    /// fmi3SetString.
    pub fn set_string(&mut self, vrs: &[u32], values: &[std::ffi::CString]) -> Result<(), Refused> {
        let call = "fmi3SetString";
        self.check(call, "String", vrs, values.len(), true)?;
        for (&r, x) in vrs.iter().zip(values) {
            if r == vr::PREFIX {
                let p = x.to_string_lossy();
                mrldm_ipc::channels::config_for_prefix(&p).map_err(|e| format!("{call}: prefix {p:?}: {e}"))?;
            }
        }
        for (&r, x) in vrs.iter().zip(values) {
            match r {
                vr::PREFIX => self.params.prefix = x.clone(),
                vr::CONFIG => self.params.config = x.clone(),
                _ => unreachable!("checked: {r} is a settable String"),
            }
        }
        Ok(())
    }

    /// fmi3GetString: pointers into the instance, valid until the next set.
    pub fn get_string(&self, vrs: &[u32], values: &mut [*const std::ffi::c_char]) -> Result<(), Refused> {
        self.check("fmi3GetString", "String", vrs, values.len(), false)?;
        for (&r, out) in vrs.iter().zip(values) {
            *out = match r {
                vr::PREFIX => self.params.prefix.as_ptr(),
                vr::CONFIG => self.params.config.as_ptr(),
                _ => unreachable!("checked: {r} is a String"),
            };
        }
        Ok(())
    }
}

/// One step over either engine: the outputs filled from the answer, and the
/// compute time (s) and snapshot status it reported.
fn answer<T: Transport>(
    transport: &mut T,
    header: &SnapshotHeader,
    agents: &[AgentState],
    deadline: Instant,
    out: &mut Outputs,
) -> Result<(f64, u32), StepError> {
    let response = transport.step(header, agents, deadline)?;
    fill(out, agents, response.agents());
    let h = response.header();
    Ok((h.compute_ns as f64 * 1e-9, h.status))
}

/// Writes the commands (one per controlled agent among the first, in
/// snapshot order) into the slots; controlled slots without one are marked
/// for the fallback, the others not served.
fn fill(out: &mut Outputs, agents: &[AgentState], commands: &[AgentCommand]) {
    let mut next = commands.iter().peekable();
    for (i, a) in agents.iter().enumerate() {
        if !a.agent_flags().contains(AgentFlags::CONTROLLED) {
            out.not_served(i);
            continue;
        }
        match next.peek() {
            Some(c) if c.id == a.id => {
                out.answered(i, c);
                next.next();
            }
            _ => out.fallback(i),
        }
    }
}

/// Each of `vrs` with its values in `values` (the sizes checked before).
fn each<'a, T>(capacity: usize, vrs: &'a [u32], values: &'a [T]) -> impl Iterator<Item = (u32, &'a [T])> {
    let mut rest = values;
    vrs.iter().map(move |&r| {
        let (x, tail) = rest.split_at(variables::variable(r).expect("checked").len(capacity));
        rest = tail;
        (r, x)
    })
}

/// [`each`] for an importer's array to write into.
fn each_mut<'a, T>(capacity: usize, vrs: &'a [u32], values: &'a mut [T]) -> impl Iterator<Item = (u32, &'a mut [T])> {
    let mut rest = values;
    vrs.iter().map(move |&r| {
        let (x, tail) = std::mem::take(&mut rest).split_at_mut(variables::variable(r).expect("checked").len(capacity));
        rest = tail;
        (r, x)
    })
}

fn set_lanes<T: Copy>(lanes: &mut [Lane; MAX_LANES], x: &[T], f: impl Fn(&mut Lane, T)) {
    for (l, &x) in lanes.iter_mut().zip(x) {
        f(l, x);
    }
}

fn set_agents<T: Copy>(agents: &mut [AgentState], x: &[T], f: impl Fn(&mut AgentState, T)) {
    for (a, &x) in agents.iter_mut().zip(x) {
        f(a, x);
    }
}

fn get_each<S, T>(items: &[S], out: &mut [T], f: impl Fn(&S) -> T) {
    for (o, item) in out.iter_mut().zip(items) {
        *o = f(item);
    }
}

/// The largest configuration file read, bytes: profiles and populations
/// of a few thousand lines fit many times over.
pub const MAX_CONFIG_BYTES: u64 = 16 << 20;

/// Reads a configuration file that is a regular file of at most
/// [`MAX_CONFIG_BYTES`]: a FIFO, a device or a directory is refused before
/// it is opened, so that initialisation cannot block on it.
fn read_config(path: &Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(Error::new(ErrorKind::InvalidInput, "not a regular file (a FIFO, device or directory)"));
    }
    if meta.len() > MAX_CONFIG_BYTES {
        return Err(Error::new(ErrorKind::InvalidInput, format!("{} bytes, more than {MAX_CONFIG_BYTES}", meta.len())));
    }
    let mut text = String::new();
    std::fs::File::open(path)?.take(MAX_CONFIG_BYTES).read_to_string(&mut text)?;
    Ok(text)
}
