"""maxent-local (9): exactness on LQ problems, active bounds, derivatives, failure modes."""

import casadi as ca
import numpy as np
import pytest
from scipy.stats import multivariate_normal

import ioc_envs
import methods
from baselines.features import reward_derivatives
from baselines.maxent_local import demonstration_terms
from eval.metrics import parameter_error
from ioc_envs import ConfigError, DataError, ProblemSpec, UnsupportedProblemError
from methods.laplace import laplace_log_likelihood

ENV = "ioc_envs/ConstrainedLQ-v0"
THETA = (2.0, 0.5, 3.0, 1.0)
UNBOUNDED = {"theta": THETA, "u_max": 10.0}   # the bound never binds for x0 ~ N(0, I)
SATURATING = [np.array([4.0, 0.5]), np.array([-3.0, -2.5])]


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_recovers_theta_from_noise_free_demonstrations(system):
    """Exact for linear dynamics with quadratic reward; the nonlinear demos are exactly optimal too."""
    spec = ioc_envs.spec(ENV, system=system, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 4, seed=0, system=system, **UNBOUNDED)
    assert max(np.abs(spec.inputs(d)).max() for d in demos) < 10.0
    result = methods.make("maxent-local").fit(spec, demos, seed=0)
    assert result.status == "optimal" and result.theta[3] == pytest.approx(1.0)
    assert parameter_error(result.theta, THETA) < 1e-6
    assert result.diagnostics["rationality_capped"]  # noise-free data: a perfectly rational demonstrator


def test_recovers_lqr_weights():
    kwargs = {"Q": ((2.0, 0.0), (0.0, 0.5)), "R": ((1.0,),), "horizon": 15}
    spec, theta = ioc_envs.spec("ioc_envs/LQR-v0", **kwargs), ioc_envs.truth("ioc_envs/LQR-v0", **kwargs)["theta"]
    x0s = ioc_envs.initial_states("ioc_envs/LQR-v0", 3, seed=1, **kwargs)
    demos = [spec.trajectory(p.states, p.inputs) for p in (spec.ocp.solve(theta, x0) for x0 in x0s)]  # finite horizon
    result = methods.make("maxent-local").fit(spec, demos)
    assert parameter_error(result.theta, [2.0, 0.5, 1.0]) < 1e-6


def test_likelihood_is_the_exact_gaussian_for_lq_and_derivatives_are_exact():
    """(9) equals log N(U; U*(w), A(w)^-1) for LQ, independently computed from the condensed QP."""
    spec = ioc_envs.spec(ENV, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 3, seed=2, sigma_u=0.05, **UNBOUNDED)
    U = np.stack([spec.inputs(d).ravel() for d in demos])
    X0 = np.stack([spec.states(d)[0] for d in demos])
    _, jac, hess = reward_derivatives(spec, U, X0)
    terms = demonstration_terms(jac, hess, np.ones(U.shape, dtype=bool))
    w = np.array([1.0, 0.7, 2.0, 0.5])
    value, grad, H = laplace_log_likelihood(w, terms)
    Hq, Gq, cq = spec.condensed.lq_matrices()
    A = np.tensordot(w, Hq, 1)
    exact = sum(multivariate_normal(np.linalg.solve(A, -np.tensordot(w, Gq @ x0 + cq, 1)), np.linalg.inv(A)).logpdf(u)
                for u, x0 in zip(U, X0))
    assert value == pytest.approx(exact, rel=1e-12)
    step = 1e-6 * np.eye(4)
    fd_grad = [(laplace_log_likelihood(w + e, terms)[0] - laplace_log_likelihood(w - e, terms)[0]) / 2e-6 for e in step]
    fd_hess = [(laplace_log_likelihood(w + e, terms)[1] - laplace_log_likelihood(w - e, terms)[1]) / 2e-6 for e in step]
    np.testing.assert_allclose(grad, fd_grad, rtol=1e-6)
    np.testing.assert_allclose(H, fd_hess, rtol=1e-5, atol=1e-8)
    # outside {H_w < 0} the likelihood is undefined: reported as None, never a NaN
    assert laplace_log_likelihood(np.array([1.0, 1.0, 1.0, -5.0]), terms) is None


def test_conditioning_restricts_the_terms_to_the_free_inputs():
    jac = np.arange(12.0).reshape(1, 2, 6)
    hess = np.arange(72.0).reshape(1, 2, 6, 6)
    free = np.array([[True, False, True, True, False, True]])
    [(G, H)] = demonstration_terms(jac, hess, free)
    np.testing.assert_array_equal(G, jac[0][:, [0, 2, 3, 5]].T)
    np.testing.assert_array_equal(H, hess[0][:, [0, 2, 3, 5]][:, :, [0, 2, 3, 5]])


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_active_bounds_bias_the_method_unless_conditioned_on(system):
    spec, expert = ioc_envs.spec(ENV, system=system, theta=THETA), ioc_envs.expert(ENV, system=system, theta=THETA)
    demos = [spec.trajectory(p.states, p.inputs) for p in map(expert.plan, SATURATING)]
    assert all((np.abs(spec.inputs(d)) == 1.0).any() for d in demos)
    ignored = methods.make("maxent-local").fit(spec, demos)
    assert not ignored.ok or parameter_error(ignored.theta, THETA) > 0.1   # the thesis' expected deterioration
    conditioned = methods.make("maxent-local", active_bounds="condition").fit(spec, demos)
    assert conditioned.ok and parameter_error(conditioned.theta, THETA) < 1e-6
    assert conditioned.diagnostics["free_inputs"] < 2 * spec.horizon


def test_failure_without_a_negative_definite_hessian():
    """Features linear in the inputs: H_w is singular for every w, (9) is undefined everywhere."""
    spec = ProblemSpec(name="linear-in-u", n_x=1, n_u=1, horizon=3, dynamics=lambda x, u: x + u,
                       features=lambda X, U: ca.vertcat(ca.sumsqr(X[:-1, :]), ca.sum1(U)),
                       param_names=("q", "r"), normalization=ioc_envs.Normalization.fix("q"))
    demo = spec.trajectory(np.array([[1.0], [0.5], [0.2], [0.1]]), np.array([[-0.5], [-0.3], [-0.1]]))
    result = methods.make("maxent-local").fit(spec, [demo])
    assert result.status == "failed" and "negative definite" in result.diagnostics["error"]
    assert result.params == {}


def test_every_input_on_a_bound_is_ill_posed_when_conditioning():
    spec = ioc_envs.spec(ENV)
    inputs = -np.ones((spec.horizon, 1))  # a recorded trajectory with every input on the bound
    demo = spec.trajectory(spec.rollout(np.array([0.0, 20.0]), inputs), inputs)
    assert methods.make("maxent-local", active_bounds="condition").fit(spec, [demo]).status == "ill_posed"


def test_bad_input_and_config():
    spec = ioc_envs.spec(ENV)
    with pytest.raises(DataError, match="non-empty"):
        methods.make("maxent-local").fit(spec, [])
    with pytest.raises(DataError, match="problem"):
        methods.make("maxent-local").fit(spec, ioc_envs.demonstrations(ENV, 1, seed=0, system="nonlinear"))
    no_norm = ProblemSpec(name="no-norm", n_x=1, n_u=1, horizon=2, dynamics=lambda x, u: x + u,
                          features=lambda X, U: ca.vertcat(ca.sumsqr(X), ca.sumsqr(U)), param_names=("q", "r"))
    assert not methods.get("maxent-local").supports(no_norm)
    with pytest.raises(UnsupportedProblemError, match="normalisation"):
        methods.make("maxent-local").fit(no_norm, [no_norm.trajectory(np.ones((3, 1)), np.zeros((2, 1)))])
    for config in ({"active_bounds": "clip"}, {"max_rationality": 0.0}, {"tol": float("nan")}):
        with pytest.raises(ConfigError):
            methods.make("maxent-local", **config)
