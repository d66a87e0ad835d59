"""The projected Newton solver of the constant-Γ MAP problem reaches the maximiser of Algorithm P4-1
and of scipy.optimize on the same objective; its derivatives match finite differences."""

import numpy as np
import pytest
from scipy.optimize import Bounds, NonlinearConstraint, minimize

import ioc_envs
import methods
from ioc_envs import ConfigError
from ioc_envs.envs.driving.drivers import COMMON
from methods.kalman_inverse.constraints import EPS_LAMBDA, q_set, r_set
from methods.kalman_inverse.data import nominal_jacobian, step_data
from methods.kalman_inverse.likelihood import grad_constant_gamma, loglik_constant_gamma
from methods.kalman_inverse.newton import ConstantGammaProblem, newton_ascent
from methods.kalman_inverse.priors import Prior, sigma_theta2
from methods.kalman_inverse.projected_gradient import curvature_preconditioner, projected_gradient_ascent
from methods.kalman_inverse.statistics import SampleCovariances

ENV = "ioc_envs/DrivingTrack-v0"


@pytest.fixture(scope="module")
def drive():
    """Variant II's statistics of 5 min of Driver 3 in traffic (Task 2) at θ^c, and J̄."""
    log = ioc_envs.driving_logs(ENV, 1, seed=0, driver="driver3", traffic="table-p4-2", minutes=5.0)[0]
    data = step_data([log], COMMON.theta)
    return SampleCovariances.batch(data.u, data.v, data.w, data.e), nominal_jacobian(log, COMMON.theta)


def _problem(stats, J_bar, priors: bool):
    T = stats.count
    prior = Prior(COMMON.Q, COMMON.R, J_bar, sigma_theta2(T, 0.5) if priors else None, 1.0 / T if priors else None)
    return ConstantGammaProblem(stats, J_bar, prior, q_set(), r_set()), prior


def test_value_gradient_and_hessian(drive):
    stats, J_bar = drive
    problem, prior = _problem(stats, J_bar, True)
    Q, R = COMMON.Q + np.diag([0.5, 1e-4]), COMMON.R + 0.3 * np.eye(4)
    p = problem.pack(Q, R)
    value, grad, hess = problem.evaluate(p)
    # the value is the likelihood module's (P4-10) with constant Gamma plus (P4-12), written separately
    assert value == pytest.approx(loglik_constant_gamma(Q, R, J_bar, stats) + prior.value(Q, R), rel=1e-12)
    h = 1e-6 * np.maximum(np.abs(p), 1e-2)
    fd_grad = [(problem.evaluate(p + hi * ei, derivatives=False) - problem.evaluate(p - hi * ei, derivatives=False))
               / (2 * hi) for hi, ei in zip(h, np.eye(len(p)))]
    fd_hess = np.array([(problem.evaluate(p + hi * ei)[1] - problem.evaluate(p - hi * ei)[1]) / (2 * hi)
                        for hi, ei in zip(h, np.eye(len(p)))])
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-5, atol=1e-6 * np.abs(grad).max())
    np.testing.assert_allclose(hess, fd_hess, rtol=1e-5, atol=1e-6 * np.abs(hess).max())
    assert problem.evaluate(problem.pack(-Q, R)) is None                     # off the cone: no value


@pytest.mark.parametrize("priors", [True, False], ids=["map", "ml"])
def test_same_maximiser_as_algorithm_p4_1_run_to_convergence(drive, priors):
    stats, J_bar = drive
    problem, prior = _problem(stats, J_bar, priors)
    newton = newton_ascent(problem, COMMON.Q, COMMON.R)
    reference = projected_gradient_ascent(
        lambda Q, R: loglik_constant_gamma(Q, R, J_bar, stats) + prior.value(Q, R),
        lambda Q, R: tuple(a + b for a, b in zip(grad_constant_gamma(Q, R, J_bar, stats), prior.gradient(Q, R))),
        COMMON.Q, COMMON.R, q_set(), r_set(), precondition=curvature_preconditioner(stats.count), max_iter=100000,
        eps=1e-12)
    assert newton.converged and reference.converged
    assert newton.iterations < 40 < reference.iterations or not priors
    assert newton.value >= reference.value - 1e-9 * abs(reference.value)
    np.testing.assert_allclose(newton.Q, reference.Q, rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(newton.R, reference.R, rtol=1e-4, atol=1e-6)
    assert np.linalg.eigvalsh(newton.R).min() >= EPS_LAMBDA - 1e-12 and np.all(newton.R[0, 1:] == 0)


@pytest.mark.filterwarnings("ignore:delta_grad == 0.0")   # scipy's quasi-Newton model of the eigenvalue constraint
def test_same_maximiser_as_scipy_trust_constr(drive):
    """scipy's trust-region interior-point method on the same objective in p (scaled by the start),
    with the floors as bounds (Q's diagonal, r11) and the eigenvalues of R's 3x3 block as
    nonlinear constraints."""
    stats, J_bar = drive
    problem, _ = _problem(stats, J_bar, True)
    T = stats.count
    newton = newton_ascent(problem, COMMON.Q, COMMON.R)
    start = problem.project(problem.pack(COMMON.Q, COMMON.R))
    scale = np.abs(start) + 0.01

    def negative(x):
        value = problem.evaluate(x * scale, derivatives=False)
        return np.inf if value is None else -value / T

    block = NonlinearConstraint(lambda x: np.linalg.eigvalsh(problem.unpack(x * scale)[1][1:, 1:]), EPS_LAMBDA, np.inf)
    lower = np.full(len(start), -np.inf)
    lower[:3] = EPS_LAMBDA / scale[:3]                     # p = (q11, q22, r11, r22, r23, r24, r33, r34, r44)
    reference = minimize(negative, start / scale, jac=lambda x: -problem.evaluate(x * scale)[1] * scale / T,
                         hess=lambda x: -problem.evaluate(x * scale)[2] * np.outer(scale, scale) / T,
                         method="trust-constr", bounds=Bounds(lower, np.inf), constraints=[block],
                         options={"maxiter": 5000, "gtol": 1e-12, "xtol": 1e-14})
    Q, R = problem.unpack(reference.x * scale)
    assert reference.success
    assert -reference.fun * T <= newton.value + 1e-9 * abs(newton.value)
    np.testing.assert_allclose(newton.Q, Q, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(newton.R, R, rtol=1e-5, atol=1e-6)


def test_estimator_option(drive):
    log = ioc_envs.driving_logs(ENV, 1, seed=0, driver="driver3", traffic="table-p4-2", minutes=5.0)
    spec = ioc_envs.spec(ENV)
    for name in ("kalman-inverse-ii", "kalman-inverse-iii"):
        fast = methods.make(name, solver="newton").fit(spec, log)
        thesis = methods.make(name, max_iter=100000).fit(spec, log)
        assert fast.ok and max(fast.diagnostics["iterations"]) < 40
        for key in ("Q", "R"):
            np.testing.assert_allclose(fast.params[key], thesis.params[key], rtol=2e-3, atol=1e-5)
    with pytest.raises(ConfigError, match="Variants II and III"):
        methods.make("kalman-inverse-i", solver="newton")
    with pytest.raises(ConfigError, match="solver"):
        methods.make("kalman-inverse-ii", solver="bfgs")
