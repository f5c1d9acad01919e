"""A host on another machine: the wire contract over zenoh, through
``mrldm-gateway`` on the service's machine (the pinned ``eclipse-zenoh``,
the same version as the gateway's).

Same bytes as shared memory: a snapshot is the ``SnapshotHeader`` followed
by the ``AgentState`` array, a response the ``ResponseHeader`` followed by
the ``AgentCommand`` array, on the keys ``mrldm/<prefix>/snapshot`` and
``mrldm/<prefix>/response``; the gateway holds the liveliness token
``mrldm/<prefix>/gateway``.

    with RemoteHost("mrldm", connect=["tcp/192.168.1.20:7447"]) as host:
        host.wait_for_gateway(10.0)
        header, commands = host.step(header, agents, deadline_s=0.005)
"""

from __future__ import annotations

import ctypes
import time
import warnings
from collections.abc import Iterable
from typing import Any

import zenoh

from .peer import Peer
from .wire import AgentCommand, ResponseHeader, SnapshotHeader, Timeout

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
LEASE_MS = 1000


def keys(prefix: str) -> tuple[str, str, str]:
    """(snapshot, response, gateway liveliness) key expressions of ``prefix``."""
    return (f"mrldm/{prefix}/snapshot", f"mrldm/{prefix}/response", f"mrldm/{prefix}/gateway")


def config(listen: Iterable[str] = (), connect: Iterable[str] = ()) -> zenoh.Config:
    """The zenoh configuration mrldm uses by default (as ``mrldm::remote::config``):
    peer mode, no multicast scouting, a 1 s lease, zenoh's shared memory off, connect retried in
    the background."""
    c = zenoh.Config()

    def as_list(xs: Iterable[str]) -> str:
        return "[" + ",".join(f'"{x}"' for x in xs) + "]"

    for key, value in [
        ("mode", '"peer"'),
        ("scouting/multicast/enabled", "false"),
        ("transport/link/tx/lease", str(LEASE_MS)),
        ("transport/link/tx/keep_alive", "4"),
        # zenoh's own shared-memory transport: off (the host is remote; with
        # it on, the eclipse-zenoh wheel leaves a file in /dev/shm behind).
        ("transport/shared_memory/enabled", "false"),
        ("listen/endpoints", as_list(listen)),
        ("connect/endpoints", as_list(connect)),
        ("connect/timeout_ms", "-1"),
        ("connect/exit_on_failure", "false"),
        ("connect/retry", "{period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2}"),
    ]:
        c.insert_json5(key, value)
    return c


class RemoteHost(Peer):
    """``Host``'s contract over zenoh: ``step`` returns (ResponseHeader,
    [AgentCommand]) or raises ``Timeout`` at the deadline; stale and foreign
    responses are dropped by session and sequence."""

    def __init__(
        self, prefix: str, connect: Iterable[str] = (DEFAULT_ENDPOINT,), config_file: str | None = None
    ) -> None:
        super().__init__()
        snapshot_key, response_key, gateway_key = keys(prefix)
        conf = zenoh.Config.from_file(config_file) if config_file else config(connect=connect)
        self.zenoh: zenoh.Session | None = zenoh.open(conf)
        self.publisher = self.zenoh.declare_publisher(
            snapshot_key, congestion_control=zenoh.CongestionControl.DROP, express=True
        )
        self.subscriber = self.zenoh.declare_subscriber(response_key, zenoh.handlers.FifoChannel(64))
        self._alive = False

        def on_liveliness(sample: zenoh.Sample) -> None:
            self._alive = sample.kind == zenoh.SampleKind.PUT

        self.liveliness = self.zenoh.liveliness().declare_subscriber(gateway_key, on_liveliness, history=True)

    def close(self) -> None:
        """Undeclares the publisher and subscribers and closes the zenoh
        session. It does not raise: a session that cannot close in zenoh's
        time (after a flood, say) is left to the process's exit, with a
        ``RuntimeWarning`` saying so. Closing twice is fine."""
        session, self.zenoh = getattr(self, "zenoh", None), None
        if session is None:
            return
        while self.subscriber.try_recv() is not None:
            pass  # what a flood left queued
        entities: tuple[Any, ...] = (self.liveliness, self.subscriber, self.publisher)
        for entity in entities:
            try:
                entity.undeclare()
            except zenoh.ZError as e:
                warnings.warn(
                    f"RemoteHost.close: undeclaring {type(entity).__name__}: {e}", RuntimeWarning, stacklevel=2
                )
        try:
            session.close()
        except zenoh.ZError as e:
            warnings.warn(
                f"RemoteHost.close: the zenoh session did not close ({e}); " "it is released when the process exits",
                RuntimeWarning,
                stacklevel=2,
            )

    def gateway_connected(self) -> bool:
        """True while the gateway's liveliness token is seen (a dead gateway
        disappears after the 1 s lease)."""
        return self._alive

    def wait_for_gateway(self, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while not self._alive and time.monotonic() < end:
            time.sleep(0.005)
        return self._alive

    def step(self, header: SnapshotHeader, agents: Any, deadline_s: float) -> tuple[ResponseHeader, list[AgentCommand]]:
        """Sends a snapshot; returns (ResponseHeader, [AgentCommand]) or raises
        ``Timeout`` (also at once when no gateway is connected)."""
        while self.subscriber.try_recv() is not None:
            pass  # stale responses of earlier, timed-out steps
        if not self._alive:
            raise Timeout()
        self._stamp(header)
        payload = (
            bytes(header) + b"".join(bytes(a) for a in agents)
            if not isinstance(agents, ctypes.Array)
            else bytes(header) + bytes(agents)
        )
        self.publisher.put(payload)
        hsize, csize = ctypes.sizeof(ResponseHeader), ctypes.sizeof(AgentCommand)

        def mine() -> tuple[ResponseHeader, list[AgentCommand]] | None:
            sample = self.subscriber.try_recv()
            if sample is None:
                return None
            data = sample.payload.to_bytes()
            if len(data) < hsize or (len(data) - hsize) % csize != 0:
                return None  # not a response of this contract
            h = ResponseHeader.from_buffer_copy(data[:hsize])
            if not self._answers(h, header):
                return None
            n = min(h.agent_count, (len(data) - hsize) // csize)
            return h, [AgentCommand.from_buffer_copy(data, hsize + i * csize) for i in range(n)]

        return self._until(deadline_s, mine, pause=True)
