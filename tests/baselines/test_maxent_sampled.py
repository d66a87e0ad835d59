"""maxent-sampled (10): the closed form of its many-sample limit on LQ data (the documented bias), the
damped pendulum, admissible estimates (against cvxpy), sampling distributions, seeding, bad input."""

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import minimize

import ioc_envs
import methods
from baselines.maxent import RewardScale, maximise_admissible, sampled_log_likelihood
from baselines.maxent_sampled import perturbation_factor
from eval.metrics import parameter_error
from ioc_envs import ConfigError, DataError
from tests.baselines.psd_system import lq_demos, lq_spec
from tests.systems import PENDULUM_THETA, damped_pendulum, damped_pendulum_demos

ENV = "ioc_envs/ConstrainedLQ-v0"
THETA = np.array([2.0, 0.5, 3.0, 1.0])
UNBOUNDED = {"theta": tuple(THETA), "u_max": 10.0}


def limit_maximiser(spec, demos, factor, prior_weight):
    """Maximiser over w >= 0 of the K -> infinity limit of (10) without the demonstration in the sum.

    For linear dynamics and quadratic features w^T(phi(U + L e) - phi(U)) = a^T e + e^T B e / 2 exactly, with
    a = L^T J^T w and B = L^T H_w L, so E_e exp(-w^T dphi) = |I + B|^(-1/2) exp(a^T (I + B)^-1 a / 2) and
    (10) + D log K -> sum_d [log|I + B| - a_d^T (I + B)^-1 a_d] / 2 - lambda |w|^2 / 2 (L-BFGS-B here)."""
    H, G, c = spec.condensed.lq_matrices()
    grads = [np.stack([H[i] @ spec.inputs(d).ravel() + G[i] @ spec.states(d)[0] + c[i] for i in range(len(H))])
             for d in demos]

    def minus_limit(w):
        B = factor.T @ np.tensordot(w, H, 1) @ factor
        sign, logdet = np.linalg.slogdet(np.eye(len(B)) + B)
        if sign <= 0:
            return np.inf
        a = [factor.T @ (J.T @ w) for J in grads]
        return -sum(0.5 * logdet - 0.5 * ad @ np.linalg.solve(np.eye(len(B)) + B, ad) for ad in a) \
            + 0.5 * prior_weight * w @ w

    runs = [minimize(minus_limit, np.random.default_rng(s).uniform(0.5, 1.5, len(H)), method="L-BFGS-B",
                     bounds=[(0, None)] * len(H), options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000})
            for s in range(3)]
    w = min(runs, key=lambda r: r.fun).x
    return w / w[-1]


def test_many_samples_approach_the_closed_form_limit_which_is_biased():
    """The documented bias of (10), quantified: on noise-free LQ demonstrations the many-sample estimate
    converges to the maximiser of the closed-form limit (computed here), which is not the truth — the
    sampling distribution acts as a Gaussian base measure on the inputs, and the prior keeps the scale
    finite, where that base measure matters."""
    spec = ioc_envs.spec(ENV, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 5, seed=0, **UNBOUNDED)
    std, prior = 0.1, 1e-3
    limit = limit_maximiser(spec, demos, std * perturbation_factor("smooth", spec.horizon, spec.n_u), prior)
    assert parameter_error(limit, THETA) > 0.2
    result = methods.make("maxent-sampled", n_samples=20_000, distribution="smooth", sample_std=std,
                          prior_weight=prior, include_demo=False).fit(spec, demos, seed=0)
    assert result.status == "optimal" and parameter_error(result.theta, limit) < 0.05


def test_damped_pendulum_fails_at_the_defaults_and_converges_in_the_limit():
    """At the defaults the prior (1e-3 |w|^2 against w ~ 1e3 for weights of 1e4 : 1e3 : 1) holds the scale
    where the samples' base measure dominates and (10) is maximal at zero weight on u^2, the weight r = 1
    of the normalisation: documented failure.  With many samples and a weak prior (10) tends to the exact
    likelihood (8), whose noise-free maximiser is the truth."""
    spec, demos = damped_pendulum(), damped_pendulum_demos()
    default = methods.make("maxent-sampled").fit(spec, demos, seed=0)
    assert default.status == "failed" and "zero weight on ['r']" in default.diagnostics["error"]
    limit = methods.make("maxent-sampled", n_samples=10_000, prior_weight=1e-6).fit(spec, demos, seed=0)
    assert limit.status == "optimal" and parameter_error(limit.theta, PENDULUM_THETA) < 1e-3


def test_admissible_maximiser_against_cvxpy():
    """(10) on features where the maximiser without the PSD constraint has an indefinite Q: the coordinates
    of baselines.maxent find the constrained maximiser that Clarabel finds for the same convex program."""
    spec, rng, prior = lq_spec(psd=True), np.random.default_rng(0), 0.1
    phi_demo = rng.uniform(1, 2, (2, 4))
    phi_samples = phi_demo[:, None, :] + rng.normal(0, 0.3, (2, 30, 4)) + [0.0, 1.0, 0.0, 0.5]

    def cvx(psd):
        w = cp.Variable(4)
        value = (sum(-phi_demo[d] @ w - cp.log_sum_exp(-phi_samples[d] @ w) for d in range(2))
                 - prior / 2 * cp.sum_squares(w))
        cons = [w[0] >= 0, w[2] >= 0, w[3] >= 0] + [cp.bmat([[w[0], w[1]], [w[1], w[2]]]) >> 0] * psd
        problem = cp.Problem(cp.Maximize(value), cons)
        problem.solve(solver=cp.CLARABEL)
        return w.value, problem.value

    free, _ = cvx(False)
    assert np.linalg.eigvalsh([[free[0], free[1]], [free[1], free[2]]]).min() < -1.0  # the constraint binds
    w, value = cvx(True)
    scale = RewardScale(spec, 1e12)
    used, result = maximise_admissible(
        lambda v: sampled_log_likelihood(v, phi_demo, phi_samples, np.zeros((2, 30)), prior)[:3],
        scale.initial_theta(rng), 1.0, scale, tol=1e-14, max_iter=200)
    assert result.converged and result.value == pytest.approx(value, rel=1e-8)
    np.testing.assert_allclose(used.weights(result.y), w, rtol=1e-4)


def test_psd_constraint_leaves_an_admissible_answer_unchanged():
    free, declared = lq_spec(psd=False), lq_spec(psd=True)
    a, b = (methods.make("maxent-sampled").fit(spec, lq_demos(spec), seed=0) for spec in (free, declared))
    assert a.ok and b.ok and declared.inadmissibility(a.theta) is None
    np.testing.assert_array_equal(a.theta, b.theta)


def test_seeded_sampling():
    spec = ioc_envs.spec(ENV, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 3, seed=1, **UNBOUNDED)
    a, b = (methods.make("maxent-sampled").fit(spec, demos, seed=7) for _ in range(2))
    c = methods.make("maxent-sampled").fit(spec, demos, seed=8)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert not np.array_equal(a.theta, c.theta)
    assert a.diagnostics["samples_per_demo"] == 201  # 200 samples and the demonstration


def test_smooth_perturbations():
    """Covariance (D^T D)^-1 of the zero-boundary second differences D, scaled to unit largest variance,
    per channel, channels independent (inputs flattened row-major over time)."""
    horizon = 11
    D = np.zeros((horizon + 2, horizon))
    for k in range(horizon):
        D[k:k + 3, k] = (1.0, -2.0, 1.0)
    cov = np.linalg.inv(D.T @ D)
    cov /= cov.diagonal().max()
    L = perturbation_factor("smooth", horizon=horizon, n_u=2)
    np.testing.assert_allclose(L @ L.T, np.kron(cov, np.eye(2)), atol=1e-12)
    assert np.all(np.triu(L, 1) == 0)
    np.testing.assert_array_equal(perturbation_factor("gaussian", horizon, 2), np.eye(2 * horizon))


def test_log_likelihood_derivatives():
    rng = np.random.default_rng(0)
    phi_demo, phi_samples, log_w = rng.random((2, 3)), rng.random((2, 5, 3)), rng.standard_normal((2, 5))
    w = np.array([0.3, -0.2, 1.1])
    value, grad, hess, ess = sampled_log_likelihood(w, phi_demo, phi_samples, log_w, 0.5)
    direct = (-(phi_demo @ w).sum() - np.log(np.exp(log_w - phi_samples @ w).sum(axis=1)).sum() - 0.25 * w @ w)
    assert value == pytest.approx(direct)
    fd = [(sampled_log_likelihood(w + e, phi_demo, phi_samples, log_w, 0.5)[0]
           - sampled_log_likelihood(w - e, phi_demo, phi_samples, log_w, 0.5)[0]) / 2e-6 for e in 1e-6 * np.eye(3)]
    np.testing.assert_allclose(grad, fd, rtol=1e-6)
    fd_hess = [(sampled_log_likelihood(w + e, phi_demo, phi_samples, log_w, 0.5)[1]
                - sampled_log_likelihood(w - e, phi_demo, phi_samples, log_w, 0.5)[1]) / 2e-6 for e in 1e-6 * np.eye(3)]
    np.testing.assert_allclose(hess, fd_hess, rtol=1e-5, atol=1e-9)
    pi = np.exp(log_w - phi_samples @ w)
    pi /= pi.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(ess, 1 / (pi ** 2).sum(axis=1))
    per_entry = sampled_log_likelihood(w, phi_demo, phi_samples, log_w, np.array([0.5, 0.5, 0.5]))
    assert per_entry[0] == pytest.approx(value)  # a scalar prior is the same as one weight per entry


def test_bad_input_and_config():
    spec = ioc_envs.spec(ENV)
    with pytest.raises(DataError, match="non-empty"):
        methods.make("maxent-sampled").fit(spec, [])
    demo = ioc_envs.demonstrations(ENV, 1, seed=0)[0]
    demo.acts[2] = np.nan
    with pytest.raises(DataError, match="finite"):
        methods.make("maxent-sampled").fit(spec, [demo])
    for config in ({"distribution": "uniform"}, {"n_samples": 0}, {"n_samples": 2.5}, {"sample_std": -1.0},
                   {"prior_weight": -1.0}):
        with pytest.raises(ConfigError):
            methods.make("maxent-sampled", **config)
