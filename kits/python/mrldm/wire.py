"""The mrldm wire contract: constants, code tables and the ctypes structures
that mirror wire/src/lib.rs field for field (explicit ``reserved`` padding
included), with the shared-memory limits of transports/shm/src/channels.rs. Rust tests
compare ``layout()``, ``codes()`` and ``limits()`` with the Rust side."""

import ctypes

__all__ = [
    "PROTOCOL_VERSION",
    "MAX_LANES",
    "FIRST_RAMP_LANE_ID",
    "NO_MERGER",
    "SNAPSHOT_SERVICE",
    "RESPONSE_SERVICE",
    "SNAPSHOT_EVENT",
    "MAX_PREFIX_LEN",
    "MAX_PORTS",
    "BUFFER_SIZE",
    "MAX_NODES",
    "CONTROLLED",
    "MERGING",
    "LANE_MAIN",
    "LANE_RAMP",
    "LANE_AUXILIARY",
    "DECISIONS",
    "DECISION_RGB",
    "AGENT_STATUSES",
    "SNAPSHOT_STATUS_BITS",
    "HELD_SNAPSHOT",
    "AGENT_FLAG_BITS",
    "LANE_KINDS",
    "RESERVED_ID",
    "STRUCTS",
    "codes",
    "limits",
    "layout",
    "Timeout",
    "WireStruct",
    "Lane",
    "SnapshotHeader",
    "AgentState",
    "ResponseHeader",
    "AgentCommand",
]

PROTOCOL_VERSION = 2
MAX_LANES = 32
# The id mrldm's own hosts give their first ramp or auxiliary lane (then
# 101, 102, ...; main lanes from 0): a convention, any ids work.
FIRST_RAMP_LANE_ID = 100
NO_MERGER = 2**64 - 1

# The services and events of a prefix, and their limits (transports/shm/src/channels.rs).
SNAPSHOT_SERVICE = "mrldm/snapshot"
RESPONSE_SERVICE = "mrldm/response"
SNAPSHOT_EVENT = "mrldm/snapshot/ready"
MAX_PREFIX_LEN = 64
# Publishers, subscribers, notifiers or listeners per service: one live
# peer on each side, and room for crashed ones not cleaned up yet.
MAX_PORTS = 4
# Snapshots or responses queued per subscriber.
BUFFER_SIZE = 4
MAX_NODES = 16

# Agent flags.
CONTROLLED = 1 << 0
MERGING = 1 << 1
# Lane kinds.
LANE_MAIN = 0
LANE_RAMP = 1
LANE_AUXILIARY = 2
# Decisions.
DECISIONS = {0: "none", 1: "yield_behind", 2: "yield_ahead", 3: "block", 4: "do_nothing"}
# The colour of each decision in every mrldm picture (the plots, sumo-gui,
# highway-env's rendering): the Okabe-Ito palette, which colour-blind
# readers can tell apart; grey for none. Rust's Decision::rgb, checked by a test.
DECISION_RGB = {
    "none": (190, 190, 190),
    "yield_behind": (0, 114, 178),
    "yield_ahead": (0, 158, 115),
    "block": (213, 94, 0),
    "do_nothing": (230, 159, 0),
}
# Agent statuses (AgentCommand.status); treat any code not listed as not OK.
AGENT_STATUSES = {
    0: "ok",
    1: "fallback",
    2: "non_finite",
    3: "negative_speed",
    4: "duplicate_id",
    5: "unknown_lane",
    6: "unknown_profile",
    7: "invalid_size",
    8: "reserved_id",
    9: "invalid_flags",
    10: "main_lane_merge",
}
# Snapshot status bits (ResponseHeader.status).
SNAPSHOT_STATUS_BITS = {
    1 << 0: "TIME_BACKWARDS",
    1 << 1: "REPEATED_SEQUENCE",
    1 << 2: "OVER_CAPACITY",
    1 << 3: "INVALID_HEADER",
    1 << 4: "PROTOCOL_MISMATCH",
    1 << 5: "AGENT_FAULTS",
    1 << 6: "INVALID_LENGTH",
    1 << 7: "INVALID_ROAD",
}
# Agent flag bits (AgentState.flags) and lane kinds, by name.
AGENT_FLAG_BITS = {CONTROLLED: "CONTROLLED", MERGING: "MERGING"}
LANE_KINDS = {LANE_MAIN: "main", LANE_RAMP: "ramp", LANE_AUXILIARY: "auxiliary"}


# The snapshot statuses of a held snapshot: nothing advanced, the answer
# is the decisions in force (wire/src/lib.rs, SnapshotStatus::HELD).
HELD_SNAPSHOT = sum(
    bit
    for bit, name in SNAPSHOT_STATUS_BITS.items()
    if name
    in ("TIME_BACKWARDS", "REPEATED_SEQUENCE", "INVALID_HEADER", "PROTOCOL_MISMATCH", "INVALID_LENGTH", "INVALID_ROAD")
)


def codes() -> dict[str, dict[int, str]]:
    """Every code table, for cross-language checks (a Rust test compares it
    with the Rust enums)."""
    return {
        "decision": DECISIONS,
        "agent_status": AGENT_STATUSES,
        "snapshot_status": SNAPSHOT_STATUS_BITS,
        "agent_flags": AGENT_FLAG_BITS,
        "lane_kind": LANE_KINDS,
    }


def limits() -> dict[str, int | str]:
    """The names and limits of a prefix's services, for cross-language checks
    (a Rust test compares it with transports/shm/src/channels.rs)."""
    return {
        "snapshot_service": SNAPSHOT_SERVICE,
        "response_service": RESPONSE_SERVICE,
        "snapshot_event": SNAPSHOT_EVENT,
        "max_prefix_len": MAX_PREFIX_LEN,
        "max_ports": MAX_PORTS,
        "buffer_size": BUFFER_SIZE,
        "max_nodes": MAX_NODES,
    }


class Timeout(Exception):
    """No response by the deadline: apply your own fallback and carry on."""


# The agent id a host may not use (it means "no agent" in merger_id).
RESERVED_ID = NO_MERGER


class WireStruct(ctypes.Structure):
    """A structure of the contract; ``type_name()`` is the contract's name
    for it, by which iceoryx2 matches services."""

    @staticmethod
    def type_name() -> str:
        raise NotImplementedError


class Lane(WireStruct):
    """One lane of the road description."""

    _fields_ = [
        ("id", ctypes.c_int32),
        ("kind", ctypes.c_uint32),
        ("merges_into", ctypes.c_int32),
        ("reserved", ctypes.c_uint32),
        ("center_d_m", ctypes.c_double),
        ("width_m", ctypes.c_double),
        ("start_s_m", ctypes.c_double),
        ("end_s_m", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrldm::Lane"


class SnapshotHeader(WireStruct):
    """The user header of a snapshot (host -> service)."""

    _fields_ = [
        ("protocol_version", ctypes.c_uint32),
        ("lane_count", ctypes.c_uint32),
        ("session", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("time_s", ctypes.c_double),
        ("dt_s", ctypes.c_double),
        ("lanes", Lane * MAX_LANES),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrldm::SnapshotHeader"


class AgentState(WireStruct):
    """One agent of a snapshot."""

    _fields_ = [
        ("id", ctypes.c_uint64),
        ("lane", ctypes.c_int32),
        ("flags", ctypes.c_uint32),
        ("profile", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("s_m", ctypes.c_double),
        ("d_m", ctypes.c_double),
        ("v_mps", ctypes.c_double),
        ("a_mps2", ctypes.c_double),
        ("length_m", ctypes.c_double),
        ("width_m", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrldm::AgentState"


class ResponseHeader(WireStruct):
    """The user header of a response (service -> host)."""

    _fields_ = [
        ("protocol_version", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("session", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("capacity", ctypes.c_uint32),
        ("agent_count", ctypes.c_uint32),
        ("invalid_agents", ctypes.c_uint32),
        ("dropped_agents", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrldm::ResponseHeader"


class AgentCommand(WireStruct):
    """The service's answer for one controlled agent."""

    _fields_ = [
        ("id", ctypes.c_uint64),
        ("accel_mps2", ctypes.c_double),
        ("probabilities", ctypes.c_double * 4),
        ("decision", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("merger_id", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrldm::AgentCommand"


STRUCTS: list[type[WireStruct]] = [Lane, SnapshotHeader, AgentState, ResponseHeader, AgentCommand]


def layout() -> list[tuple[str, int, int]]:
    """(name, offset, size) rows in the form of mrldm::wire::layout()."""
    rows: list[tuple[str, int, int]] = []
    for s in STRUCTS:
        rows.append((s.__name__, 0, ctypes.sizeof(s)))
        for name, *_ in s._fields_:
            rows.append((f"{s.__name__}.{name}", getattr(s, name).offset, 0))
    return rows
