"""Independent references for the evaluation tests, written again from the equations.

Nothing here calls the package under test: the double integrator of P2 §6.1 (P2-18a/b), its
cost and its optimal plans, the receding-horizon demonstrator of ``ConstrainedLQ-v0``, the
stationarity least squares of P2 Method 1 (P2-6a) and of shortest-path IOC (P1-12) on the
pendulum of P1 §3 are computed with numpy and scipy only, so that a test can compare the
package's numbers with them.  Importable as ``tests.eval.references``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from scipy.optimize import least_squares, lsq_linear

from tests.methods.test_shortest_path import TS, least_norm_truth

# ---------------------------------------------------------------------- P2 §6.1 double integrator
#: true weights theta_t of P2 §6.1 and the input bound |u| <= 1; N + 1 = 11 inputs
THETA = np.ones(4)
U_MAX = 1.0
INPUTS = 11
A_DI = np.array([[1.0, 1.0], [0.0, 1.0]])
B_DI = np.array([0.0, 1.0])


def di_step(x, u, system: str = "linear"):
    """(P2-18a) x+ = [[1, 1], [0, 1]] x + [0, 1]' u, or (P2-18b) with the entry 1 - u^2 in place of
    the upper 1.  Plain arithmetic, so that complex arguments give complex-step derivatives."""
    a12 = 1.0 if system == "linear" else 1.0 - u * u
    return np.array([x[0] + a12 * x[1], x[1] + u])


def di_rollout(x0, inputs, system: str = "linear") -> np.ndarray:
    """States z_0..z_T (T + 1, 2) under ``inputs`` (T,)."""
    states = [np.asarray(x0)]
    for u in np.ravel(inputs):
        states.append(di_step(states[-1], u, system))
    return np.array(states)


def di_features(x0, inputs, system: str = "linear") -> np.ndarray:
    """phi of P2 §6.1: (sum_{k=0}^N z1^2, sum z2^2, sum_{k=1}^N (v_k - v_{k-1})^2, sum v_k^2);
    z_{N+1} is not penalised.  Products instead of ``abs`` keep it analytic (complex step)."""
    v = np.ravel(inputs)
    z = di_rollout(x0, v, system)[:-1]
    dv = np.diff(v)
    return np.array([np.sum(z[:, 0] * z[:, 0]), np.sum(z[:, 1] * z[:, 1]), np.sum(dv * dv), np.sum(v * v)])


def di_cost(x0, inputs, theta=THETA, system: str = "linear") -> float:
    """True cost theta' phi of an input sequence from x0 (the objective of P2-2)."""
    return float(np.asarray(theta) @ di_features(x0, inputs, system))


def di_window(x, u_prev, steps: int, theta=THETA, u_max: float = U_MAX) -> np.ndarray:
    """Optimal inputs of (P2-2) on the linear system over ``steps`` inputs from ``x``.

    The penalised states are x_0..x_{steps-1} (the end state is not penalised, as z_{N+1});
    with ``u_prev`` the first increment (v_0 - u_prev)^2 is penalised too.  The cost is a sum
    of squares of affine functions of v, so the problem is a bounded linear least-squares
    problem, solved exactly by scipy's BVLS (an active-set method, no tolerance on the
    active set)."""
    w = np.sqrt(np.asarray(theta, dtype=float))
    free, G = np.asarray(x, dtype=float), np.zeros((2, steps))   # x_j = free + G v
    rows, rhs = [], []
    for j in range(steps):
        rows += [w[0] * G[0], w[1] * G[1]]
        rhs += [-w[0] * free[0], -w[1] * free[1]]
        free, G = A_DI @ free, A_DI @ G
        G[:, j] += B_DI
    eye = np.eye(steps)
    for j in range(steps):
        rows.append(w[3] * eye[j])
        rhs.append(0.0)
        if j > 0:
            rows.append(w[2] * (eye[j] - eye[j - 1]))
            rhs.append(0.0)
        elif u_prev is not None:
            rows.append(w[2] * eye[j])
            rhs.append(w[2] * float(u_prev))
    return lsq_linear(np.array(rows), np.array(rhs), bounds=(-u_max, u_max), method="bvls", tol=1e-15).x


def di_plan(x0, theta=THETA, u_max: float = U_MAX) -> np.ndarray:
    """The exact expert's inputs (11,) of (P2-2) on the linear system from x0."""
    return di_window(x0, None, INPUTS, theta, u_max)


def di_receding_horizon(x0, look_ahead: int, theta=THETA, u_max: float = U_MAX) -> np.ndarray:
    """The misspecified demonstrator of ``ConstrainedLQ-v0``: at step k it plans
    min(look_ahead, 11 - k) inputs from (x_k, u_{k-1}), applies the first and re-plans."""
    x, u_prev, inputs = np.asarray(x0, dtype=float), None, []
    for k in range(INPUTS):
        u_prev = di_window(x, u_prev, min(look_ahead, INPUTS - k), theta, u_max)[0]
        inputs.append(u_prev)
        x = di_step(x, u_prev)
    return np.array(inputs)


def di_closed_loop(x0, policy, theta=THETA, u_max: float = U_MAX, system: str = "linear"):
    """A policy in closed loop as the env runs it: observation [x1, x2, u_{k-1}, k/11] (u_{-1} = 0),
    action clipped to |u| <= u_max.  Returns the applied inputs (11,) and their true cost."""
    x, u_prev, inputs = np.asarray(x0, dtype=float), 0.0, []
    for k in range(INPUTS):
        action = np.ravel(policy(np.array([x[0], x[1], u_prev, k / INPUTS])))[0]
        u_prev = float(np.clip(action, -u_max, u_max))
        inputs.append(u_prev)
        x = di_step(x, u_prev, system)
    return np.array(inputs), di_cost(x0, inputs, theta, system)


def di_kkt_relaxed(demos, system: str = "linear", u_max: float = U_MAX, active_tol: float = 1e-9):
    """P2 Method 1 (P2-6a) from its statement: min over theta = (theta1..3, 1) >= 0 and lambda >= 0 of
    sum_d ||J_phi,d' theta + J_g,d' lambda_d||^2, lambda_d only on the bounds u <= u_max, -u <= u_max
    that the data touch (g >= -active_tol, the active-set rule of P2 §3).

    J_phi is the complex-step Jacobian of :func:`di_features` (exact to round-off), the problem a
    bounded linear least-squares problem (BVLS).  ``demos`` are (x0, inputs) pairs.

    Returns
    -------
    theta : ndarray (4,)
    residual : float
        The minimal stationarity residual norm relative to the gradient of the normalised term
        theta4 sum v^2: 0 iff the data are KKT points of (P2-2) for some theta of the family.
    """
    h = 1e-30
    blocks, columns = [], []
    for x0, v in demos:
        v = np.ravel(v).astype(float)
        jac = np.array([di_features(x0, v + 1j * h * e, system).imag / h for e in np.eye(len(v))])  # (n_v, 4)
        blocks.append(jac)
        up, low = v - u_max >= -active_tol, -v - u_max >= -active_tol
        columns.append(np.hstack([np.eye(len(v))[:, up], -np.eye(len(v))[:, low]]))
    jac = np.vstack(blocks)
    A = np.hstack([jac[:, :3], scipy.linalg.block_diag(*columns)])
    solution = lsq_linear(A, -jac[:, 3], bounds=(0.0, np.inf), method="bvls", tol=1e-15)
    theta = np.r_[solution.x[:3], 1.0]
    return theta, float(np.linalg.norm(A @ solution.x + jac[:, 3]) / np.linalg.norm(jac[:, 3]))


# ---------------------------------------------------------------------- LQR-v0 (ch. IV §3.4)
def dare(A, B, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Stabilising Riccati solution P and the LQR gain K (u = Kx) by scipy."""
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A), P


def riccati_ml(states, inputs, A=A_DI, B=B_DI[:, None], start=(1.0, 1.0)):
    """Input least squares (13) over the diagonal LQR family Q = diag(q1, q2) >= 0, R = 1:
    min sum_k ||u_k - K(q) x_k||^2 with K(q) from scipy's DARE, by scipy's trust-region
    reflective least squares.  Returns theta = (q1, q2, 1) and the residual norm relative to the
    inputs' (0 iff a gain of the family reproduces the data)."""
    def residuals(q):
        return (inputs - states @ dare(A, B, np.diag(q), np.eye(B.shape[1]))[0].T).ravel()

    fit = least_squares(residuals, np.asarray(start, dtype=float), bounds=(0.0, np.inf), xtol=1e-15, ftol=1e-15,
                        gtol=1e-15)
    return np.r_[fit.x, 1.0], float(np.linalg.norm(fit.fun) / np.linalg.norm(inputs))


# ---------------------------------------------------------------------- P1 §3 pendulum
GRAVITY = 9.81   # g / l with l = m = 1; T_s = 0.01 s (TS)


def pendulum_shortest_path(states, inputs, tol: float = 1e-9, candidates: bool = True):
    """Shortest-path IOC (P1-12) on one pendulum segment, from its statement (P1-8, P1-9).

    The stationarity of L = sum_i l(x_i, u_i) + nu'(F_e(U) - x_e) + lambda terms in u_i is
    dl/du_i + B' p_{i+1} + lambda^u_i - lambda^l_i with the costates p_e = nu,
    p_i = dl/dx_i + A_i' p_{i+1} (A_i the Jacobian of the Euler step at x_i, B = (0, T_s)), and
    l = theta'(x1^2, 2 x1 x2, x2^2, |u|, u^2).  It is linear in (theta, nu, lambda): least squares
    with the candidates u <= max u, -u <= -min u of P1-13 (multipliers >= 0 where the data touch
    them; none with ``candidates=False``), Q11, Q22, r >= 0 and R = 1.  Q12 = 0 removes the unidentified direction (only
    Q22 - T_s Q12 is determined); the least-norm member is returned, in the closed form of
    ``least_norm_truth`` (``tests/methods/test_shortest_path.py``) with q = Q22 - T_s Q12.
    Where an input is 0 (within ``tol``: the dead zone of r|u|) the gradient r sign(u_i) is a subgradient
    w_i in [-r, r], a variable of its own that absorbs the equation of stage i: those equations
    are left out, and the w_i they imply are checked to lie in [-r, r] afterwards (the minimiser
    of the relaxation is then feasible, hence the minimiser).  Q must come out positive definite
    (then the PSD constraint of P1 §3.1 is inactive); that is checked too.

    Returns
    -------
    theta : ndarray (5,)
    Lambda : ndarray (2,)
        Multiplier sums (P1-11) of the upper and the lower candidate.
    residual : float
        The minimal stationarity residual norm relative to the gradient of the normalised term u^2
        (0 iff the segment is a shortest path of a member of the family).
    scale : float
        :math:`\\sum_i |\\partial_u l_i| + |B^T p_{i+1}|`, the scale of the thresholded ``Lambda / scale``
        (:mod:`methods.shortest_path`).
    """
    x, u = np.asarray(states, dtype=float), np.ravel(inputs).astype(float)
    e = len(u)
    kink = np.abs(u) <= tol   # a zero of the exact solution (round-off: ~1e-27 here)

    def stationarity(dl_dx, dl_du, nu):
        """dL/du_i for stage-cost gradients dl_dx (e, 2), dl_du (e,) and the end multiplier nu."""
        p, out = np.asarray(nu, dtype=float), np.zeros(e)
        for i in range(e - 1, -1, -1):
            out[i] = dl_du[i] + TS * p[1]                                  # B' p_{i+1}
            jac = np.array([[1.0, TS], [-TS * GRAVITY * np.cos(x[i, 0]), 1.0]])
            p = dl_dx[i] + jac.T @ p
        return out

    zero_x, zero_u = np.zeros((e, 2)), np.zeros(e)
    x1, x2 = x[:e, 0], x[:e, 1]
    columns = [stationarity(np.column_stack([2 * x1, 0 * x1]), zero_u, (0, 0)),    # Q11
               stationarity(np.column_stack([0 * x1, 2 * x2]), zero_u, (0, 0)),    # Q22 (Q12 = 0)
               stationarity(zero_x, np.where(kink, 0.0, np.sign(u)), (0, 0)),     # r (w_i at kinks)
               stationarity(zero_x, zero_u, (1, 0)), stationarity(zero_x, zero_u, (0, 1))]   # nu
    constant = stationarity(zero_x, 2 * u, (0, 0))                                 # R = 1
    upper = (u >= u.max() - tol * (1 + abs(u.max()))) & candidates
    lower = (-u >= -u.min() - tol * (1 + abs(u.min()))) & candidates
    eye = np.eye(e)
    A = np.column_stack(columns + [eye[:, upper], -eye[:, lower]])
    lo = np.r_[0.0, 0.0, 0.0, -np.inf, -np.inf, np.zeros(upper.sum() + lower.sum())]
    fit = lsq_linear(A[~kink], -constant[~kink], bounds=(lo, np.inf), method="bvls", tol=1e-15)
    q11, c, r = fit.x[:3]
    theta = least_norm_truth(c, r)
    theta[0] = q11
    w = -(A[kink] @ fit.x + constant[kink])
    if np.abs(w).max(initial=0.0) > r * (1 + 1e-9):
        raise ValueError("a subgradient of r|u| leaves [-r, r]: the relaxation is not the minimiser")
    if np.linalg.eigvalsh([[theta[0], theta[1]], [theta[1], theta[2]]]).min() <= 0:
        raise ValueError("Q is not positive definite: the PSD constraint would be active")
    lam = fit.x[5:]
    Lambda = np.array([lam[: upper.sum()].sum(), lam[upper.sum():].sum()])
    # the cost's terms in the stationarity equations, sum_i |dl/du_i| + |B' p_{i+1}| (with Q12 = 0:
    # another member of the identified set moves the costates by a few 1e-3 relative)
    dl_du = 2 * u + np.where(kink, 0.0, r * np.sign(u))
    dl_du[kink] = w
    p, scale = fit.x[3:5].copy(), 0.0
    for i in range(e - 1, -1, -1):
        scale += abs(dl_du[i]) + abs(TS * p[1])
        jac = np.array([[1.0, TS], [-TS * GRAVITY * np.cos(x[i, 0]), 1.0]])
        p = np.array([2 * q11 * x[i, 0], 2 * c * x[i, 1]]) + jac.T @ p
    residual = float(np.linalg.norm(A[~kink] @ fit.x + constant[~kink]) / np.linalg.norm(constant))
    return theta, Lambda, residual, scale
