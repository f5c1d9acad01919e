"""A small Python host for mrldm: a platoon of five cars and one merger.

    python3 -m venv .venv && .venv/bin/pip install ./kits/python
    ./target/release/mrldm serve --prefix pyhost &      # terminal 1
    .venv/bin/python examples/python-host/host.py pyhost 300
"""

import sys

import mrldm as m

DT = 0.1


def main():
    prefix = sys.argv[1] if len(sys.argv) > 1 else "mrldm"
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 300
    with m.Host(prefix, max_agents=8) as host:
        run(host, steps)


def run(host, steps):
    header = m.SnapshotHeader(lane_count=2, dt_s=DT)
    header.lanes[0] = m.Lane(id=0, kind=m.LANE_MAIN, merges_into=-1, center_d_m=0.0, width_m=3.5)
    header.lanes[1] = m.Lane(id=10, kind=m.LANE_RAMP, merges_into=0, center_d_m=-3.5, width_m=3.5, end_s_m=400.0)
    agents = [m.AgentState(id=i + 1, lane=0, flags=m.CONTROLLED, profile=i % 5, s_m=150.0 - 35.0 * i,
                           v_mps=25.0, length_m=4.8, width_m=1.9) for i in range(5)]
    agents.append(m.AgentState(id=100, lane=10, flags=m.MERGING, s_m=60.0, d_m=-3.5, v_mps=22.0, length_m=4.8, width_m=1.9))
    answered = timeouts = decisions = 0
    for k in range(steps):
        header.sequence = k  # a session may start anywhere, 0 included
        header.time_s = k * DT
        try:
            resp, cmds = host.step(header, agents, deadline_s=0.5)
        except m.Timeout:
            timeouts += 1
            continue
        answered += 1
        by_id = {c.id: c for c in cmds}
        for a in agents:
            c = by_id.get(a.id)
            if c is not None:
                a.a_mps2 = c.accel_mps2
                decisions += c.decision != 0
            v = max(0.0, a.v_mps + a.a_mps2 * DT)
            a.s_m += 0.5 * (a.v_mps + v) * DT
            a.v_mps = v
        assert resp.sequence == k and resp.protocol_version == m.PROTOCOL_VERSION
    print(f"answered {answered} timeouts {timeouts} lag_decisions {decisions} protocol {m.PROTOCOL_VERSION}")


if __name__ == "__main__":
    main()
