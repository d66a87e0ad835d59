"""Track geometry: lap lengths, Frenet round trips and the offset gradient (closed forms of P4 §9)."""

import math

import numpy as np
import pytest

from ioc_envs.envs.driving.track import LANE_WIDTH, circle, oval, track_by_name
from ioc_envs.errors import ConfigError


def test_oval_length_is_two_straights_and_two_half_circles():
    assert oval().length == pytest.approx(2 * 200 + 2 * math.pi * 53.6, rel=1e-14)


def test_oval_closes_where_it_starts():
    end, heading = oval().segments[-1].end()
    assert np.allclose(end, (0.0, 0.0), atol=1e-9) and heading == pytest.approx(2 * math.pi)


@pytest.mark.parametrize("track", [oval(), circle(50.0), circle(500.0)], ids=lambda t: t.name)
def test_frenet_round_trip(track):
    rng = np.random.default_rng(0)
    s = rng.uniform(0, track.length, 200)
    n = rng.uniform(-2.0, LANE_WIDTH + 2.0, 200)
    points, headings = track.point(s, n)
    frame = track.project(points)
    assert np.allclose(frame.progress, s, atol=1e-9)
    assert np.allclose(frame.offset, n, atol=1e-9)
    assert np.allclose(np.cos(frame.heading - headings), 1.0)


def test_oval_points_by_hand():
    track = oval()
    # 50 m along the first straight, 1 m left of the right lane's centerline
    assert np.allclose(track.point(50.0, 1.0)[0], [[50.0, 1.0]])
    # apex of the first turn: centre (200, 53.6), outermost point (253.6, 53.6)
    assert np.allclose(track.point(200 + math.pi * 53.6 / 2)[0], [[253.6, 53.6]])
    frame = track.project([[253.6 - 3.6, 53.6]])
    assert frame.offset[0] == pytest.approx(3.6) and frame.curvature[0] == pytest.approx(1 / 53.6)


def test_offset_and_progress_gradients_match_finite_differences():
    track, rng, eps = oval(), np.random.default_rng(1), 1e-6
    points, _ = track.point(rng.uniform(0, track.length, 50), rng.uniform(-1, 4, 50))
    frame = track.project(points)
    for axis in range(2):
        step = np.zeros(2)
        step[axis] = eps
        plus, minus = track.project(points + step), track.project(points - step)
        assert np.allclose((plus.offset - minus.offset) / (2 * eps), frame.normal[:, axis], atol=1e-6)
        ds = np.mod(plus.progress - minus.progress + 1, track.length) - 1
        assert np.allclose(ds / (2 * eps), frame.progress_gradient()[:, axis], atol=1e-6)


def test_track_names():
    assert track_by_name("circle-r25").length == pytest.approx(2 * math.pi * 25)
    with pytest.raises(ConfigError, match="unknown track"):
        track_by_name("figure-eight")
    with pytest.raises(ConfigError, match="radius"):
        circle(2.0)


def test_gap_is_the_forward_progress_mod_the_lap():
    """Within one lap (the fast path) and beyond it, ``gap`` is (ahead - behind) mod L."""
    track, rng = oval(), np.random.default_rng(5)
    L = track.length
    for scale in (1.0, 3.0):                       # progresses in [0, L), then in [0, 3L)
        ahead, behind = rng.uniform(0, scale * L, (200, 7)), rng.uniform(0, scale * L, (200, 1))
        np.testing.assert_array_equal(track.gap(ahead, behind), np.mod(ahead - behind, L))
        assert np.all((track.gap(ahead, behind) >= 0) & (track.gap(ahead, behind) < L))
