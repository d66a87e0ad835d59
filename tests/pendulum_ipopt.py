"""An independent expert for ``Pendulum-v0``: one IPOPT solve of the Euler pendulum, written apart
from the package (no ioc_envs code), to generate test data the estimators have never seen.

(P1-2) is approximated by a long horizon: ``seconds`` of inputs, of which the tests use the
first ones (the pendulum has come to rest long before the end).  The nonsmooth r|u| is the
epigraph a >= |u|.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

DT, G = 0.01, 9.81


def euler_step(x, u):
    """The P1 §3 pendulum (l = m = 1), Euler forward with Ts = 0.01 s (numpy or CasADi)."""
    lib = ca if isinstance(x, (ca.MX, ca.SX)) else np
    return lib.vertcat(x[0] + DT * x[1], x[1] - DT * G * lib.sin(x[0]) + DT * u) if lib is ca else \
        np.array([x[0] + DT * x[1], x[1] - DT * G * np.sin(x[0]) + DT * u])


def ipopt_pendulum(x0, q: float, r: float, seconds: float = 20.0, u_max: float = 5.0):
    """Optimal states (N+1, 2) and inputs (N, 1) of sum x'(qI)x + r|u| + u^2 from ``x0``, |u| <= u_max."""
    N = int(round(seconds / DT))
    opti = ca.Opti()
    X, U, A = opti.variable(2, N + 1), opti.variable(1, N), opti.variable(1, N)
    opti.subject_to(X[:, 0] == np.asarray(x0, dtype=float))
    for k in range(N):
        opti.subject_to(X[:, k + 1] == euler_step(X[:, k], U[0, k]))
    opti.subject_to(opti.bounded(-u_max, U, u_max))
    opti.subject_to(A >= U)
    opti.subject_to(A >= -U)
    opti.minimize(q * ca.sumsqr(X[:, :N]) + r * ca.sum2(A) + ca.sumsqr(U))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-12,
                                                   "bound_relax_factor": 0.0, "max_iter": 3000})
    sol = opti.solve()
    return np.asarray(sol.value(X)).T, np.asarray(sol.value(U)).reshape(-1, 1)
