"""A Python host on "another machine": mrldm.remote over zenoh, through
``mrldm-gateway``. Steps a platoon and a merger (constant speeds) and writes
every step's agents and commands as JSON, so that a shared-memory client
can replay the inputs and compare.

    python remote_host.py PREFIX ENDPOINT OUT.json [STEPS]
"""

import json
import sys

from mrldm import CONTROLLED, LANE_MAIN, LANE_RAMP, MERGING, AgentState, Lane, SnapshotHeader, Timeout
from mrldm.remote import RemoteHost


def main():
    prefix, endpoint, out = sys.argv[1:4]
    steps = int(sys.argv[4]) if len(sys.argv) > 4 else 100
    header = SnapshotHeader(lane_count=2, dt_s=0.05)
    header.lanes[0] = Lane(id=0, kind=LANE_MAIN, merges_into=-1, center_d_m=0.0, width_m=3.5, end_s_m=0.0)
    header.lanes[1] = Lane(id=1, kind=LANE_RAMP, merges_into=0, center_d_m=-3.5, width_m=3.5, end_s_m=260.0)
    agents = [dict(id=k + 1, lane=0, flags=CONTROLLED, profile=k % 3, s=150.0 - 30.0 * k, d=0.0, v=24.0 + k % 3,
                   a=0.0, length=4.6, width=1.8) for k in range(5)]
    agents.append(dict(id=100, lane=1, flags=MERGING, profile=0, s=120.0, d=-3.5, v=21.0, a=0.0, length=4.4, width=1.8))
    record = []
    with RemoteHost(prefix, connect=[endpoint]) as host:
        if not host.wait_for_gateway(20.0):
            sys.exit("no gateway")
        for k in range(steps):
            header.sequence = k + 1
            header.time_s = k * 0.05
            states = [AgentState(id=a["id"], lane=a["lane"], flags=a["flags"], profile=a["profile"], s_m=a["s"], d_m=a["d"],
                                 v_mps=a["v"], a_mps2=a["a"], length_m=a["length"], width_m=a["width"]) for a in agents]
            try:
                h, cmds = host.step(header, states, 2.0)
            except Timeout:
                sys.exit(f"step {k}: timeout")
            record.append(dict(t=header.time_s, dt=header.dt_s, agents=[dict(a) for a in agents],
                               acceleration=[c.accel_mps2 for c in cmds], decision=[c.decision for c in cmds],
                               sequence=h.sequence))
            for a in agents:
                a["s"] += a["v"] * 0.05
    json.dump(dict(steps=record), open(out, "w"))
    print(json.dumps(dict(steps=len(record), decisions=sorted({d for r in record for d in r["decision"]}))))


if __name__ == "__main__":
    main()
