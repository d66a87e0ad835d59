"""A particle-filter motion planner with the requirements as artificial measurements (P4 §11).

The family the thesis validates with (Berntorp & Di Cairano, ACC 2016; Berntorp, Hoang & Di
Cairano, IEEE T-IV 2019; P4 Remark 1): motion planning as estimation, the requirements
:math:`y = (0, v_{\\text{nom}}, 0, 0)` treated as measurements of :math:`h_\\theta` (P4-4) and the
inputs as process noise.  Every 0.5 s step, from the current state :math:`x_{k-1}`:

1. N particles are propagated over a horizon of H steps with the proposal of the driver model,
   :math:`u_{j,i} = K_{j,i}e_{j,i} + \\sigma_{j,i}`, :math:`\\sigma_{j,i} \\sim \\mathcal N(0, \\Sigma_{j,i})`
   (P4-6, P4-8) at each particle's own state, the OVs moving at their known speeds;
2. each particle's log-weight adds the Gaussian likelihood of meeting the requirements,
   :math:`-\\tfrac12\\|y - h_\\theta(x_{j,i}, u_{j,i})\\|^2_{\\Gamma_{j,i}^{-1}}` (Remark 1), and the
   particles are resampled (systematic) when the effective sample size falls below N/2;
3. the planned input is the weighted mean of the first inputs of the surviving trajectories
   (Remark 1's :math:`u^N_k`, with weights of the whole horizon: the receding-horizon version).

The thesis states none of N, H or the resampling; here N = :data:`PARTICLES` = 64, H =
:data:`HORIZON` = 6 steps (3 s of look-ahead), systematic resampling at ESS < N/2, all
seeded by the caller's generator (``benchmarks/bench_driving_planner.py`` times them).  The
target lane is the driver rule's (:class:`~.drivers.KalmanDriver`), held over the horizon.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ioc_envs.envs.driving.drivers import DriverParams, KalmanDriver, kalman_factors
from ioc_envs.envs.driving.requirements import Requirements
from ioc_envs.envs.driving.traffic import Traffic

__all__ = ["ParticlePlanner", "PARTICLES", "HORIZON"]

PARTICLES, HORIZON = 64, 6


@dataclasses.dataclass
class ParticlePlanner:
    """Planner x: the particle filter above with the requirement parameters and Q, R of ``params``.

    Parameters
    ----------
    params : DriverParams
        Q, R and θ (a driver's, the common ones (P4-21) for Planner C, or a fit's).
    requirements : Requirements
    traffic : Traffic
        The OVs whose speeds the planner uses to predict them.
    particles, horizon : int
    """

    params: DriverParams
    requirements: Requirements
    traffic: Traffic = Traffic()
    particles: int = PARTICLES
    horizon: int = HORIZON

    def lane(self, x_pred: np.ndarray, current: int, obstacles: np.ndarray) -> int:
        return KalmanDriver(self.params, self.requirements).lane(x_pred, current, obstacles)

    def decide(self, x_prev: np.ndarray, lane: int, obstacles: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The planned input u_k from x_{k-1} (module docstring); ``obstacles`` are the OVs at step k."""
        req, p, n = self.requirements, self.params, self.particles
        vehicle, track = req.vehicle, req.track
        speeds = np.array([v.speed for v in self.traffic.vehicles]).reshape(-1)
        x = np.repeat(x_prev[None], n, axis=0)
        lanes = np.full(n, lane)
        logw, first = np.zeros(n), None
        for j in range(self.horizon):
            ovs = obstacles.copy()
            if len(speeds):
                ovs[:, 0] = np.mod(ovs[:, 0] + speeds * j * vehicle.dt, track.length)
            ovs = np.broadcast_to(ovs, (n,) + ovs.shape)
            x_pred, G = vehicle.f(x), vehicle.g(x)
            h, H, D = req.evaluate(p.theta, x_pred, np.zeros((n, 2)), lanes, ovs)
            Gamma, K, S = kalman_factors(H @ G + D, p.Q, p.R)
            noise = np.einsum("kab,kb->ka", S, rng.standard_normal((n, 2)))
            u = np.einsum("kab,kb->ka", K, req.targets - h) + noise
            x = x_pred + np.einsum("kab,kb->ka", G, u)
            miss = req.targets - req.evaluate(p.theta, x, u, lanes, ovs, jacobians=False)
            logw -= 0.5 * np.einsum("ka,ka->k", miss, np.linalg.solve(Gamma, miss[..., None])[..., 0])
            if first is None:
                first = u
            w = np.exp(logw - logw.max())
            w /= w.sum()
            if 1.0 / np.sum(w ** 2) < n / 2 and j < self.horizon - 1:
                index = np.searchsorted(np.cumsum(w), (rng.random() + np.arange(n)) / n).clip(0, n - 1)
                x, first, logw = x[index], first[index], np.zeros(n)
        w = np.exp(logw - logw.max())
        return (w / w.sum()) @ first
