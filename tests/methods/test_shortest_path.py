"""shortest-path (P1-12) and kkt-finite-horizon (Remark 2): the claims of Figures P1-1 and P1-2."""

import dataclasses

import casadi as ca
import numpy as np
import pytest

import eval.tasks
import ioc_envs
import methods
from eval.metrics import parameter_error
from ioc_envs import ConfigError, DataError, Normalization, ProblemSpec, UnsupportedProblemError
from ioc_envs.core.constraints import with_stage_constraints
from ioc_envs.core.infinite_horizon import InfiniteHorizonSpec
from ioc_envs.core.shooting import ShootingSolver
from ioc_envs.core.stages import StageTerms
from ioc_envs.segments import segment, segments
from methods.candidates import build_candidates
from methods.shortest_path import _drop_ineffective, _drop_known
from tests.systems import pendulum_least_norm_theta

ENV = "ioc_envs/Pendulum-v0"
SMOOTH = {"Q": ((1.0, 0.0), (0.0, 1.0)), "r": 0.0}
TS = 0.01


def q_error(result, Q) -> float:
    return float(np.linalg.norm(result.params["Q"] - Q) / np.linalg.norm(Q))


def r_error(result, r) -> float:
    return abs(float(result.params["r"]) - r) / max(r, 1.0)


def least_norm_truth(q, r):
    """The least-norm member of the identified set (:func:`tests.systems.pendulum_least_norm_theta`);
    test_cross_term_is_reported_as_unidentified checks that only it is determined."""
    return pendulum_least_norm_theta(q, r, TS)


#: data are optimal to the expert's certificate (relative KKT residual ~1e-8); the shortest-path least
#: squares weighs terms of order 1 against terms of order Ts^2 = 1e-4, so a condition number of about
#: 1e4 carries it to ~1e-4 in theta
RECOVERY_RTOL = 1e-4


@pytest.fixture(scope="module")
def spec():
    return ioc_envs.spec(ENV)


@pytest.fixture(scope="module")
def demo():
    """Q = 10 I, r = 1 (Figure P1-2): 5 s, u <= 5 active from 0.16 s to 0.96 s."""
    return ioc_envs.demonstrations(ENV, 1, seed=0, demo_seconds=5.0)[0]


@pytest.fixture(scope="module")
def smooth_demo():
    """Q = I, r = 0 (Figure P1-1)."""
    return ioc_envs.demonstrations(ENV, 1, seed=0, **SMOOTH)[0]


def test_figure_p1_1_claim(spec, smooth_demo):
    """0 to 0.5 s: shortest path recovers Q = I within 1 %; both finite-horizon methods are off > 10 %."""
    piece = segment(spec, smooth_demo, 0, 50)
    sp = methods.make("shortest-path", candidates="none").fit(spec, [piece])
    fh = methods.make("kkt-finite-horizon", candidates="none").fit(spec, [piece])
    ml = methods.make("ml-finite-horizon").fit(spec, [piece])
    assert sp.ok and fh.ok and ml.ok
    assert q_error(sp, np.eye(2)) < 0.01 and abs(float(sp.params["r"])) < 1e-6
    assert q_error(fh, np.eye(2)) > 0.1 and q_error(ml, np.eye(2)) > 0.1


def test_cross_term_is_reported_as_unidentified(spec, smooth_demo):
    """sum 2 x1 x2 telescopes along the Euler dynamics: only Q22 - Ts Q12 is determined on a path."""
    piece = segment(spec, smooth_demo, 0, 50)
    sp = methods.make("shortest-path", candidates="none").fit(spec, [piece])
    (direction,) = np.array(sp.diagnostics["unidentified_directions"])
    expected = np.array([0.0, 1.0, TS, 0.0, 0.0]) / np.hypot(1.0, TS)
    assert abs(abs(direction @ expected) - 1.0) < 1e-8
    theta = sp.theta
    assert theta[2] - TS * theta[1] == pytest.approx(1.0, abs=1e-5)        # the identified combination
    assert theta[1] == pytest.approx(-TS * theta[2] / 2, rel=1e-4)          # least Frobenius norm
    fh = methods.make("kkt-finite-horizon", candidates="none").fit(spec, [piece])
    assert fh.diagnostics["unidentified_directions"] == []                  # the free end fixes it


@pytest.mark.parametrize("t_i", [0.0, 0.5, 0.9])
def test_active_bound_is_identified_and_cost_recovered(spec, demo, t_i):
    piece = segment(spec, demo, int(round(t_i / TS)), 200)
    result = methods.make("shortest-path").fit(spec, [piece])
    assert result.ok
    lam = result.diagnostics["Lambda"]
    assert result.identified_labels == ("u0 <= 5",) and lam["u0 <= 5"] > 100 * result.diagnostics["threshold"]
    lower = [label for label in lam if label.startswith("u0 >=")][0]
    assert lam[lower] < result.diagnostics["threshold"]                      # -u <= g_l < 5: not a constraint
    np.testing.assert_allclose(result.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)


@pytest.mark.parametrize("t_i", [1.0, 2.0, 3.0])
def test_inactive_bound_is_not_identified(spec, demo, t_i):
    piece = segment(spec, demo, int(round(t_i / TS)), 200)
    result = methods.make("shortest-path").fit(spec, [piece])
    assert result.ok and result.identified_labels == ()
    assert max(result.diagnostics["Lambda"].values()) < result.diagnostics["threshold"]
    np.testing.assert_allclose(result.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)


@pytest.mark.parametrize("t_i", [0.0, 0.5])
def test_without_candidates_active_segments_are_misfit(spec, demo, t_i):
    piece = segment(spec, demo, int(round(t_i / TS)), 200)
    result = methods.make("shortest-path", candidates="none").fit(spec, [piece])
    assert result.ok and result.identified_labels == ()
    assert max(q_error(result, 10 * np.eye(2)), r_error(result, 1.0)) > 0.1


def test_finite_horizon_kkt_is_biased_on_infinite_horizon_data(spec, demo):
    result = methods.make("kkt-finite-horizon").fit(spec, [segment(spec, demo, 0, 200)])
    assert result.ok and "u0 <= 5" in result.identified_labels                     # as in Figure P1-2 (bottom)
    assert q_error(result, 10 * np.eye(2)) > 0.1 and float(result.params["r"]) < 0.1


def test_finite_horizon_kkt_is_exact_on_finite_horizon_data():
    """On a finite-horizon optimum (free end) Remark 2's method is right, cross term included."""
    p = ioc_envs.params(ENV)
    true_spec = p.true_spec()
    plan = ShootingSolver(true_spec, 150).solve(p.true_theta(), [1.65, 0.0])
    piece = p.spec().trajectory(plan.states, plan.inputs)
    fh = methods.make("kkt-finite-horizon").fit(p.spec(), [piece])
    np.testing.assert_allclose(fh.theta, p.true_theta(), atol=1e-5)
    sp = methods.make("shortest-path").fit(p.spec(), [piece])      # a piece of it is a shortest path too
    np.testing.assert_allclose(sp.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)


def test_plan_obeys_identified_constraints(spec, demo):
    result = methods.make("shortest-path").fit(spec, [segment(spec, demo, 0, 200)])
    x0 = spec.states(demo)[0]
    planned = result.plan(x0)
    np.testing.assert_array_equal(result.planning_problem.input_bounds[1], [5.0])
    assert planned.max() == 5.0
    np.testing.assert_allclose(planned, ioc_envs.expert(ENV).plan(x0).inputs, atol=1e-6)


def test_subgradients_explain_the_dead_zone(spec, demo):
    """From 3 s most inputs are exactly 0 (r|u|); treating them as smooth points breaks the fit."""
    piece = segment(spec, demo, 300, 200)
    assert (np.abs(spec.inputs(piece)) < 1e-12).mean() > 0.5
    good = methods.make("shortest-path").fit(spec, [piece])
    assert good.diagnostics["kinks"] > 100
    np.testing.assert_allclose(good.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)
    bad = methods.make("shortest-path", kink_tol=0.0).fit(spec, [piece])
    assert max(q_error(bad, 10 * np.eye(2)), r_error(bad, 1.0)) > 0.1


def test_several_segments_share_the_cost(spec, demo):
    pieces = segments(spec, demo, duration=1.0, starts=[0.2, 1.5, 3.0])
    result = methods.make("shortest-path").fit(spec, pieces)
    assert result.ok and result.data_used["demonstrations"] == 3 and len(result.diagnostics["end_multipliers"]) == 3
    np.testing.assert_allclose(result.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)
    assert result.identified_labels == ("u0 <= 5",)


def test_inputs_on_an_active_candidate_can_make_it_ill_posed(spec, demo):
    piece = segment(spec, demo, 20, 70)                       # u = 5 throughout
    assert (spec.inputs(piece) == 5.0).all()
    result = methods.make("shortest-path").fit(spec, [piece])
    assert result.status == "ill_posed" and not result.ok
    # its multipliers are as undetermined as theta: an ill-posed fit identifies nothing (u0 <= 5
    # has Lambda far above the threshold here, so listing it would be a guess)
    assert result.diagnostics["Lambda"]["u0 <= 5"] > result.diagnostics["threshold"]
    assert result.identified_constraints == () and not any(c["identified"] for c in result.diagnostics["candidates"])
    bounded = user_spec(input_bounds=([-1.0], [1.5]))          # 56 of 60 inputs on a bound:
    plan = bounded.ocp.trajectory(np.array([2.0, 0.5, 0.3, 1.0]), [3.0, 0.0], 60)
    assert (np.abs(plan.inputs - 0.25) == 1.25).sum() == 56     # 4 equations for 3 weights and nu
    result = methods.make("shortest-path").fit(user_spec(), [user_spec().trajectory(plan.states, plan.inputs)])
    assert result.status == "ill_posed"


def test_segment_errors(spec, demo):
    with pytest.raises(DataError, match="too short"):
        methods.make("shortest-path").fit(spec, [segment(spec, demo, 0, 5)])
    with pytest.raises(DataError, match="too short"):
        methods.make("kkt-finite-horizon").fit(spec, [segment(spec, demo, 0, 3)])
    lq = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0")
    wrong_shape = ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 1, seed=0)
    with pytest.raises(DataError, match="columns"):
        methods.make("shortest-path").fit(spec, wrong_shape)
    with pytest.raises(DataError):
        methods.make("shortest-path").fit(spec, [])
    assert methods.make("shortest-path").fit(lq, wrong_shape).ok            # through its stage form
    no_form = dataclasses.replace(lq, name="lq-without-stage-form", stage_form=None)
    with pytest.raises(UnsupportedProblemError, match="stage-cost.*no stage form"):
        methods.make("shortest-path").fit(no_form, [no_form.trajectory(lq.states(wrong_shape[0]),
                                                                       lq.inputs(wrong_shape[0]))])


@pytest.mark.parametrize("config", [{"candidates": "hull"}, {"threshold": -1.0}, {"solver": "NOPE"},
                                    {"max_candidates": 0}, {"rank": 1}, {"threshold": True},
                                    {"max_candidates": True}])
def test_config_errors(config):
    with pytest.raises(ConfigError):
        methods.make("shortest-path", **config)


def user_spec(**kwargs):
    """A user's nonlinear system with an L1 input cost (infinite horizon), no known constraints."""
    return InfiniteHorizonSpec(
        name="user-l1", n_x=2, n_u=1, horizon=30, tail=300, dt=0.05,
        dynamics=lambda x, u: ca.vertcat(x[0] + 0.05 * x[1], x[1] + 0.05 * (u[0] - 0.5 * x[0] ** 3)),
        stage_features=lambda x, u: ca.vertcat(x[0] ** 2, x[1] ** 2, ca.fabs(u[0]), u[0] ** 2),
        param_names=("q1", "q2", "r", "R"), normalization=Normalization.fix("R"),
        param_lower=(0.0, 0.0, 0.0, 0.0), **kwargs)


def test_candidates_repeating_a_known_bound_are_dropped_by_their_rows():
    """Same row as a known bound (also -0 vs 0) is dropped; a bound 4e-6 away is another constraint."""
    spec = user_spec(input_bounds=([-0.0], [100.0]), state_bounds=([-np.inf, -np.inf], [2.0, np.inf]))
    Z = np.array([[2.0, 0.3, 0.0], [1.0, 0.7, 100.0004]])
    cands = build_candidates("box", Z, 2, 1)
    assert cands.labels == ("x0 <= 2", "x0 >= 1", "x1 <= 0.7", "x1 >= 0.3", "u0 <= 100", "u0 >= 0")
    kept = _drop_known(cands, spec, 2)
    assert kept.labels == ("x0 >= 1", "x1 <= 0.7", "x1 >= 0.3", "u0 <= 100")
    np.testing.assert_array_equal(kept.p, [-1.0, 0.7, -0.3, 100.0004])


def _double_integrator_terms(e: int, dt: float) -> StageTerms:
    """Stage terms of x+ = x + dt v, v+ = v + dt a (no features, kinks or stage constraints)."""
    A = np.tile([[1.0, dt], [0.0, 1.0]], (e, 1, 1))
    B = np.tile([[0.0], [dt]], (e, 1, 1))
    empty = np.zeros((e, 0))
    return StageTerms(A=A, B=B, hx=np.zeros((e, 0, 2)), hu=np.zeros((e, 0, 1)), c=empty, cx=np.zeros((e, 0, 2)),
                      cu=np.zeros((e, 0, 1)), g=empty, gx=np.zeros((e, 0, 2)), gu=np.zeros((e, 0, 1)),
                      D=np.zeros((0, 0)))


@pytest.mark.parametrize("saturated, dropped", [((0, 1, 2, 3), True), ((0, 1, 3), False)])
def test_a_velocity_extreme_the_saturated_accelerations_explain_is_not_a_constraint(saturated, dropped):
    """v_4 = v_0 + dt (a_0 + ... + a_3): the bound v_4 >= v_min acts on the equations of a_0..a_3 as
    dt times the bounds a_k >= -a_max do, so with all four on their bound its multiplier is not
    determined (the row is marked inactive); with a_2 free it is (the row stays)."""
    e, dt = 6, 0.05
    gx, gu = np.zeros((e, 2, 2)), np.zeros((e, 2, 1))
    gu[:, 0, 0] = -1.0                    # row 0: a >= -a_max
    gx[:, 1, 1] = -1.0                    # row 1: v >= v_min
    active = np.zeros((e, 2), dtype=bool)
    active[list(saturated), 0] = True
    active[4, 1] = True
    _drop_ineffective(_double_integrator_terms(e, dt), gx, gu, active)
    assert active[4, 1] == (not dropped)
    np.testing.assert_array_equal(np.flatnonzero(active[:, 0]), saturated)     # rows with inputs stay


def test_user_spec_with_every_candidate_kind():
    family = user_spec()
    truth = np.array([2.0, 0.5, 0.3, 1.0])
    bounded = user_spec(input_bounds=([-1.0], [1.5]))
    plan = bounded.ocp.trajectory(truth, [2.0, 1.0], 60)
    assert plan.inputs.max() == 1.5 and plan.inputs.min() == -1.0          # both bounds active
    demo = family.trajectory(plan.states, plan.inputs)
    for kind in ("input-bounds", "box", "convex-hull", "ellipsoid", "none"):
        result = methods.make("shortest-path", candidates=kind).fit(family, [demo])
        assert result.diagnostics["candidate_kind"] == kind and "theta" in result.params
        Lambda = result.diagnostics["Lambda_scaled"]         # the measure the threshold applies to
        above = {k for k, v in Lambda.items() if v >= result.diagnostics["threshold"]}
        # an ill-posed fit (the hull's many facets absorb the equations) identifies nothing
        assert set(result.identified_labels) == (set() if result.status == "ill_posed" else above)
        if kind in ("input-bounds", "box"):
            assert {"u0 <= 1.5", "u0 >= -1"} <= set(result.identified_labels)
            np.testing.assert_allclose(result.theta, truth, rtol=1e-4)
        if kind == "input-bounds":
            assert result.ok and result.identified_labels == ("u0 <= 1.5", "u0 >= -1")
        if kind == "none":       # the active bounds cannot be explained without candidates
            assert result.ok and np.abs(result.theta - truth).max() > 0.1


def test_stage_cost_spec_without_normalisation_is_unsupported():
    spec = ProblemSpec.from_stage_cost(name="raw", n_x=1, n_u=1, horizon=5, dynamics=lambda x, u: x + u,
                                       stage_features=lambda x, u: ca.vertcat(x[0] ** 2, u[0] ** 2),
                                       param_names=("q", "r"))
    assert not methods.get("shortest-path").supports(spec)
    assert "normalisation" in methods.get("kkt-finite-horizon").unsupported_reason(spec)


# ---------------------------------------------------------------------- ConstrainedLQ-v0 via its stage form
LQ = "ioc_envs/ConstrainedLQ-v0"
LQ_THETA = (2.0, 0.5, 3.0, 1.0)
#: a mild initial state, and three that saturate |u| <= 1 at the start
LQ_X0S = [np.array([0.5, -0.3]), np.array([1.5, 1.0]), np.array([4.0, 0.5]), np.array([-3.0, -2.5])]


def lq_demo(system, x0, theta=LQ_THETA):
    spec, plan = ioc_envs.spec(LQ, system=system), ioc_envs.expert(LQ, system=system, theta=theta).plan(x0)
    return spec, plan, spec.trajectory(plan.states, plan.inputs)


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
@pytest.mark.parametrize("name", ["shortest-path", "kkt-finite-horizon"])
def test_constrained_lq_is_recovered_exactly_through_its_stage_form(system, name):
    """Full-horizon optima: free end state, so nu = 0 and both KKT methods are exact (lifted state)."""
    saturated = 0
    for x0 in LQ_X0S:
        spec, plan, demo = lq_demo(system, x0)
        result = methods.make(name).fit(spec, [demo])
        assert result.ok and result.problem is spec and result.stage_form is spec.stage_form
        assert result.diagnostics["stage_form"] == {"lifted_spec": spec.lifted_spec.name, "n_x": 4}
        assert parameter_error(result.theta, LQ_THETA) < 1e-6 and result.theta[3] == pytest.approx(1.0)
        assert result.diagnostics["unidentified_directions"] == [] and result.identified_labels == ()
        if name == "shortest-path":                                 # verified, not assumed: nu = 0
            assert np.abs(result.diagnostics["end_multipliers"]).max() < 1e-6
        if np.abs(plan.inputs).max() == 1.0:                        # the known bound carries the active inputs
            saturated += 1
            assert max(result.diagnostics["known_constraints"].values()) > 1.0
            assert not any(c["label"] in ("u0 <= 1", "u0 >= -1") for c in result.diagnostics["candidates"])
        np.testing.assert_allclose(result.plan(x0), plan.inputs, atol=1e-6)
    assert saturated == 3


@pytest.mark.parametrize("system", ["linear", "nonlinear"])
def test_constrained_lq_from_several_demonstrations(system):
    spec = ioc_envs.spec(LQ, system=system)
    demos = ioc_envs.demonstrations(LQ, 6, seed=1, system=system, theta=LQ_THETA)
    for name in ("shortest-path", "kkt-finite-horizon"):
        result = methods.make(name).fit(spec, demos)
        assert result.ok and parameter_error(result.theta, LQ_THETA) < 1e-6
        assert result.diagnostics["unidentified_directions"] == []


def test_constrained_lq_prefixes_are_shortest_paths():
    """A prefix of the lifted optimum is a shortest path (free nu), not a finite-horizon optimum."""
    spec, _, demo = lq_demo("linear", LQ_X0S[0])
    prefix = segment(spec, demo, 0, 8)
    sp = methods.make("shortest-path").fit(spec, [prefix])
    fh = methods.make("kkt-finite-horizon").fit(spec, [prefix])
    assert sp.ok and parameter_error(sp.theta, LQ_THETA) < 1e-5
    assert fh.ok and parameter_error(fh.theta, LQ_THETA) > 0.1


def test_constrained_lq_candidates_live_on_the_original_state_and_input():
    """No candidates on the memory coordinates (previous input, indicator) of the lifted state."""
    spec, plan, demo = lq_demo("linear", LQ_X0S[2])
    for kind in ("box", "ellipsoid"):
        result = methods.make("shortest-path", candidates=kind).fit(spec, [demo])
        assert result.ok and parameter_error(result.theta, LQ_THETA) < 1e-6
        labels = [c["label"] for c in result.diagnostics["candidates"]]
        assert not any(name in label for label in labels for name in ("x2", "x3"))
        if kind == "box":                      # x0, x1 and one input side (u0 >= -1 is known)
            assert len(labels) == 5 and "u0 >= -1" not in labels


def test_identified_constraints_carry_over_to_the_lifted_spec():
    spec, plan, demo = lq_demo("nonlinear", LQ_X0S[2])
    Z = np.hstack([plan.states[:-1], plan.inputs])
    cands = build_candidates("box", Z, 2, 1)
    constrained = with_stage_constraints(spec, cands.select([0, 2]).constraints())      # x0 <= max, x1 <= max
    lifted = constrained.lifted_spec                                 # inherits the bounds
    np.testing.assert_array_equal(lifted.state_bounds[1], np.r_[constrained.state_bounds[1], np.inf, np.inf])
    theta = np.array(LQ_THETA)
    x0 = constrained.stage_form.lift_state(LQ_X0S[2])
    np.testing.assert_allclose(lifted.ocp.solve(theta, x0, initial_guess=plan.inputs).inputs,
                               constrained.ocp.solve(theta, LQ_X0S[2], initial_guess=plan.inputs).inputs, atol=1e-6)


def test_solver_round_off_never_gives_an_inadmissible_theta():
    """On this segment the program's r is -7e-9 (solver round-off below r >= 0); the result
    must be admissible, or planning refuses a negative weight on |u|."""
    task = eval.tasks.get("pendulum-misspecified")
    result = methods.make("kkt-finite-horizon").fit(task.spec(), task.data(1), seed=1)
    assert result.ok and float(result.params["r"]) >= 0.0
    assert np.all(result.theta >= task.spec().lower_bounds())
    assert np.all(np.abs(result.plan(np.array([0.1, 0.0]))) <= 5.0 + 1e-9)


# ---------------------------------------------------------------------- convergence (issue 11, item 1)
def test_badly_conditioned_segment_is_driven_to_convergence(spec, demo):
    """0.5 s from 0.6 s (saturated until 0.96 s): the conic solver stops at a residual of 1e-5
    with theta 35 % off; the data allow round-off (the truth's residual is 1e-14)."""
    piece = segments(spec, demo, duration=0.5, starts=[0.6])
    result = methods.make("shortest-path").fit(spec, piece)
    assert result.status == "optimal" and result.diagnostics["polish"] == "certified"
    assert result.diagnostics["residual_norm"] < 1e-11
    np.testing.assert_allclose(result.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)


@pytest.fixture(scope="module")
def ipopt_demo():
    """Independent data: one IPOPT solve of the Euler pendulum from (-0.5, 3), Q = 10 I, r = 1."""
    from tests.pendulum_ipopt import ipopt_pendulum
    return ipopt_pendulum((-0.5, 3.0), 10.0, 1.0, seconds=8.0)


def test_independent_segment_is_driven_to_convergence(spec, ipopt_demo):
    """The first 0.5 s of the independent expert (u = -5 for 0.35 s): 18 % error before the polish."""
    states, inputs = ipopt_demo
    assert (inputs[:50] <= -5.0 + 1e-9).sum() > 30
    result = methods.make("shortest-path").fit(spec, [spec.trajectory(states[:51], inputs[:50])])
    assert result.status == "optimal"
    np.testing.assert_allclose(result.theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)
    assert result.identified_labels == ("u0 >= -5",)


# ---------------------------------------------------------------------- kinks are no constraints (item 4)
def test_no_candidate_at_a_kink_of_the_cost(spec):
    """Independent data from (0.3, -4): the inputs fall from u = 5 to the dead zone of r|u|, whose
    0 (to IPOPT's 1e-13) is the smallest input; "u >= 4e-13" would get Lambda = 0.13 from the
    subgradient it duplicates and be identified."""
    from tests.pendulum_ipopt import ipopt_pendulum
    states, inputs = ipopt_pendulum((0.3, -4.0), 10.0, 1.0, seconds=8.0)
    piece = spec.trajectory(states[:51], inputs[:50])
    assert 0.0 <= inputs[:50].min() < 1e-12
    results = {name: methods.make(name).fit(spec, [piece]) for name in ("shortest-path", "kkt-finite-horizon")}
    for name, result in results.items():
        assert result.identified_labels == ("u0 <= 5",), name
        assert [label.split(" ")[:2] for label in result.diagnostics["candidates_at_kinks"]] == [["u0", ">="]]
        assert result.constraint_candidates == 1
    np.testing.assert_allclose(results["shortest-path"].theta, least_norm_truth(10.0, 1.0), rtol=RECOVERY_RTOL)


# ---------------------------------------------------------------------- a scale for the threshold (item 6)
def test_finite_horizon_kkt_identifies_no_bound_after_saturation(spec, demo):
    """P1-2's 2 s segment from 1 s, after the saturation ended at 0.96 s: the finite-horizon
    method's theta is 20 times the truth, and so is its raw Lambda of "u <= 4.035" (0.40)."""
    piece = segment(spec, demo, 100, 200)
    assert spec.inputs(piece).max() < 4.1
    result = methods.make("kkt-finite-horizon").fit(spec, [piece])
    label = next(iter(result.diagnostics["Lambda"]))
    assert label.startswith("u0 <= 4.03") and result.diagnostics["Lambda"][label] > 100 * result.diagnostics["threshold"]
    assert result.diagnostics["Lambda_scaled"][label] < result.diagnostics["threshold"]
    assert result.identified_labels == ()


def finite_horizon_misfit(states, inputs, theta) -> np.ndarray:
    """dL/du_i of Remark 2's finite-horizon problem (P1-8 with nu = 0, free end: p_e = 0) on the Euler
    pendulum (x1+ = x1 + Ts x2, x2+ = x2 - Ts g sin x1 + Ts u, g = 9.81) at theta = (Q11, Q12, Q22, r, R)
    without constraint multipliers: what the cost's terms leave unbalanced at each stage, written from
    the statement (l = Q11 x1^2 + 2 Q12 x1 x2 + Q22 x2^2 + r|u| + R u^2; valid at stages with u_i != 0)."""
    q11, q12, q22, r, big_r = theta
    x, u = np.asarray(states, dtype=float), np.ravel(inputs)
    p, out = np.zeros(2), np.zeros(len(u))
    for i in range(len(u) - 1, -1, -1):
        out[i] = r * np.sign(u[i]) + 2 * big_r * u[i] + TS * p[1]
        jac = np.array([[1.0, TS], [-TS * 9.81 * np.cos(x[i, 0]), 1.0]])
        p = np.array([2 * q11 * x[i, 0] + 2 * q12 * x[i, 1], 2 * q12 * x[i, 0] + 2 * q22 * x[i, 1]]) + jac.T @ p
    return out


def test_finite_horizon_kkt_takes_no_misfit_for_a_constraint(spec, demo):
    """Issue 11 item 6: Figure P1-2's 2 s segment from 2.2 s.  Its smallest input, -0.2246 at its first
    step, makes the candidate "u0 >= -0.2246" (the true bound is |u| <= 5, untouched there).  The
    finite-horizon model does not fit a segment of an infinite-horizon demonstration (residual 2.76,
    shortest-path's 1e-14): the candidate's multiplier, the only free variable of stage 0, takes up
    that stage's misfit (0.328), which is no more than the misfit the fit leaves at the next step
    (0.369), where no candidate acts.  Its share of the cost's terms, 3.3e-3, passed the threshold
    1e-3; only force beyond the neighbouring misfit counts now (methods.stationarity.constraint_forces)."""
    piece = segment(spec, demo, 220, 200)
    u = spec.inputs(piece)[:, 0]
    assert u.argmin() == 0 and abs(u.min() + 0.2246) < 1e-4
    truth = {c.label for c in ioc_envs.params(ENV).constraints_to_identify()}
    assert truth == {"u0 <= 5", "u0 >= -5"}
    result = methods.make("kkt-finite-horizon").fit(spec, [piece])
    assert result.ok and result.identified_labels == ()
    label = next(label for label in result.diagnostics["Lambda"] if label.startswith("u0 >= -0.2246"))
    force = result.diagnostics["Lambda"][label]
    misfit = finite_horizon_misfit(spec.states(piece), u, result.theta)
    assert np.all(u[:2] != 0)                                     # stages 0 and 1 are no kinks of r|u|
    np.testing.assert_allclose(force, misfit[0], rtol=1e-3)       # the multiplier is stage 0's misfit ...
    assert misfit[1] > force                                      # ... no larger than the next stage's
    assert force / result.diagnostics["cost_scale"] > 3 * result.diagnostics["threshold"]   # identified before
    assert result.diagnostics["Lambda_scaled"][label] == 0.0


@pytest.mark.parametrize("t_i, spurious", [(1.1, "u0 <= 1.665"), (2.2, "u0 >= -0.2246")])
def test_finite_horizon_kkt_identifies_the_true_bound_only(spec, demo, t_i, spurious):
    """Thesis P1 §3.2 (Figure P1-2, bottom): the finite-horizon method "learns the constraint u(k) <= 5
    using similar arguments" where the data touch it (t_i < 0.96 s); after it only data bounds are
    candidates, and none is a constraint of the env."""
    truth = {c.label for c in ioc_envs.params(ENV).constraints_to_identify()}
    on_bound = methods.make("kkt-finite-horizon").fit(spec, [segment(spec, demo, 90, 200)])
    assert on_bound.identified_labels == ("u0 <= 5",) and set(on_bound.identified_labels) <= truth
    after = methods.make("kkt-finite-horizon").fit(spec, [segment(spec, demo, int(round(t_i / TS)), 200)])
    assert any(label.startswith(spurious) for label in after.diagnostics["Lambda"])
    assert after.ok and after.identified_labels == ()


def test_scaled_lambda_does_not_depend_on_the_scale_of_the_cost(spec, demo):
    """The same data under the normalisation R = 10: theta and the raw Lambda_j scale by 10, the
    scaled measure does not (the identification of u <= 5 on the saturated segment stays)."""
    piece = segment(spec, demo, 0, 80)
    ten = dataclasses.replace(spec, normalization=Normalization.fix("R", 10.0))
    one, scaled = (methods.make("shortest-path").fit(s, [s.trajectory(spec.states(piece), spec.inputs(piece))])
                   for s in (spec, ten))
    np.testing.assert_allclose(scaled.theta, 10 * one.theta, rtol=RECOVERY_RTOL)
    np.testing.assert_allclose(scaled.diagnostics["Lambda"]["u0 <= 5"], 10 * one.diagnostics["Lambda"]["u0 <= 5"],
                               rtol=RECOVERY_RTOL)
    np.testing.assert_allclose(scaled.diagnostics["Lambda_scaled"]["u0 <= 5"],
                               one.diagnostics["Lambda_scaled"]["u0 <= 5"], rtol=RECOVERY_RTOL)
    assert one.identified_labels == scaled.identified_labels == ("u0 <= 5",)
