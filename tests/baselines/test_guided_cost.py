"""guided-cost (11): importance weights, recovery (linear reward), the neural reward, bad input."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

import ioc_envs
import methods
from baselines.guided_cost import GaussianSampler, SamplePool
from eval.metrics import normalized_input_errors, parameter_error
from ioc_envs import ConfigError, DataError
from tests.baselines.psd_system import THETA as PSD_THETA
from tests.baselines.psd_system import lq_demos, lq_spec
from tests.systems import PENDULUM_THETA, damped_pendulum, damped_pendulum_demos

ENV = "ioc_envs/ConstrainedLQ-v0"
THETA = (2.0, 0.5, 3.0, 1.0)
UNBOUNDED = {"theta": THETA, "u_max": 10.0}
PENDULUM = "ioc_envs/Pendulum-v0"
SHORT_PENDULUM = {"horizon": 20, "tail_seconds": 1.0}


def test_sampler_densities_and_fused_importance_weights():
    rng = np.random.default_rng(0)
    means = rng.standard_normal((2, 3))
    roots = rng.standard_normal((2, 3, 3))
    precisions = np.einsum("dij,dkj->dik", roots, roots) + np.eye(3)
    first, second = GaussianSampler(means, precisions), GaussianSampler(means + 1.0, 2 * precisions)
    draws = first.sample(rng, 4)
    for d in range(2):
        exact = multivariate_normal(means[d], np.linalg.inv(precisions[d])).logpdf(draws[d])
        np.testing.assert_allclose(first.log_density(draws)[d], exact, rtol=1e-10)
    pool = SamplePool()
    pool.add(first, draws)
    pool.add(second, second.sample(rng, 6))       # 4 + 6 draws: the mixture weighs q_l by n_l / N
    density = [multivariate_normal(means[d], np.linalg.inv(precisions[d])).pdf(pool.samples[d]) for d in range(2)]
    density2 = [multivariate_normal(means[d] + 1.0, np.linalg.inv(2 * precisions[d])).pdf(pool.samples[d])
                for d in range(2)]
    mixture = 0.4 * np.array(density) + 0.6 * np.array(density2)
    np.testing.assert_allclose(pool.log_weights(), -np.log(mixture) - np.log(10), rtol=1e-10)  # log z_k - log N


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_linear_reward_recovers_theta_from_noise_free_demonstrations(system):
    """Noise-free unconstrained LQ demonstrations: the maximiser of (8) is the truth at infinite scale, so the
    importance-sampled estimate approaches it (biased methods are off by 0.1-1 here, see maxent-sampled)."""
    spec = ioc_envs.spec(ENV, system=system, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 5, seed=0, system=system, **UNBOUNDED)
    result = methods.make("guided-cost").fit(spec, demos, seed=0)
    assert result.status == "optimal_inaccurate" and parameter_error(result.theta, THETA) < 1e-3
    assert result.diagnostics["rounds"] == 40 and result.diagnostics["samples_per_demo"] == 2000
    assert result.diagnostics["rationality"] > 1e3  # the scale keeps growing: a perfectly rational demonstrator


def test_recovers_the_user_pendulum():
    """Failed before ('the likelihood is maximal at zero weight on r'): the first samplers sat at the
    maximiser of a poor start, far from the swing-ups (|u| ~ 28), and a projected step reached beta = 0.
    With samples at the demonstrations too, the truth (q1/r = 1e4) is recovered and so are its plans."""
    spec, demos = damped_pendulum(), damped_pendulum_demos()
    result = methods.make("guided-cost").fit(spec, demos, seed=0)
    assert result.ok and parameter_error(result.theta, PENDULUM_THETA) < 1e-3
    for x0 in ([-0.75, 0.0], [0.25, 0.0]):
        V = spec.ocp.solve(PENDULUM_THETA, x0).inputs
        assert np.linalg.norm(result.plan(x0) - V) / np.linalg.norm(V) < 1e-2


def test_pendulum_estimate_is_admissible():
    """Refused before as inadmissible (Q = [[17.6, -3.3], [-3.3, 0]] after two rounds): every estimate of
    the ascent is in the spec's admissible set now."""
    spec = ioc_envs.spec(PENDULUM, **SHORT_PENDULUM)
    demos = ioc_envs.demonstrations(PENDULUM, 2, seed=0, **SHORT_PENDULUM)
    result = methods.make("guided-cost", n_iterations=5).fit(spec, demos, seed=0)
    assert result.ok and spec.inadmissibility(result.theta) is None
    assert result.diagnostics["rounds"] == 5


def test_psd_constraint_leaves_an_admissible_answer_unchanged():
    free, declared = lq_spec(psd=False), lq_spec(psd=True)
    a, b = (methods.make("guided-cost").fit(spec, lq_demos(spec), seed=0) for spec in (free, declared))
    assert a.ok and b.ok and parameter_error(a.theta, PSD_THETA) < 1e-3
    np.testing.assert_array_equal(a.theta, b.theta)


def test_a_fit_that_never_moves_is_no_success():
    """With a trust region that admits no step beyond round-off, the estimate stays the random start: no success."""
    spec = ioc_envs.spec(ENV, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 2, seed=0, **UNBOUNDED)
    result = methods.make("guided-cost", n_iterations=3, min_ess=1 - 1e-12).fit(spec, demos, seed=0)
    assert result.status == "failed" and "trust region" in result.diagnostics["error"]


def test_linear_reward_approaches_the_exact_likelihood_on_noisy_data():
    """For unconstrained LQ the Laplace likelihood (9) is exact, so maxent-local is the exact maximum
    likelihood estimate of (8); the importance-sampled estimate agrees with it to Monte Carlo error."""
    spec = ioc_envs.spec(ENV, **UNBOUNDED)
    demos = ioc_envs.demonstrations(ENV, 5, seed=0, sigma_u=0.01, **UNBOUNDED)
    exact = methods.make("maxent-local").fit(spec, demos)
    sampled = methods.make("guided-cost", n_iterations=25).fit(spec, demos, seed=1)
    assert exact.ok and sampled.ok
    assert np.linalg.norm(sampled.theta - exact.theta) / np.linalg.norm(exact.theta) < 0.03
    assert sampled.diagnostics["rationality"] == pytest.approx(exact.diagnostics["rationality"], rel=0.1)


def test_neural_reward_learns_a_planner():
    import torch

    spec, expert = ioc_envs.spec(ENV), ioc_envs.expert(ENV)
    demos = ioc_envs.demonstrations(ENV, 3, seed=1)
    result = methods.make("guided-cost", reward="neural", n_iterations=6, samples_per_iteration=20,
                          gradient_steps=20).fit(spec, demos, seed=1)
    assert result.status == "optimal" and "theta" not in result.params
    assert isinstance(result.reward_net, torch.nn.Module)
    x0s = ioc_envs.initial_states(ENV, 5, seed=99)
    plan = result.plan(x0s[0])
    assert plan.shape == (spec.horizon, 1) and np.abs(plan).max() <= 1.0  # plans respect the input bounds
    errors = normalized_input_errors(result, expert, x0s)
    assert np.median(errors) < 0.3  # a learned planner, not the zero plan (which scores 1)


def test_bad_input_and_config():
    spec = ioc_envs.spec(ENV)
    with pytest.raises(DataError, match="non-empty"):
        methods.make("guided-cost").fit(spec, [])
    with pytest.raises(DataError, match="problem"):
        methods.make("guided-cost").fit(spec, ioc_envs.demonstrations("ioc_envs/LQR-v0", 1, seed=0))
    for config in ({"reward": "gp"}, {"n_iterations": 0}, {"min_ess": 1.5}, {"learning_rate": 0.0},
                   {"weight_decay": -1.0}, {"samples_per_iteration": True}):
        with pytest.raises(ConfigError):
            methods.make("guided-cost", **config)
