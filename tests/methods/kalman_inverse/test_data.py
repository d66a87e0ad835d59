"""The vectorised data pass (:mod:`methods.kalman_inverse.data`) equals a per-sample loop written
here, its Jacobians J_k = H_kG_k + D_k equal finite differences of h(f(x) + g(x)u, u) in u, and one
:class:`StepGeometry` serves several θ (the lines of Algorithm P4-4) with the data of a fresh pass."""

import numpy as np
import pytest

import ioc_envs
from ioc_envs.envs.driving.drivers import COMMON
from ioc_envs.envs.driving.requirements import Theta
from methods.kalman_inverse.data import StepGeometry, requirements_of, step_data

ENV = "ioc_envs/DrivingTrack-v0"


@pytest.fixture(scope="module")
def logs():
    """Two drives of 2 min of Driver 3 in traffic (Task 2): obstacle rows active on some steps."""
    return ioc_envs.driving_logs(ENV, 2, seed=3, driver="driver3", traffic="table-p4-2", minutes=2.0)


def _per_sample(log, theta: Theta, reduced: bool):
    """(u, v, w, e, J) of the module docstring of :mod:`.data`, one step at a time."""
    req = requirements_of(log)
    obstacles = log.context.obstacles
    rows = []
    for k in range(1, log.steps + 1):
        x_prev, x, u, lane, obs = log.states[k - 1], log.states[k], log.inputs[k - 1], log.context.lane[k:k + 1], \
            obstacles[k:k + 1]
        x_pred, G = req.vehicle.f(x_prev), req.vehicle.g(x_prev)
        h, H, D = req.evaluate(theta, x_pred[None], np.zeros((1, 2)), lane, obs)
        J = H[0] @ G + D[0]
        e = req.targets - h[0]
        v = req.targets - req.evaluate(theta, x[None], u[None], lane, obs, jacobians=False)[0]
        n = 3 if reduced else 4
        rows.append((u, v[:n], (e - J @ u)[:n], e[:n], J[:n]))
    return [np.array(column) for column in zip(*rows)]


@pytest.mark.parametrize("reduced", [False, True], ids=["full", "traffic-free"])
def test_vectorised_pass_equals_the_per_sample_loop(logs, reduced):
    theta = Theta(0.4, 1.7, 9.0, 2.5)
    data = step_data(logs, theta, reduced=reduced)
    reference = [np.concatenate(parts) for parts in zip(*(_per_sample(log, theta, reduced) for log in logs))]
    assert data.count == sum(log.steps for log in logs)
    for name, got, want in zip("uvweJ", (data.u, data.v, data.w, data.e, data.J), reference):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=name)
    assert data.J.shape[1] == (3 if reduced else 4)


def test_jacobian_is_the_derivative_of_h_along_the_inputs(logs):
    """J_k = d/du h(f(x_{k-1}) + g(x_{k-1})u, u) at u = 0, by central differences (P4-3, P4-6)."""
    log, theta, step = logs[0], COMMON.theta, 1e-6
    req = requirements_of(log)
    data = step_data([log], theta)
    X, lane, obstacles = log.states[:-1], log.context.lane[1:], log.context.obstacles[1:]

    def h(u):
        return req.evaluate(theta, req.vehicle.step(X, u), u, lane, obstacles, jacobians=False)

    fd = np.stack([(h(np.tile(step * ei, (len(X), 1))) - h(np.tile(-step * ei, (len(X), 1)))) / (2 * step)
                   for ei in np.eye(2)], axis=-1)
    scale = np.maximum(1.0, np.abs(data.J).max(axis=(1, 2)))
    # no step of these drives lies within the difference step of the obstacle requirement's switch
    assert (np.abs(fd - data.J).max(axis=(1, 2)) / scale).max() < 1e-6
    assert (np.abs(data.J[:, 3]) > 0).sum() > 0.1 * log.steps                     # the obstacle row is exercised


def test_one_geometry_serves_several_theta(logs):
    geometry = StepGeometry(logs)
    for theta, reduced in ((Theta(0.3, 1.8, 8.0, 5.0), True), (Theta(0.3, 1.8, 10.3, 2.0), False)):
        shared, fresh = geometry.step_data(theta, reduced=reduced), step_data(logs, theta, reduced=reduced)
        for name in ("u", "v", "w", "e", "J"):
            np.testing.assert_array_equal(getattr(shared, name), getattr(fresh, name), err_msg=name)
