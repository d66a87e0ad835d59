"""The synthetic drivers of Table P4-3 against the input limits (issue 16, "the drivers that leave the model").

The findings of :mod:`ioc_envs.envs.driving.drivers` ("Drivers 1, 2, 4 and 5 leave the model"),
each checked against something computed independently of the driver code: the acceleration noise
of (P4-8) on the straight against its closed form, the sampled share beyond the limit against the
Gaussian tail, the source of the turn-entry braking against the gain's columns.
"""

import math

import numpy as np
import pytest

from ioc_envs.envs.driving.drivers import DRIVERS, KalmanDriver, kalman_factors, kalman_gain
from ioc_envs.envs.driving.requirements import Requirements
from ioc_envs.envs.driving.simulate import drive, start_state
from ioc_envs.envs.driving.track import oval
from ioc_envs.envs.driving.traffic import TRAFFIC
from ioc_envs.envs.driving.vehicle import INPUT_LIMITS, TS

REQ = Requirements(oval())
NO_OVS = np.zeros((0, 2))
A_LIMIT = INPUT_LIMITS[0]


def _tail(sd: float) -> float:
    """P(|N(0, sd^2)| > A_LIMIT)."""
    return math.erfc(A_LIMIT / (sd * math.sqrt(2)))


@pytest.mark.parametrize("name", sorted(DRIVERS))
def test_acceleration_noise_on_the_straight_is_the_closed_form(name):
    """On the centerline of the straight at v_nom only the velocity row of J_k sees u_1 (T_s), since the
    comfort row is linearised at u = 0 where dh^c/da_x = 0, so Sigma_11 = 1 / (1/q11 + T_s^2 (R^-1)_vv)."""
    p = DRIVERS[name]
    mean, Sigma = KalmanDriver(p, REQ).posterior(start_state(REQ), 0, NO_OVS)
    closed = 1.0 / (1.0 / p.Q[0, 0] + TS ** 2 * np.linalg.inv(p.R)[1, 1])
    assert Sigma[0, 0] == pytest.approx(closed, rel=1e-10)
    assert Sigma[1, 1] == pytest.approx(p.Q[1, 1], rel=1e-10) and abs(Sigma[0, 1]) < 1e-12
    assert np.allclose(mean, 0.0, atol=1e-12)


def test_noise_alone_leaves_the_limits_for_drivers_1_2_4_5():
    """The zero-mean noise of (P4-8) with the Table P4-3 values exceeds |a_x| = 6 m/s^2 on 1.8-5.9 % of the
    straight's steps for drivers 1, 2, 4, 5 (never for driver 3); the sampled share agrees with the tail."""
    rng = np.random.default_rng(0)
    x0 = start_state(REQ)
    tails = {}
    for name, p in DRIVERS.items():
        driver = KalmanDriver(p, REQ)
        sd = math.sqrt(driver.posterior(x0, 0, NO_OVS)[1][0, 0])
        tails[name] = _tail(sd)
        draws = np.array([driver.decide(x0, 0, NO_OVS, rng)[0] for _ in range(4000)])
        share = np.mean(np.abs(draws) > A_LIMIT)
        assert abs(share - tails[name]) <= 4 * math.sqrt(tails[name] * (1 - tails[name]) / 4000) + 1e-9
    assert tails["driver3"] < 1e-7
    assert all(0.015 < tails[n] < 0.07 for n in ("driver1", "driver2", "driver4", "driver5"))


@pytest.mark.parametrize("name", ["driver2", "driver5"])
def test_hard_braking_comes_from_the_centerline_row_and_hard_acceleration_from_the_velocity_row(name):
    """Where the mean input K_ke_k asks for more than 6 m/s^2, the columns of K_k say why: braking is
    supplied by the centerline error at the 10 m preview point (travelling less far reduces it in the
    turns), the acceleration afterwards by the velocity error against v_nom (measured: 92-113 % and
    87-97 % of the request for drivers 1, 2, 4, 5 on this drive)."""
    driver = KalmanDriver(DRIVERS[name], REQ)
    log = drive(driver, REQ, TRAFFIC["none"], 600, np.random.default_rng(0), name=name)
    parts = []
    for x_prev in log.states[:-1]:
        e, J = driver._linearised(x_prev, 0, NO_OVS)
        parts.append(kalman_gain(J, driver.params.Q, driver.params.R)[1][0] * e)
    parts = np.array(parts)
    mean = parts.sum(axis=1)
    brake, accelerate = mean < -A_LIMIT, mean > A_LIMIT
    assert brake.sum() >= 20 and accelerate.sum() >= 20
    assert parts[brake, 0].sum() / mean[brake].sum() > 0.8
    assert parts[accelerate, 1].sum() / mean[accelerate].sum() > 0.8


def test_driver3_drives_within_the_limits_without_stalling():
    log = drive(KalmanDriver(DRIVERS["driver3"], REQ), REQ, TRAFFIC["none"], 600, np.random.default_rng(0),
                name="driver3")
    assert np.all(np.abs(log.inputs) < np.asarray(INPUT_LIMITS))
    assert log.states[20:, 3].min() > 8.0                       # m/s, after the first 10 s


@pytest.mark.xfail(strict=True, reason="issue 16 item 1 open: drivers 1, 2, 4, 5 leave the model (module docstring)")
@pytest.mark.parametrize("name", ["driver1", "driver2", "driver4", "driver5"])
def test_drivers_stay_within_the_limits(name):
    log = drive(KalmanDriver(DRIVERS[name], REQ), REQ, TRAFFIC["none"], 600, np.random.default_rng(0), name=name)
    assert np.mean(np.any(np.abs(log.inputs) >= np.asarray(INPUT_LIMITS), axis=1)) < 0.01
    assert log.states[20:, 3].min() > 3.0


def test_gain_is_finite_far_off_the_road():
    """Huge J (a particle far off the road): K_k and a square root of Sigma_k stay finite, and match the
    covariance form (I - KJ)Q of (P4-6f) where that is well conditioned."""
    p = DRIVERS["driver2"]
    rng = np.random.default_rng(3)
    J = rng.normal(size=(5, 4, 2)) * np.array([1.0, 1e3, 1e6, 1e9, 1e12])[:, None, None]
    Gamma, K, S = kalman_factors(J, p.Q, p.R)
    assert np.all(np.isfinite(K)) and np.all(np.isfinite(S))
    Sigma = kalman_gain(J, p.Q, p.R)[2]
    assert np.allclose(S @ np.swapaxes(S, -1, -2), Sigma, rtol=1e-12, atol=0)
    assert np.all(np.linalg.eigvalsh(Sigma) > 0)
    plain = (np.eye(2) - p.Q @ J[0].T @ np.linalg.solve(Gamma[0], J[0])) @ p.Q
    assert np.allclose(Sigma[0], plain, rtol=1e-10, atol=1e-14)
