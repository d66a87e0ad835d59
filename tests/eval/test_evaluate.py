"""Evaluation of fitted results: one behaviour path through the true plant, plan failures, the metrics."""

import math

import numpy as np
import pytest

import ioc_envs
import methods
from eval.evaluate import evaluate, reference
from eval.tasks import Task
from ioc_envs import ConfigError, SolveError
from ioc_envs.core.constraints import input_bounds
from methods import FittedResult
from tests.eval import references
from tests.eval.estimators import LeastSquaresPolicy, oracle_policy_result

ENV = "ioc_envs/ConstrainedLQ-v0"


@pytest.fixture(scope="module")
def task():
    return Task(name="t-eval", env_id=ENV, heldout=6, heldout_seed=7)


def test_exact_parameters_score_zero(task):
    result = FittedResult("exact", task.spec(), {"theta": 3 * np.ones(4)}, "optimal")  # a scaled truth
    metrics, details = evaluate(result, task)
    assert metrics["input_error"] < 1e-10 and metrics["state_error"] < 1e-10
    assert abs(metrics["regret"]) < 1e-10 and metrics["param_error"] < 1e-12
    assert metrics["plan_failures"] == 0 and details["mode"] == "plan"
    assert len(details["input_error"]) == 6


def test_regret_and_input_error_of_zero_inputs(task):
    """theta = (0, 0, 0, 1) plans V = 0: P2-19 is exactly 1 and the regret is the free-motion cost."""
    metrics, details = evaluate(FittedResult("inputs-only", task.spec(), {"theta": np.r_[0.0, 0, 0, 1]}, "optimal"),
                                task)
    assert metrics["input_error"] == 1.0
    regrets = []
    for x0 in task.heldout_states():
        x, free = np.array(x0), 0.0
        for _ in range(11):  # (P2-18a) without input; cost x1^2 + x2^2 for k = 0..N
            free += x @ x
            x = np.array([x[0] + x[1], x[1]])
        best = references.di_cost(x0, references.di_plan(x0))  # the optimum of (P2-2) by BVLS
        regrets.append((free - best) / best)
    np.testing.assert_allclose(details["regret"], regrets, rtol=1e-9)
    assert metrics["regret"] == pytest.approx(np.median(regrets), rel=1e-9)


def test_failed_plans_are_counted_and_score_inf(task):
    nonconvex = FittedResult("bad", task.spec(), {"theta": np.r_[-1.0, 0, 0, 1]}, "optimal")
    metrics, details = evaluate(nonconvex, task)
    assert metrics["plan_failures"] == 6 and math.isinf(metrics["input_error"]) and math.isinf(metrics["regret"])
    assert details["input_error"] == [None] * 6 and "SolveError" in details["plan_errors"][0]
    assert np.isfinite(metrics["param_error"])


class _HalfFails(FittedResult):
    def plan(self, x0):
        if x0[0] > 0:
            raise SolveError("refused", "infeasible")
        return super().plan(x0)


def test_partial_plan_failures_enter_the_median_as_worst(task):
    x0s = task.heldout_states()
    n_fail = int((x0s[:, 0] > 0).sum())
    assert 0 < n_fail < 6
    metrics, details = evaluate(_HalfFails("half", task.spec(), {"theta": np.ones(4)}, "optimal"), task)
    assert metrics["plan_failures"] == n_fail
    per_state = np.array([math.inf if v is None else v for v in details["input_error"]])
    assert np.isinf(per_state).sum() == n_fail and metrics["input_error"] == np.median(per_state)


class _BadPlans(FittedResult):
    def plan(self, x0):
        return np.full((11, 1), np.nan) if x0[0] > 0 else np.zeros((4, 1))


def test_malformed_plans_are_failures_not_nan(task):
    metrics, details = evaluate(_BadPlans("bad-plans", task.spec(), {"theta": np.ones(4)}, "optimal"), task)
    assert metrics["plan_failures"] == 6 and math.isinf(metrics["input_error"]) and math.isinf(metrics["regret"])
    assert all("non-finite" in e or "shape (4, 1)" in e for e in details["plan_errors"])


#: agreement of two exact solutions of the strictly convex QP (P2-2) — the package's IPOPT plan polished
#: to round-off and scipy's BVLS — and of numbers computed from them (round-off: ~1e-14 measured)
EXACT = 1e-10


def test_policy_results_are_rolled_out_in_the_env(task):
    metrics, details = evaluate(oracle_policy_result(), task)
    assert details["mode"] == "policy" and "param_error" not in metrics
    assert metrics["input_error"] < 1e-12 and abs(metrics["regret"]) < 1e-12 and metrics["plan_failures"] == 0
    demos = ioc_envs.demonstrations(ENV, 8, seed=0)
    cloned = LeastSquaresPolicy().fit(task.spec(), demos)
    metrics, details = evaluate(cloned, task)
    # the same clone by hand: u = clip([obs, 1] K) with K the least-squares map of the demonstrated
    # (obs, u) pairs, rolled out on (P2-18a) in numpy and scored against the optimum of (P2-2)
    features = np.vstack([np.hstack([d.obs[:-1], np.ones((len(d.acts), 1))]) for d in demos])
    gain = np.linalg.lstsq(features, np.vstack([d.acts for d in demos]), rcond=None)[0]
    errors, regrets, state_errors = [], [], []
    for x0 in task.heldout_states():
        inputs, cost = references.di_closed_loop(x0, lambda obs: np.append(obs, 1.0) @ gain)
        best = references.di_plan(x0)
        np.testing.assert_allclose(best, ioc_envs.expert(ENV).plan(x0).inputs.ravel(), atol=EXACT)
        errors.append(np.linalg.norm(inputs - best) / np.linalg.norm(best))                    # P2-19
        regrets.append(cost / references.di_cost(x0, best) - 1)
        state_errors.append(np.sqrt(np.mean((references.di_rollout(x0, inputs)[1:]
                                             - references.di_rollout(x0, best)[1:]) ** 2)))     # P1-17
    for name, expected in (("input_error", errors), ("regret", regrets), ("state_error", state_errors)):
        np.testing.assert_allclose(details[name], expected, rtol=EXACT, atol=EXACT)
        assert metrics[name] == pytest.approx(np.median(expected), rel=EXACT, abs=EXACT)
    assert min(regrets) > 0            # the clone is no optimal plan from any held-out state


def test_a_result_that_cannot_act_gets_only_parameter_metrics(task):
    metrics, details = evaluate(FittedResult("mute", task.spec(), {}, "optimal"), task)
    assert metrics == {} and details["mode"] is None


def test_reference_is_shared_by_tasks_of_the_same_env(task):
    other = Task(name="t-eval-noisy", env_id=ENV, heldout=6, heldout_seed=7, sigma_u=0.1)
    assert reference(other) is reference(task)
    result = methods.make("kkt-relaxed").fit(other.spec(), other.data(0))
    metrics, details = evaluate(result, other)
    # scored against the exact expert, not the noisy data: the plans of theta_hat and of the truth,
    # both solved again by BVLS (they obey |u| <= 1, so the env applies them unclipped)
    expected = [np.linalg.norm(references.di_plan(x0, result.theta) - references.di_plan(x0))
                / np.linalg.norm(references.di_plan(x0)) for x0 in task.heldout_states()]
    np.testing.assert_allclose(details["input_error"], expected, rtol=EXACT, atol=EXACT)
    assert metrics["input_error"] == pytest.approx(np.median(expected), rel=EXACT) and min(expected) > 10 * EXACT


# ---------------------------------------------------------------------- constraint identification
CONSTRAINT_METRICS = ("input_error", "param_error", "regret", "constraint_violations", "constraint_precision",
                      "constraint_recall")


def _input_bounds(labels):
    """Identified input bounds on (x0, x1, u0) from labels such as ``"u0 <= 5"``, ``"u0 >= -0.8"``."""
    out = []
    for label in labels:
        op, value = label.split()[1:]
        lo, hi = (-np.inf, float(value)) if op == "<=" else (float(value), np.inf)
        out += [c for c in input_bounds(2, 1, lo, hi)]
    return tuple(out)


def _identifying(task, constraints, n_candidates=None) -> FittedResult:
    """A result with the truth as theta that identified ``constraints`` among candidates like P1's."""
    return FittedResult("identifies", task.spec(), {"theta": ioc_envs.truth(task.env_id, **task.kwargs)["theta"]},
                        "optimal", identified_constraints=_input_bounds(constraints),
                        constraint_candidates=len(constraints) if n_candidates is None else n_candidates)


@pytest.fixture(scope="module")
def pendulum_task():
    """A short pendulum window from (1.65, 0): the upper bound is active from 0.16 s, the lower never."""
    return Task(name="t-pendulum-constraints", env_id="ioc_envs/Pendulum-v0", heldout=1,
                env_kwargs={"horizon": 60, "tail_seconds": 5.0}, metrics=CONSTRAINT_METRICS)


def test_constraint_metrics_against_the_bounds_the_demonstrations_touch(pendulum_task):
    metrics, details = evaluate(_identifying(pendulum_task, ["u0 <= 5", "u0 >= -0.8"]), pendulum_task, seed=0)
    assert metrics["constraint_precision"] == 0.5 and metrics["constraint_recall"] == 1.0
    assert details["constraint_truth"] == ["u0 <= 5"]          # u0 >= -5 is never active: not in the truth
    metrics, _ = evaluate(_identifying(pendulum_task, [], n_candidates=2), pendulum_task, seed=0)
    assert metrics["constraint_precision"] == 1.0 and metrics["constraint_recall"] == 0.0
    misspecified = Task(name="t-pendulum-constraints-mis", env_id=pendulum_task.env_id, heldout=1,
                        env_kwargs=pendulum_task.kwargs, metrics=CONSTRAINT_METRICS, demonstrator="misspecified")
    _, details = evaluate(_identifying(misspecified, ["u0 <= 5"]), misspecified, seed=0)
    assert details["constraint_truth"] == ["u0 <= 5"]          # the torque-change human saturates as well


def test_constraint_metrics_are_absent_for_results_that_identify_nothing(pendulum_task):
    plain = FittedResult("plain", pendulum_task.spec(), {"theta": np.r_[10.0, 0, 10, 1, 1]}, "optimal")
    metrics, details = evaluate(plain, pendulum_task, seed=0)
    assert "constraint_precision" not in metrics and "constraint_recall" not in metrics
    assert "constraint_truth" not in details and "param_error" in metrics
    result = methods.make("shortest-path", candidates="none").fit(pendulum_task.spec(), pendulum_task.data(0))
    assert "constraint_recall" not in evaluate(result, pendulum_task, seed=0)[0]


def test_shortest_path_identifies_the_active_bound(pendulum_task):
    result = methods.make("shortest-path").fit(pendulum_task.spec(), pendulum_task.data(1))
    metrics, details = evaluate(result, pendulum_task, seed=1)
    assert result.identified_labels == ("u0 <= 5",) and details["constraint_truth"] == ["u0 <= 5"]
    assert metrics["constraint_precision"] == metrics["constraint_recall"] == 1.0


def test_without_true_constraints_every_identified_one_is_a_false_discovery():
    lqr = Task(name="t-lqr-constraints", env_id="ioc_envs/LQR-v0", env_kwargs={"horizon": 15}, heldout=2,
               metrics=CONSTRAINT_METRICS)
    metrics, details = evaluate(_identifying(lqr, ["u0 <= 0.3"]), lqr, seed=0)
    assert (metrics["constraint_precision"], metrics["constraint_recall"]) == (0.0, 1.0)
    assert details["constraint_truth"] == []
    with pytest.raises(ConfigError, match="seed"):
        evaluate(_identifying(lqr, ["u0 <= 0.3"]), lqr)


# ---------------------------------------------------------------------- one behaviour path
def _numpy_pendulum_cost(x0, inputs, dt=0.01, g=9.81):
    """True cost x'(10 I)x + |u| + u^2 of the Euler pendulum of P1 §3 (l = m = 1), written again in numpy."""
    x, cost = np.array(x0, dtype=float), 0.0
    for u in np.asarray(inputs, dtype=float).ravel():
        cost += 10.0 * x @ x + abs(u) + u ** 2
        x = np.array([x[0] + dt * x[1], x[1] - dt * g * np.sin(x[0]) + dt * u])
    return cost


class _Overdrives(FittedResult):
    """Plans twice the expert's torque: beyond the true bound |u| <= 5 wherever the expert saturates."""

    def plan(self, x0):
        return 2.0 * ioc_envs.expert(self.diagnostics["env"], **self.diagnostics["kwargs"]).plan(x0).inputs


def _numpy_pendulum_final_state(x0, inputs, dt=0.01, g=9.81):
    x = np.array(x0, dtype=float)
    for u in np.asarray(inputs, dtype=float).ravel():
        x = np.array([x[0] + dt * x[1], x[1] - dt * g * np.sin(x[0]) + dt * u])
    return x


def test_a_plan_beyond_the_true_bound_is_executed_clipped_and_counted(pendulum_task):
    result = _Overdrives("overdrives", pendulum_task.spec(), {}, "optimal",
                         diagnostics={"env": pendulum_task.env_id, "kwargs": pendulum_task.kwargs})
    metrics, details = evaluate(result, pendulum_task, seed=0)
    assert metrics["constraint_violations"] == pendulum_task.heldout == 1
    assert details["violations"] == [["u0 <= 5"]]
    params, x0 = pendulum_task.env_params(), pendulum_task.heldout_states()[0]
    expert_inputs = params.expert().plan(x0).inputs
    executed = np.clip(2.0 * expert_inputs, -5.0, 5.0)          # the env's rule, applied here by hand
    assert np.abs(2.0 * expert_inputs).max() > 5.0
    assert details["input_error"][0] == pytest.approx(np.linalg.norm(executed - expert_inputs)
                                                      / np.linalg.norm(expert_inputs), rel=1e-12)
    # the episode costs less than the expert's (a negative regret on the window alone), but
    # it leaves the pendulum where the rest costs more: with the optimal cost-to-go it is worse
    window, best_window = _numpy_pendulum_cost(x0, executed), _numpy_pendulum_cost(x0, expert_inputs)
    assert window < best_window
    total = window + params.cost_to_go(_numpy_pendulum_final_state(x0, executed))
    best = best_window + params.cost_to_go(_numpy_pendulum_final_state(x0, expert_inputs))
    # Bellman on the truncated horizons the cost-to-go solves (N = horizon + tail steps): the expert's
    # window is the start of the N-step optimum from x0, so V_N(x0) = window + V_{N-60}(x_60), and
    # best - V_N(x0) = V_N(x_60) - V_{N-60}(x_60) lies in [0, C]: C is what 60 more steps with u = 0 cost
    # after the (N-60)-step optimum from x_60 (a feasible N-step plan), computed here in numpy
    spec = params.true_spec()
    n = spec.horizon + spec.tail
    end = _numpy_pendulum_final_state(x0, expert_inputs)
    rest = spec.ocp.solver(n - 60).solve(params.true_theta(), end)
    bound = _numpy_pendulum_cost(rest.states[-1], np.zeros(60))
    assert 0 <= best - params.cost_to_go(x0) <= bound * (1 + 1e-9) + 1e-9
    assert details["regret"][0] == pytest.approx((total - best) / best, rel=1e-6) and details["regret"][0] > 0


def test_ignoring_the_unstated_bound_is_counted(pendulum_task):
    """The true weights on the spec without the torque bound plan beyond it: executed clipped and counted."""
    spec, x0 = pendulum_task.spec(), pendulum_task.heldout_states()[0]
    truth = ioc_envs.truth(pendulum_task.env_id, **pendulum_task.kwargs)["theta"]
    result = FittedResult("ignores-bound", spec, {"theta": truth}, "optimal")
    assert np.abs(result.plan(x0)).max() > 5.0
    metrics, details = evaluate(result, pendulum_task, seed=0)
    assert metrics["constraint_violations"] == 1 and details["violations"] == [["u0 <= 5"]]
    assert metrics["regret"] > 0


def test_the_expert_reference_goes_through_the_same_path(pendulum_task):
    ref = reference(pendulum_task)
    x0 = pendulum_task.heldout_states()[0]
    plan = ioc_envs.expert(pendulum_task.env_id, **pendulum_task.kwargs).plan(x0)
    assert ref.behaviours[0].violations == () and np.array_equal(ref.behaviours[0].inputs, plan.inputs)
    assert ref.behaviours[0].cost == pytest.approx(_numpy_pendulum_cost(x0, plan.inputs), rel=1e-12)


class _SpeedsUpAtTheEnd(FittedResult):
    """Rests 12 steps, then accelerates the shoulder flexion at 100 rad/s^2 (clipped to a_max = 8) for
    the last 8 steps of the window, away from its nearer angle limit."""

    def plan(self, x0):
        lo, hi = self.diagnostics["angle_limits"]
        inputs = np.zeros((20, 4))
        inputs[12:, 0] = 100.0 if hi - x0[0] > x0[0] - lo else -100.0
        return inputs


@pytest.mark.slow
def test_an_end_state_without_feasible_continuation_is_a_violation_not_a_failure():
    """The failed held-out evaluation of manipulation-s1-clean: an end velocity of 8 * 0.0185 * 8 = 1.184 rad/s,
    beyond v_max + Ts a_max = 1.048 of subject 1, leaves (P1-2) infeasible: regret inf, a violation."""
    from eval.metrics import NO_CONTINUATION
    from eval.tasks import get

    task = get("manipulation-s1-clean")
    result = _SpeedsUpAtTheEnd("speeds-up", task.spec(), {}, "optimal",
                               diagnostics={"angle_limits": task.env_params().angle_limits[0]})
    metrics, details = evaluate(result, task, seed=0)
    assert metrics["plan_failures"] == 0 and "plan_errors" not in details
    assert metrics["constraint_violations"] == task.heldout == 3
    for labels in details["violations"]:
        assert NO_CONTINUATION in labels and ({"x8 <= 0.9", "x8 >= -0.9"} & set(labels))
    assert details["regret"] == [None] * 3 and math.isinf(metrics["regret"])
    assert all(np.isfinite(details["input_error"])) and np.isfinite(metrics["state_error"])
