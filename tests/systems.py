"""User-defined systems of the tests, built with the README's own-system constructor.

``pendulum_least_norm_theta`` is the closed-form answer of shortest-path IOC on noise-free
data of ``Pendulum-v0``.

``damped_pendulum`` is the swing-up task of the contract-v2 issue: a damped rod pendulum,
x2+ = x2 + dt (u - m g l sin x1 - 0.1 x2) / (m l^2 / 3) with l = m = 1, g = 10, dt = 0.1,
horizon 20, stage features ((x1 - pi)^2, x2^2, u^2), terminal features ((x1 - pi)^2, x2^2, 0),
true weights (10, 1, 0.001).  Its plans are checked against an independent solver in
``tests/ioc_envs/core/test_ocp.py``.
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
