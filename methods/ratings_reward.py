"""``ratings-reward``: a controller learned from human ratings (P3 §3-§4).

**Reward models (P3-3, P3-5).**  For each rated phase j (HS, MS, TO, SW) a quadratic reward

.. math::

    r_j(x_j) = \\tfrac12 x_j^T W_j x_j + w_j^T x_j + b_j, \\qquad W_j = W_j^T \\prec 0,

of the phase's features :math:`x_j` (z-scored on the training data, P3 §3) is fitted to the
integer ratings :math:`r_i \\in 1..S` by the convex program (P3-5): the S-1 classification
boundaries :math:`r^l(x) = r(x) - l - 0.5` (P3-5d, P3-5e) separate the ratings with hinge
losses :math:`\\xi_i^l \\ge 0`, :math:`y_i^l r^l(x_i) \\ge 1 - \\xi_i^l` (P3-5b, P3-5c), with the
L1 regularisation :math:`\\lambda_1(\\|W\\|_1 + \\|w\\|_1)` (P3-5a).  The strict inequality
(P3-5f) is imposed with a margin, :math:`W_j \\preceq -\\varepsilon I` (``margin``), a
semidefinite constraint solved by Clarabel (SCS if Clarabel fails).  S = 3 uses the ratings
as they are; S = 2 (``scale=2``) the good/bad reduction of P3 §5.

**Steady-state model (P3-7).**  :math:`s \\approx M x + m` on the stacked features
:math:`x = [x_{HS}; x_{MS}; x_{TO}; x_{SW}]` and the settings normalised to [0, 1] by the
problem's state bounds (Table P3-1's ranges for GaitSettings-v0), by L1-regularised least
squares with weight :math:`\\lambda_2`.

**Control law (P3-6) and setting selection (P3 §4.4).**

.. math::

    \\Delta s = M\\big(\\alpha(W x + w) + x\\big) + m - s,
    \\qquad k^* = \\arg\\max_k |\\Delta s^k|

with the block-diagonal :math:`W` and stacked :math:`w` of the four phases and normalised
settings (so :math:`\\Delta s^k` is already divided by the range of setting k); the adaptation
is setting :math:`k^*` by one step in the direction of :math:`\\Delta s^{k^*}`, and the
adaptation stops when :math:`|\\Delta s^{k^*}| \\le \\beta`.  The thesis states neither
:math:`\\alpha, \\beta` nor :math:`\\lambda_1, \\lambda_2`; the defaults here (``alpha`` = 0.5,
``beta`` = 0.05, about the normalised step of a knee setting, ``lam_reward`` = 0.1,
``lam_steady`` = 40) were chosen on the training subjects' ratings of GaitSettings-v0 (Case 1
of Table P3-5 in sample; a small ``lam_steady`` gives a near-least-squares M whose rows mix
many correlated features, and M(Wx + w) then points at speed and support only).

The result's ``policy`` is this control law on the observations of ``GaitSettings-v0``
(48 features, then the 7 normalised settings) and returns its discrete action (0 = stop,
2k+1 = setting k up, 2k+2 = setting k down).  ``features="kinematic"`` (the default here)
keeps only the angle features (x2-x4, x8-x10 of Table P3-3, Remark 7); ``features="all"`` uses
all 48 as the thesis' main model does.  On GaitSettings-v0 the torque and power features
scale with each subject's weight, and with them the fitted W hardly curves (its largest
eigenvalues sit at the margin) and the closed loop oscillates between speed and support
(measured: no physiological gait within 20 adaptations from 8 of 9 scenarios on test-05),
while the kinematic model reaches one in 8 of 17 trials on test-03 and test-05.
``concave=False`` drops (P3-5f): the same
quadratic reward with any symmetric W, the baseline of issue 15 item 5.

**Why the closed loop falls short on GaitSettings-v0** (measured; ``python -m
benchmarks.bench_gait_closed_loop --stopping`` reproduces the trials).  The fixed point of
(P3-6), :math:`\\Delta s = 0`, is one point per feature vector for the whole population, while
each synthetic subject's physiological settings carry an individual deviation (s.d. one step
of Table P3-1 per setting, :mod:`ioc_envs.envs.gait.subjects`) that no feature reveals and
the therapists rate against the subject's own walk.  Measured:

* the 26 subjects' physiological settings spread by a normalised s.d. of 0.114, 0.074,
  0.098, 0.126, 0.043, 0.080, 0.070 (the seven settings) — above ``beta`` = 0.05 in six —
  and their physiological walks by 0.4-0.8 tolerances (s.d.; 1.4-3.5 range) per descriptor
  of the therapists, so no population reward (P3-5) peaks at every subject's gait;
* at the physiological settings of held-out training subjects (4 folds of 4 subjects) the
  stopping rule never fires: :math:`\\max_k|\\Delta s^k|` has median 0.158 (quartiles 0.144,
  0.182), against 0.225 at the 31 deviated sets of Table P3-2; at the training subjects'
  own physiological settings (in sample) the steady-state residual :math:`|Mx + m - s|` is
  0.044, 0.039, 0.044, 0.116, 0.051, 0.076, 0.069 per setting (knee offset, orthosis speed
  and support are hardly visible in the angle features) and the gradient term
  :math:`|\\alpha M(Wx + w)|` 0.112 for the hip range of motion (the rest < 0.05);
* in the trials on test-03, test-05 and test-08 (26 trials, every scenario the plant
  produces; ``eval.gait_trials``), a physiological gait is reached in 12 (0.46, APT 5.6);
  continued past it until the controller stops (a second run, therapists drawn by the env:
  0.42 reached), it stops in 85 % of the trials, at a physiological gait in 8 %; there
  ``alpha`` = 0.1 reaches 0.19 (it stops early), 1.5 reaches 0.42 (stops in 46 %, never at
  a physiological gait), ``beta`` = 0.02 0.46 (stops in 12 %, never at a physiological
  gait), all 48 features 0.42.  Without (P3-5f) 0.46; the therapists'
  heuristic rules 0.65 (APT 4.8), Bayesian optimisation of the rating sum 0.38 (APT 13.7, 74
  ratings per trial against 37 of the controller), random adaptation 0.15;
* with the subjects' individual deviations set to zero (physiological settings from the body
  alone; the collection, fit and trials redone), the stopping rule fires at the physiological
  settings of 4 of the 10 test subjects (:math:`\\max_k|\\Delta s^k|` 0.038-0.144) and the
  trials on test-03, -05, -08 reach a physiological gait in 17 of 27 (0.63, APT 3.2).  The
  rest is the body dependence the angle features do not show: at the physiological settings
  of the others the controller asks for less bodyweight support (30 % of the body weight, in
  kg, Table P3-1) or a smaller knee offset.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import cvxpy as cp
import numpy as np

from ioc_envs import ConfigError, DataError, ProblemSpec, Ratings
from ioc_envs.data import kinds as data_kinds
from methods.base import FAILED, INACCURATE, INADMISSIBLE, OPTIMAL, Estimator, FittedResult

__all__ = ["RatingsReward", "RatingsPolicy", "KINEMATIC"]

#: indices of the kinematic features within a phase's 12 (Table P3-3: hip and knee angle min, max, range)
KINEMATIC = (1, 2, 3, 7, 8, 9)
_SOLVERS = (("CLARABEL", {}), ("SCS", {"eps": 1e-7, "max_iters": 20000}))


def _solve(problem: cp.Problem) -> str:
    """Solve with Clarabel, then (unless optimal) SCS at a tight tolerance; the best cvxpy status reached."""
    best, solution = "solver_error", None
    for solver, options in _SOLVERS:
        try:
            problem.solve(solver=solver, **options)
        except cp.error.SolverError:
            continue
        if problem.status == "optimal":
            return "optimal"
        if problem.status == "optimal_inaccurate" and solution is None:
            best, solution = problem.status, [v.value for v in problem.variables()]
    if solution is not None:
        for v, value in zip(problem.variables(), solution):
            v.value = value
    return best


def fit_reward(x: np.ndarray, ratings: np.ndarray, scale: int, lam: float, margin: float | None):
    """The reward model of one phase by (P3-5).

    Parameters
    ----------
    x : ndarray (N, n)
        Normalised features of the phase.
    ratings : ndarray of int (N,)
        Ratings in 1..scale.
    scale : int
        S.
    lam : float
        :math:`\\lambda_1`.
    margin : float or None
        :math:`\\varepsilon` of :math:`W \\preceq -\\varepsilon I`; None drops (P3-5f) (any symmetric W).

    Returns
    -------
    W, w, b, status
    """
    n_samples, n = x.shape
    W, w, b = cp.Variable((n, n), symmetric=True), cp.Variable(n), cp.Variable()
    outer = np.einsum("ij,ik->ijk", x, x).reshape(n_samples, n * n)
    reward = 0.5 * outer @ cp.vec(W, order="C") + x @ w + b            # r(x_i), (P3-3)
    slack, constraints = [], [] if margin is None else [W << -margin * np.eye(n)]   # (P3-5f) with a margin
    for level in range(1, scale):
        y = np.where(ratings > level + 0.5, 1.0, -1.0)
        xi = cp.Variable(n_samples, nonneg=True)                         # (P3-5c)
        constraints.append(cp.multiply(y, reward - level - 0.5) >= 1 - xi)   # (P3-5b, d, e)
        slack.append(cp.sum(xi))
    objective = cp.Minimize(sum(slack) + lam * (cp.sum(cp.abs(W)) + cp.norm1(w)))   # (P3-5a)
    status = _solve(cp.Problem(objective, constraints))
    if W.value is None:
        return None, None, None, status
    return 0.5 * (W.value + W.value.T), np.asarray(w.value), float(b.value), status


def fit_steady_state(x: np.ndarray, s: np.ndarray, lam: float):
    """The steady-state model :math:`s \\approx Mx + m` by (P3-7); returns M (n_s, n), m (n_s,), status."""
    M, m = cp.Variable((s.shape[1], x.shape[1])), cp.Variable(s.shape[1])
    residual = s - x @ M.T - np.ones((len(x), 1)) @ cp.reshape(m, (1, s.shape[1]), order="C")
    objective = cp.Minimize(cp.sum_squares(residual) + lam * (cp.sum(cp.abs(M)) + cp.norm1(m)))
    status = _solve(cp.Problem(objective))
    if M.value is None:
        return None, None, status
    return np.asarray(M.value), np.asarray(m.value), status


@dataclasses.dataclass
class RatingsPolicy:
    """The control law (P3-6) with the setting selection and stopping rule of P3 §4.4.

    Parameters
    ----------
    W, w : list of ndarray
        The phases' reward Hessians and gradients (normalised feature coordinates).
    M, m : ndarray
        The steady-state model on normalised features and settings.
    mean, std : ndarray
        Feature normalisation (on all 48 raw features).
    columns : ndarray of int
        The raw feature columns the models use, phase after phase.
    alpha, beta : float
    """

    W: list
    w: list
    M: np.ndarray
    m: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    columns: np.ndarray
    alpha: float
    beta: float

    def adaptation(self, features, settings) -> np.ndarray:
        """:math:`\\Delta s` (P3-6), normalised, for raw features (n_f,) and normalised settings (n_s,)."""
        x = ((np.asarray(features, dtype=float) - self.mean) / self.std)[self.columns]
        blocks = np.split(x, len(self.W))
        gradient = np.concatenate([W @ xj + w for W, w, xj in zip(self.W, self.w, blocks)])   # Wx + w
        return self.M @ (self.alpha * gradient + x) + self.m - np.asarray(settings, dtype=float)

    def action(self, features, settings) -> int:
        """The discrete adaptation: 0 (stop) if :math:`\\max_k |\\Delta s^k| \\le \\beta`, else
        ``2k+1`` / ``2k+2`` for setting :math:`k^*` up / down."""
        ds = self.adaptation(features, settings)
        k = int(np.argmax(np.abs(ds)))
        if abs(ds[k]) <= self.beta:
            return 0
        return 2 * k + 1 if ds[k] > 0 else 2 * k + 2

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3-style: the action for an observation ``[features, normalised settings]`` (or a batch)."""
        obs = np.asarray(obs, dtype=float)
        n_s = self.M.shape[0]
        if obs.ndim == 1:
            return np.int64(self.action(obs[:-n_s], obs[-n_s:])), state
        return np.array([self.action(o[:-n_s], o[-n_s:]) for o in obs], dtype=np.int64), state


@dataclasses.dataclass
class RatingsReward(Estimator):
    """Quadratic rewards per phase from ratings with W < 0 (P3-5), steady-state model (P3-7), control law (P3-6)."""

    name: ClassVar[str] = "ratings-reward"
    data_kind: ClassVar[str] = data_kinds.RATINGS
    exact_horizon: ClassVar[bool] = False

    scale: int = 2
    lam_reward: float = 0.1
    lam_steady: float = 40.0
    margin: float = 1e-3
    alpha: float = 0.5
    beta: float = 0.05
    features: str = "kinematic"
    concave: bool = True

    def __post_init__(self):
        if self.scale not in (2, 3):
            raise ConfigError(f"ratings-reward: scale must be 2 (good/bad) or 3 (P3 §5), got {self.scale!r}")
        if self.features not in ("all", "kinematic"):
            raise ConfigError(f"ratings-reward: features must be 'all' or 'kinematic', got {self.features!r}")
        for name in ("lam_reward", "lam_steady", "margin", "alpha", "beta"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ConfigError(f"ratings-reward: {name} must be a positive number, got {value!r}")

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        if problem.state_bounds is None or problem.input_bounds is None or problem.n_u != problem.n_x \
                or not (np.isfinite(problem.state_bounds[0]).all() and np.isfinite(problem.state_bounds[1]).all()):
            return (f"{cls.name} adapts settings by steps: it needs a problem whose state is the settings "
                    f"(finite state bounds = their ranges) and whose inputs are their changes (n_u = n_x, input "
                    f"bounds = the steps), as GaitSettings-v0; {problem.name} has n_x = {problem.n_x}, "
                    f"n_u = {problem.n_u}, state bounds {'set' if problem.state_bounds is not None else 'none'}")
        return None

    def _fit(self, problem: ProblemSpec, ratings: Ratings, rng: np.random.Generator) -> FittedResult:
        if ratings.settings is None or ratings.settings.shape[1] != problem.n_x:
            raise DataError(f"{self.name}: the ratings must carry the settings of {problem.name} "
                            f"({problem.n_x} columns) for the steady-state model (P3-7)")
        n_phases = len(ratings.phases)
        if ratings.n_features % n_phases:
            raise DataError(f"{self.name}: {ratings.n_features} features do not split into the {n_phases} phases")
        if ratings.scale < self.scale:
            raise DataError(f"{self.name}: scale {self.scale} needs ratings on 1..{self.scale}, got 1..{ratings.scale}")
        data = ratings.binary() if self.scale == 2 and ratings.scale != 2 else ratings
        per_phase = ratings.n_features // n_phases
        keep = np.arange(per_phase) if self.features == "all" else np.array(KINEMATIC)
        if keep.max() >= per_phase:
            raise DataError(f"{self.name}: kinematic features need Table P3-3's 12 features per phase")
        columns = np.concatenate([j * per_phase + keep for j in range(n_phases)])
        mean, std = ratings.features.mean(axis=0), ratings.features.std(axis=0)
        std = np.where(std > 0, std, 1.0)
        x = (ratings.features - mean) / std
        lo, hi = problem.state_bounds
        s = (ratings.settings - lo) / (hi - lo)
        params, statuses, eigen = {}, [], {}
        Ws, ws = [], []
        for j, phase in enumerate(ratings.phases):
            W, w, b, status = fit_reward(x[:, j * per_phase + keep], data.labels[:, j], data.scale,
                                         self.lam_reward, self.margin if self.concave else None)
            statuses.append(status)
            if W is None:
                return FittedResult(self.name, problem, {}, FAILED,
                                    diagnostics={"error": f"reward program of {phase}: {status}"})
            params.update({f"W_{phase}": W, f"w_{phase}": w, f"b_{phase}": np.array(b)})
            eigen[phase] = float(np.linalg.eigvalsh(W).max())
            Ws.append(W)
            ws.append(w)
        M, m, status = fit_steady_state(x[:, columns], s, self.lam_steady)
        statuses.append(status)
        if M is None:
            return FittedResult(self.name, problem, params, FAILED, diagnostics={"error": f"steady-state: {status}"})
        params.update({"M": M, "m": m, "feature_mean": mean, "feature_std": std, "columns": columns})
        result_status = OPTIMAL if all(st == "optimal" for st in statuses) else INACCURATE
        diagnostics = {"solver_status": statuses, "max_eigenvalue": eigen, "scale": data.scale,
                       "n_features": int(len(columns))}
        if self.concave and max(eigen.values()) > -0.5 * self.margin:
            result_status = INADMISSIBLE
            diagnostics["error"] = f"{self.name}: W not negative definite to the margin: {eigen}"
        policy = RatingsPolicy(Ws, ws, M, m, mean, std, columns, self.alpha, self.beta)
        return FittedResult(self.name, problem, params, result_status, diagnostics=diagnostics, policy=policy)

