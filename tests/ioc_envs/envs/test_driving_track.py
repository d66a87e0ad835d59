"""DrivingTrack-v0: logs of the driver model (P4-8) and of the misspecified driver, the env's reward."""

import gymnasium as gym
import numpy as np
import pytest

import ioc_envs
from ioc_envs import ConfigError, DataError, DrivingLog
from ioc_envs.data import kinds
from ioc_envs.envs.driving.vehicle import INPUT_LIMITS, Vehicle

ENV = "ioc_envs/DrivingTrack-v0"


def test_logs_are_reproducible_valid_and_follow_the_vehicle():
    a = ioc_envs.driving_logs(ENV, 1, seed=3, driver="driver3", minutes=2.0)[0]
    b = ioc_envs.driving_logs(ENV, 1, seed=3, driver="driver3", minutes=2.0)[0]
    assert isinstance(a, DrivingLog) and a.steps == 240 and a.driver == "driver3"
    np.testing.assert_array_equal(a.inputs, b.inputs)
    kinds.get("driving-log").validate(ioc_envs.spec(ENV, minutes=2.0), [a])
    np.testing.assert_allclose(Vehicle().step(a.states[:-1], a.inputs), a.states[1:], atol=1e-12)   # (P4-3)
    assert np.all(np.abs(a.inputs) <= np.asarray(INPUT_LIMITS))


def test_driver_inputs_are_drawn_from_the_posterior_of_p4_8():
    """Whitened u_k - K_k e_k have identity covariance (driver 3 never reaches the input limits in Task 1)."""
    params = ioc_envs.params(ENV, driver="driver3", minutes=15.0)
    log, driver = params.driving_logs(1, seed=0)[0], params.expert()
    assert np.all(np.abs(log.inputs) < np.asarray(INPUT_LIMITS))
    z = []
    for k in range(log.steps):
        mean, sigma = driver.posterior(log.states[k], int(log.context.lane[k + 1]), log.context.obstacles[k + 1])
        z.append(np.linalg.solve(np.linalg.cholesky(sigma), log.inputs[k] - mean))
    z = np.array(z)
    assert np.allclose(z.mean(axis=0), 0, atol=0.1) and np.allclose(z.T @ z / len(z), np.eye(2), atol=0.12)


def test_driver_3_laps_the_oval_in_task_1():
    log = ioc_envs.driving_logs(ENV, 1, seed=1, driver="driver3", minutes=5.0)[0]
    travelled = np.sum(np.mod(np.diff(log.context.progress) + 100, 736.78) - 100)
    assert travelled / 736.78 > 4.5                         # about 45 km/h for 5 min
    assert np.sqrt(log.requirement("centerline").mean()) < 1.5


def test_task_2_has_traffic_and_lane_changes():
    log = ioc_envs.driving_logs(ENV, 1, seed=0, driver="driver3", traffic="table-p4-2", minutes=5.0)[0]
    assert log.context.obstacles.shape == (601, 7, 2)
    assert np.isfinite(log.context.separation).all() and np.abs(np.diff(log.context.lane)).sum() >= 2


def test_misspecified_driver_differs_and_drives():
    exact = ioc_envs.driving_logs(ENV, 1, seed=0, minutes=2.0)[0]
    mis = ioc_envs.driving_logs(ENV, 1, seed=0, minutes=2.0, demonstrator="misspecified")[0]
    assert mis.driver == "misspecified" and not np.allclose(mis.inputs, exact.inputs)
    assert 30 / 3.6 < mis.states[:, 3].mean() < 50 / 3.6


def test_env_reward_is_minus_the_stage_cost_of_the_drive():
    params = ioc_envs.params(ENV, driver="driver1", minutes=0.5)
    log = params.driving_logs(1, seed=2)[0]
    env = gym.make(ENV, driver="driver1", minutes=0.5)
    env.reset(seed=0)
    rewards = [env.step(u)[1] for u in log.inputs]
    np.testing.assert_allclose(rewards, -params.stage_costs(log.states, log.inputs), rtol=1e-12)


def test_bad_options():
    with pytest.raises(ConfigError, match="unknown driver"):
        ioc_envs.params(ENV, driver="driver9")
    with pytest.raises(ConfigError, match="unknown traffic"):
        ioc_envs.params(ENV, traffic="rush-hour")
    with pytest.raises(ConfigError, match="driving-log"):
        ioc_envs.demonstrations(ENV, 1, seed=0)
    with pytest.raises(ConfigError, match="not driving logs"):
        ioc_envs.driving_logs("ioc_envs/LQR-v0", 1, seed=0)
    env = gym.make(ENV, minutes=0.5)
    env.reset(seed=0)
    with pytest.raises(DataError):
        env.step([np.nan, 0.0])


def test_spec_objective_is_the_information_form_of_the_traffic_free_requirements():
    """theta' phi(x, u) = u'Q^-1 u / 2 + e'R^-1 e / 2 with e from the numpy requirement function."""
    import casadi as ca

    from ioc_envs.envs.driving.drivers import COMMON
    from ioc_envs.envs.driving.requirements import Requirements
    from ioc_envs.envs.driving.track import oval

    spec, req = ioc_envs.spec(ENV), Requirements(oval())
    Qi, Ri = np.linalg.inv(COMMON.Q), np.linalg.inv(COMMON.R[1:3, 1:3])
    theta = np.array([Qi[0, 0], Qi[1, 1], 1 / COMMON.R[0, 0], Ri[0, 0], Ri[0, 1], Ri[1, 1]])
    assert spec.inadmissibility(theta) is None
    x_sym, u_sym = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    phi = ca.Function("phi", [x_sym, u_sym], [spec.stage_features(x_sym, u_sym)])
    rng = np.random.default_rng(0)
    for s in (50.0, 300.0, 500.0):
        point, heading = req.track.point(s, 0.7)
        x = np.r_[point[0], heading[0] + 0.05, 12.0, 0.03]
        u = rng.normal(size=2) * [1.0, 0.05]
        xn = req.vehicle.step(x, u)
        h = req.evaluate(COMMON.theta, xn[None], u[None], np.array([0]), np.zeros((1, 0, 2)), jacobians=False)[0]
        e = req.targets[:3] - h[:3]
        R3 = np.linalg.inv(COMMON.R[:3, :3])
        expected = 0.5 * u @ Qi @ u + 0.5 * e @ R3 @ e
        assert float(theta @ np.asarray(phi(x, u)).ravel()) == pytest.approx(expected, rel=1e-10)


def test_reward_stays_finite_far_off_the_road():
    # far off the road J grows like the centerline distance and inverting Q^-1 + J'R^-1J is
    # singular in floating point; the information form of the likelihood is not
    env = gym.make("ioc_envs/DrivingTrack-v0").unwrapped
    env.reset(seed=0, options={"initial_state": [2.3e7, 3.6e7, 0.3, 20.0, 0.1]})
    _, reward, *_ = env.step(np.array([1.0, 0.1]))
    assert np.isfinite(reward) and reward < -1e10
