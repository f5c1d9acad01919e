//! One FMU instance in safe Rust: the FMI state machine, the variables'
//! storage, and a step in service or embedded mode. The C functions of
//! [`crate::fmi3`] only convert pointers and call in here; every refusal is
//! a [`Refused`] whose message the importer's logger receives.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mrldm_engine::in_process::InProcess;
use mrldm_engine::ServiceConfig;
use mrldm_model::dynamics::IdmParams;
#[cfg(feature = "service")]
use mrldm_shm::{ClientOptions, HostClient};
use mrldm_wire::{
    AgentCommand, AgentFlags, AgentState, AgentStatus, Answer, Decision, SnapshotHeader, SnapshotStatus, StepError,
    Transport, NO_MERGER, PROTOCOL_VERSION,
};

use crate::access::Api;
use crate::fallback::Fallback;
use crate::variables::{self, Causality, Mode, StepStatus, Variable, STATUS_NOT_SERVED};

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
    #[cfg(feature = "service")]
    Service(Box<HostClient>),
}

/// The per-slot outputs.
#[derive(Debug, Default)]
pub(crate) struct Outputs {
    pub(crate) acceleration: Vec<f64>,
    pub(crate) decision: Vec<i64>,
    pub(crate) probabilities: [Vec<f64>; 4],
    pub(crate) status: Vec<i64>,
    pub(crate) merger_id: Vec<u64>,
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
pub(crate) struct Parameters {
    pub(crate) capacity: usize,
    pub(crate) mode: Mode,
    pub(crate) prefix: std::ffi::CString,
    pub(crate) deadline_s: f64,
    pub(crate) connect_timeout_s: f64,
    pub(crate) config: std::ffi::CString,
    pub(crate) seed: u64,
    pub(crate) step_size_s: f64,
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
    pub(crate) params: Parameters,
    pub(crate) header: SnapshotHeader,
    pub(crate) agent_count: usize,
    pub(crate) agents: Vec<AgentState>,
    pub(crate) out: Outputs,
    pub(crate) step_status: StepStatus,
    pub(crate) snapshot_status: u32,
    pub(crate) agents_answered: u32,
    pub(crate) compute_time_s: f64,
    pub(crate) step_time_s: f64,
    pub(crate) fallback_steps: u64,
    pub(crate) time_s: f64,
    engine: Option<Engine>,
    idm: Vec<IdmParams>,
    fallback: Fallback,
}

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
        vec![AgentState::new(0, 0, 0.0, 0.0); capacity]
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

    fn allowed_in(&self, call: &str, phases: &[Phase]) -> Result<(), Refused> {
        if phases.contains(&self.phase) {
            Ok(())
        } else {
            Err(format!("{call}: not allowed in {:?} (allowed in {phases:?})", self.phase).into())
        }
    }

    /// fmi3EnterConfigurationMode.
    pub fn enter_configuration(&mut self) -> Result<(), Refused> {
        self.allowed_in("fmi3EnterConfigurationMode", &[Phase::Instantiated])?;
        self.phase = Phase::Configuration;
        Ok(())
    }

    /// fmi3ExitConfigurationMode: the arrays take the new capacity.
    pub fn exit_configuration(&mut self) -> Result<(), Refused> {
        self.allowed_in("fmi3ExitConfigurationMode", &[Phase::Configuration])?;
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
        self.allowed_in("fmi3EnterInitializationMode", &[Phase::Instantiated])?;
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
        self.allowed_in("fmi3ExitInitializationMode", &[Phase::Initialization])?;
        let path = self.config_path();
        let text = mrldm_engine::config::read_text(&path)
            .map_err(|e| format!("fmi3ExitInitializationMode: config {}: {e}", path.display()))?;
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
            #[cfg(feature = "service")]
            Mode::Service => {
                let prefix = self.params.prefix.to_string_lossy().into_owned();
                let options = ClientOptions {
                    max_agents: capacity,
                    wait: mrldm_wire::WaitMode::Spin,
                    ..ClientOptions::default()
                };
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
            #[cfg(not(feature = "service"))]
            Mode::Service => {
                return Err("fmi3ExitInitializationMode: mode = service, but this FMU was built without the service \
                     mode (cargo build -p mrldm-fmu --features service); use mode = embedded"
                    .into())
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
        self.allowed_in("fmi3Terminate", &[Phase::Step, Phase::Initialization])?;
        self.engine = None;
        self.phase = Phase::Terminated;
        Ok(())
    }

    /// fmi3DoStep from `t` over `h`: the agents' states at `t` in, the
    /// commands for `[t, t + h)` out.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<StepNote, Refused> {
        self.allowed_in("fmi3DoStep", &[Phase::Step])?;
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
            #[cfg(feature = "service")]
            Some(Engine::Service(client)) => answer(client.as_mut(), header, agents, deadline, out),
            None => return Err("fmi3DoStep: no engine (initialisation did not complete)".into()),
        }
        .map(|(compute_time_s, snapshot_status)| {
            self.compute_time_s = compute_time_s;
            self.snapshot_status = snapshot_status;
        });
        let note = match answered {
            Ok(()) => self.answered(t, before),
            Err(e) => self.fell_back(&e, t, before),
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

    /// After an answer: the step status, the slots answered and the IDM
    /// accelerations of controlled slots the answer left out.
    fn answered(&mut self, t: f64, before: StepStatus) -> StepNote {
        let n = self.agent_count;
        let status = SnapshotStatus::from_bits_truncate(self.snapshot_status);
        let held = status.intersects(SnapshotStatus::HELD);
        self.step_status = if held { StepStatus::Held } else { StepStatus::Ok };
        self.agents_answered = self.out.status[..n]
            .iter()
            .filter(|&&s| s != STATUS_NOT_SERVED && s != i64::from(AgentStatus::Fallback.code()))
            .count() as u32;
        self.apply_fallbacks(|s| s == i64::from(AgentStatus::Fallback.code()));
        if held {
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

    /// After a failed step: IDM accelerations for every controlled slot.
    fn fell_back(&mut self, e: &StepError, t: f64, before: StepStatus) -> StepNote {
        self.step_status = match e {
            StepError::Timeout => StepStatus::Timeout,
            StepError::ServiceGone => StepStatus::ServiceGone,
            StepError::Transport(_) => StepStatus::TransportError,
        };
        self.fallback_steps += 1;
        self.agents_answered = 0;
        self.compute_time_s = 0.0;
        self.snapshot_status = 0;
        for i in 0..self.agent_count {
            if self.agents[i].agent_flags().contains(AgentFlags::CONTROLLED) {
                self.out.fallback(i);
            } else {
                self.out.not_served(i);
            }
        }
        self.apply_fallbacks(|s| s == i64::from(AgentStatus::Fallback.code()));
        let first = before == StepStatus::Ok || before != self.step_status;
        StepNote::Fallback(
            first.then(|| format!("step at t = {t} s: {e}; IDM fallback accelerations for the controlled agents")),
        )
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

    // --- getters and setters: served from the variable table's accessors ---

    /// The variables `vrs` of API type `api`, checked: known, of that type,
    /// settable now (for `set`), and `n_values` the sum of their sizes.
    fn check(&self, call: &str, api: &str, vrs: &[u32], n_values: usize, set: bool) -> Result<(), Refused> {
        let mut total = 0usize;
        for &r in vrs {
            let v = variables::variable(r).ok_or_else(|| format!("{call}: no variable has value reference {r}"))?;
            if v.access.api() != api {
                let t = v.access.api();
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

    /// `fmi3Get<A>`: the values of `vrs`, in order, into `values`. String
    /// pointers point into the instance and stay valid until the next set.
    pub fn get<A: Api>(&self, vrs: &[u32], values: &mut [A::Out]) -> Result<(), Refused> {
        let call = A::GET;
        self.check(call, A::NAME, vrs, values.len(), false)?;
        for (v, out) in each_mut(self.params.capacity, vrs, values) {
            let (read, _) = A::of(&v.access).expect("checked: the variable is of this type");
            read(self, out);
        }
        Ok(())
    }

    /// `fmi3Set<A>`: every value checked first, so that a refused call
    /// changes nothing, then written.
    pub fn set<A: Api>(&mut self, vrs: &[u32], values: &[A::In]) -> Result<(), Refused> {
        let call = A::SET;
        self.check(call, A::NAME, vrs, values.len(), true)?;
        for (v, x) in each(self.params.capacity, vrs, values) {
            let (_, set) = A::of(&v.access).expect("checked: the variable is of this type");
            let (allowed, _) = set.expect("checked: the variable is settable");
            allowed(self, v, x).map_err(|reason| format!("{call}: {reason}"))?;
        }
        for (v, x) in each(self.params.capacity, vrs, values) {
            let (_, set) = A::of(&v.access).expect("checked: the variable is of this type");
            let (_, write) = set.expect("checked: the variable is settable");
            write(self, x);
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
fn each<'a, T>(capacity: usize, vrs: &'a [u32], values: &'a [T]) -> impl Iterator<Item = (&'static Variable, &'a [T])> {
    let mut rest = values;
    vrs.iter().map(move |&r| {
        let v = variables::variable(r).expect("checked");
        let (x, tail) = rest.split_at(v.len(capacity));
        rest = tail;
        (v, x)
    })
}

/// [`each`] for an importer's array to write into.
fn each_mut<'a, T>(
    capacity: usize,
    vrs: &'a [u32],
    values: &'a mut [T],
) -> impl Iterator<Item = (&'static Variable, &'a mut [T])> {
    let mut rest = values;
    vrs.iter().map(move |&r| {
        let v = variables::variable(r).expect("checked");
        let (x, tail) = std::mem::take(&mut rest).split_at_mut(v.len(capacity));
        rest = tail;
        (v, x)
    })
}
