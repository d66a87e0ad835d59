"""ml-finite-horizon: exact Laplace terms, exact likelihood gradient, a projected local maximum."""

import casadi as ca
import numpy as np
import pytest

import ioc_envs
import methods
from ioc_envs import ConfigError, ProblemSpec, UnsupportedProblemError
from ioc_envs.segments import segment
from eval.metrics import input_error, parameter_error
from methods.laplace import laplace_log_likelihood
from methods.ml_finite_horizon import laplace_terms

ENV = "ioc_envs/Pendulum-v0"
SMOOTH = {"Q": ((1.0, 0.0), (0.0, 1.0)), "r": 0.0}


@pytest.fixture(scope="module")
def piece():
    spec = ioc_envs.spec(ENV)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, **SMOOTH)[0]
    return spec, segment(spec, demo, 20, 40)


def test_laplace_terms_are_the_exact_gradient_and_hessian(piece):
    spec, seg = piece
    states, inputs = spec.states(seg), spec.inputs(seg)
    G, H, _ = laplace_terms(spec, states, inputs)
    short = ProblemSpec.from_stage_cost(name="short", n_x=2, n_u=1, horizon=40, dynamics=spec.dynamics,
                                        stage_features=spec.stage_features, param_names=spec.param_names)
    theta = np.array([1.3, 0.2, 0.7, 0.4, 1.0])
    grad, hess = (np.array(a) for a in short.condensed.lagrangian_derivatives(
        inputs.ravel(), states[0], theta, np.zeros(short.condensed.n_g)))
    np.testing.assert_allclose(G @ theta, grad.ravel(), atol=1e-12)
    np.testing.assert_allclose(np.tensordot(theta, H, 1), hess, atol=1e-12)


def test_likelihood_derivatives_on_pendulum_terms_match_finite_differences(piece):
    spec, seg = piece
    G, H, _ = laplace_terms(spec, spec.states(seg), spec.inputs(seg))
    theta = np.array([2.0, 0.3, 1.5, 0.0, 1.0])
    value, grad, hess = laplace_log_likelihood(theta, [(G, H)])
    assert laplace_log_likelihood(theta, [(G, H)], order=0) == value
    for k in range(5):
        step = np.eye(5)[k] * 1e-6
        plus, minus = laplace_log_likelihood(theta + step, [(G, H)]), laplace_log_likelihood(theta - step, [(G, H)])
        assert grad[k] == pytest.approx((plus[0] - minus[0]) / 2e-6, rel=1e-5, abs=1e-6)
        np.testing.assert_allclose(hess[k], (plus[1] - minus[1]) / 2e-6, rtol=1e-4, atol=1e-4)


def test_fit_is_a_projected_local_maximum(piece):
    spec, seg = piece
    result = methods.make("ml-finite-horizon").fit(spec, [seg])
    assert result.ok and result.diagnostics["free_inputs"] == 40
    G, H, _ = laplace_terms(spec, spec.states(seg), spec.inputs(seg))
    best = laplace_log_likelihood(result.theta, [(G, H)], order=0)
    rng = np.random.default_rng(0)
    for _ in range(20):       # feasible perturbations (R fixed by the normalisation) do not improve it
        trial = spec.project_params(result.theta + np.r_[rng.standard_normal(4) * 1e-2, 0.0])
        assert laplace_log_likelihood(trial, [(G, H)], order=0) <= best + 1e-7 * abs(best)
    assert np.linalg.eigvalsh(result.params["Q"]).min() >= -1e-12


def test_inputs_on_known_bounds_are_held_fixed():
    spec = ioc_envs.spec(ENV, known_constraints=True)
    demo = ioc_envs.demonstrations(ENV, 1, seed=0, known_constraints=True)[0]
    seg = segment(spec, demo, 0, 60)                      # u = 5 from step 16, u = 0 at two kinks
    result = methods.make("ml-finite-horizon").fit(spec, [seg])
    u = spec.inputs(seg).ravel()
    assert result.ok and result.diagnostics["free_inputs"] == int(((u < 5) & (np.abs(u) > 1e-9)).sum())


def test_normalised_parameter_inside_a_psd_block_is_unsupported():
    spec = ProblemSpec.from_stage_cost(
        name="trace", n_x=1, n_u=1, horizon=5, dynamics=lambda x, u: x + u,
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, u[0] ** 2), param_names=("q", "r"),
        normalization=ioc_envs.Normalization.fix("q"), psd_blocks=(("Q", (("q",),)),))
    with pytest.raises(UnsupportedProblemError, match="PSD"):
        methods.make("ml-finite-horizon").fit(spec, [spec.trajectory(np.zeros((6, 1)), np.zeros((5, 1)))])


def test_bad_config_and_missing_normalisation():
    for config in ({"step_size": 0.0}, {"step_size": True}, {"tol": float("nan")}, {"kink_tol": -1.0},
                   {"max_iter": 0}, {"max_steps": 2.5}):
        with pytest.raises(ConfigError):
            methods.make("ml-finite-horizon", **config)
    no_norm = ProblemSpec.from_stage_cost(
        name="no-norm", n_x=1, n_u=1, horizon=5, dynamics=lambda x, u: x + u,
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, u[0] ** 2), param_names=("q", "r"))
    assert "normalisation" in methods.get("ml-finite-horizon").unsupported_reason(no_norm)
    with pytest.raises(UnsupportedProblemError, match="normalisation"):
        methods.make("ml-finite-horizon").fit(no_norm, [no_norm.trajectory(np.zeros((6, 1)), np.zeros((5, 1)))])


LQ = "ioc_envs/ConstrainedLQ-v0"
LQ_THETA = (2.0, 0.5, 3.0, 1.0)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_laplace_terms_of_the_stage_form_are_those_of_the_objective(system):
    """G theta and sum theta_k H_k on the lifted data = gradient and Hessian of theta^T phi(V) of P2 §6.1."""
    spec = ioc_envs.spec(LQ, system=system)
    demo = ioc_envs.demonstrations(LQ, 1, seed=4, sigma_u=0.3, system=system)[0]
    states, inputs = spec.states(demo), spec.inputs(demo)
    G, H, _ = laplace_terms(spec.lifted_spec, spec.stage_form.lift_trajectory(states, inputs), inputs)
    theta = np.array([1.3, 0.2, 0.7, 1.0])
    grad, hess = (np.array(a) for a in spec.condensed.lagrangian_derivatives(
        inputs.ravel(), states[0], theta, np.zeros(spec.condensed.n_g)))
    np.testing.assert_allclose(G @ theta, grad.ravel(), atol=1e-12)
    np.testing.assert_allclose(np.tensordot(theta, H, 1), hess, atol=1e-12)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
@pytest.mark.parametrize("x0", [np.array([0.5, -0.3]), np.array([-3.0, -2.5])], ids=["mild", "saturated"])
def test_ml_fits_constrained_lq_through_its_stage_form(system, x0):
    """Runs on the lifted spec; noise-free data put the Laplace maximum at a large scale, 28-34 % off."""
    spec = ioc_envs.spec(LQ, system=system)
    plan = ioc_envs.expert(LQ, system=system, theta=LQ_THETA).plan(x0)
    result = methods.make("ml-finite-horizon").fit(spec, [spec.trajectory(plan.states, plan.inputs)])
    assert result.ok and result.problem is spec and "stage_form" in result.diagnostics
    assert result.diagnostics["free_inputs"] == int((np.abs(plan.inputs) < 1.0).sum())   # bound-held inputs
    theta = result.theta
    assert np.isfinite(theta).all() and (theta >= 0).all() and theta[3] == pytest.approx(1.0)
    assert parameter_error(theta, LQ_THETA) < 0.4
    assert input_error(result.plan(x0), plan.inputs) < 0.1
