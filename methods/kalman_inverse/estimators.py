"""Kalman-filter inverse learning of a driver (P4): Algorithm P4-4 in Variants I, II and III.

.. code-block:: text

    Algorithm P4-4
    1: s, n_c by (P4-18) from s^p, n_c^p of Algorithm P4-2
    2: Q^TF, R^TF by Algorithm P4-1 with the traffic-free requirements h^r (P4-19)
    3: d_min, t_s by (P4-18) from d_min^p, t_s^p of Algorithm P4-3
    4: Q, R by Algorithm P4-1 with h_theta

* **Variant I** — the likelihood (P4-10) with the time-varying :math:`\\Gamma_k` (P4-1);
  storage and time linear in T.
* **Variant II** — :math:`\\Gamma_k \\approx \\Gamma = \\bar JQ\\bar J^T + R` with :math:`\\bar J` at
  the nominal state (P4 §8): after one pass over the data only the sample covariances
  :math:`\\hat U, \\hat V, \\hat W, \\hat E` enter Algorithm P4-1 (P4-2).
* **Variant III** — as II with :math:`\\theta = \\theta^c`: the statistics are updated step by
  step in constant memory (:meth:`~.statistics.SampleCovariances.update`); only line 4 runs.

Priors (P4-12): the common belief :math:`\\sigma_c^2 = (T/T_{1/2})^2` and the structural belief
:math:`\\sigma_s^2 = 1/T` (P4 §10.1), both switchable (``common_prior``, ``structural_prior``);
the common parameters default to (P4-21).  Without traffic (no finite separation in the
logs) Algorithm P4-3 has nothing to learn from and :math:`d_{\\min}, t_s` stay at
:math:`\\theta^c` (line 3 is skipped); where Algorithm P4-2 cannot run (too few or degenerate
accelerations) :math:`\\theta^p` of the comfort is :math:`\\theta^c` and
``diagnostics["theta_personal"]["comfort_error"]`` says why.

**Recovery from the synthetic drivers** (issue 16; ``tests/methods/kalman_inverse/test_recovery.py``).
On 30 min of Task 1 (3600 samples):

* *Driver 3* stays inside the driver model (no input reaches the vehicle's limits) and its
  inputs follow it: the maximiser of the driver's own conditional likelihood
  :math:`\\sum_k\\log p(u_k|K_ke_k,\\Sigma_k)` (P4-8) is within 1–2 standard errors of the truth in
  every entry (q11 1.350 vs 1.37, q22 0.0032 vs 0.0032, r11 0.252 vs 0.257, r22 1.80 vs
  1.63, r23 -0.70 vs -0.725, r33 9.6 vs 10.1) — the simulation, the linearisation and
  :mod:`.data` are consistent.
* *The likelihood (P4-11)* adds :math:`\\log p(v_k|0,R)`, the slack at the state reached.  A
  driver of (P4-8) (or a human) does not draw its slack from N(0, R): :math:`v_k` is the
  closed loop's deviation (for Driver 3, :math:`\\text{var}(v_1) = 1.97` against
  :math:`r_{11} = 0.257`).  So the ML of Variant I (priors off) is biased however long the drive:
  :math:`q_{11}` is recovered (within 1 %), but :math:`q_{22}` comes out ×2.2, :math:`r_{11}` ×4.7,
  :math:`r_{33}` ×0.26 (seeds 0 and 1, 5 → 30 min: these ratios converge, they do not shrink).
  This is the thesis' estimator, not a defect of the code (Theorem 1 is tested).
* *Variants II/III*: :math:`\\bar J` at the nominal state has a zero centerline row (on the
  centerline :math:`\\partial h^l/\\partial x = 0`) and zero comfort derivatives
  (:math:`a_x = a_y = 0`), so :math:`\\Gamma_{11} = r_{11}` and the :math:`r_{11}` terms of (P4-10),
  :math:`-\\tfrac T2[(\\hat V_{11} + \\hat W_{11} - \\hat E_{11})/r_{11} + \\log r_{11}]`, grow without bound
  as :math:`r_{11} \\to 0` whenever :math:`\\hat E_{11} \\ge \\hat V_{11} + \\hat W_{11}` (Driver 3: 26.2
  against 2.2): :math:`r_{11}` sits at the floor :math:`\\epsilon_\\lambda`, not identifiable with
  a constant :math:`\\Gamma`.  Likewise :math:`r_{44}` without traffic (no obstacle data).
* *The priors*: the structural belief has :math:`\\sigma_s^2 = 1/T`, so its weight grows with T
  like the likelihood's and pulls R towards :math:`\\bar JQ\\bar J^T` = diag(0, q11/4, 0, 0) at
  any T (Driver 3, Variant I, 30 min: q11 2.88, r33 0.97) — the MAP does not approach the
  truth by design; recovery is tested with the priors off.
* *Drivers 1, 2, 4, 5* leave the model: their Q (q11 = 13.6–30 m²/s⁴) makes the sampled
  acceleration hit the vehicle's ±6 m/s² on 11, 32, 12 and 24 % of the steps (seed 1), the
  applied input is the clipped one, and Driver 2 stalls in the turns (v ≤ 0 for tens of
  seconds); the clipped :math:`|a_x|` equal :math:`a_{\\max}` of Algorithm P4-2, whose loop then
  never ends (``theta_personal["comfort_error"]``, θ = θ^c).  Their Q, R are not recovered
  (conditional ML q11 8.8 against 13.6 for Driver 1).

The result's ``params`` hold ``Q`` (2x2), ``R`` (4x4) and ``s``, ``n_c``, ``d_min``, ``t_s``;
the spec's θ (an information-form family of the env) is not estimated, so the result has no
``theta`` and no ``plan``; it acts through ``policy``, the particle-filter planner with the
learned parameters (:mod:`.policy`, Planner x of P4 §11); ``diagnostics`` hold the personal θ^p, iterations, the stages' times and, for
Variant III, the numbers its statistics store.
"""

from __future__ import annotations

import dataclasses
import time
from typing import ClassVar

import numpy as np

from ioc_envs import ConfigError, DataError, DrivingLog, ProblemSpec
from ioc_envs.data import kinds as data_kinds
from ioc_envs.envs.driving.drivers import COMMON, DriverParams
from ioc_envs.envs.driving.requirements import THETA_NAMES, Theta
from methods.base import INACCURATE, OPTIMAL, Estimator, FittedResult
from methods.kalman_inverse.constraints import q_set, r_set
from methods.kalman_inverse.data import StepData, StepGeometry, nominal_jacobian, requirements_of, step_data
from methods.kalman_inverse.likelihood import (
    grad_constant_gamma,
    grad_time_varying,
    kalman_mean,
    loglik_constant_gamma,
    loglik_time_varying,
)
from methods.kalman_inverse.newton import ConstantGammaProblem, newton_ascent
from methods.kalman_inverse.policy import PlannerPolicy
from methods.kalman_inverse.priors import Prior, sigma_theta2
from methods.kalman_inverse.projected_gradient import AscentResult, curvature_preconditioner, projected_gradient_ascent
from methods.kalman_inverse.requirement_parameters import comfort_parameters, map_combination, obstacle_parameters
from methods.kalman_inverse.statistics import SampleCovariances

__all__ = ["KalmanInverse", "KalmanInverseI", "KalmanInverseII", "KalmanInverseIII", "DRIVING_ENV"]

DRIVING_ENV = "ioc_envs/DrivingTrack-v0"


@dataclasses.dataclass
class KalmanInverse(Estimator):
    """Base of the three variants (configuration shared; ``variant`` fixed per subclass).

    Parameters
    ----------
    common_prior, structural_prior : bool
        Use the common and the structural belief of (P4-12).
    metric : {"fisher", "euclidean"}
        Gradient metric of Algorithm P4-1 (:mod:`.projected_gradient`): the Fisher metric of
        the likelihood, or the thesis' plain gradient.
    max_iter : int
        Cap on the accepted steps of each run of Algorithm P4-1 (or Newton steps).
    solver : {"p4-1", "newton"}
        How the MAP problem (P4-13) of each line 2/4 is solved: Algorithm P4-1 (the thesis'
        method, default), or — for the constant Γ of Variants II and III only — the projected
        Newton method of :mod:`.newton`, which reaches the same maximiser in about ten steps
        instead of hundreds (Variant I has no constant-size Hessian; ``ConfigError``).
    """

    name: ClassVar[str] = "kalman-inverse"
    variant: ClassVar[str] = "II"
    data_kind: ClassVar[str] = data_kinds.DRIVING_LOG
    exact_horizon: ClassVar[bool] = False
    common_prior: bool = True
    structural_prior: bool = True
    metric: str = "fisher"
    max_iter: int = 5000
    solver: str = "p4-1"

    def __post_init__(self):
        if self.metric not in ("fisher", "euclidean"):
            raise ConfigError(f"metric must be 'fisher' or 'euclidean', got {self.metric!r}")
        if self.solver not in ("p4-1", "newton"):
            raise ConfigError(f"solver must be 'p4-1' or 'newton', got {self.solver!r}")
        if self.solver == "newton" and self.variant == "I":
            raise ConfigError("solver='newton' needs the constant Gamma of Variants II and III; Variant I runs "
                              "Algorithm P4-1")

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        if problem.env_id != DRIVING_ENV:
            return f"{cls.name} learns from driving logs of {DRIVING_ENV}; {problem.name} is another problem"
        return None

    # ------------------------------------------------------------------ Algorithm P4-1 on one data set
    def _ascent(self, stats: SampleCovariances, data: StepData | None, J_bar: np.ndarray, Qc, Rc,
                dt: float) -> AscentResult:
        """Algorithm P4-1 with the variant's likelihood and the priors (P4-12), from (Q^c, R^c)."""
        T = stats.count
        prior = Prior(Qc, Rc, J_bar, sigma_theta2(T, dt) if self.common_prior else None,
                      1.0 / T if self.structural_prior else None)
        if data is None and self.solver == "newton":
            return newton_ascent(ConstantGammaProblem(stats, J_bar, prior, q_set(), r_set(len(Rc))), Qc, Rc,
                                 max_iter=self.max_iter)
        if data is None:
            def objective(Q, R):
                return loglik_constant_gamma(Q, R, J_bar, stats) + prior.value(Q, R)

            def gradient(Q, R):
                return tuple(a + b for a, b in zip(grad_constant_gamma(Q, R, J_bar, stats), prior.gradient(Q, R)))
        else:
            def objective(Q, R):
                return loglik_time_varying(Q, R, data.J, stats, data.e) + prior.value(Q, R)

            def gradient(Q, R):
                return tuple(a + b for a, b in zip(grad_time_varying(Q, R, data.J, stats, data.e),
                                                   prior.gradient(Q, R)))
        # the Fisher metric of the likelihood alone: adding the priors' curvature (kappa) took
        # more iterations on 30 min of Task 2 (507 + 450 against 309 + 226)
        precondition = curvature_preconditioner(T) if self.metric == "fisher" else None
        return projected_gradient_ascent(objective, gradient, Qc, Rc, q_set(), r_set(len(Rc)), max_iter=self.max_iter,
                                         precondition=precondition)

    def _covariances(self, logs: list[DrivingLog], data: StepData, theta: Theta, *, reduced: bool) -> AscentResult:
        """Algorithm P4-1 on the step data of ``logs`` at ``theta`` (``step_data(logs, theta, reduced=reduced)``)."""
        stats = SampleCovariances.batch(data.u, data.v, data.w, data.e)
        n = 3 if reduced else 4
        return self._ascent(stats, data if self.variant == "I" else None, nominal_jacobian(logs[0], theta, reduced=reduced),
                            COMMON.Q, COMMON.R[:n, :n], logs[0].dt)

    # ------------------------------------------------------------------ Algorithm P4-4
    def _fit(self, problem: ProblemSpec, logs: list[DrivingLog], rng: np.random.Generator) -> FittedResult:
        dt = logs[0].dt
        for log in logs:
            requirements_of(log)
        T = sum(log.steps for log in logs)
        timings, diagnostics = {}, {"variant": self.variant, "samples": T}
        theta_c = COMMON.theta.array()
        if self.variant == "III":
            start = time.perf_counter()
            stats, J_bar = self._recursive_statistics(logs), nominal_jacobian(logs[0], COMMON.theta)
            timings["statistics"] = time.perf_counter() - start
            start = time.perf_counter()
            final = self._ascent(stats, None, J_bar, COMMON.Q, COMMON.R, dt)
            timings["covariances"] = time.perf_counter() - start
            theta, iterations = theta_c, [final.iterations]
            diagnostics["stored_numbers"] = stats.stored_numbers
            converged = final.converged
        else:
            sigma2 = sigma_theta2(T, dt)
            start = time.perf_counter()
            ax = np.concatenate([log.inputs[:, 0] for log in logs])
            ay = np.concatenate([log.requirement("a_y")[1:] for log in logs])
            try:
                s_p, n_p = comfort_parameters(ax, ay)                                      # line 1
                comfort_note = None
            except DataError as exc:       # too few or degenerate accelerations: the prior alone
                (s_p, n_p), comfort_note = theta_c[:2], str(exc)
            s, n_c = map_combination([s_p, n_p], theta_c[:2], sigma2)
            theta_1 = Theta(s, n_c, *theta_c[2:])
            timings["comfort"] = time.perf_counter() - start
            start = time.perf_counter()
            geometry = StepGeometry(logs)                   # the data pass's θ-independent part, for lines 2 and 4
            data_1 = geometry.step_data(theta_1, reduced=True)
            traffic_free = self._covariances(logs, data_1, theta_1, reduced=True)          # line 2
            timings["traffic_free"] = time.perf_counter() - start
            start = time.perf_counter()
            obstacle = self._obstacle_parameters(logs, data_1, traffic_free)               # line 3
            d_min, t_s = theta_c[2:] if obstacle is None else map_combination(obstacle[:2], theta_c[2:], sigma2)
            theta = np.array([s, n_c, d_min, t_s])
            timings["obstacle"] = time.perf_counter() - start
            start = time.perf_counter()
            final = self._covariances(logs, geometry.step_data(Theta(*theta)), Theta(*theta), reduced=False)  # line 4
            timings["covariances"] = time.perf_counter() - start
            iterations = [traffic_free.iterations, final.iterations]
            converged = traffic_free.converged and final.converged
            diagnostics["theta_personal"] = {"s": float(s_p), "n_c": float(n_p),
                                             **({} if obstacle is None else {"d_min": obstacle[0], "t_s": obstacle[1]})}
            if comfort_note is not None:
                diagnostics["theta_personal"]["comfort_error"] = comfort_note
        diagnostics.update(iterations=iterations, seconds=timings, log_posterior=final.value)
        params = {"Q": final.Q, "R": final.R, **{n: np.array(v) for n, v in zip(THETA_NAMES, theta)}}
        policy = PlannerPolicy(DriverParams(self.name, final.Q, final.R, Theta(*theta)), requirements_of(logs[0]),
                               seed=int(rng.integers(2 ** 31)))
        return FittedResult(self.name, problem, params, OPTIMAL if converged else INACCURATE, diagnostics=diagnostics,
                            policy=policy)

    def _obstacle_parameters(self, logs, data: StepData, traffic_free: AscentResult):
        """Algorithm P4-3 with the residuals :math:`u_k - K^r_ke^r_k` of the traffic-free model
        (``data``: the traffic-free step data of line 2)."""
        d = np.concatenate([log.context.separation[1:] if log.context.separation is not None
                            else np.full(log.steps, np.inf) for log in logs])
        if not np.isfinite(d).any():
            return None
        residual = data.u - kalman_mean(traffic_free.Q, traffic_free.R, data.J, data.e)
        v = np.concatenate([log.states[1:, 3] for log in logs])
        return obstacle_parameters(d, v, residual)

    @staticmethod
    def _recursive_statistics(logs: list[DrivingLog]) -> SampleCovariances:
        """Variant III: the statistics at θ^c in constant memory, each drive merged when it ends
        (:meth:`~.statistics.SampleCovariances.merge`, the recursion of one step unrolled over the drive)."""
        stats = None
        for log in logs:
            data = step_data([log], COMMON.theta)
            if stats is None:
                stats = SampleCovariances.empty(data.u.shape[1], data.e.shape[1])
            if data.count:
                stats.merge(SampleCovariances.batch(data.u, data.v, data.w, data.e))
        if stats is None or stats.count == 0:
            raise DataError("Variant III needs at least one step of driving")
        return stats


@dataclasses.dataclass
class KalmanInverseI(KalmanInverse):
    """Variant I: exact time-varying Γ_k."""

    name: ClassVar[str] = "kalman-inverse-i"
    variant: ClassVar[str] = "I"


@dataclasses.dataclass
class KalmanInverseII(KalmanInverse):
    """Variant II: constant Γ."""

    name: ClassVar[str] = "kalman-inverse-ii"
    variant: ClassVar[str] = "II"


@dataclasses.dataclass
class KalmanInverseIII(KalmanInverse):
    """Variant III: constant Γ, θ = θ^c, recursive statistics."""

    name: ClassVar[str] = "kalman-inverse-iii"
    variant: ClassVar[str] = "III"
