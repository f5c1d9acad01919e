//! The FMU's variables, once: value references, types, causality, units and
//! descriptions. `modelDescription.xml` and the documentation's table are
//! written from this table, and the instance serves every get and set
//! from its accessor column ([`crate::access`]), so the three cannot drift
//! apart.

use std::fmt::Write as _;

use mrldm_wire::{AgentStatus, Decision, LaneKind, MAX_LANES, PROTOCOL_VERSION};
use strum::IntoEnumIterator;

use crate::access::{self, agent, lane, output, scalar, Access};
use crate::instance::Instance;

/// The FMU's model identifier: the shared object is `binaries/x86_64-linux/mrldm.so`.
pub const MODEL_IDENTIFIER: &str = "mrldm";

/// The instantiation token: an importer must pass it to
/// `fmi3InstantiateCoSimulation`, so an FMU and a model description from
/// different builds are refused.
pub const INSTANTIATION_TOKEN: &str = concat!("{mrldm-fmu-", env!("CARGO_PKG_VERSION"), "-wire-", "2", "-vars-4}");

const _: () = assert!(PROTOCOL_VERSION == 2, "update INSTANTIATION_TOKEN with the protocol version");

/// The default of the structural parameter `capacity`.
pub const DEFAULT_CAPACITY: usize = 32;

/// Largest `capacity`.
pub const MAX_CAPACITY: usize = 100_000;

/// Per-slot status of a slot the FMU did not pass to the model: not
/// controlled, or beyond `agent_count` (an FMU-only code beside the wire's
/// [`AgentStatus`] codes).
pub const STATUS_NOT_SERVED: i64 = -1;

/// How the FMU computes a step (the `mode` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i64)]
pub enum Mode {
    /// One host-client step against a running `mrldm serve`.
    Service = 1,
    /// The service's stepper inside the FMU.
    Embedded = 2,
}

/// What a step did (the `step_status` output).
#[derive(Debug, Clone, Copy, PartialEq, Eq, strum::EnumIter, strum::IntoStaticStr)]
#[strum(serialize_all = "snake_case")]
#[repr(i64)]
pub enum StepStatus {
    /// Answered by the model.
    Ok = 0,
    /// No answer by the deadline: IDM fallback accelerations.
    Timeout = 1,
    /// No service connected: IDM fallback accelerations.
    ServiceGone = 2,
    /// The shared-memory transport failed: IDM fallback accelerations.
    TransportError = 3,
    /// Answered, but the snapshot was held (`snapshot_status` says why: a
    /// bad header, time going backwards): the decisions in force, nothing
    /// advanced; `fmi3DoStep` returns `fmi3Warning`.
    Held = 4,
}

/// Value references, by name.
#[allow(missing_docs)]
pub mod vr {
    pub const TIME: u32 = 0;
    pub const CAPACITY: u32 = 1;
    pub const MODE: u32 = 2;
    pub const PREFIX: u32 = 3;
    pub const DEADLINE: u32 = 4;
    pub const CONNECT_TIMEOUT: u32 = 5;
    pub const CONFIG: u32 = 6;
    pub const SEED: u32 = 7;
    pub const STEP_SIZE: u32 = 8;
    pub const LANE_COUNT: u32 = 10;
    pub const LANE_ID: u32 = 11;
    pub const LANE_KIND: u32 = 12;
    pub const LANE_MERGES_INTO: u32 = 13;
    pub const LANE_CENTER_D: u32 = 14;
    pub const LANE_WIDTH: u32 = 15;
    pub const LANE_END_S: u32 = 16;
    pub const LANE_START_S: u32 = 17;
    pub const AGENT_COUNT: u32 = 20;
    pub const ID: u32 = 21;
    pub const LANE: u32 = 22;
    pub const FLAGS: u32 = 23;
    pub const PROFILE: u32 = 24;
    pub const S: u32 = 25;
    pub const D: u32 = 26;
    pub const V: u32 = 27;
    pub const A: u32 = 28;
    pub const LENGTH: u32 = 29;
    pub const WIDTH: u32 = 30;
    pub const ACCELERATION: u32 = 40;
    pub const DECISION: u32 = 41;
    pub const P_YIELD_BEHIND: u32 = 42;
    pub const P_YIELD_AHEAD: u32 = 43;
    pub const P_BLOCK: u32 = 44;
    pub const P_DO_NOTHING: u32 = 45;
    pub const STATUS: u32 = 46;
    pub const MERGER_ID: u32 = 47;
    pub const STEP_STATUS: u32 = 50;
    pub const SNAPSHOT_STATUS: u32 = 51;
    pub const AGENTS_ANSWERED: u32 = 52;
    pub const COMPUTE_TIME: u32 = 53;
    pub const STEP_TIME: u32 = 54;
    pub const FALLBACK_STEPS: u32 = 55;
}

/// A variable's type in `modelDescription.xml` (enumerations are read and
/// written through `fmi3GetInt64`/`fmi3SetInt64`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `fmi3Float64`.
    Float64,
    /// `fmi3Int32`.
    Int32,
    /// `fmi3UInt32`.
    UInt32,
    /// `fmi3UInt64`.
    UInt64,
    /// `fmi3String`.
    String,
    /// An enumeration of this type definition (`fmi3Int64`).
    Enum(EnumType),
}

impl Kind {
    /// The C API type that reads and writes it.
    pub fn api(self) -> &'static str {
        match self {
            Kind::Float64 => "Float64",
            Kind::Int32 => "Int32",
            Kind::UInt32 => "UInt32",
            Kind::UInt64 => "UInt64",
            Kind::String => "String",
            Kind::Enum(_) => "Int64",
        }
    }
}

/// The enumeration types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnumType {
    /// [`Mode`].
    Mode,
    /// The wire's [`LaneKind`].
    LaneKind,
    /// The wire's [`Decision`].
    Decision,
    /// The wire's [`AgentStatus`] and [`STATUS_NOT_SERVED`].
    AgentStatus,
    /// [`StepStatus`].
    StepStatus,
}

impl EnumType {
    /// Its name in `TypeDefinitions`.
    pub fn name(self) -> &'static str {
        match self {
            EnumType::Mode => "Mode",
            EnumType::LaneKind => "LaneKind",
            EnumType::Decision => "Decision",
            EnumType::AgentStatus => "AgentStatus",
            EnumType::StepStatus => "StepStatus",
        }
    }

    /// Its items, (name, value).
    pub fn items(self) -> Vec<(&'static str, i64)> {
        match self {
            EnumType::Mode => vec![("service", Mode::Service as i64), ("embedded", Mode::Embedded as i64)],
            EnumType::LaneKind => LaneKind::iter().map(|k| (k.name(), i64::from(k.code()))).collect(),
            EnumType::Decision => Decision::iter().map(|d| (d.name(), i64::from(d.code()))).collect(),
            EnumType::AgentStatus => std::iter::once(("not_served", STATUS_NOT_SERVED))
                .chain(AgentStatus::iter().map(|s| (s.name(), i64::from(s.code()))))
                .collect(),
            EnumType::StepStatus => StepStatus::iter().map(|s| (s.into(), s as i64)).collect(),
        }
    }

    /// Whether `value` is one of its items (without allocating: setters
    /// call it every step).
    pub fn contains(self, value: i64) -> bool {
        let code = u32::try_from(value);
        match self {
            EnumType::Mode => value == Mode::Service as i64 || value == Mode::Embedded as i64,
            EnumType::LaneKind => code.is_ok_and(|c| LaneKind::from_repr(c).is_some()),
            EnumType::Decision => code.is_ok_and(|c| Decision::from_repr(c).is_some()),
            EnumType::AgentStatus => {
                value == STATUS_NOT_SERVED || code.is_ok_and(|c| AgentStatus::from_repr(c).is_some())
            }
            EnumType::StepStatus => StepStatus::iter().any(|s| s as i64 == value),
        }
    }
}

/// FMI causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// The independent variable (time).
    Independent,
    /// Sets array sizes; changed in configuration mode only.
    StructuralParameter,
    /// Set before initialisation ends.
    Parameter,
    /// Set by the importer each step.
    Input,
    /// Computed by the FMU.
    Output,
}

/// FMI variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Fixed after initialisation.
    Fixed,
    /// Changes at communication points only.
    Discrete,
    /// Changes over time.
    Continuous,
}

/// How many values a variable holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// One.
    Scalar,
    /// One per lane of the road description ([`MAX_LANES`]).
    Lanes,
    /// One per agent slot (`capacity`).
    Slots,
}

/// One variable.
#[derive(Debug, Clone, Copy)]
pub struct Variable {
    /// Its value reference.
    pub vr: u32,
    /// Its name.
    pub name: &'static str,
    /// Its type.
    pub kind: Kind,
    /// Its causality.
    pub causality: Causality,
    /// Its variability.
    pub variability: Variability,
    /// Scalar or array.
    pub shape: Shape,
    /// Its unit, if any.
    pub unit: Option<&'static str>,
    /// Its start value (every element's, for arrays); empty for outputs
    /// without one and for time.
    pub start: &'static str,
    /// What it is.
    pub description: &'static str,
    /// Where its values live in an instance, and how they are set.
    pub access: Access,
}

#[allow(clippy::too_many_arguments)] // one row of the table
const fn var(
    vr: u32,
    name: &'static str,
    kind: Kind,
    causality: Causality,
    variability: Variability,
    shape: Shape,
    unit: Option<&'static str>,
    start: &'static str,
    description: &'static str,
    access: Access,
) -> Variable {
    Variable { vr, name, kind, causality, variability, shape, unit, start, description, access }
}

use Causality::{Independent, Input, Output, Parameter, StructuralParameter};
use Kind::{Float64, Int32, String as Str, UInt32, UInt64};
use Shape::{Lanes, Scalar, Slots};
use Variability::{Continuous, Discrete, Fixed};

const M: Option<&str> = Some("m");
const S: Option<&str> = Some("s");
const MPS: Option<&str> = Some("m/s");
const MPS2: Option<&str> = Some("m/s2");

/// Every variable, by value reference.
pub const VARIABLES: &[Variable] = &[
    var(vr::TIME, "time", Float64, Independent, Continuous, Scalar, S, "", "Simulation time.",
        scalar!(Float64, |i: &Instance| i.time_s)),
    var(vr::CAPACITY, "capacity", UInt32, StructuralParameter, Fixed, Scalar, None, "32",
        "Most agents per step: the length of every per-slot array (1 to 100000; set in configuration mode).",
        Access::UInt32(
            |i, o| o[0] = i.params.capacity as u32,
            Some((access::capacity, |i, x| i.params.capacity = x[0] as usize)),
        )),
    var(vr::MODE, "mode", Kind::Enum(EnumType::Mode), Parameter, Fixed, Scalar, None, "2",
        "service: each step is one round trip to a running `mrldm serve`; embedded: the same stepper runs inside the FMU.",
        Access::Int64(
            |i, o| o[0] = i.params.mode as i64,
            Some((access::item, |i, x| {
                i.params.mode = if x[0] == Mode::Service as i64 { Mode::Service } else { Mode::Embedded }
            })),
        )),
    var(vr::PREFIX, "prefix", Str, Parameter, Fixed, Scalar, None, "mrldm",
        "Service mode: the iceoryx2 prefix of the running service.",
        Access::String(
            |i, o| o[0] = i.params.prefix.as_ptr(),
            Some((access::prefix, |i, x| i.params.prefix = x[0].clone())),
        )),
    var(vr::DEADLINE, "deadline", Float64, Parameter, Fixed, Scalar, S, "0.001",
        "Service mode: the longest a step waits for the service's answer (0 < deadline <= 10 s); then IDM fallbacks.",
        scalar!(Float64, params.deadline_s, access::deadline)),
    var(vr::CONNECT_TIMEOUT, "connect_timeout", Float64, Parameter, Fixed, Scalar, S, "5",
        "Service mode: how long fmi3ExitInitializationMode waits for the service to appear (0 to 600 s).",
        scalar!(Float64, params.connect_timeout_s, access::connect_timeout)),
    var(vr::CONFIG, "config", Str, Parameter, Fixed, Scalar, None, "",
        "Driver profiles (a service configuration file): an absolute path or one relative to the FMU's resources; empty: resources/mrldm.toml (the built-in profiles). Embedded mode decides with it; both modes take fallback IDM parameters from it.",
        Access::String(
            |i, o| o[0] = i.params.config.as_ptr(),
            Some((access::any, |i, x| i.params.config = x[0].clone())),
        )),
    var(vr::SEED, "seed", UInt64, Parameter, Fixed, Scalar, None, "0",
        "Embedded mode: the model's seed (a configuration file's seed is not used; 0, as `mrldm serve`'s default).",
        scalar!(UInt64, params.seed, access::any)),
    var(vr::STEP_SIZE, "step_size", Float64, Parameter, Fixed, Scalar, S, "0",
        "If > 0, every fmi3DoStep must have this communication step size; 0: any positive step size.",
        scalar!(Float64, params.step_size_s, access::non_negative)),
    var(vr::LANE_COUNT, "lane_count", UInt32, Input, Discrete, Scalar, None, "0",
        "Lanes in the road description (1 to 32).",
        scalar!(UInt32, header.lane_count, access::lane_count)),
    var(vr::LANE_ID, "lane_id", Int32, Input, Discrete, Lanes, None, "0", "Lane id, unique in the road.",
        lane!(Int32, id, access::any)),
    var(vr::LANE_KIND, "lane_kind", Kind::Enum(EnumType::LaneKind), Input, Discrete, Lanes, None, "0",
        "Main lane, ramp (acceleration lane or a junction's merge) or auxiliary lane (a weave's).",
        Access::Int64(
            |i, o| access::get_each(&i.header.lanes, o, |l| i64::from(l.kind)),
            Some((access::item, |i, x| access::set_lanes(&mut i.header.lanes, x, |l, x| l.kind = x as u32))),
        )),
    var(vr::LANE_MERGES_INTO, "lane_merges_into", Int32, Input, Discrete, Lanes, None, "-1",
        "For a ramp or an auxiliary lane: the id of the main lane it merges into; -1 for a main lane.",
        lane!(Int32, merges_into, access::any)),
    var(vr::LANE_CENTER_D, "lane_center_d", Float64, Input, Discrete, Lanes, M, "0",
        "Lateral position of the lane centre.",
        lane!(Float64, center_d_m, access::finite)),
    var(vr::LANE_WIDTH, "lane_width", Float64, Input, Discrete, Lanes, M, "3.5", "Lane width (> 0).",
        lane!(Float64, width_m, access::finite)),
    var(vr::LANE_START_S, "lane_start_s", Float64, Input, Discrete, Lanes, M, "0",
        "For a ramp or an auxiliary lane: where it begins beside its main lane (finite); not used for main lanes.",
        lane!(Float64, start_s_m, access::not_nan)),
    var(vr::LANE_END_S, "lane_end_s", Float64, Input, Discrete, Lanes, M, "0",
        "For a ramp or an auxiliary lane: where it ends (finite, not before its start); not used for main lanes (may be infinite).",
        lane!(Float64, end_s_m, access::not_nan)),
    var(vr::AGENT_COUNT, "agent_count", UInt32, Input, Discrete, Scalar, None, "0",
        "Agent slots in use this step, from slot 0 (at most capacity).",
        Access::UInt32(
            |i, o| o[0] = i.agent_count as u32,
            Some((access::agent_count, |i, x| i.agent_count = x[0] as usize)),
        )),
    var(vr::ID, "id", UInt64, Input, Discrete, Slots, None, "0",
        "Agent id, unique while the agent exists (not 18446744073709551615).",
        agent!(UInt64, id, access::any)),
    var(vr::LANE, "lane", Int32, Input, Discrete, Slots, None, "0", "The agent's lane id.",
        agent!(Int32, lane, access::any)),
    var(vr::FLAGS, "flags", UInt32, Input, Discrete, Slots, None, "0",
        "Agent flags: 1 CONTROLLED (mrldm answers for it), 2 MERGING (changing onto the main road).",
        agent!(UInt32, flags, access::any)),
    var(vr::PROFILE, "profile", UInt32, Input, Discrete, Slots, None, "0",
        "Driver profile index in the configuration.",
        agent!(UInt32, profile, access::any)),
    var(vr::S, "s", Float64, Input, Continuous, Slots, M, "0", "Front-bumper position along the road.",
        agent!(Float64, s_m, access::finite)),
    var(vr::D, "d", Float64, Input, Continuous, Slots, M, "0", "Lateral position of the vehicle centre.",
        agent!(Float64, d_m, access::finite)),
    var(vr::V, "v", Float64, Input, Continuous, Slots, MPS, "0", "Speed along the road (>= 0).",
        agent!(Float64, v_mps, access::finite)),
    var(vr::A, "a", Float64, Input, Continuous, Slots, MPS2, "0", "Current acceleration (informational).",
        agent!(Float64, a_mps2, access::finite)),
    var(vr::LENGTH, "length", Float64, Input, Discrete, Slots, M, "4.5", "Vehicle length (> 0).",
        agent!(Float64, length_m, access::finite)),
    var(vr::WIDTH, "width", Float64, Input, Discrete, Slots, M, "1.8", "Vehicle width (> 0).",
        agent!(Float64, width_m, access::finite)),
    var(vr::ACCELERATION, "acceleration", Float64, Output, Discrete, Slots, MPS2, "0",
        "Acceleration to apply until the next communication point (controlled slots; the IDM fallback when not answered; 0 for slots not served).",
        output!(Float64, acceleration)),
    var(vr::DECISION, "decision", Kind::Enum(EnumType::Decision), Output, Discrete, Slots, None, "0",
        "The lag decision in force (none when the agent is not a lag).",
        output!(Int64, decision)),
    var(vr::P_YIELD_BEHIND, "p_yield_behind", Float64, Output, Discrete, Slots, None, "0", "Probability of yield behind.",
        output!(Float64, probabilities[0])),
    var(vr::P_YIELD_AHEAD, "p_yield_ahead", Float64, Output, Discrete, Slots, None, "0", "Probability of yield ahead.",
        output!(Float64, probabilities[1])),
    var(vr::P_BLOCK, "p_block", Float64, Output, Discrete, Slots, None, "0", "Probability of block.",
        output!(Float64, probabilities[2])),
    var(vr::P_DO_NOTHING, "p_do_nothing", Float64, Output, Discrete, Slots, None, "0", "Probability of do nothing.",
        output!(Float64, probabilities[3])),
    var(vr::STATUS, "status", Kind::Enum(EnumType::AgentStatus), Output, Discrete, Slots, None, "-1",
        "The slot's status: the wire's agent status, fallback when a controlled slot got no answer, not_served for slots not controlled or unused.",
        output!(Int64, status)),
    var(vr::MERGER_ID, "merger_id", UInt64, Output, Discrete, Slots, None, "18446744073709551615",
        "Id of the merger the agent lags, or 18446744073709551615.",
        output!(UInt64, merger_id)),
    var(vr::STEP_STATUS, "step_status", Kind::Enum(EnumType::StepStatus), Output, Discrete, Scalar, None, "0",
        "What the last step did: ok, held (the service held the snapshot: see snapshot_status), or why it fell back to IDM.",
        scalar!(Int64, |i: &Instance| i.step_status as i64)),
    var(vr::SNAPSHOT_STATUS, "snapshot_status", UInt32, Output, Discrete, Scalar, None, "0",
        "The response's snapshot status bits (wire/README.md; 0 when all is well).",
        scalar!(UInt32, |i: &Instance| i.snapshot_status)),
    var(vr::AGENTS_ANSWERED, "agents_answered", UInt32, Output, Discrete, Scalar, None, "0",
        "Controlled agents the model answered in the last step.",
        scalar!(UInt32, |i: &Instance| i.agents_answered)),
    var(vr::COMPUTE_TIME, "compute_time", Float64, Output, Discrete, Scalar, S, "0",
        "The model's compute time of the last step (the service's, in service mode).",
        scalar!(Float64, |i: &Instance| i.compute_time_s)),
    var(vr::STEP_TIME, "step_time", Float64, Output, Discrete, Scalar, S, "0",
        "Wall time of the last fmi3DoStep, round trip included.",
        scalar!(Float64, |i: &Instance| i.step_time_s)),
    var(vr::FALLBACK_STEPS, "fallback_steps", UInt64, Output, Discrete, Scalar, None, "0",
        "Steps since initialisation that fell back to IDM.",
        scalar!(UInt64, |i: &Instance| i.fallback_steps)),
];

/// The variable with value reference `vr`.
pub fn variable(vr: u32) -> Option<&'static Variable> {
    VARIABLES.iter().find(|v| v.vr == vr)
}

impl Variable {
    /// Its number of values with `capacity` slots.
    pub fn len(&self, capacity: usize) -> usize {
        match self.shape {
            Shape::Scalar => 1,
            Shape::Lanes => MAX_LANES,
            Shape::Slots => capacity,
        }
    }

    /// Whether it holds no values (never: every variable holds at least one).
    pub fn is_empty(&self, capacity: usize) -> bool {
        self.len(capacity) == 0
    }
}

/// The declared Float64 type of variables in `unit`.
fn unit_type(unit: &str) -> &'static str {
    match unit {
        "m" => "Length",
        "m/s" => "Velocity",
        "m/s2" => "Acceleration",
        "s" => "Time",
        other => unreachable!("no declared type for unit {other}"),
    }
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// `UnitDefinitions` and `TypeDefinitions`: the units, their Float64
/// types and the enumerations.
fn definitions(x: &mut String) {
    x.push_str("  <UnitDefinitions>\n");
    for (unit, m, s) in [("m", 1, 0), ("m/s", 1, -1), ("m/s2", 1, -2), ("s", 0, 1)] {
        let mut base = String::new();
        if m != 0 {
            let _ = write!(base, r#" m="{m}""#);
        }
        if s != 0 {
            let _ = write!(base, r#" s="{s}""#);
        }
        let _ = writeln!(x, r#"    <Unit name="{unit}"><BaseUnit{base}/></Unit>"#);
    }
    x.push_str("  </UnitDefinitions>\n  <TypeDefinitions>\n");
    for unit in ["m", "m/s", "m/s2", "s"] {
        let _ = writeln!(x, r#"    <Float64Type name="{}" unit="{unit}"/>"#, unit_type(unit));
    }
    for t in [EnumType::Mode, EnumType::LaneKind, EnumType::Decision, EnumType::AgentStatus, EnumType::StepStatus] {
        let _ = writeln!(x, r#"    <EnumerationType name="{}">"#, t.name());
        for (name, value) in t.items() {
            let _ = writeln!(x, r#"      <Item name="{name}" value="{value}"/>"#);
        }
        x.push_str("    </EnumerationType>\n");
    }
    x.push_str("  </TypeDefinitions>\n");
}

/// One variable's element of `ModelVariables`.
fn model_variable(x: &mut String, v: &Variable, capacity: usize) {
    let element = match v.kind {
        Kind::Enum(_) => "Enumeration",
        k => k.api(),
    };
    let causality = match v.causality {
        Causality::Independent => "independent",
        Causality::StructuralParameter => "structuralParameter",
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
    };
    let variability = match v.variability {
        Variability::Fixed => "fixed",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    };
    let _ = write!(
        x,
        r#"    <{element} name="{}" valueReference="{}" causality="{causality}" variability="{variability}" description="{}""#,
        v.name,
        v.vr,
        escape(v.description)
    );
    if let Kind::Enum(t) = v.kind {
        let _ = write!(x, r#" declaredType="{}""#, t.name());
    }
    // Units through declared types (every importer reads those; some
    // do not accept a unit attribute on the variable itself).
    if let Some(u) = v.unit {
        let _ = write!(x, r#" declaredType="{}""#, unit_type(u));
    }
    if v.vr == vr::CAPACITY {
        let _ = write!(x, r#" min="1" max="{MAX_CAPACITY}""#);
    }
    match v.causality {
        Causality::Independent => {}
        Causality::Output => x.push_str(r#" initial="exact""#),
        _ => {}
    }
    let n = v.len(capacity);
    let starts = if v.causality == Causality::Independent {
        String::new()
    } else if v.vr == vr::CAPACITY {
        capacity.to_string()
    } else {
        vec![v.start; n].join(" ")
    };
    if v.kind == Kind::String {
        if v.shape == Shape::Scalar {
            let _ = write!(x, r#"><Start value="{}"/></{element}>"#, escape(&starts));
            x.push('\n');
            return;
        }
    } else if v.causality != Causality::Independent {
        let _ = write!(x, r#" start="{starts}""#);
    }
    match v.shape {
        Shape::Scalar => x.push_str("/>\n"),
        Shape::Lanes => {
            let _ = writeln!(x, r#"><Dimension start="{MAX_LANES}"/></{element}>"#);
        }
        Shape::Slots => {
            let _ = writeln!(x, r#"><Dimension valueReference="{}"/></{element}>"#, vr::CAPACITY);
        }
    }
}

/// `modelDescription.xml` for `capacity` slots (the default of the
/// structural parameter: array start values have that many elements).
pub fn model_description(capacity: usize) -> String {
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="mrldm" instantiationToken="{}" description="MR-LDM lag-vehicle decisions and MR-IDM accelerations for the cars around a merging vehicle" version="{}" generationTool="mrldm-fmu-pack" variableNamingConvention="flat">"#,
        INSTANTIATION_TOKEN,
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="false" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" hasEventMode="false" canReturnEarlyAfterIntermediateUpdate="false" providesIntermediateUpdate="false" needsExecutionTool="false" canBeInstantiatedOnlyOncePerProcess="false"/>"#
    );
    definitions(&mut x);
    x.push_str(
        "  <LogCategories>\n    <Category name=\"logStatusError\" description=\"Refused calls and failures.\"/>\n    <Category name=\"logStatusWarning\" description=\"Steps that fell back to IDM, and why.\"/>\n    <Category name=\"logEvents\" description=\"Connection and configuration.\"/>\n  </LogCategories>\n",
    );
    let _ = writeln!(x, r#"  <DefaultExperiment startTime="0" stopTime="60" stepSize="0.05"/>"#);
    x.push_str("  <ModelVariables>\n");
    for v in VARIABLES {
        model_variable(&mut x, v, capacity);
    }
    x.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    for v in VARIABLES.iter().filter(|v| v.causality == Causality::Output) {
        let _ = writeln!(x, r#"    <Output valueReference="{}"/>"#, v.vr);
    }
    x.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    x
}

/// The variables as a Markdown table (name, value reference, type,
/// causality, shape, unit, description), for the documentation.
pub fn markdown_table() -> String {
    let mut t = String::from(
        "| name | vr | type | causality | size | unit | description |\n| --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for v in VARIABLES {
        let kind = match v.kind {
            Kind::Enum(e) => e.name().to_string(),
            k => k.api().to_string(),
        };
        let causality = format!("{:?}", v.causality);
        let size = match v.shape {
            Shape::Scalar => "1".to_string(),
            Shape::Lanes => MAX_LANES.to_string(),
            Shape::Slots => "capacity".to_string(),
        };
        let _ = writeln!(
            t,
            "| `{}` | {} | {kind} | {causality} | {size} | {} | {} |",
            v.name,
            v.vr,
            v.unit.unwrap_or(""),
            v.description
        );
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_accessors_agree_with_the_types_and_causalities() {
        for v in VARIABLES {
            assert_eq!(v.access.api(), v.kind.api(), "{}", v.name);
            let settable = !matches!(v.causality, Causality::Output | Causality::Independent);
            assert_eq!(v.access.settable(), settable, "{}", v.name);
        }
    }

    #[test]
    fn value_references_and_names_are_unique() {
        for (i, a) in VARIABLES.iter().enumerate() {
            for b in &VARIABLES[i + 1..] {
                assert_ne!(a.vr, b.vr, "{} and {}", a.name, b.name);
                assert_ne!(a.name, b.name);
            }
        }
    }

    #[test]
    fn contains_agrees_with_the_items() {
        for t in [EnumType::Mode, EnumType::LaneKind, EnumType::Decision, EnumType::AgentStatus, EnumType::StepStatus] {
            for value in -3..20 {
                assert_eq!(t.contains(value), t.items().iter().any(|(_, v)| *v == value), "{} {value}", t.name());
            }
        }
    }

    #[test]
    fn enumeration_starts_are_items() {
        for v in VARIABLES {
            if let Kind::Enum(t) = v.kind {
                let start: i64 = v.start.parse().unwrap();
                assert!(t.contains(start), "{} starts at {start}, not an item of {}", v.name, t.name());
            }
        }
    }

    #[test]
    fn the_model_description_has_one_element_per_variable() {
        let xml = model_description(4);
        assert_eq!(
            xml.matches("valueReference=\"").count() - VARIABLES.iter().filter(|v| v.shape == Shape::Slots).count(),
            VARIABLES.len() + VARIABLES.iter().filter(|v| v.causality == Causality::Output).count()
        );
        assert!(xml.contains(r#"name="s" valueReference="25""#));
        assert!(xml.contains(r#"start="0 0 0 0""#));
    }
}
