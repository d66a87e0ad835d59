"""The particle-filter planner: Table P4-5's ordering of planners on circular tracks."""

import numpy as np
import pytest

from ioc_envs.envs.driving.drivers import COMMON, DRIVERS
from ioc_envs.envs.driving.planner import ParticlePlanner
from ioc_envs.envs.driving.requirements import Requirements
from ioc_envs.envs.driving.simulate import drive
from ioc_envs.envs.driving.track import circle, oval
from ioc_envs.envs.driving.traffic import TABLE_P4_2, TRAFFIC

#: Table P4-5 (km/h): radius -> Planner C, 1..5
TABLE_P4_5 = {500: (46.4, 46.0, 40.0, 49.7, 44.6, 44.3), 100: (41.0, 36.4, 26.0, 49.3, 34.5, 34.1),
              50: (35.6, 29.7, 19.4, 49.0, 27.7, 27.5), 25: (28.3, 23.2, 13.8, 48.2, 20.8, 20.7)}


def mean_speed(params, radius, steps=120, seed=0):
    req = Requirements(circle(radius))
    log = drive(ParticlePlanner(params, req), req, TRAFFIC["none"], steps, np.random.default_rng(seed), name="p")
    return log.states[steps // 4:, 3].mean() * 3.6


def test_table_p4_5_ordering_on_two_radii():
    speeds = {r: [mean_speed(p, r) for p in (COMMON, DRIVERS["driver2"], DRIVERS["driver3"])] for r in (100, 25)}
    for r, (c, two, three) in speeds.items():
        assert two < c < three                                       # Planner 2 slowest, 3 fastest
    assert speeds[25][0] < speeds[100][0] and speeds[25][1] < speeds[100][1]   # slower in tighter turns
    assert abs(speeds[25][2] - speeds[100][2]) < 5.0                 # Planner 3 nearly constant (thesis: 1.1 km/h)


@pytest.mark.slow
def test_table_p4_5_every_planner_and_radius():
    planners = (COMMON,) + tuple(DRIVERS.values())
    table = {r: np.array([mean_speed(p, r, steps=240) for p in planners]) for r in TABLE_P4_5}
    for r, speeds in table.items():
        assert np.argmin(speeds) == 2                                 # Planner 2 slowest on every radius
        assert np.all(np.abs(speeds - np.array(TABLE_P4_5[r])) < 12.0)
    radii = sorted(table, reverse=True)
    assert all(np.all(table[a][[0, 1, 2, 4, 5]] > table[b][[0, 1, 2, 4, 5]]) for a, b in zip(radii, radii[1:]))


def _traffic_drive(seed, steps=120):
    req = Requirements(oval())
    return drive(ParticlePlanner(COMMON, req, TABLE_P4_2), req, TABLE_P4_2, steps, np.random.default_rng(seed),
                 name="C")


def test_planner_in_traffic_is_seeded():
    a, b = _traffic_drive(1, steps=40), _traffic_drive(1, steps=40)
    np.testing.assert_array_equal(a.inputs, b.inputs)


@pytest.fixture(scope="module")
def traffic_drives():
    """Planner C on the oval with the OVs of Table P4-2, 60 s from each of eight seeds."""
    return [_traffic_drive(seed) for seed in range(8)]


@pytest.mark.slow
def test_planner_tracks_the_centerline_in_traffic_over_seeds(traffic_drives):
    """The rms centerline distance (at the preview point) of a drive, as a statistic over seeds: its
    median below 2 m (one seed's value moves with round-off: the drives are chaotic, see below)."""
    rms = [np.sqrt(log.requirement("centerline").mean()) for log in traffic_drives]
    assert np.median(rms) < 2.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 16 item 1 open: Planner C's proposal is the (P4-8) driver model, which "
                                       "stalls in the turns with the common Q; a stalled EV is driven through by OVs "
                                       "from behind (they do not react), so separations near 0 m occur on seeds 4, 6 and 7")
def test_planner_keeps_its_distance_in_traffic_on_every_seed(traffic_drives):
    """A separation (centre to centre, along the lane) of at least 5 m, a car length, on every seed."""
    assert min(log.context.separation.min() for log in traffic_drives) > 5.0
