"""A host that lies about its slice length, against a real `mrldm serve`
(started by tests/it/python_host.rs): its publisher holds one agent per
sample, and it overwrites iceoryx2's element count in the sample header
with a larger number before sending. The service must not read past the
host's shared memory: it answers INVALID_LENGTH with no commands, and
keeps serving honest snapshots.

    python lying_length.py PREFIX CLAIM...
"""

import ctypes
import sys
import time

import mrldm as m

INVALID_LENGTH = next(bit for bit, name in m.SNAPSHOT_STATUS_BITS.items() if name == "INVALID_LENGTH")
# iceoryx2 0.10's sample header (repr(C)), 48 bytes before the user
# header: node id (u128), publisher id (u128), element count (u64),
# payload offset (u64). The count is 16 bytes before the user header.
COUNT_BEFORE_USER_HEADER = 16


def send(host, header, agent, claim=None):
    """Sends one agent; with ``claim``, iceoryx2's count says ``claim``."""
    header.protocol_version = m.PROTOCOL_VERSION
    header.session = host.session
    sample = host.publisher.loan_slice_uninit(1)
    ctypes.memmove(sample.user_header_ptr, ctypes.addressof(header), ctypes.sizeof(header))
    ctypes.memmove(sample.payload_ptr, ctypes.addressof(agent), ctypes.sizeof(agent))
    count = ctypes.c_uint64.from_address(sample.user_header_ptr - COUNT_BEFORE_USER_HEADER)
    assert count.value == 1, f"iceoryx2's sample header changed its layout (count reads {count.value})"
    if claim is not None:
        count.value = claim
    sample.assume_init().send()
    host.notifier.notify()


def answer(host, sequence, deadline_s=5.0):
    end = time.monotonic() + deadline_s
    h = m.ResponseHeader()
    while time.monotonic() < end:
        got = host.subscriber.receive()
        if got is None:
            time.sleep(0.001)
            continue
        ctypes.memmove(ctypes.addressof(h), got.user_header_ptr, ctypes.sizeof(h))
        if h.session == host.session and h.sequence == sequence:
            return h, h.agent_count
    raise AssertionError(f"no answer to sequence {sequence}")


def main():
    prefix, claims = sys.argv[1], [int(c) for c in sys.argv[2:]]
    header = m.SnapshotHeader(lane_count=1, dt_s=0.1)
    header.lanes[0] = m.Lane(id=0, kind=m.LANE_MAIN, merges_into=-1, center_d_m=0.0, width_m=3.5)
    agent = m.AgentState(id=1, lane=0, flags=m.CONTROLLED, s_m=100.0, v_mps=25.0, length_m=4.8, width_m=1.9)
    with m.Host(prefix, max_agents=1) as host:
        assert host.wait_for_service(10.0), "no service"
        sequence = 0
        for claim in claims:
            header.sequence, header.time_s = sequence, 0.1 * sequence
            send(host, header, agent, claim)
            h, n = answer(host, sequence)
            assert h.status == INVALID_LENGTH and n == 0, f"claim {claim}: status {h.status}, {n} commands"
            # The lie left no trace: the same sequence, told honestly, is served.
            send(host, header, agent)
            h, n = answer(host, sequence)
            assert h.status == 0 and n == 1, f"after claim {claim}: status {h.status}, {n} commands"
            sequence += 1
            print(f"claim {claim}: INVALID_LENGTH, then the honest snapshot served")


if __name__ == "__main__":
    main()
