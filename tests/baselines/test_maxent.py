"""baselines.maxent: the admissible coordinates of the reward weights, their derivatives, support."""

import casadi as ca
import numpy as np
import pytest

import ioc_envs
import methods
from baselines.maxent import RewardScale, blocks_psd, lower_factor
from ioc_envs import Normalization, ProblemSpec
from tests.baselines.psd_system import lq_spec

PENDULUM = "ioc_envs/Pendulum-v0"


@pytest.mark.parametrize("S", [np.array([[4.0, 1.0], [1.0, 3.0]]), np.array([[1.0, 2.0], [2.0, 4.0]]),
                               np.zeros((2, 2)), np.diag([0.0, 2.0, 5.0])])
def test_lower_factor(S):
    M = lower_factor(S)
    np.testing.assert_allclose(M @ M.T, S, atol=1e-12)
    assert np.all(np.triu(M, 1) == 0) and np.all(np.diag(M) >= 0)
    if np.linalg.eigvalsh(S).min() > 0:
        np.testing.assert_allclose(M, np.linalg.cholesky(S), atol=1e-12)


def test_coordinates_reproduce_the_weights_and_every_box_point_is_admissible():
    spec = ioc_envs.spec(PENDULUM)                   # theta = (Q11, Q12, Q22, r, R), Q PSD, R = 1
    scale = RewardScale(spec, 1e12)
    for theta in ([10.0, 0.0, 10.0, 1.0, 1.0], [1.0, 2.0, 4.0, 0.0, 1.0], [0.0, 0.0, 3.0, 0.5, 1.0]):
        y = scale.coordinates(np.array(theta), 2.5)
        assert np.all(y >= scale.lower) and np.all(y <= scale.upper)
        np.testing.assert_allclose(scale.weights(y), 2.5 * np.array(theta), atol=1e-12)
        np.testing.assert_allclose(scale.theta(y), theta, atol=1e-12)
    rng = np.random.default_rng(0)
    for _ in range(200):  # any point of the box is an admissible normalised theta
        y = np.clip(rng.standard_normal(len(scale.lower)) * 3, scale.lower, scale.upper)
        y[-1] = rng.uniform(0.1, 5.0)
        theta = scale.theta(y)
        assert theta[-1] == pytest.approx(1.0) and spec.inadmissibility(theta) is None
        assert np.linalg.eigvalsh(np.array([[theta[0], theta[1]], [theta[1], theta[2]]])).min() >= -1e-12


def test_chain_rule_against_finite_differences():
    """Gradient and Hessian in y of f(w(y)) for a non-quadratic f, against central differences."""
    scale = RewardScale(ioc_envs.spec(PENDULUM), 1e12)
    a = np.array([0.3, -0.2, 0.5, 0.1, 0.7])

    def f(w):  # value, gradient, Hessian of sum(a * w) + 0.1 * sum(w^3)
        return a @ w + 0.1 * np.sum(w ** 3), a + 0.3 * w ** 2, np.diag(0.6 * w)

    y = np.array([0.4, 1.3, -0.7, 0.9, 1.7])
    _, grad, hess = scale.chain(y, *f(scale.weights(y)))
    step = 1e-6 * np.eye(len(y))
    fd_grad = [(f(scale.weights(y + e))[0] - f(scale.weights(y - e))[0]) / 2e-6 for e in step]
    fd_hess = [(scale.chain(y + e, *f(scale.weights(y + e)))[1] - scale.chain(y - e, *f(scale.weights(y - e)))[1])
               / 2e-6 for e in step]
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-7)
    np.testing.assert_allclose(hess, fd_hess, rtol=1e-6, atol=1e-8)


def test_blocks_psd_is_scale_free():
    spec = lq_spec(psd=True)
    assert blocks_psd(spec, np.array([2.0, 0.5, 1.0, 1.0])) and blocks_psd(spec, 1e-6 * np.array([1.0, 1.0, 1.0, 0.0]))
    assert not blocks_psd(spec, np.array([1.0, 2.0, 1.0, 1.0])) and not blocks_psd(spec, 1e6 * np.array([1, 2, 1, 1.0]))


def _spec(**kwargs):
    base = {"name": "cases", "n_x": 2, "n_u": 1, "horizon": 4, "dynamics": lambda x, u: ca.vertcat(x[0] + x[1], u[0]),
            "stage_features": lambda x, u: ca.vertcat(x[0] ** 2, 2 * x[0] * x[1], x[1] ** 2, u[0] ** 2),
            "param_names": ("Q11", "Q12", "Q22", "r"), "psd_blocks": (("Q", (("Q11", "Q12"), ("Q12", "Q22"))),)}
    return ProblemSpec.from_stage_cost(**{**base, **kwargs})


@pytest.mark.parametrize("kwargs, reason", [
    ({"normalization": Normalization.fix("Q11"), "param_lower": (0, -np.inf, 0, 0)}, "eliminated through"),
    ({"normalization": Normalization.fix("r"), "param_lower": (0, 0, 0, 0)}, "not expressible"),
    ({"normalization": Normalization.fix("r"), "param_lower": (1, -np.inf, 0, 0)}, "not expressible"),
])
def test_unsupported_admissible_sets_are_refused_before_fitting(kwargs, reason):
    spec = _spec(**kwargs)
    for name in ("maxent-local", "maxent-sampled", "guided-cost"):
        assert not methods.get(name).supports(spec)
        assert reason in methods.get(name).unsupported_reason(spec)
    assert methods.get("maxent-local").supports(_spec(normalization=Normalization.fix("r"),
                                                      param_lower=(0, -np.inf, 0, 0)))
