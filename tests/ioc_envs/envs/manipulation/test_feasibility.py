"""Certain infeasibility of (P1-2) from a lifted state, checked against an LP feasibility solve per joint."""

import numpy as np
import pytest
from scipy.optimize import linprog

import ioc_envs
from ioc_envs.envs.manipulation.feasibility import infeasibility

ENV = "ioc_envs/ManipulationChain-v0"
SUBJECT1 = ioc_envs.params(ENV, horizon=5, form="acceleration")
STEPS = 40


def _joint_lp_infeasible(x, w, lo, hi, v, a, dt, steps) -> bool:
    """Whether one arm joint's constraints admit no inputs u(0..N-1), by HiGHS (zero objective):
    |u(k)| <= v, |u(k) - u(k-1)| <= dt a with u(-1) = w, lo <= x + dt sum_{i<K} u(i) <= hi for K = 1..N."""
    diff = np.eye(steps) - np.eye(steps, k=-1)          # rows u(k) - u(k-1), u(-1) moved to the right side
    rate_rhs = np.full(steps, dt * a)
    shift = np.zeros(steps)
    shift[0] = w
    cumulative = dt * np.tril(np.ones((steps, steps)))
    A = np.vstack([diff, -diff, cumulative, -cumulative])
    b = np.r_[rate_rhs + shift, rate_rhs - shift, np.full(steps, hi - x), np.full(steps, x - lo)]
    out = linprog(np.zeros(steps), A_ub=A, b_ub=b, bounds=[(-v, v)] * steps, method="highs")
    assert out.status in (0, 2), out.message
    return out.status == 2


def _lp_infeasible(p, x, w, steps=STEPS) -> bool:
    return any(_joint_lp_infeasible(x[j], w[j], *p.angle_limits[j], p.velocity_limits[j], p.acceleration_limits[j],
                                    p.dt, steps) for j in range(4))


def test_the_velocity_bound_is_v_max_plus_ts_a_max():
    """Subject 1's shoulder: 0.9 rad/s + 0.0185 s * 8 rad/s^2 = 1.048 rad/s (the closed form)."""
    p = SUBJECT1
    assert p.velocity_limits[0] + p.dt * p.acceleration_limits[0] == pytest.approx(1.048, abs=1e-12)
    middle = np.mean(p.angle_limits, axis=1)
    for speed, infeasible in ((1.1, True), (1.049, True), (1.047, False), (1.0, False), (-1.049, True)):
        w = np.r_[speed, 0.0, 0.0, 0.0]
        reasons = infeasibility(middle, w, p.angle_limits, p.velocity_limits, p.acceleration_limits, p.dt, STEPS)
        assert bool(reasons) is infeasible and _lp_infeasible(p, middle, w) is infeasible
        if infeasible:
            assert reasons == (f"arm joint 0: |u0(k-1)| = {abs(speed):g} > v_max + Ts a_max = 1.048",)


def test_braking_distance_decides_feasibility_within_the_limits():
    """Within the angle limits the conditions are exact: they agree with the LP on random states."""
    p, rng = SUBJECT1, np.random.default_rng(0)
    limits, reach = np.array(p.angle_limits), np.array(p.velocity_limits) + p.dt * np.array(p.acceleration_limits)
    verdicts = []
    for _ in range(60):
        # angles near a limit, velocities up to the reach: the braking distance matters
        x = np.where(rng.random(4) < 0.5, limits[:, 0], limits[:, 1]) + rng.uniform(-0.08, 0.08, 4)
        x = np.clip(x, limits[:, 0], limits[:, 1])
        w = rng.uniform(-1, 1, 4) * reach
        analytic = bool(infeasibility(x, w, p.angle_limits, p.velocity_limits, p.acceleration_limits, p.dt, STEPS))
        assert analytic == _lp_infeasible(p, x, w)
        verdicts.append(analytic)
    assert 10 < sum(verdicts) < 50                      # both kinds of state were checked


def test_outside_the_limits_an_infeasible_verdict_is_certain():
    """Beyond an angle limit the conditions are only necessary: every infeasible verdict is the LP's too."""
    p, rng = SUBJECT1, np.random.default_rng(1)
    limits = np.array(p.angle_limits)
    flagged = 0
    for _ in range(40):
        x = limits[:, 1] + rng.uniform(-0.02, 0.05, 4)
        w = rng.uniform(-1.5, 1.5, 4)
        if infeasibility(x, w, p.angle_limits, p.velocity_limits, p.acceleration_limits, p.dt, STEPS):
            flagged += 1
            assert _lp_infeasible(p, x, w)
    assert flagged > 10


def test_the_expert_scores_an_infeasible_end_state_inf_without_a_solve():
    """The reproducer of the failed held-out evaluation: a shoulder velocity beyond 1.048 rad/s."""
    z = ioc_envs.initial_states(ENV, 1, seed=0, horizon=5, form="acceleration")[0]
    z[8] = 1.1
    assert SUBJECT1.cost_to_go(z) == np.inf
