"""The SUMO host's lag rule against the service's (wire/README.md): what
the exports, the calibration data and the safety metrics use."""

from mrldm_sumo.host import Row
from mrldm_sumo.network import MAIN_LANE_ID0
from mrldm_sumo.run import follower_of, lags_of

# A row: (t, id, kind, lane, s (front), d, v, length, decision).
RAMP = 100


def row(vid: str, kind: str, lane: int, s: float, length: float = 5.0) -> Row:
    return Row(0.0, vid, kind, lane, s, 0.0, 20.0, length, "")


def test_a_lag_alongside_its_merger_is_its_lag() -> None:
    # The lag's front is 2 m ahead of the merger's, its rear 3 m behind it.
    merger = row("m", "merging", RAMP, 100.0)
    alongside = row("a", "main", MAIN_LANE_ID0, 102.0)
    behind = row("b", "main", MAIN_LANE_ID0, 80.0)
    assert lags_of([merger, alongside, behind]) == {"m": alongside}


def test_a_vehicle_wholly_ahead_is_not_the_lag() -> None:
    merger = row("m", "merging", RAMP, 100.0)
    ahead = row("a", "main", MAIN_LANE_ID0, 106.0)
    behind = row("b", "main", MAIN_LANE_ID0, 90.0)
    assert lags_of([merger, ahead, behind]) == {"m": behind}


def test_a_long_vehicle_lags_until_its_rear_passes() -> None:
    merger = row("m", "merging", RAMP, 100.0)
    truck = row("t", "main", MAIN_LANE_ID0, 115.0, length=18.0)
    assert lags_of([merger, truck]) == {"m": truck}


def test_a_lag_claimed_twice_lags_the_nearest_merger() -> None:
    near = row("near", "merging", RAMP, 95.0)
    far = row("far", "merging", RAMP, 130.0)
    lag = row("l", "main", MAIN_LANE_ID0, 90.0)
    assert lags_of([far, near, lag]) == {"near": lag}


def test_merging_vehicles_and_other_lanes_are_never_lags() -> None:
    merger = row("m", "merging", RAMP, 100.0)
    other_merger = row("o", "merging", RAMP, 90.0)
    left_lane = row("x", "main", MAIN_LANE_ID0 + 1, 95.0)
    assert lags_of([merger, other_merger, left_lane]) == {}


def test_a_merged_vehicle_is_followed_by_the_nearest_behind_in_its_lane() -> None:
    merged = row("m", "main", MAIN_LANE_ID0, 100.0)
    follower = row("f", "main", MAIN_LANE_ID0, 92.0)
    further = row("g", "main", MAIN_LANE_ID0, 70.0)
    assert follower_of([merged, further, follower], merged) == follower
