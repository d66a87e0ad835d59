"""maxent-local (9): exactness on LQ problems, active bounds, derivatives, admissible estimates (against
the convex program solved by cvxpy), failure modes."""

import casadi as ca
import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.stats import multivariate_normal

import ioc_envs
import methods
from baselines.features import reward_derivatives
from baselines.maxent_local import demonstration_terms
from eval.metrics import parameter_error
from ioc_envs import ConfigError, DataError, ProblemSpec, UnsupportedProblemError
from methods.laplace import laplace_log_likelihood
from tests.baselines.psd_system import THETA as PSD_THETA
from tests.baselines.psd_system import lq_demos, lq_spec

ENV = "ioc_envs/ConstrainedLQ-v0"
THETA = (2.0, 0.5, 3.0, 1.0)
UNBOUNDED = {"theta": THETA, "u_max": 10.0}   # the bound never binds for x0 ~ N(0, I)
SATURATING = [np.array([4.0, 0.5]), np.array([-3.0, -2.5])]
PENDULUM = "ioc_envs/Pendulum-v0"
SHORT_PENDULUM = {"horizon": 20, "tail_seconds": 1.0}   # 20-input windows: (9) small enough for an SDP


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_recovers_theta_from_noise_free_demonstrations(system):
    """Exact for linear dynamics with quadratic reward; the nonlinear demos are exactly optimal too."""
    spec = ioc_envs.spec(ENV, system=system, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 4, seed=0, system=system, **UNBOUNDED)
    assert max(np.abs(spec.inputs(d)).max() for d in demos) < 10.0
    result = methods.make("maxent-local").fit(spec, demos, seed=0)
    assert result.status == "optimal" and parameter_error(result.theta, THETA) < 1e-6
    assert result.diagnostics["rationality_capped"]  # noise-free data: a perfectly rational demonstrator


def gaussian_log_likelihood(spec, demos):
    """-log p(U | w) of (8) for LQ and its gradient: exp(-w^T phi(U)) is N(U; -A^-1 b, A^-1) with
    A = sum w_i H_i and b = sum w_i (G_i x0 + c_i) from the condensed QP (independent of (9)'s code)."""
    Hq, Gq, cq = spec.condensed.lq_matrices()
    data = [(spec.inputs(d).ravel(), np.einsum("ivx,x->iv", Gq, spec.states(d)[0]) + cq) for d in demos]

    def minus(w):
        A = np.tensordot(w, Hq, 1)
        if np.linalg.eigvalsh(A).min() <= 0:
            return np.inf, np.zeros_like(w)
        Ainv, value, grad = np.linalg.inv(A), 0.0, np.zeros_like(w)
        for u, B in data:
            b = w @ B
            m = -Ainv @ b
            r = u - m
            value += 0.5 * r @ A @ r - 0.5 * np.linalg.slogdet(A)[1] + 0.5 * len(u) * np.log(2 * np.pi)
            # d/dw_i: r = u + A^-1 b, dr = A^-1 (B_i - H_i A^-1 b)
            dr = (Ainv @ (B - np.einsum("iuv,v->iu", Hq, Ainv @ b)).T).T
            grad += 0.5 * np.einsum("u,iuv,v->i", r, Hq, r) + dr @ (A @ r) - 0.5 * np.einsum("uv,ivu->i", Ainv, Hq)
        return value, grad

    return minus


@pytest.mark.parametrize("seed, sigma_u, interior", [(0, 0.01, True), (0, 0.05, False)])
def test_noisy_lq_estimate_is_the_exact_maximum_likelihood(seed, sigma_u, interior):
    """For LQ (9) is (8), which has a closed form; its maximiser over w >= 0 (L-BFGS-B on the closed form) is
    what maxent-local returns, direction and scale.  Where that maximiser has zero weight on u^2 (noisier
    data), the normalised theta does not exist and the fit fails, as it says."""
    spec = ioc_envs.spec(ENV, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 4, seed=seed, sigma_u=sigma_u, **UNBOUNDED)
    best = minimize(gaussian_log_likelihood(spec, demos), np.ones(4), jac=True, method="L-BFGS-B",
                    bounds=[(0, None)] * 4, options={"ftol": 1e-16, "gtol": 1e-11, "maxiter": 10_000})
    result = methods.make("maxent-local").fit(spec, demos, seed=0)
    assert result.diagnostics["log_likelihood"] == pytest.approx(-best.fun, rel=1e-9)
    if interior:
        assert result.status == "optimal" and best.x[3] > 1.0
        np.testing.assert_allclose(result.theta, best.x / best.x[3], rtol=1e-5)
        assert result.diagnostics["rationality"] == pytest.approx(best.x[3], rel=1e-5)
    else:
        assert best.x[3] == 0.0 and result.status == "failed" and "zero weight" in result.diagnostics["error"]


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
    """The thesis' expected deterioration: at inputs on a bound the true reward's gradient is not zero, so the
    truth is no stationary point of (9) over all inputs; conditioned on the face of the box it is exact."""
    spec, expert = ioc_envs.spec(ENV, system=system, theta=THETA), ioc_envs.expert(ENV, system=system, theta=THETA)
    demos = [spec.trajectory(p.states, p.inputs) for p in map(expert.plan, SATURATING)]
    on_bound = [np.abs(spec.inputs(d)).ravel() == 1.0 for d in demos]
    assert all(mask.any() for mask in on_bound)
    _, jac, _ = reward_derivatives(spec, np.stack([spec.inputs(d).ravel() for d in demos]),
                                   np.stack([spec.states(d)[0] for d in demos]))
    gradients = [np.abs(np.array(THETA) @ J) for J in jac]      # cost gradient of the truth at the demonstrations
    assert all(g[mask].min() > 1e-3 and g[~mask].max() < 1e-8 for g, mask in zip(gradients, on_bound))
    ignored = methods.make("maxent-local").fit(spec, demos)
    conditioned = methods.make("maxent-local", active_bounds="condition").fit(spec, demos)
    assert conditioned.ok and parameter_error(conditioned.theta, THETA) < 1e-6
    assert conditioned.diagnostics["free_inputs"] == sum(int((~mask).sum()) for mask in on_bound)
    assert not ignored.ok or parameter_error(ignored.theta, THETA) > 1e-3


def _laplace_program(spec, demos, psd: bool):
    """(9) as a convex program in cvxpy (matrix-fractional and log-det terms, second solver): the max over
    admissible w = beta theta (lower bounds, Q PSD if ``psd``), and the normalised maximiser."""
    U = np.stack([spec.inputs(d).ravel() for d in demos])
    _, jac, hess = reward_derivatives(spec, U, np.stack([spec.states(d)[0] for d in demos]))
    w = cp.Variable(spec.n_params)
    value = sum(-0.5 * cp.matrix_frac(J.T @ w, sum(w[i] * Hd[i] for i in range(spec.n_params)))
                + 0.5 * cp.log_det(sum(w[i] * Hd[i] for i in range(spec.n_params))) for J, Hd in zip(jac, hess))
    lower = spec.lower_bounds()
    cons = [w[i] >= 0 for i in np.flatnonzero(np.isfinite(lower))] + [w[-1] <= 1e4]
    if psd:
        cons.append(cp.bmat([[w[0], w[1]], [w[1], w[2]]]) >> 0)
    problem = cp.Problem(cp.Maximize(value), cons)
    problem.solve(solver=cp.CLARABEL)
    assert problem.status == cp.OPTIMAL
    n_v = U.shape[1]
    return w.value / w.value[-1], problem.value - 0.5 * n_v * len(demos) * np.log(2 * np.pi)


def test_pendulum_estimate_is_admissible_and_the_constrained_maximiser():
    """Refused before as inadmissible (Q indefinite, the maximiser of (9) without the PSD constraint); now the
    maximiser of (9) over Q >= 0, as the convex program solved independently by Clarabel finds it."""
    spec = ioc_envs.spec(PENDULUM, **SHORT_PENDULUM)
    demos = ioc_envs.demonstrations(PENDULUM, 2, seed=0, **SHORT_PENDULUM)
    result = methods.make("maxent-local").fit(spec, demos, seed=0)
    assert result.status == "optimal" and spec.inadmissibility(result.theta) is None
    unconstrained, _ = _laplace_program(spec, demos, psd=False)
    assert spec.inadmissibility(unconstrained) is not None      # the constraint binds here
    theta, value = _laplace_program(spec, demos, psd=True)
    np.testing.assert_allclose(result.theta, theta, rtol=1e-5, atol=1e-6 * np.abs(theta).max())
    assert result.diagnostics["log_likelihood"] == pytest.approx(value, rel=1e-8)
    Q = np.array([[result.theta[0], result.theta[1]], [result.theta[1], result.theta[2]]])
    assert np.linalg.eigvalsh(Q).min() == pytest.approx(0.0, abs=1e-6 * np.abs(Q).max())  # on the cone's face


@pytest.mark.slow
def test_default_pendulum_estimate_is_admissible():
    """The contract-v2 case: two default demonstrations gave Q = [[4.1, 152.8], [152.8, 6.1]]."""
    spec, demos = ioc_envs.spec(PENDULUM), ioc_envs.demonstrations(PENDULUM, 2, seed=0)
    result = methods.make("maxent-local").fit(spec, demos, seed=0)
    assert result.status == "optimal" and spec.inadmissibility(result.theta) is None


def test_psd_constraint_leaves_an_admissible_answer_unchanged():
    """Full Q, positive definite truth, noise-free LQ data: (9) is exact and its maximiser is the truth,
    admissible without the constraint; declaring Q PSD must give the same estimate."""
    free, declared = lq_spec(psd=False), lq_spec(psd=True)
    a, b = (methods.make("maxent-local").fit(spec, lq_demos(spec), seed=0) for spec in (free, declared))
    assert a.status == b.status == "optimal"
    assert parameter_error(a.theta, PSD_THETA) < 1e-8
    np.testing.assert_array_equal(a.theta, b.theta)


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
