"""Finding the merges of a network: the acceleration lane of an on-ramp, on
the right or the left, the auxiliary lane of a weave (an on-ramp lane that
runs on to an exit) and a ramp that joins at a junction, one by one and all
at once along a corridor, on networks netconvert builds from the bundled
scenarios."""

import subprocess
from pathlib import Path

import mrldm
import pytest
from mrldm_sumo import scenarios
from mrldm_sumo.network import RAMP_LANE_ID, NetworkError, Road, find_road


def net(name: str, tmp_path: Path) -> str:
    scenarios.write(name, str(tmp_path / name), end_s=10)
    return str(tmp_path / name / f"{name}.net.xml")


@pytest.mark.parametrize("name", ["ramp2", "ramp3", "weave2"])
def test_each_scenario_has_one_merge_found_without_lane_flags(name: str, tmp_path: Path) -> None:
    road = find_road(net(name, tmp_path))
    (merge,) = road.ramps
    assert (merge.edge, merge.ramp_lane, merge.main_lane) == ("merge", "merge_0", "merge_1")
    lanes = {lane.id: lane for lane in road.lanes}
    kind = "auxiliary" if name == "weave2" else "ramp"
    assert lanes[RAMP_LANE_ID].kind == kind and lanes[RAMP_LANE_ID].end_s == merge.end_s > 0
    assert merge.continues_to == {"main_out"}


def test_a_ramp_joining_at_a_junction_ends_there_beside_the_lane_it_joins(tmp_path: Path) -> None:
    road = find_road(net("junction2", tmp_path))
    (merge,) = road.ramps
    assert (merge.edge, merge.ramp_lane, merge.main_lane, merge.end_s) == ("merge", "ramp_0", "merge_0", 0.0)
    ramp = {lane.id: lane for lane in road.lanes}[RAMP_LANE_ID]
    assert ramp.end_s == 0.0 and ramp.center_d < 0 and ramp.merges_into == 0
    # The ramp's lane and the junction lane it drives through lie before
    # s = 0, on the ramp; the main road's lanes keep their own.
    k, start = road.lane_map["ramp_0"]
    assert road.lanes[k].id == RAMP_LANE_ID and start < -300
    assert road.lanes[road.lane_map["main_in_0"][0]].id == 0
    assert road.lanes[road.lane_map["merge_1"][0]].id == 1


def test_a_weave_tells_the_vehicles_that_merge_from_those_that_leave(tmp_path: Path) -> None:
    road = find_road(net("weave2", tmp_path))
    (merge,) = road.ramps
    assert not merge.leaves(["ramp", "merge", "main_out"])
    assert merge.leaves(["ramp", "merge", "exit"])
    assert merge.leaves(["main_in", "merge", "exit"])
    # The exit is not mapped: a vehicle that took it has left the frame.
    assert not any(lane.startswith("exit") for lane in road.lane_map)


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
        find_road(diverge(tmp_path))


def corridor(tmp_path: Path) -> Road:
    return find_road(net("corridor4", tmp_path))


def test_a_corridor_pairs_every_merge_in_one_frame(tmp_path: Path) -> None:
    road = corridor(tmp_path)
    got = [(r.lane_id, r.kind, r.side, r.ramp_lane, r.main_lane, r.target) for r in road.ramps]
    assert got == [
        (100, "ramp", "right", "acc1_0", "acc1_1", 0),
        (101, "ramp", "left", "acc2_2", "acc2_1", 1),
        (102, "auxiliary", "right", "weave_0", "weave_1", 0),
        (103, "junction", "right", "r4_0", "main_out_0", 0),
    ]
    # Along the road, in order, each beside its main lane on its side.
    starts = [r.start_s for r in road.ramps]
    assert starts == sorted(starts) and starts[0] == 0.0
    lanes = {lane.id: lane for lane in road.lanes}
    assert lanes[101].center_d > lanes[1].center_d > lanes[0].center_d > lanes[100].center_d
    assert lanes[103].start_s == lanes[103].end_s == road.ramps[3].start_s
    # Every main-road lane is mapped once, the exit is not.
    for edge in ["main_in", "acc1", "m2", "acc2", "m3", "weave", "m4", "main_out"]:
        assert f"{edge}_0" in road.lane_map and f"{edge}_1" in road.lane_map, edge
    assert not any(lane.startswith("exit") for lane in road.lane_map)
    assert road.lanes[road.lane_map["m3_0"][0]].id == 0 and road.lanes[road.lane_map["acc2_0"][0]].id == 0
    # The wire takes the road as it is.
    kinds = {"main": mrldm.LANE_MAIN, "ramp": mrldm.LANE_RAMP, "auxiliary": mrldm.LANE_AUXILIARY}
    assert {lane.kind for lane in road.lanes} <= set(kinds)


def test_ramp_lane_flags_restrict_and_name_what_is_not_a_merge(tmp_path: Path) -> None:
    path = net("corridor4", tmp_path)
    road = find_road(path, ["acc2_2", "r4_0"])
    assert [(r.lane_id, r.ramp_lane) for r in road.ramps] == [(100, "acc2_2"), (101, "r4_0")]
    assert road.ramps[0].start_s == 0.0
    with pytest.raises(NetworkError, match="--ramp-lane m2_0 is not the ramp lane of a merge"):
        find_road(path, ["m2_0"])
    with pytest.raises(NetworkError, match="--ramp-lane nope: no such lane"):
        find_road(path, ["nope"])
    with pytest.raises(NetworkError, match="--main-lane pairs one --ramp-lane"):
        find_road(path, None, main_lane="acc1_1")


def two_directions(tmp_path: Path) -> str:
    """Both directions of a freeway, each with an on-ramp's acceleration
    lane: eastbound at y = 0, westbound at y = 20 running the other way."""
    nodes = [("A", -1000, 0), ("J1", 0, 0), ("J2", 250, 0), ("B", 1500, 0), ("R", -400, -60)]
    nodes += [("C", 1500, 20), ("K1", 500, 20), ("K2", 250, 20), ("D", -1000, 20), ("S", 900, 80)]
    edges = [("e_in", "A", "J1", 2), ("e_acc", "J1", "J2", 3), ("e_out", "J2", "B", 2), ("e_ramp", "R", "J1", 1)]
    edges += [("w_in", "C", "K1", 2), ("w_acc", "K1", "K2", 3), ("w_out", "K2", "D", 2), ("w_ramp", "S", "K1", 1)]
    cons = [("e_ramp", "e_acc", 0, 0), ("w_ramp", "w_acc", 0, 0)]
    for d in ("e", "w"):
        for i in range(2):
            cons += [(f"{d}_in", f"{d}_acc", i, i + 1), (f"{d}_acc", f"{d}_out", i + 1, i)]
    (tmp_path / "t.nod.xml").write_text(
        "<nodes>" + "".join(f'<node id="{n}" x="{x}" y="{y}"/>' for n, x, y in nodes) + "</nodes>"
    )
    (tmp_path / "t.edg.xml").write_text(
        "<edges>"
        + "".join(f'<edge id="{e}" from="{a}" to="{b}" numLanes="{n}" speed="33.33"/>' for e, a, b, n in edges)
        + "</edges>"
    )
    (tmp_path / "t.con.xml").write_text(
        "<connections>"
        + "".join(f'<connection from="{a}" to="{b}" fromLane="{f}" toLane="{t}"/>' for a, b, f, t in cons)
        + "</connections>"
    )
    netconvert = scenarios.tool("netconvert")
    args = ["-n", "t.nod.xml", "-e", "t.edg.xml", "-x", "t.con.xml", "-o", "t.net.xml", "--no-warnings", "true"]
    subprocess.run([netconvert, *args], cwd=tmp_path, check=True, stdout=subprocess.DEVNULL)
    return str(tmp_path / "t.net.xml")


def test_each_direction_of_a_freeway_gets_a_corridor_of_its_own(tmp_path: Path) -> None:
    road = find_road(two_directions(tmp_path))
    assert sorted((r.ramp_lane, r.target) for r in road.ramps) == [("e_acc_0", 0), ("w_acc_0", 10)]
    mains = sorted(lane.id for lane in road.lanes if lane.kind == "main")
    assert mains == [0, 1, 10, 11]
    # The second corridor lies 1,000 km on, so no vehicle of one is near one of the other.
    second = next(r for r in road.ramps if r.target == 10)
    assert second.start_s == 1e6 and road.lane_map["w_in_0"][1] < 1e6 < road.lane_map["w_out_0"][1]
    assert road.lanes[road.lane_map["e_out_1"][0]].id == 1 and road.lanes[road.lane_map["w_out_1"][0]].id == 11
    zones = {road.zone[road.lane_map[n][0]] for n in ("e_acc_1", "w_acc_1")}
    assert len(zones) == 2
