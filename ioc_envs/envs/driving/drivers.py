"""The synthetic drivers of DrivingTrack-v0: the stochastic driver model (P4-6)–(P4-8) and a misspecified one.

**Stochastic driver model.**  From :math:`x_{k-1}`, with the prediction :math:`\\bar x_k =
f(x_{k-1})` (P4-3), :math:`G_k = g(x_{k-1})` and the linearisation
:math:`h_\\theta(x, u) \\approx h_\\theta(\\bar x_k, 0) + H_k(x - \\bar x_k) + D_k u` at
:math:`(\\bar x_k, 0)` (P4 §5.1 linearises at :math:`\\hat x_k`; we take the input-free prediction,
as §10.1 does for the structural prior, so that :math:`H_k, D_k` do not depend on the input
they produce),

.. math::

    e_k &= y_k - h_\\theta(f(x_{k-1}), 0),  \\qquad J_k = H_kG_k + D_k, \\\\
    \\Gamma_k &= J_k Q J_k^T + R, \\qquad K_k = Q J_k^T \\Gamma_k^{-1},            \\tag{P4-6d,e} \\\\
    u_k &= K_k e_k + \\sigma_k, \\qquad \\sigma_k \\sim \\mathcal N\\big(0, (I - K_kJ_k)Q\\big).  \\tag{P4-8}

The printed (P4-6f), :math:`\\Sigma_k = (I - K_kJ_k)\\Sigma_k`, is circular; the proof of
Lemma 1 (:math:`|\\Sigma_k| = |Q||I - K_kJ_k|`) gives :math:`\\Sigma_k = (I - K_kJ_k)Q`, the
posterior covariance of :math:`u_k` given :math:`e_k`, used here.

**Target lane** (Task 2; not part of (P4-8), which tracks the centerline of a given lane —
P4 leaves lateral decisions to the planner of [7]): before each step the driver keeps to the
right lane (0) while its obstacle requirement :math:`h^o` at :math:`\\bar x_k` is zero, and
otherwise targets the lane with the smaller :math:`h^o` (staying on ties).

**Ground truth.**  The five drivers of Table P4-3 (their Q, R, s, n_c, d_min, t_s; in P4
estimates from human data, here the true parameters of synthetic drivers) and the common
parameters (P4-21).

**Drivers 1, 2, 4 and 5 leave the model (issue 16 item 1: diagnosis, not yet fixed).**  On a
seeded 5 min drive of Task 1 (``rng = default_rng(0)``, 600 steps) their accelerations reach the
±6 m/s² limit of :data:`~.vehicle.INPUT_LIMITS` on 8.3 / 28.2 / 12.2 / 16.3 % of the steps
(driver 3: 0 %), and drivers 2 and 5 stall in a turn and roll backwards (minimum speed −4.7 and
−5.2 m/s).  Two causes, both of the assigned Table P4-3 values under (P4-8) as linearised here
(``tests/ioc_envs/envs/driving/test_drivers.py`` checks each):

1. *The acceleration noise.*  The comfort row is linearised at :math:`u = 0` (P4-6c), where
   :math:`\\partial h^c/\\partial a_x = 0`, so on the straight only the velocity row informs
   :math:`u_1`: :math:`\\Sigma_{11} = (1/q_{11} + T_s^2(R^{-1})_{vv})^{-1}`, standard deviation
   2.53 / 3.18 / 1.06 / 2.58 / 2.88 m/s² for drivers 1–5 (Table P4-3's :math:`q_{11}` of 13.6–30.3
   against driver 3's 1.37).  The zero-mean noise alone leaves the limits on 1.8 / 5.9 / 1.5e-6 /
   2.0 / 3.7 % of the steps — a floor no choice of preview point or targets removes.
2. *The mean input in the turns.*  Entering a turn, the centerline distance at the 10 m preview
   point grows by travelling further (the preview point leaves the curve), and the comfort row makes
   steering expensive (:math:`\\partial a_y/\\partial\\delta = v_x^2/L` against small
   :math:`r_{33}`), so the gain puts the correction into :math:`u_1` (prior variance
   :math:`q_{11}`): requests of −16 to −20 m/s², of which the centerline column of :math:`K_k`
   supplies 92–113 %; the velocity column then asks for the lost speed back (87–97 % of the
   requests above +6 m/s²).  Measured on the same drive with other preview distances (clipped
   share of drivers 1–5; minimum speed after 10 s): 5 m — all five stall (12–40 %); 15 m — 5.7 / 16.0
   / 0 / 7.0 / 8.8 %, none below 3.7 m/s; 20 m — 5.5 / 11.8 / 0 / 6.3 / 7.0 %, none below 4.4 m/s;
   30 m — 4.7 / 11.3 / 0 / 4.3 / 5.7 %.  A longer preview removes the stall but not the clipping.

Tried and measured, not adopted (same drive): P4 §5.1's own linearisation at :math:`\\hat x_k`
(at the mean input, iterated four times) does not reduce the noise — 8.2 / 23.5 / 0.7 / 16.8 /
19.7 % at 10 m, worse at 20 m; a 20 m preview with an acceleration limit of ±10 m/s² (about 1 g,
the friction limit; 6 m/s² is this suite's choice, not P4's) gives 0–0.5 / 2.0–3.7 / 0 / 0.2–0.5
/ 0.3–0.7 % on seeds 0–3, but driver 2 still stalls on seed 1 and Planner 3's speed on the 25 m
circle falls 6 km/h below the 100 m one (Table P4-5: 1.1 km/h); the traffic-free reduction of
(P4-19) (:math:`r_{i4} = 0`, so the inactive obstacle row no longer conditions the velocity
slack: its effective variance rises from :math:`r_{22} - r_{24}^2/r_{44}` to :math:`r_{22}`)
makes it worse, 13–36 % and a stall for each of drivers 1, 2, 4, 5 (seeds 0, 1).  :data:`~.requirements.PREVIEW`
and :data:`~.vehicle.INPUT_LIMITS` therefore stay at 10 m and 6 m/s².

**Misspecified driver** (:class:`PreviewDriver`): a human-like preview controller outside the
model class of (P4-8): pure-pursuit steering towards a point ``preview`` seconds ahead on the
target lane's centerline, a speed target limited by a lateral-acceleration budget on the
previewed curvature, a reaction lag (the mean of the commands of two consecutive steps) and Gaussian action noise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ioc_envs.envs.driving.requirements import Requirements, Theta
from ioc_envs.errors import ConfigError

__all__ = ["DriverParams", "DRIVERS", "COMMON", "KalmanDriver", "PreviewDriver", "kalman_gain", "kalman_factors",
           "driver_by_name"]


def _sym(upper: list[list[float]]) -> np.ndarray:
    """A symmetric matrix from the upper triangle printed in Table P4-3."""
    n = len(upper)
    M = np.zeros((n, n))
    for i, row in enumerate(upper):
        M[i, i:] = row
    return M + np.triu(M, 1).T


@dataclasses.dataclass(frozen=True, eq=False)
class DriverParams:
    """True parameters of a synthetic driver: Q (2x2), R (4x4) and θ (Table P4-3)."""

    name: str
    Q: np.ndarray
    R: np.ndarray
    theta: Theta

    def __post_init__(self):
        Q, R = np.array(self.Q, dtype=float), np.array(self.R, dtype=float)
        if Q.shape != (2, 2) or R.shape != (4, 4):
            raise ConfigError(f"driver {self.name}: Q must be 2x2 and R 4x4, got {Q.shape}, {R.shape}")
        for label, M in (("Q", Q), ("R", R)):
            if not np.allclose(M, M.T) or np.linalg.eigvalsh(M).min() <= 0:
                raise ConfigError(f"driver {self.name}: {label} must be symmetric positive definite")
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "R", R)

    def truth(self) -> dict[str, np.ndarray]:
        return {"Q": self.Q.copy(), "R": self.R.copy(), "theta": self.theta.array()}


#: Table P4-3, Drivers 1-5 (estimated with Variant II from 30 min in P4; ground truth here)
DRIVERS = {
    "driver1": DriverParams("driver1", np.diag([13.6, 0.0017]),
                            _sym([[0.085, 0, 0, 0], [13.1, -6.39, -11.4], [6.68, 5.29], [14.3]]),
                            Theta(2.71, 0.95, 7.32, 4.10)),
    "driver2": DriverParams("driver2", np.diag([30.3, 0.0009]),
                            _sym([[0.055, 0, 0, 0], [27.0, -5.31, -24.9], [2.69, 3.94], [28.8]]),
                            Theta(3.17, 0.89, 13.6, 7.00)),
    "driver3": DriverParams("driver3", np.diag([1.37, 0.0032]),
                            _sym([[0.257, 0, 0, 0], [1.63, -0.725, -0.214], [10.1, 0.0856], [1.54]]),
                            Theta(0.65, 0.9, 5.89, 3.21)),
    "driver4": DriverParams("driver4", np.diag([19.5, 0.0013]),
                            _sym([[0.066, 0, 0, 0], [19.0, -5.22, -17.5], [3.87, 3.78], [20.0]]),
                            Theta(1.92, 0.86, 8.52, 5.87)),
    "driver5": DriverParams("driver5", np.diag([23.7, 0.0010]),
                            _sym([[0.083, 0, 0, 0], [23.7, -4.06, -21.9], [1.79, 2.95], [25.3]]),
                            Theta(0.9, 0.81, 6.42, 6.35)),
}
#: the common parameters (P4-21), Variant III on all drivers pooled in P4
COMMON = DriverParams("common", np.diag([16.1, 0.0016]),
                      _sym([[0.105, 0, 0, 0], [16.2, -4.10, -14.7], [5.02, 4.38], [17.4]]), Theta(1, 1, 8, 5))


def _information(J: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:math:`Q^{1/2}`, and the eigenvectors V and eigenvalues λ ≥ 0 of
    :math:`B = Q^{1/2}J^TR^{-1}JQ^{1/2}`, so that :math:`\\Sigma = (Q^{-1} + J^TR^{-1}J)^{-1} =
    Q^{1/2}V(I + \\Lambda)^{-1}V^TQ^{1/2}` — a symmetric eigenproblem, well posed however large
    J grows (far off the road, where :func:`kalman_gain`'s inverse of
    :math:`Q^{-1} + J^TR^{-1}J` is singular in floating point)."""
    q, U = np.linalg.eigh(Q)
    Qh = (U * np.sqrt(q)) @ U.T
    Jt = np.swapaxes(J, -1, -2)
    B = Qh @ Jt @ np.linalg.solve(R, J) @ Qh
    lam, V = np.linalg.eigh(0.5 * (B + np.swapaxes(B, -1, -2)))
    return Qh, V, np.maximum(lam, 0.0)


def kalman_gain(J: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Γ_k, K_k (P4-6d,e) and Σ_k = (I - K_kJ_k)Q for J of shape (..., n_y, n_u).

    Σ_k and K_k are computed in information form, :math:`\\Sigma_k = (Q^{-1} + J_k^TR^{-1}J_k)^{-1}`
    and :math:`K_k = \\Sigma_kJ_k^TR^{-1}` — the same matrices (matrix inversion lemma) without
    the cancellation of :math:`Q - QJ^T\\Gamma^{-1}JQ` when :math:`JQJ^T \\gg R` (the steering
    row, :math:`\\partial a_y/\\partial\\delta = v_x^2/L`, makes it lose positive definiteness) —
    through the symmetric eigenproblem of :func:`_information`, :math:`\\Sigma_k =
    Q^{1/2}V(I + \\Lambda)^{-1}V^TQ^{1/2}`, so that a particle far off the road (huge
    :math:`J_k`, where the inverse of :math:`Q^{-1} + J^TR^{-1}J` is singular in floating point)
    gets a finite gain and a positive definite Σ_k instead of a ``LinAlgError``.
    """
    Gamma, K, S = kalman_factors(J, Q, R)
    Sigma = S @ np.swapaxes(S, -1, -2)
    return Gamma, K, 0.5 * (Sigma + np.swapaxes(Sigma, -1, -2))


def kalman_factors(J: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Γ_k, K_k and a square root :math:`S_k = Q^{1/2}V(I + \\Lambda)^{-1/2}` of
    :math:`\\Sigma_k = S_kS_k^T` (:func:`kalman_gain`), for drawing :math:`\\sigma_k = S_kz`,
    :math:`z \\sim \\mathcal N(0, I)` (P4-8) where a Cholesky factor of a nearly singular
    :math:`\\Sigma_k` fails."""
    Gamma = J @ Q @ np.swapaxes(J, -1, -2) + R
    RinvJ = np.linalg.solve(R, J)
    Qh, V, lam = _information(J, Q, R)
    S = (Qh @ V) / np.sqrt(1.0 + lam)[..., None, :]
    K = S @ (np.swapaxes(S, -1, -2) @ np.swapaxes(RinvJ, -1, -2))
    return Gamma, K, S


def _log_normal(x: np.ndarray, cov: np.ndarray) -> float:
    """:math:`\\log p(x|0, \\Sigma)` of one vector."""
    _, logdet = np.linalg.slogdet(cov)
    return float(-0.5 * (x @ np.linalg.solve(cov, x) + logdet + len(x) * math.log(2 * math.pi)))


def _log_input_likelihood(u: np.ndarray, e: np.ndarray, J: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    """:math:`\\log p(u|K e, \\Sigma)` of (P4-8) with :math:`\\Sigma = (Q^{-1} + J^TR^{-1}J)^{-1}` and
    :math:`K = \\Sigma J^TR^{-1}`, through the eigenproblem of :func:`_information`: the
    precision :math:`Q^{-1/2}V(I + \\Lambda)V^TQ^{-1/2}` and
    :math:`\\log\\det\\Sigma = \\log\\det Q - \\sum\\log(1 + \\lambda_i)` (finite for any J, unlike
    :func:`kalman_gain`'s inverse far off the road)."""
    Qh, V, lam = _information(J, Q, R)
    W = Qh @ V
    mean = (W / (1.0 + lam)) @ (W.T @ (J.T @ np.linalg.solve(R, e)))
    z = V.T @ np.linalg.solve(Qh, u - mean)
    logdet = np.linalg.slogdet(Q)[1] - np.log1p(lam).sum()
    return float(-0.5 * (z @ ((1.0 + lam) * z) + logdet + len(u) * math.log(2 * math.pi)))


@dataclasses.dataclass
class KalmanDriver:
    """The stochastic driver model (P4-6)–(P4-8) of one driver on one track."""

    params: DriverParams
    requirements: Requirements

    def lane(self, x_pred: np.ndarray, current: int, obstacles: np.ndarray) -> int:
        """Target lane for the step (module docstring)."""
        if obstacles.shape[0] == 0:
            return current
        zero = np.zeros((2, 2))
        h = self.requirements.evaluate(self.params.theta, np.stack([x_pred, x_pred]), zero, np.array([0, 1]),
                                       np.stack([obstacles, obstacles]), jacobians=False)[:, 3]
        if h[0] == 0.0:
            return 0
        return current if h[current] <= h[1 - current] else 1 - current

    def _linearised(self, x_prev: np.ndarray, lane: int, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The innovation :math:`e_k = y - h_\\theta(f(x_{k-1}), 0)` and :math:`J_k = H_kG_k + D_k`."""
        vehicle = self.requirements.vehicle
        x_pred, G = vehicle.f(x_prev), vehicle.g(x_prev)
        h, H, D = self.requirements.evaluate(self.params.theta, x_pred[None], np.zeros((1, 2)), np.array([lane]),
                                             obstacles[None])
        return self.requirements.targets - h[0], H[0] @ G + D[0]

    def posterior(self, x_prev: np.ndarray, lane: int, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean :math:`\\hat u_k = K_ke_k` and covariance :math:`\\Sigma_k` of the input (P4-6c, P4-8)."""
        e, J = self._linearised(x_prev, lane, obstacles)
        _, K, Sigma = kalman_gain(J, self.params.Q, self.params.R)
        return K @ e, Sigma

    def decide(self, x_prev: np.ndarray, lane: int, obstacles: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The input u_k of (P4-8) from x_{k-1} for the target lane and the OVs at step k."""
        mean, Sigma = self.posterior(x_prev, lane, obstacles)
        return mean + rng.multivariate_normal(np.zeros(2), Sigma, method="cholesky")

    def log_likelihood(self, x_prev: np.ndarray, u: np.ndarray, lane: int, obstacles: np.ndarray) -> float:
        """The step's term of (P4-11): :math:`\\log p(u_k|\\hat u_k, \\Sigma_k) + \\log p(v_k|0, R)`,
        with the slack :math:`v_k = y_k - h_\\theta(x_k, u_k)` at the state the input leads to
        (finite wherever the vehicle is: :func:`_log_input_likelihood`)."""
        p = self.params
        e, J = self._linearised(x_prev, lane, obstacles)
        x = self.requirements.vehicle.step(x_prev, u)
        h = self.requirements.evaluate(p.theta, x[None], u[None], np.array([lane]), obstacles[None],
                                       jacobians=False)[0]
        return _log_input_likelihood(u, e, J, p.Q, p.R) + _log_normal(self.requirements.targets - h, p.R)


@dataclasses.dataclass
class PreviewDriver:
    """The misspecified driver: pure pursuit with preview, a lateral-acceleration speed budget,
    one step of reaction delay and action noise (module docstring).

    Parameters
    ----------
    requirements : Requirements
    preview : float
        Look-ahead time of the pure-pursuit point (s).
    lateral_budget : float
        Lateral acceleration the driver accepts in curves (m/s²).
    speed_gain, steer_gain : float
        Proportional gains of the speed (1/s) and steering-angle (1/s) loops.
    noise : tuple of float
        Standard deviations of the acceleration (m/s²) and steering-rate (rad/s) noise.
    """

    requirements: Requirements
    preview: float = 3.0
    lateral_budget: float = 2.0
    speed_gain: float = 0.6
    steer_gain: float = 1.5
    noise: tuple[float, float] = (0.3, 0.01)
    _pending: np.ndarray | None = dataclasses.field(default=None, init=False, repr=False)

    def lane(self, x_pred: np.ndarray, current: int, obstacles: np.ndarray) -> int:
        """Keep right unless an OV is within the common safety distance ahead, then take the freer lane."""
        return KalmanDriver(COMMON, self.requirements).lane(x_pred, current, obstacles)

    def decide(self, x_prev: np.ndarray, lane: int, obstacles: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The mean of the commands decided at this and the previous step (a reaction lag of a
        quarter second on average; a full 0.5 s step of delay makes pure pursuit oscillate) plus
        action noise."""
        command = self.command(x_prev, lane)
        previous = command if self._pending is None else self._pending
        self._pending = command
        return 0.5 * (command + previous) + np.asarray(self.noise) * rng.standard_normal(2)

    def command(self, x: np.ndarray, lane: int) -> np.ndarray:
        """The noise-free input the driver decides at state ``x`` (applied one step later)."""
        track, L = self.requirements.track, self.requirements.vehicle.wheel_base
        frame = track.project(x[:2])
        ahead = frame.progress[0] + max(x[3], 1.0) * self.preview
        target, _ = track.point(ahead, track.lane_offset(lane))
        kappa = track.project(target).curvature[0]
        dx, dy = target[0] - x[:2]
        alpha = (math.atan2(dy, dx) - x[2] + math.pi) % (2 * math.pi) - math.pi
        distance = math.hypot(dx, dy)
        delta_ref = math.atan2(2 * L * math.sin(alpha), distance)
        v_ref = min(self.requirements.v_nom, math.sqrt(self.lateral_budget / kappa) if kappa > 0 else math.inf)
        return np.array([self.speed_gain * (v_ref - x[3]), self.steer_gain * (delta_ref - x[4])])


def driver_by_name(name: str) -> DriverParams:
    """The true parameters of ``"driver1"`` … ``"driver5"`` or ``"common"``.

    Raises
    ------
    ConfigError
        For another name.
    """
    if name == "common":
        return COMMON
    if name not in DRIVERS:
        raise ConfigError(f"unknown driver {name!r}; valid: {sorted(DRIVERS) + ['common', 'misspecified']}")
    return DRIVERS[name]
