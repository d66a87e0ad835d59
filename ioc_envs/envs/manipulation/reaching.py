"""The misspecified demonstrator of ``ManipulationChain-v0``: a minimum-jerk reacher (DESIGN.md §4).

A classic model of human point-to-point movements (Flash & Hogan 1985): each arm joint
follows the minimum-jerk profile from rest to rest,

.. math::

    x_h(t) = x_h(0) + \\big(x_h^f - x_h(0)\\big)\\,(10s^3 - 15s^4 + 6s^5), \\qquad s = t / T_r,

over ``REACH_SECONDS`` :math:`T_r` and then stays at :math:`x_h^f`; the inputs are the exact
Euler increments :math:`u(k) = (x_h(k+1) - x_h(k))/T_s`, so the object follows (P1-16) as for
any input.  The final posture :math:`x_h^f` solves the two equations
:math:`x_{o,1:2}(N) = y_s` along the rolled-out model (four unknowns), found by a trust-region
Gauss–Newton iteration from the start posture, which picks a solution near it.

No stage cost :math:`l(x, u)` of the spec's family has these paths as shortest paths: the
profile is fixed in time and symmetric (bell-shaped velocities of fixed duration), while the
optimal corrections of (P1-2) start at their steepest (or at the acceleration limit) and decay
exponentially.  The reacher knows nothing of the subject's limits (it may leave them); its
recorded cost is the subject's true cost.  Noise comes from the noise model of
:meth:`ioc_envs.EnvParams.demonstrations` (``sigma_u``, ``sigma_x0``).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from ioc_envs.core.plan import Plan
from ioc_envs.envs.base import Demonstrator
from ioc_envs.envs.manipulation.recording import to_acceleration_form
from ioc_envs.errors import DataError, SolveError

__all__ = ["MinimumJerkReacher", "REACH_SECONDS", "minimum_jerk"]

#: duration T_r of a reach (s)
REACH_SECONDS = 1.0


def minimum_jerk(start: np.ndarray, end: np.ndarray, steps: int, reach_steps: int) -> np.ndarray:
    """Positions (steps + 1, n) of the minimum-jerk profile from ``start`` to ``end`` in ``reach_steps``, then at rest."""
    s = np.clip(np.arange(steps + 1) / reach_steps, 0.0, 1.0)[:, None]
    return start + (end - start) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)


class MinimumJerkReacher(Demonstrator):
    """The minimum-jerk reacher of the module docstring.

    Parameters
    ----------
    params : ManipulationChainParams
        The env (model, target, recorded length, true cost).
    """

    def __init__(self, params):
        self.params = params
        self.model = params.model()

    def _inputs(self, x0: np.ndarray, end: np.ndarray, steps: int) -> np.ndarray:
        reach = max(1, int(round(REACH_SECONDS / self.model.dt)))
        return np.diff(minimum_jerk(x0[:4], end, steps, reach), axis=0) / self.model.dt

    def _rollout(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        states = [x0]
        for u in inputs:
            states.append(self.model.step(states[-1], u))
        return np.array(states)

    def record(self, x0) -> Plan:
        """The reach from ``x0`` (at rest) over ``demo_seconds``, in the spec's form.

        Raises
        ------
        DataError
            If ``x0`` is not 8 finite numbers.
        SolveError
            If no final posture brings the object to the target (residual above 1e-6 rad).
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        n = 8 if self.params.form == "velocity" else 12
        if x0.shape != (n,) or not np.isfinite(x0).all() or (n == 12 and np.any(x0[8:])):
            raise DataError(f"{self.params.env_id}: a reach starts at rest from a state of {n} finite numbers, "
                            f"got {x0!r}")
        x0 = x0[:8]
        steps, target = self.params.record_steps(), np.array(self.params.target)
        reach = max(1, int(round(REACH_SECONDS / self.model.dt)))

        def residual(end):
            X = self._rollout(x0, self._inputs(x0, end, reach))
            return X[-1, 4:6] - target

        sol = least_squares(residual, x0[:4].copy(), method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        miss = np.abs(residual(sol.x)).max()
        if miss > 1e-6:
            raise SolveError(f"{self.params.env_id}: the minimum-jerk reach misses the target by {miss:.2e} rad")
        inputs = self._inputs(x0, sol.x, steps)
        states = self._rollout(x0, inputs)
        if n == 12:
            states, inputs = to_acceleration_form(states, inputs, self.model.dt)
        return Plan(inputs, states, np.zeros(0), float(self.params.stage_costs(states, inputs).sum()), "reference",
                    "minimum-jerk")
