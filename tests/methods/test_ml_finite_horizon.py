"""ml-finite-horizon: exact Laplace terms, exact likelihood gradient, a projected local maximum."""

import casadi as ca
import numpy as np
import pytest

import ioc_envs
import methods
from eval.metrics import input_error
from ioc_envs import ConfigError, ProblemSpec, UnsupportedProblemError
from ioc_envs.segments import segment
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


def independent_log_likelihood(theta, G, H):
    """(9) written again in numpy with its gradient: -1/2 g'A^-1 g + 1/2 log det A - n/2 log 2 pi with
    g = G theta, A = sum_k theta_k H_k; d/dtheta_k = -G_k'a + 1/2 a'H_k a + 1/2 tr(A^-1 H_k), a = A^-1 g."""
    A, g = np.tensordot(theta, H, 1), G @ theta
    chol, a = np.linalg.cholesky(A), np.linalg.solve(A, g)
    value = -0.5 * g @ a + np.log(np.diag(chol)).sum() - 0.5 * len(g) * np.log(2 * np.pi)
    inverse = np.linalg.inv(A)
    grad = np.array([-G[:, k] @ a + 0.5 * a @ H[k] @ a + 0.5 * np.sum(inverse * H[k]) for k in range(len(theta))])
    return value, grad


MILD_SHORTFALL = pytest.mark.xfail(strict=True, reason=(
    "ml-finite-horizon stops short of the likelihood maximum and reports 'optimal': its convergence test "
    "|gradient mapping| <= tol (1 + |loglik|) is absolute in theta, and on noise-free mild-start data the "
    "maximum lies at theta ~ 1e5, where the gradient is ~1e-5 although theta_i dloglik/dtheta_i is ~2; "
    "L-BFGS-B from the estimate climbs from 66.00 to 66.61 (linear) / 65.68 to 66.21 (nonlinear), with "
    "theta 40 % larger"))


@pytest.mark.parametrize(("system", "x0"), [
    pytest.param("linear", np.array([0.5, -0.3]), id="mild-linear", marks=MILD_SHORTFALL),
    pytest.param("nonlinear", np.array([0.5, -0.3]), id="mild-nonlinear", marks=MILD_SHORTFALL),
    pytest.param("linear", np.array([-3.0, -2.5]), id="saturated-linear"),
    pytest.param("nonlinear", np.array([-3.0, -2.5]), id="saturated-nonlinear")])
def test_ml_fits_constrained_lq_through_its_stage_form(system, x0):
    """Runs on the lifted spec and returns the maximum of the Laplace likelihood of the free inputs
    (|u| < 1), found here independently by scipy's L-BFGS-B on (9) written in numpy (theta >= 0,
    theta4 = 1), started from the truth; its plan is the optimum of (P2-2) for the learned theta,
    solved independently (cvxpy / Opti, as in tests/ioc_envs/envs/test_constrained_lq.py)."""
    from scipy.optimize import minimize

    from tests.ioc_envs.envs.test_constrained_lq import independent_linear_plan, independent_nonlinear_plan

    spec = ioc_envs.spec(LQ, system=system)
    plan = ioc_envs.expert(LQ, system=system, theta=LQ_THETA).plan(x0)
    result = methods.make("ml-finite-horizon").fit(spec, [spec.trajectory(plan.states, plan.inputs)])
    assert result.ok and result.problem is spec and "stage_form" in result.diagnostics
    free = np.abs(plan.inputs.ravel()) < 1.0
    assert result.diagnostics["free_inputs"] == int(free.sum())   # bound-held inputs
    theta = result.theta
    assert np.isfinite(theta).all() and (theta >= 0).all() and theta[3] == pytest.approx(1.0)
    reference_plan = (independent_linear_plan if system == "linear" else independent_nonlinear_plan)(x0, theta)
    assert input_error(result.plan(x0), reference_plan[:, None]) < 1e-6

    G, H, _ = laplace_terms(spec.lifted_spec, spec.stage_form.lift_trajectory(plan.states, plan.inputs), plan.inputs)
    G, H = G[free], H[:, free][:, :, free]

    def negative(eta):
        try:
            value, grad = independent_log_likelihood(np.r_[eta, 1.0], G, H)
        except np.linalg.LinAlgError:       # A not positive definite: outside the domain
            return np.inf, np.zeros(3)
        return -value, -grad[:3]

    best = minimize(negative, np.array(LQ_THETA[:3]), jac=True, method="L-BFGS-B", bounds=[(0.0, None)] * 3,
                    options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000})
    estimate = independent_log_likelihood(theta, G, H)[0]
    assert estimate == pytest.approx(result.diagnostics["log_likelihood"], rel=1e-10)
    # a maximiser's value: not below the independent maximum by more than 10 x the estimator's tol (1e-7)
    assert estimate >= -best.fun - 1e-6 * abs(best.fun)
