//! The wire contract between `mrldm serve` and its hosts: the types that
//! cross from a host to the service and back, their codes and their layout,
//! and [`Transport`], what a host needs of its connection whatever carries
//! it. `wire/README.md` documents every field.
//!
//! This crate is the contract only: no transport, no I/O, no model; its
//! structs as bytes ([`bytes`]: the one encoding, which zenoh carries and
//! the engine compares roads by). It may depend on small crates for bit
//! sets, enums and errors; the transports (`mrldm-shm`, `mrldm-zenoh`) and
//! the engine build on it.
//!
//! ```
//! // A host refuses a service that speaks another protocol.
//! assert!(mrldm_wire::compatible(mrldm_wire::PROTOCOL_VERSION));
//! assert!(!mrldm_wire::compatible(mrldm_wire::PROTOCOL_VERSION + 1));
//! ```

#![warn(missing_docs)]

pub mod bytes;
mod error;
mod meet;
pub mod transport;

pub use error::{StepError, TransportError};
pub use meet::{check_prefix, InvalidPrefix, InvalidWaitMode, WaitMode, MAX_PREFIX_LEN};
pub use transport::{Answer, Transport};

/// True when a peer announcing `version` speaks this crate's protocol.
pub fn compatible(version: u32) -> bool {
    version == PROTOCOL_VERSION
}

use serde::{Deserialize, Serialize};

/// Version of the wire protocol. Bumped on every change of a shared layout
/// or of the meaning of a field.
pub const PROTOCOL_VERSION: u32 = 2;

/// Most lanes a road description carries: main lanes, ramps and auxiliary
/// lanes together (for example 8 main lanes and 24 ramps).
pub const MAX_LANES: usize = 32;

/// The id mrldm's own hosts give their first ramp or auxiliary lane (the
/// next ones get 101, 102, ...; main lanes are numbered from 0). A host may
/// use any ids; these are a convention, so that logs and files of
/// different hosts read alike.
pub const FIRST_RAMP_LANE_ID: i32 = 100;

/// Lane kinds ([`Lane::kind`]).
#[repr(u32)]
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, strum::FromRepr, strum::IntoStaticStr, strum::EnumIter, strum::EnumCount,
)]
#[strum(serialize_all = "snake_case")]
pub enum LaneKind {
    /// A main (through) lane.
    Main = 0,
    /// An on-ramp: an acceleration lane beside its main lane from
    /// [`Lane::start_s_m`] to [`Lane::end_s_m`], or a ramp that joins at a
    /// junction (start and end at the merge point). Its vehicles must merge
    /// before its end.
    Ramp = 1,
    /// An auxiliary lane from [`Lane::start_s_m`] to [`Lane::end_s_m`], entered
    /// from an on-ramp and left either into its main lane (its merging
    /// vehicles are served as on a ramp) or by the off-ramp at its end (its
    /// other vehicles drive on): the lane of a weave.
    Auxiliary = 2,
}

impl LaneKind {
    /// True for the lanes whose vehicles merge into a main lane (ramps and
    /// auxiliary lanes).
    pub const fn merges(self) -> bool {
        matches!(self, LaneKind::Ramp | LaneKind::Auxiliary)
    }
}

bitflags::bitflags! {
    /// Agent flags ([`AgentState::flags`]). An agent with a bit set that is
    /// not defined here is refused ([`AgentStatus::InvalidFlags`]).
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
    pub struct AgentFlags: u32 {
        /// The service computes this agent's acceleration. Without it the agent
        /// is external (the ego, a replayed vehicle): seen by others, not answered.
        const CONTROLLED = 1 << 0;
        /// The agent is merging: on a ramp wanting the main lane, or changing
        /// lanes into it.
        const MERGING = 1 << 1;
    }
}

/// Decisions ([`AgentCommand::decision`]).
#[repr(u32)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    Default,
    strum::FromRepr,
    strum::IntoStaticStr,
    strum::EnumString,
    strum::Display,
    strum::EnumIter,
    strum::EnumCount,
    Serialize,
    Deserialize,
)]
#[strum(serialize_all = "snake_case")]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    /// Not a lag this step: plain car-following.
    #[default]
    None = 0,
    /// Yield behind the merger.
    YieldBehind = 1,
    /// Yield ahead of the merger.
    YieldAhead = 2,
    /// Block the merger.
    Block = 3,
    /// Do nothing.
    DoNothing = 4,
}

/// Per-agent statuses ([`AgentCommand::status`]). Anything but `Ok` means the
/// acceleration is a fallback (see `wire/README.md`); codes may be added
/// within a protocol version, so treat an unknown code as not `Ok`.
#[repr(u32)]
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    Default,
    strum::FromRepr,
    strum::IntoStaticStr,
    strum::EnumString,
    strum::Display,
    strum::EnumIter,
    strum::EnumCount,
)]
#[strum(serialize_all = "snake_case")]
pub enum AgentStatus {
    /// Computed by the model.
    #[default]
    Ok = 0,
    /// The model could not be applied (an internal error); fallback used.
    Fallback = 1,
    /// A field of the agent is NaN or infinite.
    NonFinite = 2,
    /// The agent's speed is negative.
    NegativeSpeed = 3,
    /// Another agent earlier in the snapshot has the same id.
    DuplicateId = 4,
    /// The agent's lane is not in the road description.
    UnknownLane = 5,
    /// The agent's driver profile index is not configured; the first
    /// (default) profile was used.
    UnknownProfile = 6,
    /// Length or width not positive.
    InvalidSize = 7,
    /// The id is [`RESERVED_ID`], which means "no agent" on the wire.
    ReservedId = 8,
    /// A flag bit this protocol does not define is set, or `reserved` is not 0.
    InvalidFlags = 9,
    /// `MERGING` is set on a vehicle in a main lane: lane changes between main
    /// lanes are not modelled. The agent is served as a plain car-follower
    /// (IDM), occupies every lane it overlaps, and gets no lag.
    MainLaneMerge = 10,
}

/// Number of agent status codes (one past the largest).
pub const AGENT_STATUS_COUNT: usize = <AgentStatus as strum::EnumCount>::COUNT;

bitflags::bitflags! {
    /// Snapshot statuses ([`ResponseHeader::status`]); empty is OK.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
    pub struct SnapshotStatus: u32 {
        /// `time_s` is earlier than the previous advancing snapshot's: held.
        const TIME_BACKWARDS = 1 << 0;
        /// `sequence` is not greater than the previous advancing snapshot's: held.
        const REPEATED_SEQUENCE = 1 << 1;
        /// More agents than the service's capacity: the first `capacity` were
        /// served, the rest dropped (`dropped_agents`).
        const OVER_CAPACITY = 1 << 2;
        /// A bad `dt_s` or `time_s`: held.
        const INVALID_HEADER = 1 << 3;
        /// `protocol_version` differs from the service's: nothing was computed.
        const PROTOCOL_MISMATCH = 1 << 4;
        /// At least one agent had a non-OK status (`invalid_agents` counts them).
        const AGENT_FAULTS = 1 << 5;
        /// The sample claims more agents than the shared memory it lies in
        /// holds (iceoryx2's element count was overwritten): nothing was
        /// read, no commands; held.
        const INVALID_LENGTH = 1 << 6;
        /// The road description breaks a rule of the wire (a bad lane, a
        /// ramp into no main lane, overlapping ramps, ...): held; the
        /// service logs which lane and why, and hosts can check their road
        /// beforehand.
        const INVALID_ROAD = 1 << 7;
    }
}

impl SnapshotStatus {
    /// The statuses of a held snapshot: the decisions in force were
    /// answered, nothing advanced (a host may treat the answer as refused).
    pub const HELD: SnapshotStatus = SnapshotStatus::TIME_BACKWARDS
        .union(SnapshotStatus::REPEATED_SEQUENCE)
        .union(SnapshotStatus::INVALID_HEADER)
        .union(SnapshotStatus::PROTOCOL_MISMATCH)
        .union(SnapshotStatus::INVALID_LENGTH)
        .union(SnapshotStatus::INVALID_ROAD);
}

/// The wire value of a code, and the code of a wire value.
macro_rules! wire_code {
    ($t:ty) => {
        impl From<$t> for u32 {
            fn from(code: $t) -> u32 {
                code as u32
            }
        }

        impl TryFrom<u32> for $t {
            type Error = UnknownCode;
            fn try_from(value: u32) -> Result<Self, UnknownCode> {
                <$t>::from_repr(value).ok_or(UnknownCode { kind: stringify!($t), value })
            }
        }

        impl $t {
            /// The wire value.
            pub const fn code(self) -> u32 {
                self as u32
            }

            /// The name logs, files and command lines use.
            pub fn name(self) -> &'static str {
                self.into()
            }
        }
    };
}
wire_code!(LaneKind);
wire_code!(Decision);
wire_code!(AgentStatus);

/// A wire value that is not a code of its kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{value} is not a {kind} code")]
pub struct UnknownCode {
    /// The kind of code.
    pub kind: &'static str,
    /// The value.
    pub value: u32,
}

impl SnapshotStatus {
    /// The names of the set bits, lowest first (`TIME_BACKWARDS`, ...).
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        self.iter_names().map(|(name, _)| name)
    }
}

/// One lane of the road description.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Lane {
    /// The id agents refer to in [`AgentState::lane`].
    pub id: i32,
    /// [`LaneKind`]: main, ramp or auxiliary.
    pub kind: u32,
    /// For a ramp or an auxiliary lane: the id of the main lane it merges
    /// into; -1 for a main lane.
    pub merges_into: i32,
    /// Padding, 0.
    pub reserved: u32,
    /// Lateral position of the lane centre, m.
    pub center_d_m: f64,
    /// Lane width, m.
    pub width_m: f64,
    /// For a ramp or an auxiliary lane: where it begins beside its main
    /// lane, m. 0 for a main lane.
    pub start_s_m: f64,
    /// For a ramp or an auxiliary lane: where it ends, m (no earlier than
    /// `start_s_m`). 0 for a main lane.
    pub end_s_m: f64,
}

impl Lane {
    /// A main (through) lane.
    pub fn main(id: i32, center_d_m: f64, width_m: f64) -> Self {
        Self {
            id,
            kind: LaneKind::Main.code(),
            merges_into: -1,
            reserved: 0,
            center_d_m,
            width_m,
            start_s_m: 0.0,
            end_s_m: 0.0,
        }
    }

    /// An on-ramp merging into main lane `merges_into`, beside it from
    /// `start_s_m` to `end_s_m`.
    pub fn ramp(id: i32, merges_into: i32, center_d_m: f64, width_m: f64, start_s_m: f64, end_s_m: f64) -> Self {
        Self { id, kind: LaneKind::Ramp.code(), merges_into, reserved: 0, center_d_m, width_m, start_s_m, end_s_m }
    }

    /// An auxiliary lane (a weave's) beside main lane `merges_into` from
    /// `start_s_m` to `end_s_m`.
    pub fn auxiliary(id: i32, merges_into: i32, center_d_m: f64, width_m: f64, start_s_m: f64, end_s_m: f64) -> Self {
        Self {
            kind: LaneKind::Auxiliary.code(),
            ..Self::ramp(id, merges_into, center_d_m, width_m, start_s_m, end_s_m)
        }
    }
}

/// The user header of a scene snapshot (host -> service).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct SnapshotHeader {
    /// Must equal [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// Number of valid entries in `lanes`.
    pub lane_count: u32,
    /// Identifies one host run; a new value resets the service's per-agent
    /// state and its sequence and time checks.
    pub session: u64,
    /// Increases by one per step; answered in [`ResponseHeader::sequence`].
    pub sequence: u64,
    /// Simulation time, s.
    pub time_s: f64,
    /// Step length, s (> 0): how far decision windows advance.
    pub dt_s: f64,
    /// The road: the first `lane_count` entries are valid.
    pub lanes: [Lane; MAX_LANES],
}

/// One agent of a snapshot (host -> service).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct AgentState {
    /// Unique per agent for as long as it exists.
    pub id: u64,
    /// Lane id from the road description.
    pub lane: i32,
    /// [`AgentFlags`] bits.
    pub flags: u32,
    /// Index of the driver profile in the service's configuration.
    pub profile: u32,
    /// Padding, 0.
    pub reserved: u32,
    /// Front-bumper position along the road, m.
    pub s_m: f64,
    /// Lateral position of the vehicle centre, m.
    pub d_m: f64,
    /// Speed along the road, m/s (>= 0).
    pub v_mps: f64,
    /// Current acceleration, m/s^2 (informational).
    pub a_mps2: f64,
    /// Vehicle length, m (> 0).
    pub length_m: f64,
    /// Vehicle width, m (> 0).
    pub width_m: f64,
}

/// The user header of a response (service -> host).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct ResponseHeader {
    /// The service's [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// [`SnapshotStatus`] bits.
    pub status: u32,
    /// The session of the snapshot answered.
    pub session: u64,
    /// The sequence number of the snapshot answered.
    pub sequence: u64,
    /// The service's compute time for this step, ns (receive to send).
    pub compute_ns: u64,
    /// The service's capacity (most agents per snapshot).
    pub capacity: u32,
    /// Number of [`AgentCommand`]s (controlled agents served).
    pub agent_count: u32,
    /// Agents with a non-OK status, controlled or not.
    pub invalid_agents: u32,
    /// Agents beyond capacity, not served.
    pub dropped_agents: u32,
}

/// The service's answer for one controlled agent, in snapshot order.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct AgentCommand {
    /// The agent's id.
    pub id: u64,
    /// Acceleration to apply until the next step, m/s^2.
    pub accel_mps2: f64,
    /// Decision probabilities `[yield behind, yield ahead, block, do
    /// nothing]`; all 0 when `decision` is `NONE`.
    pub probabilities: [f64; 4],
    /// The [`Decision`] in force.
    pub decision: u32,
    /// The [`AgentStatus`].
    pub status: u32,
    /// Id of the merger this agent lags, or `u64::MAX`.
    pub merger_id: u64,
}

impl Lane {
    /// Its kind, if `kind` is a known code.
    pub fn lane_kind(&self) -> Option<LaneKind> {
        LaneKind::from_repr(self.kind)
    }
}

impl AgentState {
    /// Agent `id` on `lane`, front bumper at `s_m`, driving at `v_mps`: a
    /// 4.5 m by 1.8 m car at the road's centre line (`d_m` 0), no flags,
    /// profile 0, not accelerating. The `with_` methods set the rest.
    pub const fn new(id: u64, lane: i32, s_m: f64, v_mps: f64) -> Self {
        Self {
            id,
            lane,
            flags: 0,
            profile: 0,
            reserved: 0,
            s_m,
            d_m: 0.0,
            v_mps,
            a_mps2: 0.0,
            length_m: 4.5,
            width_m: 1.8,
        }
    }

    /// This agent with `flags` (controlled, merging).
    pub const fn with_flags(self, flags: AgentFlags) -> Self {
        Self { flags: flags.bits(), ..self }
    }

    /// This agent with driver profile `profile`.
    pub const fn with_profile(self, profile: u32) -> Self {
        Self { profile, ..self }
    }

    /// This agent at lateral position `d_m`.
    pub const fn with_d(self, d_m: f64) -> Self {
        Self { d_m, ..self }
    }

    /// This agent `length_m` long and `width_m` wide.
    pub const fn with_size(self, length_m: f64, width_m: f64) -> Self {
        Self { length_m, width_m, ..self }
    }

    /// Its flags, unknown bits kept.
    pub fn agent_flags(&self) -> AgentFlags {
        AgentFlags::from_bits_retain(self.flags)
    }
}

impl ResponseHeader {
    /// Its snapshot status bits, unknown bits kept.
    pub fn status_bits(&self) -> SnapshotStatus {
        SnapshotStatus::from_bits_retain(self.status)
    }
}

impl Decision {
    /// The colour every mrldm picture gives this decision (the plots,
    /// sumo-gui, highway-env's rendering): the Okabe-Ito palette, which
    /// colour-blind readers can tell apart; grey for no decision.
    pub const fn rgb(self) -> [u8; 3] {
        match self {
            Decision::YieldBehind => [0, 114, 178],
            Decision::YieldAhead => [0, 158, 115],
            Decision::Block => [213, 94, 0],
            Decision::DoNothing => [230, 159, 0],
            Decision::None => [190, 190, 190],
        }
    }
}

impl AgentCommand {
    /// Its decision, if `decision` is a known code.
    pub fn decision_kind(&self) -> Option<Decision> {
        Decision::from_repr(self.decision)
    }

    /// Its status, if `status` is a known code.
    pub fn agent_status(&self) -> Option<AgentStatus> {
        AgentStatus::from_repr(self.status)
    }
}

/// `merger_id` when the agent lags no merger.
pub const NO_MERGER: u64 = u64::MAX;

/// The one agent id a host may not use: it is [`NO_MERGER`] on the wire.
pub const RESERVED_ID: u64 = NO_MERGER;

// Layout checks: the sizes and offsets wire/README.md documents. A change
// here is a protocol change: bump PROTOCOL_VERSION and the README.
const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert!(size_of::<Lane>() == 48 && align_of::<Lane>() == 8);
    assert!(offset_of!(Lane, center_d_m) == 16 && offset_of!(Lane, width_m) == 24);
    assert!(offset_of!(Lane, start_s_m) == 32 && offset_of!(Lane, end_s_m) == 40);
    assert!(size_of::<SnapshotHeader>() == 40 + 48 * MAX_LANES && align_of::<SnapshotHeader>() == 8);
    assert!(offset_of!(SnapshotHeader, session) == 8 && offset_of!(SnapshotHeader, sequence) == 16);
    assert!(offset_of!(SnapshotHeader, time_s) == 24 && offset_of!(SnapshotHeader, dt_s) == 32);
    assert!(offset_of!(SnapshotHeader, lanes) == 40);
    assert!(size_of::<AgentState>() == 72 && align_of::<AgentState>() == 8);
    assert!(offset_of!(AgentState, lane) == 8 && offset_of!(AgentState, flags) == 12);
    assert!(offset_of!(AgentState, profile) == 16 && offset_of!(AgentState, s_m) == 24);
    assert!(offset_of!(AgentState, d_m) == 32 && offset_of!(AgentState, v_mps) == 40);
    assert!(offset_of!(AgentState, a_mps2) == 48 && offset_of!(AgentState, length_m) == 56);
    assert!(offset_of!(AgentState, width_m) == 64);
    assert!(size_of::<ResponseHeader>() == 48 && align_of::<ResponseHeader>() == 8);
    assert!(offset_of!(ResponseHeader, session) == 8 && offset_of!(ResponseHeader, sequence) == 16);
    assert!(offset_of!(ResponseHeader, compute_ns) == 24 && offset_of!(ResponseHeader, capacity) == 32);
    assert!(offset_of!(ResponseHeader, agent_count) == 36 && offset_of!(ResponseHeader, invalid_agents) == 40);
    assert!(offset_of!(ResponseHeader, dropped_agents) == 44);
    assert!(size_of::<AgentCommand>() == 64 && align_of::<AgentCommand>() == 8);
    assert!(offset_of!(AgentCommand, accel_mps2) == 8 && offset_of!(AgentCommand, probabilities) == 16);
    assert!(offset_of!(AgentCommand, decision) == 48 && offset_of!(AgentCommand, status) == 52);
    assert!(offset_of!(AgentCommand, merger_id) == 56);
};

/// Sizes and offsets of every field, by name, for cross-language checks
/// (the Python and C host kits assert theirs against this list).
pub fn layout() -> Vec<(&'static str, usize, usize)> {
    use core::mem::{offset_of, size_of};
    macro_rules! fields {
        ($t:ty: $($f:ident),*) => {
            vec![(stringify!($t), 0, size_of::<$t>()), $((concat!(stringify!($t), ".", stringify!($f)), offset_of!($t, $f), 0)),*]
        };
    }
    let mut out = fields!(Lane: id, kind, merges_into, reserved, center_d_m, width_m, start_s_m, end_s_m);
    out.extend(fields!(SnapshotHeader: protocol_version, lane_count, session, sequence, time_s, dt_s, lanes));
    out.extend(fields!(AgentState: id, lane, flags, profile, reserved, s_m, d_m, v_mps, a_mps2, length_m, width_m));
    out.extend(fields!(ResponseHeader: protocol_version, status, session, sequence, compute_ns, capacity, agent_count, invalid_agents, dropped_agents));
    out.extend(fields!(AgentCommand: id, accel_mps2, probabilities, decision, status, merger_id));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_agent_is_built_field_by_field() {
        let a = AgentState::new(7, 1, 30.0, 22.0)
            .with_flags(AgentFlags::CONTROLLED | AgentFlags::MERGING)
            .with_profile(2)
            .with_d(-3.5)
            .with_size(4.8, 1.9);
        let want = AgentState {
            id: 7,
            lane: 1,
            flags: 3,
            profile: 2,
            s_m: 30.0,
            d_m: -3.5,
            v_mps: 22.0,
            length_m: 4.8,
            width_m: 1.9,
            ..AgentState::default()
        };
        assert_eq!(a, want);
        assert_eq!((AgentState::new(1, 0, 0.0, 0.0).length_m, AgentState::new(1, 0, 0.0, 0.0).width_m), (4.5, 1.8));
    }

    #[test]
    fn codes_round_trip_and_names_are_unique() {
        use strum::{EnumCount, IntoEnumIterator};
        for d in Decision::iter() {
            assert_eq!(Decision::try_from(d.code()), Ok(d));
            assert_eq!(d.name().parse::<Decision>(), Ok(d));
        }
        for s in AgentStatus::iter() {
            assert_eq!(AgentStatus::try_from(u32::from(s)), Ok(s));
        }
        assert_eq!(AgentStatus::try_from(AgentStatus::COUNT as u32).unwrap_err().value, AgentStatus::COUNT as u32);
        let names: std::collections::BTreeSet<&str> = AgentStatus::iter().map(AgentStatus::name).collect();
        assert_eq!(names.len(), AgentStatus::COUNT);
        assert_eq!(Decision::YieldBehind.name(), "yield_behind");
        let bits = SnapshotStatus::OVER_CAPACITY | SnapshotStatus::AGENT_FAULTS;
        assert_eq!(bits.names().collect::<Vec<_>>(), ["OVER_CAPACITY", "AGENT_FAULTS"]);
        assert_eq!(SnapshotStatus::all().names().count(), 8);
    }

    #[test]
    fn layout_lists_every_type() {
        let l = layout();
        for (name, size) in
            [("Lane", 48), ("SnapshotHeader", 1576), ("AgentState", 72), ("ResponseHeader", 48), ("AgentCommand", 64)]
        {
            assert!(l.contains(&(name, 0, size)), "{name}");
        }
        assert!(l.contains(&("AgentState.v_mps", 40, 0)));
    }
}
