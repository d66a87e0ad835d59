"""Guided cost learning: maximum entropy IRL with adaptive importance sampling, registered as ``guided-cost``.

Finn, Levine & Abbeel, *Guided cost learning: deep inverse optimal control via policy
optimization*, ICML 2016 — reference [54] of thesis chapter IV, §2.2 "Guided sampling-based
approximation".

Math
----
The partition function of (8) is estimated by importance sampling from distributions
:math:`q_l \\propto \\exp(r_{\\theta_l})` built at the successive estimates :math:`\\theta_l`,

.. math::

    \\max_\\theta \\; \\sum_d \\Big[ r_\\theta(x_0, U) - \\log \\frac1N \\sum_{k=1}^{N} z_k
        \\exp\\big(r_\\theta(x_0, U^{(k)})\\big) \\Big], \\qquad
    z_k = \\Big(\\frac1L \\sum_{l=1}^{L} q_l(x_0, U^{(k)})\\Big)^{-1} ,                \\tag{11}

where the :math:`N` samples of a demonstration are pooled over all :math:`L` rounds so
far, so :math:`z_k` is the inverse density of the mixture of the samplers, each weighted
by its share of the samples (the "fusion" of [54]).  Each round (i) builds the samplers of
every demonstration's initial state at the current estimate, (ii) draws
``samples_per_iteration`` new input sequences from them, (iii) improves :math:`\\theta` on
(11) with the pooled samples.  As the estimate improves, so do the samplers and with them
the partition function estimate.

Samplers.  :math:`q_l` is the Laplace approximation of :math:`\\exp(r_{\\theta_l})`: a
Gaussian at the maximiser of :math:`r_{\\theta_l}(x_0, \\cdot)` (Newton's method, started at
the demonstration) with precision :math:`-\\nabla^2_U r_{\\theta_l}` there (eigenvalues
floored at ``1e-9`` of the largest, so it is a proper density).  For linear dynamics and a
quadratic reward it *is* :math:`\\exp(r_{\\theta_l})` normalised — the role the
linear-Gaussian policies fitted by trajectory optimisation play in [54].  Half of every
round's samples come instead from a Gaussian **at the demonstration** with the precision
:math:`-\\nabla^2_U r_{\\theta_l}` of the current reward there — the demonstrations' own
density in the sampling mixture of [54], which adds the demonstrations to the background
samples.  Without it the first rounds sample only around the maximiser of a poor
:math:`\\theta_0`, far from the demonstration (on the damped pendulum of
``tests/systems.py``, inputs of 2 around a swing-up with inputs of 28): the estimate of
:math:`Z` there says nothing about the neighbourhood of the demonstration, and (11) is
maximised by zero weight on :math:`u^2`, the feature the demonstration has most of, which is
the weight the spec's normalisation fixes.  The densities are evaluated exactly, so the
weights :math:`z_k` are correct whatever the samplers' accuracy.  Constraints are not part
of (11) (the thesis notes it): the samplers are unconstrained.

Rewards (``reward``):

* ``"linear"`` — :math:`r = -w^T\\phi` with the spec's features, :math:`w = \\beta\\theta` with
  the rationality :math:`\\beta` learned (:mod:`baselines.maxent`).  (11) is concave in
  :math:`w` for fixed samples, and step (iii) maximises it by projected Newton ascent inside a
  **trust region** where the importance weights are informative: a trial point at which the
  effective sample size :math:`(\\sum_k\\pi_k)^2/\\sum_k\\pi_k^2` of any demonstration drops below
  ``min_ess`` times its value at :math:`\\theta_l` is rejected (without it the maximiser of
  (11) on noise-free data runs off to infinite scale along any direction in which the
  demonstration beats all current samples), and so is rationality :math:`\\beta = 0`, where
  the normalised estimate does not exist: a few Newton steps on one round's samples are no
  evidence that the likelihood is maximal there.  Status ``"optimal"`` means that the last
  round's ascent converged and moved the normalised estimate and the scale by less than
  ``tol`` (relative); on noise-free data the scale keeps growing, so the status is
  ``"optimal_inaccurate"`` after ``n_iterations`` rounds.  If no round moves the estimate by
  more than ``tol`` (every step leaves the trust region), the fit fails: its estimate would
  be the random start.  ``theta`` is returned in spec order, normalised and admissible
  (:func:`baselines.maxent.maximise_admissible` in every round); ``plan(x0)`` solves the
  spec's forward problem.
* ``"neural"`` — the reward of [54]'s deep variant: :math:`r_\\psi(x_0, U) = -\\sum_k
  c_\\psi(z_k)` with a torch stage cost :math:`c_\\psi(z) = \\tfrac12\\|L z + W_2\\tanh(W_1 z +
  b_1) + b_2\\|^2` (non-negative, quadratic growth through the linear part :math:`L`, as the
  quadratic-form costs of [54]) of the stage input :math:`z_k = (x_k, u_k, u_{k-1}, k/T)`, so
  that costs on input increments are representable.  Step (iii) is ``gradient_steps`` Adam
  steps on minus (11) with weight decay, each on a minibatch of the pooled samples as in [54].
  The samplers' precision is the Gauss–Newton form
  :math:`J_z^T \\nabla^2 c\\, J_z` (exact for linear dynamics).  The result carries no
  ``theta``: it has the trained network (``result.reward_net``, a ``torch.nn.Module``) and
  **plans by optimising the learned reward**: ``plan(x0)`` maximises :math:`r_\\psi(x_0, U)`
  over the inputs within the spec's input bounds (projected Gauss–Newton ascent with exact
  gradients through the dynamics, from :math:`U = 0`).  Only input bounds are respected by
  that plan.

torch is imported only by the neural variant.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from ioc_envs import ProblemSpec, SolveError

from baselines.features import reward_derivatives, trajectory_features
from baselines.maxent import MaxEntEstimator, RewardScale, fitted_result, maximise_admissible, sampled_log_likelihood
from baselines.torch_threads import torch_threads
from methods.base import FAILED, INACCURATE, OPTIMAL, FittedResult
from methods.extras import require
from methods.projected_newton import maximise
from methods.validation import check, check_choice

__all__ = ["GuidedCost", "GaussianSampler", "SamplePool", "Reward", "LinearReward", "NeuralReward",
           "NeuralRewardResult"]

REWARDS = ("linear", "neural")


# ---------------------------------------------------------------------------- samplers
class GaussianSampler:
    """One Gaussian per demonstration, :math:`N(m_d, P_d^{-1})`, given by mean and precision.

    Parameters
    ----------
    mean : ndarray, shape (D, n)
    precision : ndarray, shape (D, n, n)
        Symmetric; eigenvalues are floored at ``floor`` times the largest.
    """

    def __init__(self, mean: np.ndarray, precision: np.ndarray, floor: float = 1e-9):
        evals, evecs = np.linalg.eigh(0.5 * (precision + precision.transpose(0, 2, 1)))
        top = evals.max(axis=1, keepdims=True)
        if not (top > 0).all():
            raise SolveError("sampler precision has no positive eigenvalue", "nonconvex")
        evals = np.maximum(evals, floor * top)
        self.mean = mean
        self._root = evecs / np.sqrt(evals)[:, None, :]        # covariance = root root^T
        self._whiten = evecs * np.sqrt(evals)[:, None, :]      # precision = whiten whiten^T
        n = mean.shape[1]
        self._log_norm = 0.5 * np.log(evals).sum(axis=1) - 0.5 * n * np.log(2 * np.pi)

    def sample(self, rng: np.random.Generator, k: int) -> np.ndarray:
        """``k`` draws per demonstration, shape (D, k, n)."""
        eps = rng.standard_normal((self.mean.shape[0], k, self.mean.shape[1]))
        return self.mean[:, None, :] + np.einsum("dij,dkj->dki", self._root, eps)

    def log_density(self, samples: np.ndarray) -> np.ndarray:
        """Log densities (D, N) of samples (D, N, n) under each demonstration's Gaussian."""
        white = np.einsum("dki,dij->dkj", samples - self.mean[:, None, :], self._whiten)
        return self._log_norm[:, None] - 0.5 * (white ** 2).sum(axis=2)


class SamplePool:
    """Samples of all rounds with their log densities under every sampler so far (fusion of (11)).

    The pooled samples are draws from the mixture :math:`\\sum_l (n_l/N) q_l` of the samplers,
    :math:`n_l` of them from :math:`q_l` (equal weights :math:`1/L` when every sampler drew
    equally many), whose inverse density is :math:`z_k`.
    """

    def __init__(self):
        self.samples: np.ndarray | None = None       # (D, N, n_v)
        self.log_q: np.ndarray | None = None         # (D, N, L)
        self.samplers: list[GaussianSampler] = []
        self.counts: list[int] = []

    def add(self, sampler: GaussianSampler, samples: np.ndarray) -> None:
        new_cols = [s.log_density(samples) for s in self.samplers] + [sampler.log_density(samples)]
        new_rows = np.stack(new_cols, axis=2)
        if self.samples is None:
            self.samples, self.log_q = samples, new_rows
        else:
            old = sampler.log_density(self.samples)[:, :, None]
            self.log_q = np.concatenate([np.concatenate([self.log_q, old], axis=2), new_rows], axis=1)
            self.samples = np.concatenate([self.samples, samples], axis=1)
        self.samplers.append(sampler)
        self.counts.append(samples.shape[1])

    def log_weights(self) -> np.ndarray:
        """:math:`\\log z_k - \\log N` (D, N): log of the mixture's inverse density over N."""
        N = self.log_q.shape[1]
        log_q = self.log_q + np.log(np.array(self.counts) / N)
        top = log_q.max(axis=2)
        log_mix = top + np.log(np.exp(log_q - top[:, :, None]).sum(axis=2))
        return -log_mix - np.log(N)


class Reward(abc.ABC):
    """A reward :math:`r(x_0, V)` with exact derivatives, and its Laplace sampler (the :math:`q_l` of (11))."""

    problem: ProblemSpec

    @abc.abstractmethod
    def derivatives(self, v: np.ndarray, x0: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Value, gradient and (an approximation of) the Hessian of :math:`r(x_0, \\cdot)` at ``v``."""

    def maximiser(self, x0: np.ndarray, start: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """:math:`\\arg\\max_V r(x_0, V)` within bounds, by projected Newton ascent from ``start``."""
        result = maximise(lambda v: self.derivatives(v, x0), start, lower, upper, tol=1e-12, max_iter=50)
        if result is None or not np.isfinite(result.y).all():
            raise SolveError("maximising the reward failed", "failed")
        return result.y

    def sampler(self, inputs: np.ndarray, x0s: np.ndarray) -> GaussianSampler:
        """Laplace approximation of :math:`\\exp(r(x_0,\\cdot))` at its maximiser, per demonstration."""
        free = np.full(inputs.shape[1], np.inf)
        modes = np.stack([self.maximiser(x0, v, -free, free) for v, x0 in zip(inputs, x0s)])
        return self.local_sampler(modes, x0s)

    def local_sampler(self, centres: np.ndarray, x0s: np.ndarray) -> GaussianSampler:
        """Gaussians at ``centres`` with the precision :math:`-\\nabla^2 r` there, per demonstration."""
        return GaussianSampler(centres, np.stack([-self.derivatives(m, x0)[2] for m, x0 in zip(centres, x0s)]))


class LinearReward(Reward):
    """:math:`r_w(x_0, V) = -w^T\\phi(x_0, V)` with the spec's features (exact Hessian)."""

    def __init__(self, problem: ProblemSpec, w: np.ndarray):
        self.problem, self.w = problem, w

    def derivatives(self, v, x0):
        phi, jac, hess = reward_derivatives(self.problem, v[None, :], x0[None, :])
        return -float(phi[0] @ self.w), -jac[0].T @ self.w, -np.tensordot(self.w, hess[0], 1)


# ---------------------------------------------------------------------------- neural reward
def _torch():
    import torch

    return torch


@functools.lru_cache(maxsize=1)
def _stage_cost_class():
    torch = _torch()

    class StageCost(torch.nn.Module):
        """:math:`c_\\psi(z) = \\tfrac12\\|Lz + W_2\\tanh(W_1 z + b_1) + b_2\\|^2`."""

        def __init__(self, n_z: int, hidden: int):
            super().__init__()
            self.linear = torch.nn.Linear(n_z, n_z, bias=False, dtype=torch.float64)
            self.hidden = torch.nn.Linear(n_z, hidden, dtype=torch.float64)
            self.out = torch.nn.Linear(hidden, n_z, dtype=torch.float64)

        def forward(self, z):
            f = self.linear(z) + self.out(torch.tanh(self.hidden(z)))
            return 0.5 * (f ** 2).sum(-1)

        def derivatives(self, z: np.ndarray):
            """Costs (T,), gradients (T, n_z) and exact Hessians (T, n_z, n_z) at stage inputs (T, n_z).

            With :math:`a = \\tanh(W_1z + b_1)` and :math:`f = Lz + W_2a + b_2`:
            :math:`J_f = L + W_2\\,\\text{diag}(1 - a^2)W_1`, :math:`\\nabla c = J_f^Tf`,
            :math:`\\nabla^2 c = J_f^TJ_f + W_1^T\\text{diag}\\big((W_2^Tf) \\odot (-2a(1 - a^2))\\big)W_1`
            (closed form, vectorised over the stages; far cheaper than autograd Hessians).
            """
            L, W1, b1 = (p.detach().numpy() for p in (self.linear.weight, self.hidden.weight, self.hidden.bias))
            W2, b2 = self.out.weight.detach().numpy(), self.out.bias.detach().numpy()
            a = np.tanh(z @ W1.T + b1)
            f = z @ L.T + a @ W2.T + b2
            J = L + np.einsum("mh,th,hn->tmn", W2, 1 - a ** 2, W1)
            curvature = (f @ W2) * (-2 * a * (1 - a ** 2))
            hess = np.einsum("tmi,tmj->tij", J, J) + np.einsum("hi,th,hj->tij", W1, curvature, W1)
            return 0.5 * (f ** 2).sum(-1), np.einsum("tmn,tm->tn", J, f), hess

    return StageCost


@functools.lru_cache(maxsize=32)
def _stage_input_functions(problem: ProblemSpec) -> tuple[ca.Function, ca.Function]:
    """(V, x0) -> z_0..z_{T-1} stacked (T*n_z), and the same with its Jacobian in V."""
    sym = problem.condensed.symbols
    V, x0 = sym["V"], sym["x0"]
    T, n_u = problem.horizon, problem.n_u
    U = ca.reshape(V, n_u, T).T
    x, rows = x0, []
    for k in range(T):
        u_prev = U[k - 1, :].T if k > 0 else ca.SX.zeros(n_u)
        rows.append(ca.vertcat(x, U[k, :].T, u_prev, k / T))
        x = problem.condensed.step(x, U[k, :].T)
    Z = ca.vertcat(*rows)
    return (ca.Function("z", [V, x0], [Z]), ca.Function("z_jac", [V, x0], [Z, ca.jacobian(Z, V)]))


class NeuralReward(Reward):
    """The learned reward :math:`r_\\psi(x_0, U) = -\\sum_k c_\\psi(z_k)` through the spec's dynamics.

    Parameters
    ----------
    problem : ProblemSpec
    net : torch.nn.Module
        Stage cost :math:`c_\\psi`, mapping (..., n_z) to (...).
    """

    def __init__(self, problem: ProblemSpec, net):
        self.problem, self.net = problem, net
        self.n_z = problem.n_x + 2 * problem.n_u + 1
        self._z, self._z_jac = _stage_input_functions(problem)

    def stage_inputs(self, inputs: np.ndarray, x0s: np.ndarray) -> np.ndarray:
        """Stage inputs (N, T, n_z) of N flattened input sequences (N, n_v)."""
        Z = np.asarray(self._z(inputs.T, x0s.T)).T
        return Z.reshape(len(inputs), self.problem.horizon, self.n_z)

    def derivatives(self, v: np.ndarray, x0: np.ndarray):
        """:math:`r_\\psi(x_0, V)`, its exact gradient in V and the Gauss–Newton form of its Hessian.

        Returns
        -------
        value : float
        gradient : ndarray, shape (n_v,)
            :math:`-J_z^T \\nabla c`, exact through the dynamics.
        hessian : ndarray, shape (n_v, n_v)
            :math:`-J_z^T \\nabla^2 c\\, J_z` (exact for linear dynamics).
        """
        Z, J = (np.asarray(a) for a in self._z_jac(v, x0))
        T, n = self.problem.horizon, self.n_z
        cost, grad_z, hess = self.net.derivatives(Z.reshape(T, n))
        J = J.reshape(T, n, -1)
        return -float(cost.sum()), -np.einsum("kai,ka->i", J, grad_z), -np.einsum("kai,kab,kbj->ij", J, hess, J)

    def plan(self, x0) -> np.ndarray:
        """Inputs (T, n_u) maximising the learned reward from ``x0`` within the input bounds."""
        x0 = np.asarray(x0, dtype=float).reshape(self.problem.n_x)
        lo, hi = self.problem.condensed.variable_bounds()
        v = self.maximiser(x0, np.zeros(len(lo)), lo, hi)
        return v.reshape(self.problem.horizon, self.problem.n_u)


@dataclasses.dataclass
class NeuralRewardResult(FittedResult):
    """Fitted result of the neural variant: no ``theta``; plans by optimising the learned reward.

    Attributes
    ----------
    reward : NeuralReward
        The learned reward; ``reward.net`` is the torch stage-cost network.
    """

    reward: Any = None

    @property
    def reward_net(self):
        """The trained torch stage-cost network :math:`c_\\psi`."""
        return self.reward.net

    def plan(self, x0) -> np.ndarray:
        if not self.ok:
            raise SolveError(f"{self.method} fit has status {self.status!r}; no plan", self.status)
        return self.reward.plan(x0)


# ---------------------------------------------------------------------------- estimator
@dataclasses.dataclass
class GuidedCost(MaxEntEstimator):
    """Guided cost learning [54]: (11) with adaptive importance sampling from exp(r) at the estimate
    and at the demonstrations.

    Parameters
    ----------
    reward : {"linear", "neural"}
        Linear in the spec's features, or a torch neural stage cost.
    n_iterations : int
        Sampling rounds L.
    samples_per_iteration : int
        New samples per demonstration and round: half (rounded up) from the sampler at the
        reward's maximiser, half from the one at the demonstration.
    min_ess : float
        Linear variant: trust region of each update, as a fraction of the effective sample
        size at the round's start.
    prior_weight : float
        Linear variant: Gauss prior on the reward weights (0 allowed).
    max_rationality : float
        Linear variant: cap of the scale :math:`\\beta`.
    tol : float
        Linear variant: stop when the normalised theta and the scale change by less (relative).
    hidden : int
        Neural variant: hidden units.
    learning_rate, gradient_steps, batch_size, weight_decay : float, int, int, float
        Neural variant: Adam steps per round, each on a uniform minibatch of ``batch_size``
        pooled samples per demonstration (the importance weights are rescaled accordingly).
    """

    name: ClassVar[str] = "guided-cost"
    reward: str = "linear"
    n_iterations: int = 40
    samples_per_iteration: int = 50
    min_ess: float = 0.2
    newton_steps: int = 3
    prior_weight: float = 0.0
    max_rationality: float = 1e12
    tol: float = 1e-8
    hidden: int = 32
    learning_rate: float = 1e-2
    gradient_steps: int = 25
    batch_size: int = 64
    weight_decay: float = 1e-4

    def __post_init__(self):
        check_choice(self.name, "reward", self.reward, REWARDS)
        if self.reward == "neural":
            require("deep", f"{self.name}'s neural reward", modules=("torch",))
        check(self.name, "positive integer", n_iterations=self.n_iterations, newton_steps=self.newton_steps,
              samples_per_iteration=self.samples_per_iteration, hidden=self.hidden,
              gradient_steps=self.gradient_steps, batch_size=self.batch_size)
        check(self.name, "positive", max_rationality=self.max_rationality, tol=self.tol,
              learning_rate=self.learning_rate)
        check(self.name, "fraction", min_ess=self.min_ess)
        check(self.name, "non-negative", prior_weight=self.prior_weight, weight_decay=self.weight_decay)

    def _fit(self, problem, demos, rng) -> FittedResult:
        inputs = np.stack([u.reshape(-1) for _, u in demos])
        x0s = np.stack([x[0] for x, _ in demos])
        if self.reward == "linear":
            result = self._fit_linear(problem, inputs, x0s, rng)
        else:
            with torch_threads(1):
                result = self._fit_neural(problem, inputs, x0s, rng)
        result.diagnostics["samples_per_demo"] = int(result.diagnostics.get("rounds", 0) * self.samples_per_iteration)
        return result

    def _draw(self, pool: SamplePool, reward: Reward, inputs, x0s, rng) -> np.ndarray:
        """One round's samples (D, samples_per_iteration, n_v): half (rounded up) from the sampler at
        the reward's maximiser, half from the one at the demonstrations; both join the pool.

        Raises
        ------
        SolveError
            If the reward has no maximiser or a sampler no positive curvature.
        """
        guided, local = reward.sampler(inputs, x0s), reward.local_sampler(inputs, x0s)
        n_local = self.samples_per_iteration // 2
        draws = [(guided, guided.sample(rng, self.samples_per_iteration - n_local))]
        if n_local:
            draws.append((local, local.sample(rng, n_local)))
        for sampler, new in draws:
            pool.add(sampler, new)
        return np.concatenate([new for _, new in draws], axis=1)

    # -------------------------------------------------------------------- linear reward
    def _fit_linear(self, problem, inputs, x0s, rng) -> FittedResult:
        scale = RewardScale(problem, self.max_rationality)
        c = problem.normalization.coefficients(problem.param_names)
        D, n_v = inputs.shape
        phi_demo = trajectory_features(problem, inputs, x0s)
        theta, beta = scale.initial_theta(rng), 1.0
        pool, phi_samples, result, change = SamplePool(), np.zeros((D, 0, problem.n_params)), None, np.inf
        moved = False
        for rounds in range(1, self.n_iterations + 1):
            try:
                new = self._draw(pool, LinearReward(problem, beta * theta), inputs, x0s, rng)
            except SolveError as exc:
                return FittedResult(self.name, problem, {}, FAILED, diagnostics={"error": str(exc), "rounds": rounds})
            new_phi = trajectory_features(problem, new.reshape(-1, n_v), np.repeat(x0s, new.shape[1], axis=0))
            phi_samples = np.concatenate([phi_samples, new_phi.reshape(D, -1, problem.n_params)], axis=1)
            log_weights = pool.log_weights()
            ess_start = sampled_log_likelihood(beta * theta, phi_demo, phi_samples, log_weights)[3]

            def objective(w):
                value, grad, hess, ess = sampled_log_likelihood(w, phi_demo, phi_samples, log_weights,
                                                                self.prior_weight)
                if (ess < self.min_ess * ess_start).any() or not c @ w > 0:
                    return None  # outside the importance weights' trust region, or beta = 0
                return value, grad, hess

            used, result = maximise_admissible(objective, theta, beta, scale, max_iter=self.newton_steps,
                                               max_backtracks=40)
            theta_old, beta_old = theta, beta
            theta, beta = used.theta(result.y), used.rationality(result.y)
            change = max(np.linalg.norm(theta - theta_old) / np.linalg.norm(theta_old), abs(beta - beta_old) / beta_old)
            moved = moved or change > self.tol
            if change <= self.tol and result.converged:
                break
        diagnostics = {"rounds": rounds, "last_change": float(change)}
        if not (moved or result.converged):
            diagnostics["error"] = ("no step of (11) stayed inside the trust region of the importance weights "
                                    "(min_ess): the estimate is the random start")
            return FittedResult(self.name, problem, {}, FAILED, diagnostics=diagnostics)
        fitted = fitted_result(self.name, problem, used, result, diagnostics)
        if fitted.ok:
            fitted.status = OPTIMAL if change <= self.tol and result.converged else INACCURATE
        return fitted

    # -------------------------------------------------------------------- neural reward
    def _fit_neural(self, problem, inputs, x0s, rng) -> FittedResult:
        torch = _torch()
        seed = int(rng.integers(2 ** 63 - 1))
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            net = _stage_cost_class()(problem.n_x + 2 * problem.n_u + 1, self.hidden)
        reward = NeuralReward(problem, net)
        optimiser = torch.optim.Adam(net.parameters(), lr=self.learning_rate, weight_decay=self.weight_decay)
        z_demo = torch.tensor(reward.stage_inputs(inputs, x0s))
        D = len(inputs)
        pool, z_samples, losses = SamplePool(), None, []
        for rounds in range(1, self.n_iterations + 1):
            try:
                new = self._draw(pool, reward, inputs, x0s, rng)
            except SolveError as exc:
                return NeuralRewardResult(self.name, problem, {}, FAILED, reward=reward,
                                          diagnostics={"error": str(exc), "rounds": rounds})
            z_new = reward.stage_inputs(new.reshape(-1, new.shape[2]), np.repeat(x0s, new.shape[1], axis=0))
            z_new = torch.tensor(z_new.reshape(D, new.shape[1], problem.horizon, -1))
            z_samples = z_new if z_samples is None else torch.cat([z_samples, z_new], dim=1)
            n_pool = z_samples.shape[1]
            batch = min(self.batch_size, n_pool)
            # log z_k - log(batch): a uniform minibatch of the pool estimates the same Z (as in [54])
            log_weights = torch.tensor(pool.log_weights() + np.log(n_pool) - np.log(batch))
            rows = torch.arange(D)[:, None]
            for _ in range(self.gradient_steps):
                idx = torch.from_numpy(np.argsort(rng.random((D, n_pool)), axis=1)[:, :batch])
                optimiser.zero_grad()
                r_demo = -net(z_demo).sum(-1)                                  # (D,)
                r_samples = -net(z_samples[rows, idx]).sum(-1)                 # (D, batch)
                loss = -(r_demo - torch.logsumexp(log_weights[rows, idx] + r_samples, dim=1)).sum()   # minus (11)
                loss.backward()
                optimiser.step()
            losses.append(float(loss.detach()))
            if not np.isfinite(losses[-1]):
                return NeuralRewardResult(self.name, problem, {}, FAILED, reward=reward,
                                          diagnostics={"error": "the loss (11) became non-finite", "rounds": rounds})
        return NeuralRewardResult(self.name, problem, {}, OPTIMAL, reward=reward,
                                  diagnostics={"rounds": rounds, "initial_loss": losses[0], "final_loss": losses[-1]})
