"""``Host``: a host's connection to ``mrldm serve`` over iceoryx2 shared
memory, and ``release_prefix``, which removes a prefix's last file."""

from __future__ import annotations

import atexit
import ctypes
import gc
import importlib.metadata
import os
import re
import time
import weakref
from typing import Any

import iceoryx2 as iox2

from .peer import Peer
from .wire import (
    BUFFER_SIZE,
    MAX_NODES,
    MAX_PORTS,
    RESPONSE_SERVICE,
    SNAPSHOT_EVENT,
    SNAPSHOT_SERVICE,
    AgentCommand,
    AgentState,
    ResponseHeader,
    SnapshotHeader,
)

# What a snapshot's agents may be: a ctypes array of AgentState, a numpy
# array with its layout, or any sequence of AgentState.
Agents = Any


def _config(prefix: str) -> Any:
    cfg = iox2.config.default()
    cfg.global_cfg.prefix = iox2.FileName.new(prefix + "_")
    return cfg


def _global_mgmt_files(prefix: str) -> list[str]:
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
_OPEN_HOSTS: weakref.WeakSet[Host] = weakref.WeakSet()
# Every prefix a Host or Service of this process used.
_USED_PREFIXES: set[str] = set()


@atexit.register
def _release_used_prefixes() -> None:
    # Registered before the handlers that close hosts and services, so it
    # runs after them (atexit runs last-in first-out): a host or service
    # that a signal interrupted half-way through closing, or whose objects
    # a traceback kept alive, leaves no file once this process is gone.
    gc.collect()
    for prefix in _USED_PREFIXES:
        try:
            cleanup_prefix(prefix)
        except Exception:
            pass  # at exit: the prefix stays as it is, never an error


def cleanup_prefix(prefix: str) -> bool:
    """Removes the shared memory that dead processes (a killed service, a
    crashed host) left under ``prefix``, then the prefix's last file if no
    live process uses it; returns whether the prefix is free of files."""
    node = (
        iox2.NodeBuilder.new()
        .config(_config(prefix))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    node.try_cleanup_dead_nodes()
    del node
    gc.collect()
    return release_prefix(prefix)


@atexit.register
def _close_open_hosts() -> None:
    for host in list(_OPEN_HOSTS):
        host.close()


class Host(Peer):
    """A host's connection to ``mrldm serve`` under ``prefix``.

    Use it as a context manager, or call ``close()`` when done.
    """

    def __init__(self, prefix: str, max_agents: int = 1024) -> None:
        super().__init__()
        self.prefix = prefix
        _USED_PREFIXES.add(prefix)
        self.node = (
            iox2.NodeBuilder.new()
            .config(_config(prefix))
            .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
            .create(iox2.ServiceType.Ipc)
        )
        self.node.try_cleanup_dead_nodes()

        def pubsub(name: str, payload: type[ctypes.Structure], header: type[ctypes.Structure]) -> Any:
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .publish_subscribe(iox2.Slice[payload])
                .user_header(header)
                .max_publishers(MAX_PORTS)
                .max_subscribers(MAX_PORTS)
                .subscriber_max_buffer_size(BUFFER_SIZE)
                .history_size(0)
                .max_nodes(MAX_NODES)
                .open_or_create()
            )

        def event(name: str) -> Any:
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .event()
                .max_notifiers(MAX_PORTS)
                .max_listeners(MAX_PORTS)
                .max_nodes(MAX_NODES)
                .open_or_create()
            )

        self.snapshot = pubsub(SNAPSHOT_SERVICE, AgentState, SnapshotHeader)
        self.response = pubsub(RESPONSE_SERVICE, AgentCommand, ResponseHeader)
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
        self.notifier = event(SNAPSHOT_EVENT).notifier_builder().create()
        _OPEN_HOSTS.add(self)

    def __del__(self) -> None:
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
        # A service killed while this host was connected leaves its files:
        # remove them with ours.
        self.node.try_cleanup_dead_nodes()
        for name in ("notifier", "subscriber", "publisher", "response", "snapshot"):
            setattr(self, name, None)
        self.node = None
        # The iceoryx2 objects hold references to each other: collect them
        # now, so the node is gone before the prefix is released.
        gc.collect()
        release_prefix(self.prefix)

    def cleanup_dead_nodes(self) -> None:
        """Removes what dead processes (a killed service, a crashed host)
        left under the prefix, so that a dead service no longer counts as
        connected. It lists nodes on disk: call it off the hot path."""
        self.node.try_cleanup_dead_nodes()

    def service_connected(self) -> bool:
        """True while a service subscribes to this prefix's snapshots."""
        return bool(self.snapshot.dynamic_config.number_of_subscribers > 0)

    def wait_for_service(self, timeout_s: float) -> bool:
        """Waits up to ``timeout_s`` for a service; whether one is there."""
        end = time.monotonic() + timeout_s
        while not self.service_connected() and time.monotonic() < end:
            time.sleep(0.01)
        return self.service_connected()

    def step(
        self, header: SnapshotHeader, agents: Agents, deadline_s: float
    ) -> tuple[ResponseHeader, list[AgentCommand]]:
        """Sends a snapshot; returns (ResponseHeader, [AgentCommand]) or raises Timeout.

        ``agents`` is a ctypes array of AgentState or a numpy array with
        its layout (each copied in one memmove), or any sequence of
        AgentState."""
        h, got = self._exchange(header, agents, deadline_s)
        count = min(h.agent_count, got.payload().len())
        cmds = (AgentCommand * count)()
        ctypes.memmove(ctypes.addressof(cmds), got.payload_ptr, count * ctypes.sizeof(AgentCommand))
        return h, list(cmds)

    def step_into(
        self, header: SnapshotHeader, agents: Agents, deadline_s: float, out: Any
    ) -> tuple[ResponseHeader, int]:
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

    def _exchange(self, header: SnapshotHeader, agents: Agents, deadline_s: float) -> tuple[ResponseHeader, Any]:
        while self.subscriber.receive() is not None:
            pass  # stale responses of earlier, timed-out steps
        self._stamp(header)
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
        h = ResponseHeader()

        def mine() -> tuple[ResponseHeader, Any] | None:
            got = self.subscriber.receive()
            if got is None:
                return None
            ctypes.memmove(ctypes.addressof(h), got.user_header_ptr, ctypes.sizeof(ResponseHeader))
            return (h, got) if self._answers(h, header) else None

        return self._until(deadline_s, mine)
