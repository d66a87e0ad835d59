"""h_theta of P4 §7: the corrected comfort constants, the obstacle ramp and the Jacobians."""

import numpy as np
import pytest

from ioc_envs.envs.driving.requirements import A_BAR, EPSILON, Requirements, Theta, comfort, obstacle
from ioc_envs.envs.driving.track import oval
from ioc_envs.envs.driving.traffic import TABLE_P4_2, separation
from ioc_envs.errors import ConfigError


@pytest.mark.parametrize("s, n_c", [(1.0, 1.0), (2.71, 0.95), (0.65, 0.9), (3.17, 0.89), (1.0, 2.0)])
def test_comfort_normalisation(s, n_c):
    assert comfort(0.0, 0.0, s, n_c)[0] == pytest.approx(0.0, abs=1e-12)
    assert comfort(A_BAR, 0.0, s, n_c)[0] == pytest.approx(A_BAR, rel=1e-12)
    assert comfort(0.0, A_BAR / s, s, n_c)[0] == pytest.approx(A_BAR, rel=1e-12)


def test_printed_constants_differ_unless_n_c_is_one():
    """The printed c^0 = (2 sqrt(eps)^n_c)^n_c is c_theta(0, 0) only for n_c = 1 (issue 16 item 3)."""
    def printed_c0(n_c):
        return (2 * np.sqrt(EPSILON) ** n_c) ** n_c

    def c00(n_c):                       # c_theta(0, 0) written out
        return (2 * EPSILON ** (n_c / 2)) ** (1 / n_c)

    assert printed_c0(1.0) == pytest.approx(c00(1.0))
    assert abs(printed_c0(0.9) - c00(0.9)) > 1e-3


def test_comfort_is_an_n_norm_without_eps():
    ax, ay, s, n_c = 1.5, -2.0, 1.7, 1.6
    expected = (abs(ax) ** n_c + abs(s * ay) ** n_c) ** (1 / n_c)
    assert comfort(ax, ay, s, n_c, eps=1e-14)[0] == pytest.approx(expected, rel=1e-6)


def test_obstacle_ramp():
    h, dd, dv = obstacle(np.array([10.0, 100.0, np.inf]), np.array([10.0, 10.0, 10.0]), 8.0, 5.0)
    assert np.allclose(h, [(8 + 50 - 10) / 5, 0.0, 0.0])
    assert np.allclose(dd, [-0.2, 0, 0]) and np.allclose(dv, [1, 0, 0])


def test_separation_to_the_nearest_vehicle_ahead_in_the_lane():
    track = oval()
    obstacles = TABLE_P4_2.at([0.0], track)
    assert separation(track, [50.0], [0], obstacles)[0] == pytest.approx(50.0)   # OV 1 at 100 m
    assert separation(track, [50.0], [1], obstacles)[0] == pytest.approx(300.0)  # OV 5 at 350 m
    assert separation(track, [0.0], [0], np.zeros((1, 0, 2)))[0] == np.inf


def test_jacobians_match_finite_differences():
    track = oval()
    requirements, rng, eps = Requirements(track), np.random.default_rng(0), 1e-6
    points, headings = track.point(rng.uniform(60, 95, 6), rng.uniform(-1, 4, 6))
    x = np.column_stack([points, headings + rng.uniform(-0.1, 0.1, 6), rng.uniform(8, 15, 6),
                         rng.uniform(-0.05, 0.05, 6)])
    u, lane = rng.standard_normal((6, 2)), np.array([0, 1, 0, 1, 0, 0])
    obstacles = TABLE_P4_2.at(np.zeros(6), track)
    theta = Theta(2.0, 0.9, 8.0, 5.0)
    h, H, D = requirements.evaluate(theta, x, u, lane, obstacles)
    assert (h[:, 3] > 0).any()                        # some steps are inside an obstacle ramp

    def value(xx, uu):
        return requirements.evaluate(theta, xx, uu, lane, obstacles, jacobians=False)

    H_fd = np.stack([(value(x + e, u) - value(x - e, u)) / (2 * eps) for e in eps * np.eye(5)], axis=-1)
    D_fd = np.stack([(value(x, u + e) - value(x, u - e)) / (2 * eps) for e in eps * np.eye(2)], axis=-1)
    assert np.allclose(H, H_fd, atol=1e-6) and np.allclose(D, D_fd, atol=1e-6)


def test_bad_theta():
    with pytest.raises(ConfigError, match="n_c"):
        Theta(1.0, 0.0, 8.0, 5.0)
