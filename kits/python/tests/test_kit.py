"""The Python kit on its own: the structures' layout rules, the code tables,
and a host without a service (no response by the deadline, nothing left
behind). The layout against Rust's is a Rust test (tests/it/python_host.rs)."""

import ctypes
import os
import time

import mrldm
import pytest
from mrldm import AgentState, Host, SnapshotHeader, Timeout


@pytest.mark.parametrize("struct", mrldm.STRUCTS, ids=lambda s: s.__name__)
def test_structures_have_no_hidden_padding(struct: type[mrldm.WireStruct]) -> None:
    # Every byte is a named field (padding is an explicit `reserved`), so the
    # bytes are the same whatever the compiler on either side does.
    fields = sum(ctypes.sizeof(t) for _, t, *_ in struct._fields_)
    assert ctypes.sizeof(struct) == fields
    assert ctypes.sizeof(struct) % 8 == 0
    assert struct.type_name() == f"mrldm::{struct.__name__}"


def test_code_tables_name_each_code_once() -> None:
    for table, codes in mrldm.codes().items():
        assert len(set(codes.values())) == len(codes), table
    assert mrldm.AGENT_STATUSES[0] == "ok"
    assert mrldm.DECISIONS[0] == "none"
    assert mrldm.RESERVED_ID == mrldm.NO_MERGER == 2**64 - 1


def test_limits_are_the_constants_the_host_uses() -> None:
    limits = mrldm.limits()
    assert limits["max_ports"] == mrldm.MAX_PORTS
    assert limits["snapshot_service"] == mrldm.SNAPSHOT_SERVICE


def _files(prefix: str) -> list[str]:
    return [f for f in os.listdir("/dev/shm") if f.startswith(prefix + "_")]


def test_a_step_without_a_service_times_out_at_its_deadline_and_close_leaves_nothing() -> None:
    prefix = f"mrldmtest_pykit_{os.getpid()}"
    header = SnapshotHeader(lane_count=0, sequence=1, dt_s=0.1)
    agents = (AgentState * 1)()
    with Host(prefix, max_agents=4) as host:
        assert not host.service_connected()
        started = time.monotonic()
        with pytest.raises(Timeout):
            host.step(header, agents, deadline_s=0.05)
        took = time.monotonic() - started
        assert 0.05 <= took < 1.0, took
        assert header.session == host.session and header.protocol_version == mrldm.PROTOCOL_VERSION
    assert _files(prefix) == []
    assert mrldm.release_prefix(prefix)


class _Loopback(mrldm.Peer):
    """A peer whose transport is a list of response headers."""

    def __init__(self, queued: list[mrldm.ResponseHeader]) -> None:
        super().__init__()
        self.queued = queued

    def close(self) -> None:
        self.queued = []

    def step(self, header: SnapshotHeader, deadline_s: float) -> mrldm.ResponseHeader:
        self._stamp(header)

        def mine() -> mrldm.ResponseHeader | None:
            if not self.queued:
                return None
            h = self.queued.pop(0)
            return h if self._answers(h, header) else None

        return self._until(deadline_s, mine)


def test_a_peer_takes_only_the_response_of_its_session_and_sequence() -> None:
    with _Loopback([]) as peer:
        header = SnapshotHeader(sequence=7)
        other_session = mrldm.ResponseHeader(session=peer.session ^ 1, sequence=7)
        old_sequence = mrldm.ResponseHeader(session=peer.session, sequence=6)
        answer = mrldm.ResponseHeader(session=peer.session, sequence=7, agent_count=3)
        peer.queued = [other_session, old_sequence, answer]
        got = peer.step(header, deadline_s=1.0)
        assert got is answer and got.agent_count == 3
        assert header.session == peer.session and header.protocol_version == mrldm.PROTOCOL_VERSION
        peer.queued = [other_session]
        with pytest.raises(Timeout):
            peer.step(header, deadline_s=0.02)
    assert peer.queued == []
    assert _Loopback([]).session != _Loopback([]).session


def test_waiting_for_a_service_that_is_not_there_takes_the_timeout() -> None:
    prefix = f"mrldmtest_pywait_{os.getpid()}"
    with Host(prefix, max_agents=1) as host:
        started = time.monotonic()
        assert not host.wait_for_service(0.05)
        assert 0.05 <= time.monotonic() - started < 1.0
    assert _files(prefix) == []
