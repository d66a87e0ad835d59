"""feature-matching (7): the mixture guarantee and the margin, checked with features and costs computed
here (numpy, from the plans' states and inputs) and a closed form of the dual; admissibility; bad input."""

import numpy as np
import pytest

import ioc_envs
import methods
from baselines.feature_matching import warm_start
from eval.metrics import parameter_error
from ioc_envs import ConfigError, DataError
from tests.systems import PENDULUM_THETA, damped_pendulum, damped_pendulum_demos

ENV = "ioc_envs/ConstrainedLQ-v0"
THETA = np.array([2.0, 0.5, 3.0, 1.0])
PENDULUM = "ioc_envs/Pendulum-v0"
SHORT_PENDULUM = {"horizon": 100, "tail_seconds": 5.0}   # cheaper windows; the bound still binds (81 of 100)


def clq_features(states, inputs):
    """P2 §6.1: (sum x1^2, sum x2^2, sum (u_k+1 - u_k)^2, sum u^2) over the N+1 inputs, last state unpenalised."""
    x, u = states[:-1], inputs[:, 0]
    return np.array([np.sum(x[:, 0] ** 2), np.sum(x[:, 1] ** 2), np.sum(np.diff(u) ** 2), np.sum(u ** 2)])


def damped_pendulum_features(states, inputs):
    """((x1 - pi)^2, x2^2, u^2) summed over the stages, plus the terminal ((x1 - pi)^2, x2^2)."""
    return np.array([np.sum((states[:, 0] - np.pi) ** 2), np.sum(states[:, 1] ** 2), np.sum(inputs[:, 0] ** 2)])


def pendulum_features(states, inputs):
    """(x1^2, 2 x1 x2, x2^2, |u|, u^2) summed over the stages (no terminal cost)."""
    x, u = states[:-1], inputs[:, 0]
    return np.array([np.sum(x[:, 0] ** 2), np.sum(2 * x[:, 0] * x[:, 1]), np.sum(x[:, 1] ** 2),
                     np.sum(np.abs(u)), np.sum(u ** 2)])


def feature_expectations(spec, demos, result, features):
    """mu_E, the scale s and mu^(i) of every iterate, recomputed from plans and numpy features."""
    starts = [(spec.states(d), spec.inputs(d)) for d in demos]
    phi = np.array([features(x, u) for x, u in starts])
    np.testing.assert_allclose(phi, [np.asarray(spec.condensed.phi(u.ravel(), x[0])).ravel() for x, u in starts],
                               rtol=1e-10)  # the two implementations of the features agree
    d = result.diagnostics
    mus = []
    for theta in d["thetas"][: d["iterations"]]:
        plans = [spec.ocp.solve(theta, x[0], initial_guess=warm_start(spec, x, u)) for x, u in starts]
        mus.append(np.mean([features(p.states, p.inputs) for p in plans], axis=0))
    return phi.mean(axis=0), np.abs(phi).mean(axis=0), np.array(mus)


def max_over_admissible_ball(g, kappa):
    """Closed form of max g^T th over {th >= 0, th[-1] >= kappa, |th| <= 1}: the positive part of g on the
    ball, unless that puts less than kappa on the last entry, which then sits at kappa."""
    plus = np.maximum(g, 0.0)
    if np.linalg.norm(plus) > 0 and plus[-1] / np.linalg.norm(plus) >= kappa:
        return float(np.linalg.norm(plus))
    rest = plus[:-1]
    return float(np.sqrt(1 - kappa ** 2) * np.linalg.norm(rest) + kappa * g[-1])


def check_mixture_guarantee(result, mu_e, scale, mus, directions, eps):
    """The promise of status optimal: theta^T (sum_i lambda_i mu^(i) - mu_E) <= t <= eps for every admissible
    theta of the scaled unit ball, here for each row of ``directions`` (scaled to the ball)."""
    d = result.diagnostics
    lam = np.array(d["mixture_weights"])
    assert lam.min() >= 0 and lam.sum() == pytest.approx(1.0)
    excess = np.array([theta @ (lam @ mus - mu_e) / np.linalg.norm(scale * theta) for theta in directions])
    assert d["gaps"][-1] <= eps and np.all(excess <= d["gaps"][-1] + 1e-7)
    return excess


def test_fits_the_user_pendulum_and_keeps_its_promise():
    """Failed before ('max-margin QP (7): cvxpy status infeasible'): the bound on the normalised weight was
    stated against sum u^2 ~ 1e3, outside the unit ball.  Noise-free swing-ups from five x(0)."""
    spec, demos = damped_pendulum(), damped_pendulum_demos()
    eps = 1e-3
    result = methods.make("feature-matching", epsilon=eps).fit(spec, demos, seed=0)
    assert result.status == "optimal"
    mu_e, scale, mus = feature_expectations(spec, demos, result, damped_pendulum_features)
    rng = np.random.default_rng(1)
    cone = np.vstack([PENDULUM_THETA, rng.uniform(0.0, 1.0, (20, 3)) / scale + [0, 0, 1e-3 / scale[2]]])
    excess = check_mixture_guarantee(result, mu_e, scale, mus, cone, eps)
    assert excess[0] >= -1e-9  # the demonstrations are optimal for the truth: no policy beats them

    # the margin t is the max-min of (7): for the mixture weights, the max of theta_s^T g over the admissible
    # ball (theta_s >= 0, theta_s,r >= kappa, |theta_s| <= 1 in scaled units) equals t (minimax duality)
    g = np.array(result.diagnostics["mixture_weights"]) @ (mus - mu_e) / scale
    assert max_over_admissible_ball(g, kappa=1e-3) == pytest.approx(result.diagnostics["gaps"][-1], abs=1e-8)

    # the returned theta is the iterate whose plans come closest to the demonstrations' features
    distances = np.linalg.norm((mus - mu_e) / scale, axis=1)
    assert result.diagnostics["best_iteration"] == int(np.argmin(distances))
    np.testing.assert_allclose(result.theta, result.diagnostics["thetas"][int(np.argmin(distances))])


def test_fits_pendulum_v0_with_a_psd_q_and_reports_the_beaten_expert():
    """Failed before (infeasible QP).  The expert obeys |u| <= 5, which the spec does not state: the
    unconstrained plans beat it under every admissible cost, so the margin turns negative (module
    docstring, 'Limits') — and Q, declared PSD, is PSD."""
    spec = ioc_envs.spec(PENDULUM, **SHORT_PENDULUM)
    demos = ioc_envs.demonstrations(PENDULUM, 2, seed=0, **SHORT_PENDULUM)
    result = methods.make("feature-matching").fit(spec, demos, seed=0)
    assert result.ok and result.diagnostics["gaps"][-1] < 0
    for theta in result.diagnostics["thetas"]:
        assert np.linalg.eigvalsh(np.array([[theta[0], theta[1]], [theta[1], theta[2]]])).min() >= -1e-9 * max(theta)
    mu_e, scale, mus = feature_expectations(spec, demos, result, pendulum_features)
    truth = ioc_envs.truth(PENDULUM, **SHORT_PENDULUM)["theta"]
    assert check_mixture_guarantee(result, mu_e, scale, mus, [truth], 1e-3)[0] < 0
    plans = [spec.ocp.solve(theta, spec.states(demos[0])[0]) for theta in result.diagnostics["thetas"]]
    assert max(np.abs(p.inputs).max() for p in plans) > 5.0  # what beats the expert: the unknown bound


@pytest.mark.slow
def test_fits_the_default_pendulum_v0():
    spec, demos = ioc_envs.spec(PENDULUM), ioc_envs.demonstrations(PENDULUM, 2, seed=0)
    result = methods.make("feature-matching").fit(spec, demos, seed=0)
    assert result.ok and spec.inadmissibility(result.theta) is None
    assert result.diagnostics["forward_solves"] == result.diagnostics["iterations"]  # two demos, one x(0)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_reaches_the_feature_expectation_gap(system):
    """Default demonstrations (x0 ~ N(0, I)) saturate |u| <= 1: the forward problems respect it.  The
    excess cost of the mixture under the true weights is checked with the env's own stage cost."""
    spec = ioc_envs.spec(ENV, system=system, theta=THETA)
    demos = ioc_envs.demonstrations(ENV, 5, seed=0, system=system, theta=THETA, rewards=True)
    assert any(np.abs(spec.inputs(d)).max() == 1.0 for d in demos)
    eps = 1e-3
    result = methods.make("feature-matching", epsilon=eps).fit(spec, demos, seed=0)
    d = result.diagnostics
    assert result.status == "optimal" and d["gaps"][-1] <= eps < min(d["gaps"][:-1])
    assert d["forward_solves"] == 5 * d["iterations"]
    mu_e, scale, mus = feature_expectations(spec, demos, result, clq_features)
    # the true cost of the demonstrations is what the env rewarded (minus): an independent implementation
    np.testing.assert_allclose(THETA @ mu_e, -np.mean([d.rews.sum() for d in demos]), rtol=1e-10)
    rng = np.random.default_rng(2)
    cone = np.vstack([THETA, rng.uniform(0.0, 1.0, (20, 4)) / scale + [0, 0, 0, 1e-3 / scale[3]]])
    excess = check_mixture_guarantee(result, mu_e, scale, mus, cone, eps)
    assert excess[0] >= -1e-9  # exact demonstrations: no feasible plan is cheaper under the truth


def test_iteration_cap_is_reported():
    spec = ioc_envs.spec(ENV, theta=THETA)
    demos = ioc_envs.demonstrations(ENV, 2, seed=0)
    result = methods.make("feature-matching", epsilon=1e-6, max_iter=3).fit(spec, demos)
    assert result.status == "optimal_inaccurate" and result.ok
    assert result.diagnostics["iterations"] == 3 and min(result.diagnostics["gaps"]) > 1e-6


def test_user_pendulum_numbers():
    """What the report quotes (not a bound on them): the parameter error and the P2-19 error of the plans."""
    spec, demos = damped_pendulum(), damped_pendulum_demos()
    result = methods.make("feature-matching").fit(spec, demos, seed=0)
    errors = [np.linalg.norm(result.plan(x0) - spec.ocp.solve(PENDULUM_THETA, x0).inputs)
              / np.linalg.norm(spec.ocp.solve(PENDULUM_THETA, x0).inputs) for x0 in ([-0.75, 0.0], [0.25, 0.0])]
    # the inputs of the plans are those of the truth's plans to a few per cent; the zero plan scores 1
    assert parameter_error(result.theta, PENDULUM_THETA) < 0.1 and max(errors) < 0.1


def test_bad_input_and_config():
    spec = ioc_envs.spec(ENV)
    with pytest.raises(DataError, match="non-empty"):
        methods.make("feature-matching").fit(spec, [])
    with pytest.raises(DataError, match="exactly 11"):
        demo = ioc_envs.demonstrations(ENV, 1, seed=0)[0]
        methods.make("feature-matching").fit(spec, [spec.trajectory(spec.states(demo)[:4], spec.inputs(demo)[:3])])
    for config in ({"epsilon": 0.0}, {"epsilon": 2.0}, {"max_iter": 0}, {"min_normalised": -1.0}):
        with pytest.raises(ConfigError):
            methods.make("feature-matching", **config)
