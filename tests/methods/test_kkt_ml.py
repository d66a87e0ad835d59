"""P2 Methods 2 and 3 (kkt-ml, kkt-ml-x0): recovery, Algorithm P2-1, P2 §5 and §6.2, failures."""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import least_squares

import ioc_envs
import methods
from eval.metrics import normalized_input_errors, parameter_error
from ioc_envs import ConfigError, Normalization, ProblemSpec, SolveError, UnsupportedProblemError
from ioc_envs.core.infinite_horizon import InfiniteHorizonSpec
from methods.kkt_ml.fit_data import FitData
from methods.kkt_ml.lower_level import lower_level_of
from tests.systems import PENDULUM_THETA, damped_pendulum, damped_pendulum_demos

ENV = "ioc_envs/ConstrainedLQ-v0"
ML = ["kkt-ml", "kkt-ml-x0"]
THETA = np.array([2.0, 0.5, 3.0, 1.0])
SATURATING = [np.array([4.0, 0.5]), np.array([-3.0, -2.5])]


def make(name, sigma, **config):
    """Estimator with the noise model of the data (Σ = σ² I, Σ_0 = σ² I)."""
    if name == "kkt-ml-x0":
        config.setdefault("sigma_x0", sigma)
    return methods.make(name, sigma_u=sigma, **config)


def expert_demos(system, x0s, theta=THETA):
    spec, expert = ioc_envs.spec(ENV, system=system, theta=theta), ioc_envs.expert(ENV, system=system, theta=theta)
    return spec, [spec.trajectory(p.states, p.inputs) for p in map(expert.plan, x0s)]


def unbounded_spec():
    """ConstrainedLQ-v0 (linear) without |u| <= 1: the setting of P2 §5 (Theorems 1, 2)."""
    return dataclasses.replace(ioc_envs.spec(ENV), name="ConstrainedLQ-unconstrained", input_bounds=None)


def noisy_demos(spec, n, seed, sigma_u, sigma_x0, theta=np.ones(4)):
    """The noise model (P2-3) on the expert of ``spec``: z0 ~ N(0, I), U ~ N(V, σ_u²I), x0 ~ N(z0, σ_0²I)."""
    rng, demos = np.random.default_rng(seed), []
    for _ in range(n):
        z0 = rng.standard_normal(2)
        V = spec.ocp.solve(theta, z0).inputs
        x0, U = z0 + sigma_x0 * rng.standard_normal(2), V + sigma_u * rng.standard_normal(V.shape)
        demos.append(spec.trajectory(spec.rollout(x0, U), U))
    return demos


# ------------------------------------------------------------------ noise-free recovery
@pytest.mark.parametrize("name", ML)
@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_noise_free_recovery_without_active_bounds(name, system):
    spec = ioc_envs.spec(ENV, system=system)
    demos = ioc_envs.demonstrations(ENV, 2, seed=0, system=system)
    assert all(np.abs(spec.inputs(d)).max() < 1 for d in demos)
    result = methods.make(name).fit(spec, demos)
    assert result.status == "optimal"
    assert parameter_error(result.theta, np.ones(4)) < 1e-6
    assert result.theta[3] == 1.0  # reported on the spec's normalisation (theta4 = 1)
    assert result.active_constraints == () and result.diagnostics["subproblems_solved"] == 1
    assert result.diagnostics["log_likelihood"] > -1e-12
    if name == "kkt-ml-x0":
        np.testing.assert_allclose(result.params["z0"], [spec.states(d)[0] for d in demos], atol=1e-8)


@pytest.mark.parametrize("name", ML)
@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_noise_free_recovery_with_active_bounds(name, system):
    spec, demos = expert_demos(system, SATURATING[:1])
    saturated = np.abs(spec.inputs(demos[0]).ravel()) == 1.0
    assert saturated.sum() >= 1
    result = methods.make(name).fit(spec, demos)
    assert result.status == "optimal"
    assert parameter_error(result.theta, THETA) < 1e-6
    # the identified active set is the expert's
    plan = spec.ocp.solve(THETA, spec.states(demos[0])[0])
    assert set(result.active_constraints) == set(np.array(spec.condensed.constraint_labels)[plan.active])
    np.testing.assert_allclose(result.plan(np.array([-3.0, 1.0])), spec.ocp.solve(THETA, [-3.0, 1.0]).inputs,
                               atol=1e-7)


def test_several_demonstrations_with_bounds_active_in_each():
    spec, demos = expert_demos("linear", SATURATING)
    result = methods.make("kkt-ml").fit(spec, demos)
    assert result.status == "optimal" and parameter_error(result.theta, THETA) < 1e-6
    assert {c.split(":")[0] for c in result.active_constraints} == {"demo0", "demo1"}


@pytest.mark.parametrize("name", ML)
def test_general_constraints_use_the_nlp_projection(name):
    """A state bound makes the projections (P2-9, P2-10) NLPs; recovery stays exact."""
    base = ioc_envs.spec(ENV)
    spec = dataclasses.replace(base, name="ConstrainedLQ-state-bounded", state_bounds=([-np.inf, -0.6], [np.inf, 0.6]))
    assert "box-constraints" not in spec.properties
    plan = spec.ocp.solve(THETA, [2.0, -0.3])
    assert plan.active.any()
    result = methods.make(name).fit(spec, [spec.trajectory(plan.states, plan.inputs)])
    assert result.status == "optimal" and parameter_error(result.theta, THETA) < 1e-6
    assert set(result.active_constraints) == set(np.array(spec.condensed.constraint_labels)[plan.active])


def test_input_bound_rows_match_the_jacobian_of_the_stacked_constraints():
    """The box projection's row -> (variable, value) map, read off g = A V + g0 at V = 0."""
    base = ioc_envs.spec(ENV)
    spec = dataclasses.replace(base, name="ConstrainedLQ-asymmetric", input_bounds=([-np.inf], [0.7]),
                               state_bounds=([-np.inf, -0.6], [np.inf, 0.6]))
    for sp in (base, spec):
        cp = sp.condensed
        rows, var, value = cp.input_bound_rows()
        lin = ca.Function("g_lin", [cp.symbols["V"], cp.symbols["x0"]],
                          [ca.jacobian(cp.symbols["g"], cp.symbols["V"]), cp.symbols["g"]])
        A, g0 = (np.asarray(a) for a in lin(np.zeros(cp.n_v), np.zeros(sp.n_x)))
        A, g0 = A[rows], g0.ravel()[rows]
        assert len(rows) == sp.horizon * (1 if sp is spec else 2)
        assert np.array_equal(np.abs(A).argmax(axis=1), var)
        assert np.allclose(-g0 / A[np.arange(len(rows)), var], value)
        assert np.array_equal(np.sort(np.concatenate([rows, cp.general_rows])), np.arange(cp.n_g))


@pytest.mark.parametrize("name", ML)
def test_noise_free_recovery_on_a_user_defined_system_with_terminal_cost(name):
    """The damped pendulum of tests/systems.py: nonlinear, horizon 20, terminal cost, weights
    of very different size (10, 1, 0.001); five demonstrations (their plans are checked
    against scipy in tests/ioc_envs/core/test_ocp.py)."""
    spec, demos = damped_pendulum(), damped_pendulum_demos()
    result = methods.make(name).fit(spec, demos)
    assert result.status == "optimal"
    assert parameter_error(result.theta, PENDULUM_THETA) < 1e-6
    if name == "kkt-ml-x0":
        np.testing.assert_allclose(result.params["z0"], [spec.states(d)[0] for d in demos], atol=1e-8)


def test_noisy_demonstrations_of_the_user_defined_system_give_the_maximum_likelihood():
    """Input noise σ = 0.01 on the damped pendulum: Method 1's estimate is far off (Theorem 2),
    and Newton from the recorded inputs diverges on the swing-up; kkt-ml's estimate is the
    maximum of the likelihood that scipy's least squares finds over (q1, q2) with V from the
    forward solver (no KKT model), started at the truth."""
    spec, sigma, rng = damped_pendulum(), 0.01, np.random.default_rng(0)
    demos = []
    for clean in damped_pendulum_demos():
        U = spec.inputs(clean) + sigma * rng.standard_normal(spec.inputs(clean).shape)
        demos.append(spec.trajectory(spec.rollout(spec.states(clean)[0], U), U))
    result = make("kkt-ml", sigma).fit(spec, demos)
    assert result.status == "optimal"

    def residual(q):
        theta = np.array([q[0], q[1], 1.0])
        return np.concatenate([(spec.ocp.solve(theta, spec.states(d)[0]).inputs - spec.inputs(d)).ravel()
                               for d in demos]) / sigma

    best = least_squares(residual, PENDULUM_THETA[:2] / PENDULUM_THETA[2], bounds=(0.0, np.inf), x_scale="jac",
                         xtol=1e-12, ftol=1e-12, gtol=1e-12)
    np.testing.assert_allclose(result.theta, [*best.x, 1.0], rtol=1e-6)
    np.testing.assert_allclose(result.diagnostics["log_likelihood"], -best.cost, rtol=1e-9)
    assert parameter_error(methods.make("kkt-relaxed").fit(spec, demos).theta, PENDULUM_THETA) > 0.5


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_lower_level_newton_reproduces_the_forward_solver_at_any_scale_of_theta(scale):
    """V(θ) of (P2-4) does not depend on the scale of θ, and at the true θ it is the optimal plan:
    Newton from perturbed inputs converges to the round-off of its residual, which grows with
    the scale of θ (about 1e-10 at |θ| = 10 here), so no fixed absolute tolerance serves."""
    spec, demos = damped_pendulum(), damped_pendulum_demos()
    lower, rng = lower_level_of(spec), np.random.default_rng(0)
    for demo in demos:
        U, x0 = spec.inputs(demo).ravel(), spec.states(demo)[0]
        start = U + 1e-3 * rng.standard_normal(U.shape)
        sol = lower.solve(scale * PENDULUM_THETA, x0, np.zeros(0, dtype=bool), start, np.zeros(0))
        assert sol is not None and lower.strict_minimum(sol)
        np.testing.assert_allclose(sol.V, U, atol=1e-8 * np.abs(U).max())


def test_forward_optima_of_the_lower_level_are_memoised_per_point(monkeypatch):
    """A repeated (θ, z0) gets the forward solver's optimum without solving again, and the
    solution started there is the one a fresh forward solve gives (to Newton's round-off)."""
    spec = ioc_envs.spec(ENV, system="nonlinear")
    lower, ocp = lower_level_of(spec), spec.ocp
    theta, z0 = np.array([0.3, 0.2, 0.4, 1.0]), np.array([0.4, -0.2])
    fresh = ocp.solve(theta, z0)
    lower._plans.clear()  # other tests of the session may have visited the point
    calls = []
    solve = ocp.solve
    monkeypatch.setattr(ocp, "solve", lambda *a, **k: calls.append(a) or solve(*a, **k))
    active = np.zeros(spec.condensed.n_g, dtype=bool)
    first, again = (lower.solve_from_optimum(theta, z0, active) for _ in range(2))
    assert len(calls) == 1
    np.testing.assert_array_equal(first.V, again.V)
    np.testing.assert_allclose(first.V, fresh.inputs.ravel(), atol=1e-9)


def cross_term_spec(psd_blocks=(("Q", (("q11", "q12"), ("q12", "q22"))),)):
    """A user spec with the state weight Q = [[q11, q12], [q12, q22]] (features x1^2, 2 x1 x2, x2^2, u^2)."""
    def stage(x, u):
        return ca.vertcat(x[0] ** 2, 2 * x[0] * x[1], x[1] ** 2, u[0] ** 2)

    return ProblemSpec.from_stage_cost(
        name=f"cross-term{len(psd_blocks)}", n_x=2, n_u=1, horizon=10, stage_features=stage,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.2 * x[1], x[1] + 0.2 * u[0]),
        param_names=("q11", "q12", "q22", "r"), param_lower=(0, -np.inf, 0, 0), normalization=Normalization.fix("r"),
        psd_blocks=psd_blocks)


def test_smallest_eigenvalue_of_a_psd_block_and_its_derivatives():
    """FitData.psd_terms against eigvalsh and central differences of it (a 3x3 block, simple λ_min)."""
    names = ("a", "b", "c", "d", "e", "f", "r")
    spec = ProblemSpec(name="block3", n_x=1, n_u=1, horizon=2, dynamics=lambda x, u: x + u, param_names=names,
                       features=lambda X, U: ca.vertcat(*[ca.sumsqr(X)] * 6, ca.sumsqr(U)),
                       normalization=Normalization.fix("r"),
                       psd_blocks=(("Q", (("a", "b", "c"), ("b", "d", "e"), ("c", "e", "f"))),))
    data = FitData.from_demos(spec, [(np.zeros((3, 1)), np.zeros((2, 1)))], np.eye(1), None, "test")
    theta = np.array([2.0, 0.3, -0.2, 1.0, 0.4, 1.5, 1.0])

    def lam_min(t):
        return np.linalg.eigvalsh(spec.psd_matrices(t)["Q"])[0]

    value, grad, (hess,) = data.psd_terms(theta)
    h, eye = 1e-5, np.eye(len(theta))
    fd_grad = [(lam_min(theta + h * e) - lam_min(theta - h * e)) / (2 * h) for e in eye]
    fd_hess = [[(lam_min(theta + h * (a + b)) - lam_min(theta + h * (a - b)) - lam_min(theta - h * (a - b))
                 + lam_min(theta - h * (a + b))) / (4 * h * h) for b in eye] for a in eye]
    assert value[0] == pytest.approx(lam_min(theta), rel=1e-14)
    np.testing.assert_allclose(grad[0], fd_grad, atol=1e-9)
    np.testing.assert_allclose(hess, fd_hess, atol=1e-5)
    assert np.linalg.eigvalsh(hess).max() < 1e-12          # concave: the PSD cone is convex


def test_psd_blocks_bound_the_likelihood_maximum_as_a_factored_search_does():
    """The truth Q = [[1, 1], [1, 1]] is singular; with input noise the unconstrained maximum
    has an indefinite Q.  With the PSD block, kkt-ml's maximum lies on the boundary and agrees
    with scipy's least squares over Q = L L^T with V from the forward solver (no KKT model)."""
    spec, free, sigma = cross_term_spec(), cross_term_spec(psd_blocks=()), 0.05
    rng, demos = np.random.default_rng(3), []
    for x0 in ([1.0, 0.0], [0.0, 1.0]):
        U = spec.ocp.solve(np.ones(4), x0).inputs + sigma * rng.standard_normal((spec.horizon, 1))
        demos.append(spec.trajectory(spec.rollout(x0, U), U))
    result = make("kkt-ml", sigma).fit(spec, demos)
    unconstrained = make("kkt-ml", sigma).fit(free, [free.trajectory(spec.states(d), spec.inputs(d)) for d in demos])
    assert result.status == unconstrained.status == "optimal" and spec.inadmissibility(result.theta) is None
    assert np.linalg.eigvalsh(spec.psd_matrices(unconstrained.theta)["Q"]).min() < -0.1   # the block is active

    def theta_of(z):
        L = np.array([[z[0], 0.0], [z[1], z[2]]])
        Q = L @ L.T
        return np.array([Q[0, 0], Q[0, 1], Q[1, 1], 1.0])

    def residual(z):
        return np.concatenate([(spec.ocp.solve(theta_of(z), spec.states(d)[0]).inputs - spec.inputs(d)).ravel()
                               for d in demos]) / sigma

    fits = [least_squares(residual, z0, xtol=1e-12, ftol=1e-12, gtol=1e-12)
            for z0 in np.random.default_rng(1).uniform(0.2, 2.0, (3, 3))]
    best = min(fits, key=lambda f: f.cost)
    np.testing.assert_allclose(result.diagnostics["log_likelihood"], -best.cost, rtol=1e-9)
    np.testing.assert_allclose(result.theta, theta_of(best.x), rtol=1e-6)
    fitted_x0 = make("kkt-ml-x0", sigma).fit(spec, demos)
    assert fitted_x0.ok and spec.inadmissibility(fitted_x0.theta) is None


# ------------------------------------------------------------------ Algorithm P2-1
@pytest.mark.parametrize("name", ML)
def test_algorithm_p2_1_matches_exhaustive_enumeration(name):
    """N = 3: 4 inputs, 3^4 - 1 = 80 feasible index sets besides idx = 0 (a bound's two sides
    exclude each other).  Algorithm P2-1 finds the same optimum with far fewer subproblems."""
    kwargs = dict(system="linear", horizon=3)
    spec = ioc_envs.spec(ENV, **kwargs)
    for seed in (3, 5):  # both have inputs near or beyond the bounds
        demos = ioc_envs.demonstrations(ENV, 1, seed=seed, sigma_u=0.05, sigma_x0=0.05, **kwargs)
        fast = make(name, 0.05).fit(spec, demos)
        full = make(name, 0.05, enumeration="exhaustive", max_candidates=100).fit(spec, demos)
        assert fast.ok and full.ok
        assert full.diagnostics["subproblems_solved"] == 81
        assert fast.diagnostics["subproblems_solved"] < 10
        np.testing.assert_allclose(fast.diagnostics["log_likelihood"], full.diagnostics["log_likelihood"], rtol=1e-9)
        np.testing.assert_allclose(fast.theta, full.theta, rtol=1e-6)
        assert fast.active_constraints == full.active_constraints and fast.active_constraints
        # the optimum is the best of all successful subproblems; failed ones carry no likelihood
        logs = full.diagnostics["subproblems"]
        assert max(s["log_likelihood"] for s in logs if s["status"] == "optimal") == full.diagnostics["log_likelihood"]
        assert all(s["log_likelihood"] is None for s in logs if s["status"] in ("infeasible", "failed"))
        assert full.diagnostics["subproblem_status"]["infeasible"] > 0
        # independent check: every subproblem reported optimal is a point of the bilevel
        # problem — the forward solver of (P2-2) reproduces its likelihood from its (θ, z0)
        U, x0 = spec.inputs(demos[0]).ravel(), spec.states(demos[0])[0]
        for s in logs:
            if s["status"] == "optimal":
                z0 = np.asarray(s.get("z0", [x0]))[0]
                V = spec.ocp.solve(s["theta"], z0).inputs.ravel()
                ll = -0.5 * np.sum((V - U) ** 2) / 0.05 ** 2 - 0.5 * np.sum((z0 - x0) ** 2) / 0.05 ** 2
                np.testing.assert_allclose(ll, s["log_likelihood"], rtol=1e-7, atol=1e-9)


def test_stopping_rule_and_bounds_are_consistent():
    spec = ioc_envs.spec(ENV)
    demos = ioc_envs.demonstrations(ENV, 1, seed=5, sigma_u=0.05, sigma_x0=0.05)
    result = make("kkt-ml", 0.05).fit(spec, demos)
    d = result.diagnostics
    logs = d["subproblems"]
    # the incumbent, Method 1's index set (the inputs at or beyond the bound), comes first, then idx = 0
    inputs = spec.inputs(demos[0]).ravel()
    assert d["incumbent_solved"] and logs[0]["bound"] is None
    assert logs[0]["active"] == [f"u0[{k}] <= 1" for k in np.flatnonzero(inputs >= 1.0)]
    assert logs[1]["active"] == [] and logs[1]["log_likelihood"] == d["log_likelihood_unconstrained"]
    bounds = [s["bound"] for s in logs[2:]]
    assert bounds == sorted(bounds, reverse=True)        # candidates in decreasing order (P2-11)
    assert all(b >= s["log_likelihood"] - 1e-9 for b, s in zip(bounds, logs[2:]) if s["log_likelihood"] is not None)
    assert all(b > d["log_likelihood_incumbent"] for b in bounds)  # line 5 with the incumbent's p_hat
    assert d["constraints_discarded"] >= 18 and d["candidates"] == len(logs) - 2
    assert d["log_likelihood"] == max(s["log_likelihood"] for s in logs if s["log_likelihood"] is not None)


def test_fallback_to_a_fixed_index_set_is_reported():
    spec = ioc_envs.spec(ENV)
    demos = ioc_envs.demonstrations(ENV, 1, seed=5, sigma_u=0.05, sigma_x0=0.05)
    result = make("kkt-ml", 0.05, max_candidates=0).fit(spec, demos)
    assert result.status == "optimal_inaccurate" and "P2 addendum" in result.diagnostics["fallback"]
    # Method 1's rule: the inputs at or beyond the bound
    inputs = spec.inputs(demos[0]).ravel()
    solved = [tuple(s["active"]) for s in result.diagnostics["subproblems"]]
    assert solved == [tuple(f"u0[{k}] <= 1" for k in np.flatnonzero(inputs >= 1.0)), ()]


# ------------------------------------------------------------------ P2 §5: Theorems 1 and 2
def test_theorem_2_method_1_is_not_scale_invariant():
    """On noisy unconstrained data the objective (P2-16) of Method 1 along θ = μ θ_t is
    μ² J(θ_t): its minimiser is μ = 0, and E[J(θ_t)] is t_{θt,θt} of (P2-17).  The fitted
    Method 1 (θ4 fixed) collapses toward θ_{1..3} = 0; the likelihood of Methods 2/3 does not
    depend on μ."""
    spec, sigma = unbounded_spec(), 0.05
    demos = noisy_demos(spec, 300, seed=1, sigma_u=sigma, sigma_x0=sigma)
    cp = spec.condensed
    theta_t = np.ones(4)
    objective = []
    for d in demos:
        j_phi = np.asarray(cp.kkt_terms(spec.inputs(d).ravel(), spec.states(d)[0])[0])
        objective.append(lambda mu, j=j_phi: float(np.sum((j.T @ (mu * theta_t)) ** 2)))
    mus = np.linspace(0.0, 2.0, 21)
    total = [sum(f(mu) for f in objective) for mu in mus]
    assert np.argmin(total) == 0 and np.allclose(total, mus ** 2 * total[10], rtol=1e-12)
    # (P2-17): E||M U + N x0||² = trace(M^T M Σ) + trace(N^T N Σ_0) at θ_t
    H, G, _ = cp.lq_matrices()
    M, N = np.tensordot(theta_t, H, 1), np.tensordot(theta_t, G, 1)
    expected = sigma ** 2 * (np.trace(M.T @ M) + np.trace(N.T @ N))
    assert abs(total[10] / len(demos) / expected - 1) < 0.1
    # the fitted Method 1 collapses; the ML likelihood is flat in μ
    fitted = methods.make("kkt-relaxed").fit(spec, demos[:20])
    assert fitted.ok and np.all(fitted.theta[:3] < 0.05)
    V = [spec.ocp.solve(mu * theta_t, spec.states(demos[0])[0]).inputs for mu in (0.1, 1.0, 10.0)]
    np.testing.assert_allclose(V[0], V[1], atol=1e-12)
    np.testing.assert_allclose(V[2], V[1], atol=1e-12)


def test_theorem_1_method_3_is_unbiased_on_the_unconstrained_problem():
    """Average estimated direction θ̂/|θ̂| over seeded trials of 15 demonstrations each, with the
    noise mostly in the initial state: Method 3 matches θ_t/|θ_t| within three standard errors."""
    spec, su, s0 = unbounded_spec(), 0.01, 0.05
    est = {"kkt-ml-x0": methods.make("kkt-ml-x0", sigma_u=su, sigma_x0=s0), "kkt-relaxed": methods.make("kkt-relaxed")}
    directions = {k: [] for k in est}
    for trial in range(30):
        demos = noisy_demos(spec, 15, seed=2000 + trial, sigma_u=su, sigma_x0=s0)
        for k, e in est.items():
            result = e.fit(spec, demos)
            assert result.ok
            directions[k].append(result.theta / np.linalg.norm(result.theta))
    d3 = np.array(directions["kkt-ml-x0"])
    stderr = d3.std(axis=0, ddof=1) / np.sqrt(len(d3))
    assert np.all(np.abs(d3.mean(axis=0) - 0.5) < 3 * stderr + 1e-3)
    assert np.all(stderr < 0.02)
    d1 = np.array(directions["kkt-relaxed"])
    assert np.all(d1.mean(axis=0)[:3] < 0.05)  # Method 1: biased (Theorem 2, result 1)


# ------------------------------------------------------------------ P2 §6.2
@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_ml_methods_beat_method_1_at_sigma_0_05(system):
    sigma, trials = 0.05, 16
    spec, expert = ioc_envs.spec(ENV, system=system), ioc_envs.expert(ENV, system=system)
    heldout = ioc_envs.initial_states(ENV, 2, seed=99, system=system)
    est = {"kkt-relaxed": methods.make("kkt-relaxed"), **{n: make(n, sigma) for n in ML}}
    errors = {k: [] for k in est}
    for trial in range(trials):
        demos = ioc_envs.demonstrations(ENV, 1, seed=trial, sigma_u=sigma, sigma_x0=sigma, system=system)
        for k, e in est.items():
            result = e.fit(spec, demos)
            e = normalized_input_errors(result, expert, heldout) if result.ok else np.array([np.inf])
            errors[k].append(np.mean(np.where(np.isnan(e), np.inf, e)))  # no plan counts as a miss
    median = {k: float(np.median(v)) for k, v in errors.items()}
    assert median["kkt-ml"] < median["kkt-relaxed"] and median["kkt-ml-x0"] < median["kkt-relaxed"], median
    assert median["kkt-ml"] < 0.6 * median["kkt-relaxed"], median


# ------------------------------------------------------------------ failures and config
def test_failed_subproblems_never_give_a_theta():
    spec = ioc_envs.spec(ENV)
    demos = ioc_envs.demonstrations(ENV, 1, seed=5, sigma_u=0.05, sigma_x0=0.05)
    result = make("kkt-ml", 0.05, max_iter=0).fit(spec, demos)
    assert result.status == "failed" and not result.ok and "theta" not in result.params
    assert result.diagnostics["subproblem_status"]["failed"] == result.diagnostics["subproblems_solved"] >= 1
    with pytest.raises(SolveError):
        result.plan(np.zeros(2))


def test_correlated_input_noise_uses_the_box_qp_projection():
    kwargs = dict(system="linear", horizon=3)
    spec = ioc_envs.spec(ENV, **kwargs)
    n = spec.horizon
    cov = 0.05 ** 2 * 0.6 ** np.abs(np.subtract.outer(np.arange(n), np.arange(n)))
    demos = ioc_envs.demonstrations(ENV, 1, seed=3, sigma_u=0.05, sigma_x0=0.05, **kwargs)
    fast = methods.make("kkt-ml", input_cov=cov).fit(spec, demos)
    full = methods.make("kkt-ml", input_cov=cov, enumeration="exhaustive", max_candidates=100).fit(spec, demos)
    assert fast.ok and full.ok
    np.testing.assert_allclose(fast.diagnostics["log_likelihood"], full.diagnostics["log_likelihood"], rtol=1e-9)
    assert fast.diagnostics["subproblems_solved"] < full.diagnostics["subproblems_solved"]


@pytest.mark.parametrize("config", [{"sigma_u": 0.0}, {"sigma_u": "x"}, {"max_iter": -1}, {"enumeration": "all"},
                                    {"max_candidates": 1.5}])
def test_bad_config(config):
    with pytest.raises(ConfigError):
        methods.make("kkt-ml", **config)


def test_bad_covariance_and_unsupported_problem():
    spec = ioc_envs.spec(ENV)
    demos = ioc_envs.demonstrations(ENV, 1, seed=0)
    with pytest.raises(ConfigError, match="positive definite"):
        methods.make("kkt-ml", input_cov=[[-1.0]]).fit(spec, demos)
    with pytest.raises(ConfigError, match="x0_cov"):
        methods.make("kkt-ml-x0", x0_cov=np.eye(3)).fit(spec, demos)
    with pytest.raises(ConfigError, match="sigma_x0"):
        methods.make("kkt-ml-x0", sigma_x0=-1.0)
    no_norm = dataclasses.replace(spec, name="no-normalisation", normalization=None)
    demo = no_norm.trajectory(spec.states(demos[0]), spec.inputs(demos[0]))
    with pytest.raises(UnsupportedProblemError):
        methods.make("kkt-ml").fit(no_norm, [demo])


def test_infinite_horizon_windows_and_kinks_are_refused_before_any_work():
    """Pendulum-v0 is both: windows of infinite-horizon plans (P1-2) and an r|u| cost."""
    pendulum = ioc_envs.spec("ioc_envs/Pendulum-v0")
    demos = ioc_envs.demonstrations("ioc_envs/Pendulum-v0", 2, seed=0)
    smooth = InfiniteHorizonSpec(name="smooth-infinite", n_x=2, n_u=1, horizon=10, tail=50,
                                 dynamics=lambda x, u: ca.vertcat(x[0] + 0.2 * x[1], x[1] + 0.2 * u[0]),
                                 stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, u[0] ** 2),
                                 param_names=("q1", "q2", "r"), normalization=Normalization.fix("r"))
    kinked = ProblemSpec.from_stage_cost(
        name="l1-effort", n_x=2, n_u=1, horizon=10, dynamics=smooth.dynamics, param_names=("q1", "q2", "r"),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, ca.fabs(u[0])), normalization=Normalization.fix("r"))
    for name in ML:
        cls = methods.get(name)
        reason = cls.unsupported_reason(pendulum)
        assert not cls.supports(pendulum) and "infinite-horizon" in reason and "fabs" in reason
        with pytest.raises(UnsupportedProblemError, match="infinite-horizon problem"):
            methods.make(name).fit(pendulum, demos)
        # each reason alone
        assert "infinite-horizon" in cls.unsupported_reason(smooth) and "fabs" not in cls.unsupported_reason(smooth)
        assert "fabs" in cls.unsupported_reason(kinked) and "infinite-horizon" not in cls.unsupported_reason(kinked)
        assert cls.supports(cross_term_spec())


def test_registered_with_the_thesis_names():
    assert {"kkt-ml", "kkt-ml-x0"} <= set(methods.names())
    assert methods.make("kkt-ml-x0", sigma_x0=0.1).sigma_x0 == 0.1


def test_exhaustive_enumeration_refuses_large_problems():
    spec = ioc_envs.spec(ENV)  # 3^11 - 1 index sets
    demos = ioc_envs.demonstrations(ENV, 1, seed=0, sigma_u=0.01, sigma_x0=0.01)
    with pytest.raises(ConfigError, match="max_candidates"):
        methods.make("kkt-ml", enumeration="exhaustive").fit(spec, demos)


@pytest.mark.slow
@pytest.mark.parametrize("name", ML)
def test_algorithm_p2_1_matches_exhaustive_enumeration_nonlinear_and_two_demos(name):
    """The nonlinear system (P2-18b), and two demonstrations with N = 1 (3^4 - 1 joint index sets)."""
    for kwargs, n_demos in ((dict(system="nonlinear", horizon=3), 1), (dict(system="linear", horizon=1), 2)):
        spec = ioc_envs.spec(ENV, **kwargs)
        for seed in range(3):
            demos = ioc_envs.demonstrations(ENV, n_demos, seed=seed, sigma_u=0.05, sigma_x0=0.05, **kwargs)
            fast = make(name, 0.05).fit(spec, demos)
            full = make(name, 0.05, enumeration="exhaustive", max_candidates=200).fit(spec, demos)
            assert fast.status == full.status
            if fast.ok:
                np.testing.assert_allclose(fast.diagnostics["log_likelihood"], full.diagnostics["log_likelihood"],
                                           rtol=1e-9)
                assert fast.diagnostics["subproblems_solved"] < full.diagnostics["subproblems_solved"]


@pytest.mark.slow
@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_ml_methods_beat_method_1_over_many_trials(system):
    """P2 §6.2 / Fig. P2-3 at sigma_u = sigma_0 in {0.01, 0.05}, 100 trials each."""
    spec, expert = ioc_envs.spec(ENV, system=system), ioc_envs.expert(ENV, system=system)
    for sigma in (0.01, 0.05):
        est = {"kkt-relaxed": methods.make("kkt-relaxed"), **{n: make(n, sigma) for n in ML}}
        errors = {k: [] for k in est}
        for trial in range(100):
            demos = ioc_envs.demonstrations(ENV, 1, seed=trial, sigma_u=sigma, sigma_x0=sigma, system=system)
            z0 = ioc_envs.initial_states(ENV, 1, seed=10_000 + trial, system=system)
            for k, e in est.items():
                result = e.fit(spec, demos)
                err = normalized_input_errors(result, expert, z0) if result.ok else np.array([np.inf])
                errors[k].append(float(np.where(np.isnan(err), np.inf, err).mean()))
        median = {k: float(np.median(v)) for k, v in errors.items()}
        assert max(median["kkt-ml"], median["kkt-ml-x0"]) < 0.5 * median["kkt-relaxed"], (sigma, median)
