"""The three variants behind the estimator interface, on drives of DrivingTrack-v0."""

import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import UnsupportedProblemError
from ioc_envs.envs.driving.drivers import COMMON
from methods.kalman_inverse.constraints import q_set, r_set
from methods.kalman_inverse.data import nominal_jacobian, step_data
from methods.kalman_inverse.estimators import KalmanInverseIII
from methods.kalman_inverse.likelihood import grad_constant_gamma, loglik_constant_gamma
from methods.kalman_inverse.priors import sigma_theta2
from methods.kalman_inverse.projected_gradient import curvature_preconditioner, projected_gradient_ascent
from methods.kalman_inverse.requirement_parameters import map_combination
from methods.kalman_inverse.statistics import SampleCovariances

ENV = "ioc_envs/DrivingTrack-v0"
VARIANTS = ["kalman-inverse-i", "kalman-inverse-ii", "kalman-inverse-iii"]


@pytest.fixture(scope="module")
def task1():
    return ioc_envs.spec(ENV), ioc_envs.driving_logs(ENV, 1, seed=0, driver="driver3", minutes=5.0)


@pytest.fixture(scope="module")
def task2():
    return ioc_envs.spec(ENV), ioc_envs.driving_logs(ENV, 1, seed=0, driver="driver3", traffic="table-p4-2",
                                                     minutes=5.0)


@pytest.mark.parametrize("name", VARIANTS)
def test_fits_are_admissible(name, task1):
    spec, logs = task1
    result = methods.make(name).fit(spec, logs, seed=0)
    assert result.ok and result.data_used["transitions"] == 600
    Q, R = result.params["Q"], result.params["R"]
    assert Q[0, 1] == 0 and np.all(R[0, 1:] == 0) and np.allclose(R, R.T)
    assert np.linalg.eigvalsh(Q).min() >= 1e-3 - 1e-12 and np.linalg.eigvalsh(R).min() >= 1e-3 - 1e-12
    if name.endswith("iii"):
        assert [float(result.params[n]) for n in ("s", "n_c", "d_min", "t_s")] == list(COMMON.theta.array())
        assert result.diagnostics["stored_numbers"] == 2 ** 2 + 3 * 4 ** 2 + 1


def test_variant_iii_is_algorithm_p4_1_on_the_batch_statistics(task1):
    spec, logs = task1
    data = step_data(logs, COMMON.theta)
    stats = SampleCovariances.batch(data.u, data.v, data.w, data.e)
    recursive = KalmanInverseIII._recursive_statistics(logs)
    for name in "UVWE":
        assert np.allclose(getattr(recursive, name), getattr(stats, name), rtol=1e-10, atol=1e-12)
    J_bar = nominal_jacobian(logs[0], COMMON.theta)
    direct = projected_gradient_ascent(lambda Q, R: loglik_constant_gamma(Q, R, J_bar, stats),
                                       lambda Q, R: grad_constant_gamma(Q, R, J_bar, stats), COMMON.Q, COMMON.R,
                                       q_set(), r_set(), precondition=curvature_preconditioner(600), max_iter=5000)
    result = methods.make("kalman-inverse-iii", common_prior=False, structural_prior=False).fit(spec, logs)
    assert np.allclose(result.params["Q"], direct.Q) and np.allclose(result.params["R"], direct.R)


def test_traffic_moves_the_obstacle_parameters_by_p4_18(task2):
    spec, logs = task2
    result = methods.make("kalman-inverse-ii").fit(spec, logs)
    personal = result.diagnostics["theta_personal"]
    sigma2 = sigma_theta2(600, 0.5)
    assert sigma2 == pytest.approx(1.0)                  # 5 min = T_1/2: theta = (theta^p + theta^c) / 2
    expected = map_combination([personal["d_min"], personal["t_s"]], COMMON.theta.array()[2:], sigma2)
    assert [float(result.params["d_min"]), float(result.params["t_s"])] == pytest.approx(list(expected))
    assert personal["d_min"] < 100 and 0 <= personal["t_s"] <= 10


def test_refuses_other_problems(task1):
    with pytest.raises(UnsupportedProblemError, match="driving logs"):
        methods.make("kalman-inverse-ii").fit(ioc_envs.spec("ioc_envs/LQR-v0"), task1[1])
    assert not methods.get("kalman-inverse-i").supports(ioc_envs.spec("ioc_envs/Pendulum-v0"))


def test_the_policy_is_the_planner_of_the_fit(task2):
    import gymnasium as gym

    from ioc_envs.envs.driving.drivers import DriverParams
    from ioc_envs.envs.driving.planner import ParticlePlanner
    from ioc_envs.envs.driving.requirements import Requirements, Theta
    from ioc_envs.envs.driving.track import oval

    spec, logs = task2
    result = methods.make("kalman-inverse-iii").fit(spec, logs, seed=4)
    env = gym.make(ENV, traffic="table-p4-2", minutes=0.5)
    obs, _ = env.reset(seed=0)
    params = DriverParams("fit", result.params["Q"], result.params["R"],
                          Theta(*(float(result.params[n]) for n in ("s", "n_c", "d_min", "t_s"))))
    planner = ParticlePlanner(params, Requirements(oval()))
    rng = np.random.default_rng()
    rng.bit_generator.state = result.policy.rng.bit_generator.state      # the same particles
    for _ in range(5):
        ovs = np.array([[obs[5] + obs[8], obs[7]]]) if obs[8] < 1000 else np.zeros((0, 2))
        expected = planner.decide(obs[:5], int(obs[7]), ovs, rng)
        action, _ = result.policy.predict(obs)
        np.testing.assert_allclose(action, expected)
        obs, reward, _, _, _ = env.step(action)
        assert np.isfinite(reward)
