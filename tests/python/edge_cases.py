"""What a Python host over the iceoryx2 package must get right, against a
real `mrldm serve` (started by tests/it/python_host.rs):

- a snapshot larger than the publisher's initial slice is still sent
  (PowerOfTwo allocation), and answered;
- a session may start at sequence 0;
- a host that outlives the service removes the prefix's last file on close.

    python edge_cases.py PREFIX SERVICE_PID
"""

import os
import signal
import sys
import time

import mrldm as m


def prefix_files(prefix):
    return sorted(f for f in os.listdir("/dev/shm") if f.startswith(prefix + "_"))


def exited(pid):
    """The process has exited (gone, or a zombie its parent has not reaped)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            return any(line.startswith("State:") and "Z" in line.split()[1] for line in f)
    except FileNotFoundError:
        return True


def main():
    prefix, service_pid = sys.argv[1], int(sys.argv[2])
    header = m.SnapshotHeader(lane_count=2, dt_s=0.1)
    header.lanes[0] = m.Lane(id=0, kind=m.LANE_MAIN, merges_into=-1, center_d_m=0.0, width_m=3.5)
    header.lanes[1] = m.Lane(id=10, kind=m.LANE_RAMP, merges_into=0, center_d_m=-3.5, width_m=3.5, end_s_m=400.0)
    n = 40
    agents = (m.AgentState * n)()
    for i in range(n - 1):
        agents[i] = m.AgentState(id=i + 1, lane=0, flags=m.CONTROLLED, s_m=1000.0 - 30.0 * i, v_mps=25.0,
                                 length_m=4.8, width_m=1.9)
    agents[n - 1] = m.AgentState(id=500, lane=10, flags=m.MERGING, s_m=700.0, d_m=-3.5, v_mps=22.0, length_m=4.8,
                                 width_m=1.9)
    with m.Host(prefix, max_agents=4) as host:
        assert host.wait_for_service(10.0), "no service"
        decided = 0
        for k in range(30):
            header.sequence = k
            header.time_s = 0.1 * k
            resp, cmds = host.step(header, agents, deadline_s=2.0)
            assert resp.status == 0, f"step {k}: status {resp.status}"
            assert len(cmds) == n - 1, f"{len(cmds)} commands for {n - 1} controlled agents"
            assert all(m.AGENT_STATUSES.get(c.status) == "ok" for c in cmds)
            decided += sum(1 for c in cmds if c.decision != 0)
        assert decided >= 30, f"the lag decided {decided} times in 30 steps"
        print(f"answered 30 snapshots of {n} agents from a publisher sized for 4; lag decisions {decided}")
        os.kill(service_pid, signal.SIGTERM)
        deadline = time.monotonic() + 10
        while host.service_connected() or not exited(service_pid):
            assert time.monotonic() < deadline, "the service did not stop"
            time.sleep(0.01)
        # The host outlives the service: it is the last user of the prefix.
    left = prefix_files(prefix)
    assert not left, f"the host left {left}"
    print("no file left under the prefix")


if __name__ == "__main__":
    main()
