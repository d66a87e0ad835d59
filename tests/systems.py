"""User-defined systems of the tests, built with the README's own-system constructor.

``pendulum_least_norm_theta`` is the closed-form answer of shortest-path IOC on noise-free
data of ``Pendulum-v0``.

``damped_pendulum`` is the swing-up task of the contract-v2 issue: a damped rod pendulum,
x2+ = x2 + dt (u - m g l sin x1 - 0.1 x2) / (m l^2 / 3) with l = m = 1, g = 10, dt = 0.1,
horizon 20, stage features ((x1 - pi)^2, x2^2, u^2), terminal features ((x1 - pi)^2, x2^2, 0),
true weights (10, 1, 0.001).  Its plans are checked against an independent solver in
``tests/ioc_envs/core/test_ocp.py``.

``chain`` is the system of issue 17 (kkt-ml at the size of the manipulation chain of P1 §4): 8
states, 4 inputs, nonlinear Euler dynamics, 13 parameters in two PSD blocks with trace(R) = 1,
input and velocity bounds; ``chain_demo`` is its exact finite-horizon optimum.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ioc_envs import Normalization, ProblemSpec

DT, HORIZON = 0.1, 20
#: true weights (q1, q2, r) of the damped pendulum
PENDULUM_THETA = np.array([10.0, 1.0, 0.001])
#: initial angles x1(0) of its five demonstrations (at rest)
PENDULUM_STARTS = (0.0, -1.0, -0.5, 0.5, 1.0)


@functools.lru_cache(maxsize=None)
def damped_pendulum() -> ProblemSpec:
    """The damped-pendulum spec (normalisation r = 1; θ >= 0)."""
    def f(x, u):
        return ca.vertcat(x[0] + DT * x[1], x[1] + DT * (u[0] - 10.0 * ca.sin(x[0]) - 0.1 * x[1]) / (1.0 / 3.0))

    return ProblemSpec.from_stage_cost(
        name="damped-pendulum", n_x=2, n_u=1, horizon=HORIZON, dt=DT, dynamics=f,
        stage_features=lambda x, u: ca.vertcat((x[0] - np.pi) ** 2, x[1] ** 2, u[0] ** 2),
        terminal_features=lambda x: ca.vertcat((x[0] - np.pi) ** 2, x[1] ** 2, 0),
        param_names=("q1", "q2", "r"), normalization=Normalization.fix("r"), param_lower=(0, 0, 0))


def damped_pendulum_demos(starts=PENDULUM_STARTS) -> list:
    """Noise-free optimal demonstrations (ioc_envs Trajectories) from x(0) = (x1, 0)."""
    spec = damped_pendulum()
    plans = [spec.ocp.solve(PENDULUM_THETA, np.array([x1, 0.0])) for x1 in starts]
    return [spec.trajectory(p.states, p.inputs) for p in plans]


def pendulum_least_norm_theta(q: float, r: float, dt: float = 0.01) -> np.ndarray:
    """What shortest-path IOC must return for Q = q I and r on noise-free ``Pendulum-v0`` data, in closed form.

    Along the Euler dynamics sum 2 x1 x2 telescopes, so only Q11, Q22 - Ts Q12, r (and R = 1) are
    determined; the least Frobenius-norm Q with Q22 - Ts Q12 = q is Q12 = -Ts q / (2 + Ts^2),
    Q22 = 2 q / (2 + Ts^2).
    """
    return np.array([q, -dt * q / (2 + dt ** 2), 2 * q / (2 + dt ** 2), r, 1.0])


# ---------------------------------------------------------------------------------------------
#: chain system of issue 17 (the size of the manipulation chain of P1 §4): 4 joints with
#: angles q and velocities w, x = (q, w), u = joint accelerations, Euler step of
#: q+ = q + dt w, w+ = w + dt (u - sin q - 0.2 w)
CHAIN_DT = 0.1
#: 13 parameters: a PSD block Q on (q0, q1, q2) (6), a PSD block R on (u0, u1) (3), and four
#: diagonal weights (q3^2, |w|^2, u2^2, u3^2); normalisation trace(R) = 1
CHAIN_NAMES = ("Q00", "Q01", "Q02", "Q11", "Q12", "Q22", "R00", "R01", "R11", "q3", "w", "r2", "r3")
CHAIN_THETA = np.array([2.0, 0.5, 0.2, 1.5, -0.3, 1.0, 0.6, 0.1, 0.4, 1.2, 0.3, 0.5, 0.7])
CHAIN_X0 = np.array([1.2, -0.9, 0.8, -1.0, 0.0, 0.5, 0.0, 0.0])
CHAIN_U_MAX, CHAIN_W_MAX = 1.0, 0.6


def _chain_step(x, u):
    q, w = x[:4], x[4:]
    return ca.vertcat(q + CHAIN_DT * w, w + CHAIN_DT * (u - ca.sin(q) - 0.2 * w))


def _chain_features(x, u):
    q, w = x[:4], x[4:]
    return ca.vertcat(q[0] ** 2, 2 * q[0] * q[1], 2 * q[0] * q[2], q[1] ** 2, 2 * q[1] * q[2], q[2] ** 2,
                      u[0] ** 2, 2 * u[0] * u[1], u[1] ** 2, q[3] ** 2, ca.sumsqr(w), u[2] ** 2, u[3] ** 2)


@functools.lru_cache(maxsize=None)
def chain(horizon: int = 10, bounded_velocities: int = 4) -> ProblemSpec:
    """The issue-17 chain spec: 8 states, 4 inputs, 13 parameters, input bounds and velocity
    bounds on the first ``bounded_velocities`` joints (none: only input bounds)."""
    q_block = (("Q00", "Q01", "Q02"), ("Q01", "Q11", "Q12"), ("Q02", "Q12", "Q22"))
    r_block = (("R00", "R01"), ("R01", "R11"))
    lower = tuple(0.0 if n in ("q3", "w", "r2", "r3") else -np.inf for n in CHAIN_NAMES)
    w_max = np.r_[np.full(bounded_velocities, CHAIN_W_MAX), np.full(4 - bounded_velocities, np.inf)]
    state_bounds = (np.r_[np.full(4, -np.inf), -w_max], np.r_[np.full(4, np.inf), w_max]) if bounded_velocities else None
    return ProblemSpec.from_stage_cost(
        name=f"chain-{horizon}-{bounded_velocities}", n_x=8, n_u=4, horizon=horizon, dt=CHAIN_DT, dynamics=_chain_step,
        stage_features=_chain_features, param_names=CHAIN_NAMES, param_lower=lower,
        normalization=Normalization.unit_sum(("R00", "R11")),
        psd_blocks=(("Q", q_block), ("R", r_block)),
        input_bounds=(np.full(4, -CHAIN_U_MAX), np.full(4, CHAIN_U_MAX)), state_bounds=state_bounds)


def chain_demo(horizon: int = 10, x0=CHAIN_X0, bounded_velocities: int = 4):
    """The exact finite-horizon optimum of the chain from ``x0`` (true θ normalised to trace(R) = 1)."""
    spec = chain(horizon, bounded_velocities)
    theta = spec.normalization.apply(CHAIN_THETA, spec.param_names)
    plan = spec.ocp.solve(theta, np.asarray(x0, dtype=float))
    return spec.trajectory(plan.states, plan.inputs), plan
