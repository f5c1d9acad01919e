"""The mrldm wire contract for Python hosts (see ipc/README.md).

The ctypes structures mirror ipc/src/wire.rs field for field (explicit
``reserved`` padding included); ``layout()`` lists their sizes and offsets,
which a Rust test compares with the Rust layout. ``Host`` connects to
``mrldm serve`` under a prefix and steps with a deadline.

What a Python host over the ``iceoryx2`` package needs, and ``Host`` does:

- every ctypes class has a ``type_name()`` staticmethod returning the
  contract's type name (iceoryx2 matches services by it);
- the snapshot publisher uses the ``PowerOfTwo`` allocation strategy, so a
  snapshot with more agents than ``max_agents`` is still sent (a ``Static``
  publisher refuses a larger slice);
- samples are filled and read with raw copies (``ctypes.memmove`` through
  ``payload_ptr`` and ``user_header_ptr``), not one Python object per field;
- the node's signal handling is ``Disabled``: iceoryx2 does not take over
  SIGINT/SIGTERM, so Python's own ``KeyboardInterrupt`` keeps working;
- dead nodes of crashed processes are cleaned up on connect (a service admits
  four hosts, live or dead-but-not-cleaned-up);
- ``close()`` (or leaving a ``with`` block) drops the ports and the node and,
  when no other process uses the prefix any more, removes the prefix's last
  shared-memory file (``/dev/shm/<prefix>_<hex>_node.<version>.global_mgmt``),
  which iceoryx2 keeps for as long as any process might come back. A
  ``Host`` that is garbage collected, or still open when the interpreter
  exits, is closed then (a finalizer; see ``Host.close``);
- a prefix admits four hosts: the fifth gets ``TooManyPeers``, with what to
  do, rather than iceoryx2's raw error.
"""

import atexit
import ctypes
import gc
import importlib.metadata
import os
import re
import time
import weakref

import iceoryx2 as iox2

PROTOCOL_VERSION = 1
MAX_LANES = 8
NO_MERGER = 2**64 - 1

# Agent flags.
CONTROLLED = 1 << 0
MERGING = 1 << 1
# Lane kinds.
LANE_MAIN = 0
LANE_RAMP = 1
# Decisions.
DECISIONS = {0: "none", 1: "yield_behind", 2: "yield_ahead", 3: "block", 4: "do_nothing"}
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
}
# Agent flag bits (AgentState.flags) and lane kinds, by name.
AGENT_FLAG_BITS = {CONTROLLED: "CONTROLLED", MERGING: "MERGING"}
LANE_KINDS = {LANE_MAIN: "main", LANE_RAMP: "ramp"}


def codes():
    """Every code table, for cross-language checks (a Rust test compares it
    with the Rust enums)."""
    return {
        "decision": DECISIONS,
        "agent_status": AGENT_STATUSES,
        "snapshot_status": SNAPSHOT_STATUS_BITS,
        "agent_flags": AGENT_FLAG_BITS,
        "lane_kind": LANE_KINDS,
    }


# The agent id a host may not use (it means "no agent" in merger_id).
RESERVED_ID = NO_MERGER


class Lane(ctypes.Structure):
    """One lane of the road description."""

    _fields_ = [
        ("id", ctypes.c_int32),
        ("kind", ctypes.c_uint32),
        ("merges_into", ctypes.c_int32),
        ("reserved", ctypes.c_uint32),
        ("center_d_m", ctypes.c_double),
        ("width_m", ctypes.c_double),
        ("end_s_m", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrldm::Lane"


class SnapshotHeader(ctypes.Structure):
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


class AgentState(ctypes.Structure):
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


class ResponseHeader(ctypes.Structure):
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


class AgentCommand(ctypes.Structure):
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


STRUCTS = [Lane, SnapshotHeader, AgentState, ResponseHeader, AgentCommand]


def layout():
    """(name, offset, size) rows in the form of mrldm_ipc::wire::layout()."""
    rows = []
    for s in STRUCTS:
        rows.append((s.__name__, 0, ctypes.sizeof(s)))
        for name, _ in s._fields_:
            rows.append((f"{s.__name__}.{name}", getattr(s, name).offset, 0))
    return rows


def _config(prefix: str):
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(prefix + "_")
    return cfg


def _global_mgmt_files(prefix: str) -> list:
    """The prefix's last file (one, or none): iceoryx2 names it
    ``<prefix>_<40 hex digits>_node.<major>_<minor>_<patch>.global_mgmt``,
    so that no other prefix's file matches (``a_b_<hex>...`` is not ``a``'s)."""
    version = re.escape(importlib.metadata.version("iceoryx2").replace(".", "_"))
    name = re.compile(re.escape(prefix) + r"_[0-9a-f]{40}_node\." + version + r"\.global_mgmt")
    try:
        return [os.path.join("/dev/shm", f) for f in os.listdir("/dev/shm") if name.fullmatch(f)]
    except FileNotFoundError:
        return []


def release_prefix(prefix: str) -> bool:
    """Removes the prefix's last iceoryx2 file if no node (alive or dead) uses
    the prefix; returns whether the prefix is now free of files. Call it after
    every port and node of this process is gone (``Host.close`` does). Only
    this prefix's file is touched: ``release_prefix("a")`` leaves ``a_b``'s."""
    if iox2.Node.list(iox2.ServiceType.Ipc, _config(prefix)):
        return False
    for path in _global_mgmt_files(prefix):
        try:
            os.remove(path)
        except FileNotFoundError:
            pass
    return True


class TooManyPeers(RuntimeError):
    """The prefix already has as many hosts as a service admits (four): live
    ones, or crashed ones not cleaned up yet."""


# Hosts not closed yet, closed at interpreter exit.
_OPEN_HOSTS = weakref.WeakSet()


@atexit.register
def _close_open_hosts():
    for host in list(_OPEN_HOSTS):
        host.close()


class Timeout(Exception):
    """No response by the deadline: apply your own fallback and carry on."""


class Host:
    """A host's connection to ``mrldm serve`` under ``prefix``.

    Use it as a context manager, or call ``close()`` when done.
    """

    def __init__(self, prefix: str, max_agents: int = 1024):
        self.prefix = prefix
        self.node = (
            iox2.NodeBuilder.new()
            .config(_config(prefix))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        self.node.try_cleanup_dead_nodes()

        def pubsub(name, payload, header):
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .publish_subscribe(iox2.Slice[payload])
                .user_header(header)
                .max_publishers(4)
                .max_subscribers(4)
                .subscriber_max_buffer_size(4)
                .history_size(0)
                .max_nodes(16)
                .open_or_create()
            )

        def event(name):
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .event()
                .max_notifiers(4)
                .max_listeners(4)
                .max_nodes(16)
                .open_or_create()
            )

        self.snapshot = pubsub("mrldm/snapshot", AgentState, SnapshotHeader)
        self.response = pubsub("mrldm/response", AgentCommand, ResponseHeader)
        try:
            self.publisher = (
                self.snapshot.publisher_builder()
                .initial_max_slice_len(max(1, max_agents))
                .allocation_strategy(iox2.AllocationStrategy.PowerOfTwo)
                .create()
            )
        except Exception as e:
            self.close()
            if "ExceedsMaxSupportedPublishers" not in str(e):
                raise
            raise TooManyPeers(
                f"prefix {prefix!r} already has 4 hosts connected (live, or crashed and not cleaned up yet): "
                f"run one host per prefix, and clean up after crashed ones with `mrldm clean --prefix {prefix}`"
            ) from e
        self.subscriber = self.response.subscriber_builder().create()
        self.notifier = event("mrldm/snapshot/ready").notifier_builder().create()
        self.session = int.from_bytes(os.urandom(8), "little")
        _OPEN_HOSTS.add(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        # The finalizer of a Host dropped without close().
        try:
            self.close()
        except Exception:
            pass  # at interpreter exit, modules may already be gone

    def close(self) -> None:
        """Closes the connection; removes the prefix's last file when no other
        process uses the prefix. Called by leaving a ``with`` block, and else
        when the Host is garbage collected or the interpreter exits; call it
        yourself to release the prefix at a known time. Closing twice is fine."""
        if getattr(self, "node", None) is None:
            return
        _OPEN_HOSTS.discard(self)
        for name in ("notifier", "subscriber", "publisher", "response", "snapshot"):
            setattr(self, name, None)
        self.node = None
        # The iceoryx2 objects hold references to each other: collect them
        # now, so the node is gone before the prefix is released.
        gc.collect()
        release_prefix(self.prefix)

    def service_connected(self) -> bool:
        """True while a service subscribes to this prefix's snapshots."""
        return self.snapshot.dynamic_config.number_of_subscribers > 0

    def step(self, header: SnapshotHeader, agents, deadline_s: float):
        """Sends a snapshot; returns (ResponseHeader, [AgentCommand]) or raises Timeout.

        ``agents`` is a ctypes array of AgentState or a numpy array with
        its layout (each copied in one memmove), or any sequence of
        AgentState."""
        h, got = self._exchange(header, agents, deadline_s)
        count = min(h.agent_count, got.payload().len())
        cmds = (AgentCommand * count)()
        ctypes.memmove(ctypes.addressof(cmds), got.payload_ptr, count * ctypes.sizeof(AgentCommand))
        return h, list(cmds)

    def step_into(self, header: SnapshotHeader, agents, deadline_s: float, out):
        """Like ``step``, but copies the commands into ``out`` (a writable,
        C-contiguous buffer of AgentCommand items, such as a numpy array with
        its layout) in one memmove, with no Python object per command;
        returns (ResponseHeader, number of commands copied)."""
        h, got = self._exchange(header, agents, deadline_s)
        view = memoryview(out)
        size = ctypes.sizeof(AgentCommand)
        if not view.c_contiguous or view.readonly or view.itemsize != size:
            raise ValueError("out: a writable C-contiguous buffer of AgentCommand items")
        count = min(h.agent_count, got.payload().len(), view.nbytes // size)
        address = ctypes.addressof(ctypes.c_char.from_buffer(view))
        ctypes.memmove(address, got.payload_ptr, count * size)
        return h, count

    def _exchange(self, header, agents, deadline_s):
        while self.subscriber.receive() is not None:
            pass  # stale responses of earlier, timed-out steps
        header.protocol_version = PROTOCOL_VERSION
        header.session = self.session
        n = len(agents)
        sample = self.publisher.loan_slice_uninit(n)
        ctypes.memmove(sample.user_header_ptr, ctypes.addressof(header), ctypes.sizeof(SnapshotHeader))
        size = ctypes.sizeof(AgentState)
        if isinstance(agents, ctypes.Array):
            ctypes.memmove(sample.payload_ptr, ctypes.addressof(agents), n * size)
        elif hasattr(agents, "__array_interface__"):
            # A contiguous numpy array with AgentState's layout.
            if agents.dtype.itemsize != size or not agents.flags["C_CONTIGUOUS"]:
                raise ValueError("agents: a numpy array must be C-contiguous with AgentState's item size")
            ctypes.memmove(sample.payload_ptr, agents.ctypes.data, n * size)
        else:
            for i, a in enumerate(agents):
                ctypes.memmove(sample.payload_ptr + i * size, ctypes.addressof(a), size)
        sample.assume_init().send()
        self.notifier.notify()
        end = time.monotonic() + deadline_s
        h = ResponseHeader()
        while True:
            got = self.subscriber.receive()
            if got is not None:
                ctypes.memmove(ctypes.addressof(h), got.user_header_ptr, ctypes.sizeof(ResponseHeader))
                if h.session == self.session and h.sequence == header.sequence:
                    return h, got
                continue
            if time.monotonic() >= end:
                raise Timeout()
