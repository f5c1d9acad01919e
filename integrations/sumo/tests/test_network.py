"""Finding the merge of a network: the acceleration lane of an on-ramp, the
auxiliary lane of a weave (an on-ramp lane that runs on to an exit) and a
ramp that joins at a junction, on networks netconvert builds from the
bundled scenarios."""

import subprocess
from pathlib import Path

import pytest
from mrldm_sumo import scenarios
from mrldm_sumo.network import RAMP_LANE_ID, NetworkError, find_merge


def net(name: str, tmp_path: Path) -> str:
    scenarios.write(name, str(tmp_path / name), end_s=10)
    return str(tmp_path / name / f"{name}.net.xml")


@pytest.mark.parametrize("name", ["ramp2", "ramp3", "weave2"])
def test_each_scenario_has_one_merge_found_without_lane_flags(name: str, tmp_path: Path) -> None:
    merge = find_merge(net(name, tmp_path))
    assert (merge.edge, merge.ramp_lane, merge.main_lane) == ("merge", "merge_0", "merge_1")
    lanes = {lane.id: lane for lane in merge.lanes}
    assert lanes[RAMP_LANE_ID].kind == "ramp" and lanes[RAMP_LANE_ID].end_s == merge.end_s > 0
    assert merge.continues_to == {"main_out"}


def test_a_ramp_joining_at_a_junction_ends_there_beside_the_lane_it_joins(tmp_path: Path) -> None:
    merge = find_merge(net("junction2", tmp_path))
    assert (merge.edge, merge.ramp_lane, merge.main_lane, merge.end_s) == ("merge", "ramp_0", "merge_0", 0.0)
    ramp = {lane.id: lane for lane in merge.lanes}[RAMP_LANE_ID]
    assert ramp.end_s == 0.0 and ramp.center_d < 0 and ramp.merges_into == 0
    # The ramp's lane and the junction lane it drives through lie before
    # s = 0, on the ramp; the main road's lanes keep their own.
    k, start = merge.lane_map["ramp_0"]
    assert merge.lanes[k].id == RAMP_LANE_ID and start < -300
    assert merge.lanes[merge.lane_map["main_in_0"][0]].id == 0
    assert merge.lanes[merge.lane_map["merge_1"][0]].id == 1


def test_a_weave_tells_the_vehicles_that_merge_from_those_that_leave(tmp_path: Path) -> None:
    merge = find_merge(net("weave2", tmp_path))
    assert not merge.leaves(["ramp", "merge", "main_out"])
    assert merge.leaves(["ramp", "merge", "exit"])
    assert merge.leaves(["main_in", "merge", "exit"])
    # The exit is not mapped: a vehicle that took it has left the frame.
    assert not any(lane.startswith("exit") for lane in merge.lane_map)


def diverge(tmp_path: Path) -> str:
    """A road whose rightmost lane, fed from the main road, leads only to an
    exit (an off-ramp's deceleration lane) and no on-ramp: no merge."""
    files = {
        "d.nod.xml": '<nodes><node id="A" x="-1000" y="0"/><node id="J1" x="0" y="0"/>'
        '<node id="J2" x="300" y="0"/><node id="B" x="1300" y="0"/><node id="X" x="700" y="-80"/></nodes>',
        "d.edg.xml": '<edges><edge id="main_in" from="A" to="J1" numLanes="2" speed="33.33"/>'
        '<edge id="merge" from="J1" to="J2" numLanes="3" speed="33.33"/>'
        '<edge id="main_out" from="J2" to="B" numLanes="2" speed="33.33"/>'
        '<edge id="exit" from="J2" to="X" numLanes="1" speed="25"/></edges>',
        "d.con.xml": '<connections><connection from="main_in" to="merge" fromLane="0" toLane="0"/>'
        '<connection from="main_in" to="merge" fromLane="0" toLane="1"/>'
        '<connection from="main_in" to="merge" fromLane="1" toLane="2"/>'
        '<connection from="merge" to="exit" fromLane="0" toLane="0"/>'
        '<connection from="merge" to="main_out" fromLane="1" toLane="0"/>'
        '<connection from="merge" to="main_out" fromLane="2" toLane="1"/></connections>',
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    netconvert = scenarios.tool("netconvert")
    args = ["-n", "d.nod.xml", "-e", "d.edg.xml", "-x", "d.con.xml", "-o", "d.net.xml", "--no-warnings", "true"]
    subprocess.run([netconvert, *args], cwd=tmp_path, check=True, stdout=subprocess.DEVNULL)
    return str(tmp_path / "d.net.xml")


def test_a_lane_the_main_road_feeds_towards_an_exit_is_no_merge(tmp_path: Path) -> None:
    # Its vehicles came from the main road and need not change left: no
    # merge, and the message says what was looked for.
    with pytest.raises(NetworkError, match="no acceleration lane .* no weave .* no ramp joining at a junction"):
        find_merge(diverge(tmp_path))
