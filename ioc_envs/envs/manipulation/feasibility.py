"""Certain infeasibility of the subject's problem (P1-2) from a lifted state (x, u_prev).

The arm joints of (P1-16) are decoupled integrators, :math:`x_{h,j}(k+1) = x_{h,j}(k) + T_s
u_j(k)`, and every true constraint of P1 §4.2 bounds one arm joint: its angle
:math:`\\underline x_j \\le x_{h,j}(k) \\le \\bar x_j` (k = 1..N, the states after the first),
velocity :math:`|u_j(k)| \\le \\bar v_j` and acceleration :math:`|u_j(k) - u_j(k-1)| \\le T_s
\\bar a_j` (k = 0..N-1, :math:`u_j(-1)` the last input of the state).  So the problem is
infeasible as soon as one joint's constraints admit no input sequence, which these necessary
conditions of feasibility decide without a solver:

* **velocity**: :math:`u_j(0) \\in [u_j(-1) - T_s\\bar a_j, u_j(-1) + T_s\\bar a_j] \\cap [-\\bar v_j,
  \\bar v_j]` is empty, i.e. :math:`|u_j(-1)| > \\bar v_j + T_s\\bar a_j`;
* **braking**: the rate and velocity limits bound every feasible input from below by
  :math:`u_j(k) \\ge \\max(-\\bar v_j, u_j(-1) - (k+1)T_s\\bar a_j)` (full braking), so every angle by
  :math:`x_{h,j}(K) \\ge x_{h,j}(0) + T_s\\sum_{k<K} \\max(-\\bar v_j, u_j(-1) - (k+1)T_s\\bar a_j)`;
  if that bound exceeds :math:`\\bar x_j` at some K = 1..N the joint cannot stop before its upper
  limit (and symmetrically for the lower limit).

For a state whose arm angles lie within the limits the conditions are also sufficient:
braking to rest at full deceleration and holding satisfies every constraint (its angles run
monotonically from :math:`x_{h,j}(0)` to the extreme of the bound).  The object joints are
unconstrained (the rank of :math:`J_o` is a condition of the model, not a constraint of P1-2).
"""

from __future__ import annotations

import numpy as np

__all__ = ["infeasibility"]


def infeasibility(arm_angles, u_prev, angle_limits, velocity_limits, acceleration_limits, dt: float, steps: int,
                  *, tol: float = 1e-9) -> tuple[str, ...]:
    """Why (P1-2) from the arm state (``arm_angles``, ``u_prev``) is certainly infeasible (module docstring).

    Parameters
    ----------
    arm_angles, u_prev : array_like, shape (4,)
        The arm joint angles :math:`x_h(0)` (rad) and the last input :math:`u(-1)` (rad/s).
    angle_limits : array_like, shape (4, 2)
        (lower, upper) angle limits (rad).
    velocity_limits, acceleration_limits : array_like, shape (4,)
        :math:`\\bar v`, :math:`\\bar a` (rad/s, rad/s^2).
    dt : float
        :math:`T_s` (s).
    steps : int
        N, the steps of the problem (angle limits hold at k = 1..N).
    tol : float
        A condition counts only if it fails by more than ``tol`` (1 + |limit|): round-off never
        declares a problem infeasible.

    Returns
    -------
    tuple of str
        One reason per violated condition (joint index, the condition and its numbers); empty
        if none fails, which for arm angles within their limits means the problem is feasible.
    """
    x, w = np.asarray(arm_angles, dtype=float).reshape(4), np.asarray(u_prev, dtype=float).reshape(4)
    limits = np.asarray(angle_limits, dtype=float).reshape(4, 2)
    v, a = np.asarray(velocity_limits, dtype=float).reshape(4), np.asarray(acceleration_limits, dtype=float).reshape(4)
    k = np.arange(1, steps + 1)
    reasons = []
    for j in range(4):
        reach = v[j] + dt * a[j]
        if abs(w[j]) - reach > tol * (1.0 + reach):
            reasons.append(f"arm joint {j}: |u{j}(k-1)| = {abs(w[j]):.6g} > v_max + Ts a_max = {reach:.6g}")
            continue
        lowest = x[j] + dt * np.cumsum(np.maximum(-v[j], w[j] - k * dt * a[j]))    # x_j(1..N) at full braking
        highest = x[j] + dt * np.cumsum(np.minimum(v[j], w[j] + k * dt * a[j]))
        lo, hi = limits[j]
        if lowest.max() - hi > tol * (1.0 + abs(hi)):
            reasons.append(f"arm joint {j}: cannot stop before x{j} <= {hi:g} (reaches at least {lowest.max():.6g})")
        if lo - highest.min() > tol * (1.0 + abs(lo)):
            reasons.append(f"arm joint {j}: cannot stop before x{j} >= {lo:g} (reaches at most {highest.min():.6g})")
    return tuple(reasons)
