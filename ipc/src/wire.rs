//! The wire types, their codes, and compile-time layout checks.
//!
//! Every type is `#[repr(C)]` with explicit padding fields, so that its
//! layout is the same in C, C++ and Python (ctypes) without compiler
//! padding rules; `ipc/README.md` gives every size and offset.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Version of the wire protocol. Bumped on every change of a shared layout
/// or of the meaning of a field.
pub const PROTOCOL_VERSION: u32 = 1;

/// Most lanes a road description carries.
pub const MAX_LANES: usize = 8;

/// Lane kinds ([`Lane::kind`]).
pub mod lane_kind {
    /// A main (through) lane.
    pub const MAIN: u32 = 0;
    /// An on-ramp or acceleration lane that ends at [`super::Lane::end_s_m`].
    pub const RAMP: u32 = 1;
}

/// Agent flags ([`AgentState::flags`]), a bit set.
pub mod agent_flags {
    /// The service computes this agent's acceleration. Without it the agent
    /// is external (the ego, a replayed vehicle): seen by others, not answered.
    pub const CONTROLLED: u32 = 1 << 0;
    /// The agent is merging: on a ramp wanting the main lane, or changing
    /// lanes into it.
    pub const MERGING: u32 = 1 << 1;
    /// Every bit this protocol version defines; an agent with any other bit
    /// set is refused ([`super::agent_status::INVALID_FLAGS`]).
    pub const KNOWN: u32 = CONTROLLED | MERGING;
}

/// Decisions ([`AgentCommand::decision`]).
pub mod decision {
    /// Not a lag this step: plain car-following.
    pub const NONE: u32 = 0;
    /// Yield behind the merger.
    pub const YIELD_BEHIND: u32 = 1;
    /// Yield ahead of the merger.
    pub const YIELD_AHEAD: u32 = 2;
    /// Block the merger.
    pub const BLOCK: u32 = 3;
    /// Do nothing.
    pub const DO_NOTHING: u32 = 4;
}

/// Per-agent statuses ([`AgentCommand::status`]). Anything but `OK` means the
/// acceleration is the safe fallback (see `ipc/README.md`).
pub mod agent_status {
    /// Computed by the model.
    pub const OK: u32 = 0;
    /// The model could not be applied (an internal error); fallback used.
    pub const FALLBACK: u32 = 1;
    /// A field of the agent is NaN or infinite.
    pub const NON_FINITE: u32 = 2;
    /// The agent's speed is negative.
    pub const NEGATIVE_SPEED: u32 = 3;
    /// Another agent earlier in the snapshot has the same id.
    pub const DUPLICATE_ID: u32 = 4;
    /// The agent's lane is not in the road description.
    pub const UNKNOWN_LANE: u32 = 5;
    /// The agent's driver profile index is not configured; the first
    /// (default) profile was used.
    pub const UNKNOWN_PROFILE: u32 = 6;
    /// Length or width not positive.
    pub const INVALID_SIZE: u32 = 7;
    /// The id is [`super::RESERVED_ID`], which means "no agent" on the wire.
    pub const RESERVED_ID: u32 = 8;
    /// A flag bit this protocol does not define is set, or `reserved` is not 0.
    pub const INVALID_FLAGS: u32 = 9;
    /// `MERGING` is set on a vehicle in a main lane: lane changes between main
    /// lanes are not modelled. The agent is served as a plain car-follower
    /// (IDM), occupies every lane it overlaps, and gets no lag.
    pub const MAIN_LANE_MERGE: u32 = 10;
    /// Number of agent status codes (one past the largest).
    pub const COUNT: usize = 11;

    /// The name of a status code, as logs and tools print it.
    pub fn name(code: u32) -> &'static str {
        const NAMES: [&str; COUNT] = [
            "ok",
            "fallback",
            "non_finite",
            "negative_speed",
            "duplicate_id",
            "unknown_lane",
            "unknown_profile",
            "invalid_size",
            "reserved_id",
            "invalid_flags",
            "main_lane_merge",
        ];
        NAMES.get(code as usize).copied().unwrap_or("unknown")
    }
}

/// Snapshot statuses ([`ResponseHeader::status`]), a bit set; 0 is OK.
pub mod snapshot_status {
    /// Nothing wrong.
    pub const OK: u32 = 0;
    /// `time_s` is earlier than the previous snapshot's: decisions were held,
    /// not advanced.
    pub const TIME_BACKWARDS: u32 = 1 << 0;
    /// `sequence` is not greater than the previous snapshot's: answered
    /// without advancing any state.
    pub const REPEATED_SEQUENCE: u32 = 1 << 1;
    /// More agents than the service's capacity: the first `capacity` were
    /// served, the rest dropped (`dropped_agents`).
    pub const OVER_CAPACITY: u32 = 1 << 2;
    /// `dt_s` not finite and positive, or a bad road description: decisions
    /// were held, not advanced.
    pub const INVALID_HEADER: u32 = 1 << 3;
    /// `protocol_version` differs from the service's: nothing was computed.
    pub const PROTOCOL_MISMATCH: u32 = 1 << 4;
    /// At least one agent had a non-OK status (`invalid_agents` counts them).
    pub const AGENT_FAULTS: u32 = 1 << 5;

    /// The names of the bits, lowest first, as logs and tools print them.
    pub const NAMES: [&str; 6] =
        ["time_backwards", "repeated_sequence", "over_capacity", "invalid_header", "protocol_mismatch", "agent_faults"];
}

/// One lane of the road description.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
#[type_name("mrldm::Lane")]
pub struct Lane {
    /// The id agents refer to in [`AgentState::lane`].
    pub id: i32,
    /// [`lane_kind`]: main or ramp.
    pub kind: u32,
    /// For a ramp: the id of the main lane it merges into; -1 otherwise.
    pub merges_into: i32,
    /// Padding, 0.
    pub reserved: u32,
    /// Lateral position of the lane centre, m.
    pub center_d_m: f64,
    /// Lane width, m.
    pub width_m: f64,
    /// For a ramp: where it ends along the road, m. Ignored for main lanes.
    pub end_s_m: f64,
}

impl Lane {
    /// A main (through) lane.
    pub fn main(id: i32, center_d_m: f64, width_m: f64) -> Self {
        Self { id, kind: lane_kind::MAIN, merges_into: -1, reserved: 0, center_d_m, width_m, end_s_m: 0.0 }
    }

    /// An on-ramp merging into main lane `merges_into`, ending at `end_s_m`.
    pub fn ramp(id: i32, merges_into: i32, center_d_m: f64, width_m: f64, end_s_m: f64) -> Self {
        Self { id, kind: lane_kind::RAMP, merges_into, reserved: 0, center_d_m, width_m, end_s_m }
    }
}

/// The user header of a scene snapshot (host -> service).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
#[type_name("mrldm::SnapshotHeader")]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
#[type_name("mrldm::AgentState")]
pub struct AgentState {
    /// Unique per agent for as long as it exists.
    pub id: u64,
    /// Lane id from the road description.
    pub lane: i32,
    /// [`agent_flags`].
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
#[type_name("mrldm::ResponseHeader")]
pub struct ResponseHeader {
    /// The service's [`PROTOCOL_VERSION`].
    pub protocol_version: u32,
    /// [`snapshot_status`] bits.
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
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[repr(C)]
#[type_name("mrldm::AgentCommand")]
pub struct AgentCommand {
    /// The agent's id.
    pub id: u64,
    /// Acceleration to apply until the next step, m/s^2.
    pub accel_mps2: f64,
    /// Decision probabilities `[yield behind, yield ahead, block, do
    /// nothing]`; all 0 when `decision` is `NONE`.
    pub probabilities: [f64; 4],
    /// [`decision`] in force.
    pub decision: u32,
    /// [`agent_status`].
    pub status: u32,
    /// Id of the merger this agent lags, or `u64::MAX`.
    pub merger_id: u64,
}

/// `merger_id` when the agent lags no merger.
pub const NO_MERGER: u64 = u64::MAX;

/// The one agent id a host may not use: it is [`NO_MERGER`] on the wire.
pub const RESERVED_ID: u64 = NO_MERGER;

// Layout checks: the sizes and offsets ipc/README.md documents. A change
// here is a protocol change: bump PROTOCOL_VERSION and the README.
const _: () = {
    use core::mem::{align_of, offset_of, size_of};
    assert!(size_of::<Lane>() == 40 && align_of::<Lane>() == 8);
    assert!(offset_of!(Lane, center_d_m) == 16 && offset_of!(Lane, end_s_m) == 32);
    assert!(size_of::<SnapshotHeader>() == 360 && align_of::<SnapshotHeader>() == 8);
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
    let mut out = fields!(Lane: id, kind, merges_into, reserved, center_d_m, width_m, end_s_m);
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
    fn type_names_are_explicit() {
        unsafe {
            assert_eq!(<Lane as iceoryx2::prelude::ZeroCopySend>::type_name(), "mrldm::Lane");
            assert_eq!(<SnapshotHeader as iceoryx2::prelude::ZeroCopySend>::type_name(), "mrldm::SnapshotHeader");
            assert_eq!(<AgentState as iceoryx2::prelude::ZeroCopySend>::type_name(), "mrldm::AgentState");
            assert_eq!(<ResponseHeader as iceoryx2::prelude::ZeroCopySend>::type_name(), "mrldm::ResponseHeader");
            assert_eq!(<AgentCommand as iceoryx2::prelude::ZeroCopySend>::type_name(), "mrldm::AgentCommand");
        }
    }

    #[test]
    fn layout_lists_every_type() {
        let l = layout();
        for (name, size) in
            [("Lane", 40), ("SnapshotHeader", 360), ("AgentState", 72), ("ResponseHeader", 48), ("AgentCommand", 64)]
        {
            assert!(l.contains(&(name, 0, size)), "{name}");
        }
        assert!(l.contains(&("AgentState.v_mps", 40, 0)));
    }
}
