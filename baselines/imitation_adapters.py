"""Deep imitation baselines — ``gail``, ``airl``, ``bc``, ``dagger`` from ``imitation`` 1.0.1.

These learn a *policy* from demonstrations instead of the parameters of an objective; the
thesis contrasts such methods with IOC (P4 §3.3: imitation learning "tends to replicate the
demonstrated motion plans", needs more data and gives no structure that generalises).  They
are wrapped behind the estimator interface so that the same evaluation code scores them:
``fit`` returns a :class:`PolicyResult` whose ``plan(x0)`` is the input sequence the learned
policy applies in closed loop from ``x0`` (so the P2-19 input error compares it with the
expert's plan), and whose ``policy`` is an SB3 policy for rollouts in the env.

Math
----
Demonstrations are observation-action pairs :math:`(s_k, a_k)` with the Markov observation
:math:`s_k = [x_k, u_{k-1}, k/T]` of the env (see :meth:`ioc_envs.ProblemSpec.observe`).

* **BC** (behavioural cloning, Pomerleau 1991): maximum likelihood of the demonstrated inputs
  under a Gaussian policy, :math:`\\max_\\pi \\sum_k \\log \\pi(a_k | s_k) + \\lambda H(\\pi)`.
  Supervised only: no env steps.
* **DAgger** (Ross, Gordon & Bagnell 2011): round i rolls out the mixture
  :math:`\\beta_i \\pi^* + (1 - \\beta_i)\\hat\\pi_i` in the env, labels every visited state
  with the expert's input :math:`\\pi^*(s)`, aggregates the data set and refits BC.  The
  expert :math:`\\pi^*` is exact mid-episode: the first input of the optimal plan of the
  *remaining* problem from :math:`(x_k, u_{k-1})` (:meth:`ioc_envs.Expert.act`), which the
  increment cost of ConstrainedLQ-v0 makes differ from restarting (P2-2) at :math:`x_k`.
* **GAIL** (Ho & Ermon 2016): a discriminator :math:`D(s,a)` separates expert from policy
  transitions, :math:`\\max_D E_E[\\log D] + E_\\pi[\\log(1 - D)]`, and the policy maximises
  the reward :math:`-\\log(1 - D(s,a))` with PPO.
* **AIRL** (Fu, Luo & Levine 2018): the discriminator has the form
  :math:`D = e^{f}/(e^{f} + \\pi(a|s))` with :math:`f(s,a,s') = g(s,a) + \\gamma h(s') - h(s)`;
  the policy maximises :math:`f - \\log\\pi`, and :math:`g` is the learned reward.

Design
------
* **Environment.** GAIL, AIRL and DAgger learn by interacting with the system.  They make
  it from the spec's ``env_id``/``env_kwargs`` (the registered env of the problem family,
  without the ground-truth keywords); a spec built by hand has none, and these estimators
  report ``UnsupportedProblemError``.  BC needs only the spaces, which a hand-built spec
  also defines, so BC fits any spec.  The env's own reward is never used: GAIL/AIRL replace
  it by the learned reward, BC/DAgger ignore it.  GAIL and AIRL learn with SB3's PPO inside
  the problem's input box, so they need finite input bounds in the spec: LQR-v0's spec has
  none (its env's wide action box is there for RL libraries, no constraint of the problem),
  so BC and DAgger fit it and GAIL and AIRL refuse it.
* **Env steps.** Every sub-env is wrapped in a step counter; ``data_used["env_steps"]`` is
  the number of transitions actually taken (PPO rounds its rollouts up to
  ``n_steps * n_envs``; DAgger finishes every started episode).
* **Expert for DAgger.** The interactive expert is data, not part of the problem family and
  not configuration: DAgger declares ``interactive = True`` and receives it in
  ``fit(spec, demos, oracle=ioc_envs.expert(env_id, **env_kwargs))`` (the runner passes the
  task's exact expert).
* **Results.** ``params`` is empty (no objective parameters); the learned reward of
  GAIL/AIRL (an ``imitation`` ``RewardNet``, GAIL's ``-log(1 - D)`` and AIRL's unshaped
  :math:`g`) is the attribute ``reward_net`` of the result (``diagnostics`` stays
  JSON-serialisable).
* **Seeding.** ``fit``'s seed draws one integer that seeds Python, NumPy and torch
  (``stable_baselines3.common.utils.set_random_seed``), PPO, the env resets and DAgger's
  mixing, so a seed reproduces the fit exactly.
"""

from __future__ import annotations

import abc
import contextlib
import dataclasses
import math
import tempfile
import warnings
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from methods.extras import require

try:  # the optional extra "deep": without it, an error that names the extra
    import datasets
    import torch as th
    from imitation.algorithms import bc as imitation_bc
    from imitation.algorithms import dagger as imitation_dagger
    from imitation.algorithms.adversarial.airl import AIRL as ImitationAIRL
    from imitation.algorithms.adversarial.gail import GAIL as ImitationGAIL
    from imitation.data import rollout
    from imitation.data import types as imitation_types
    from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
    from imitation.util import logger as imitation_logger
    from imitation.util.networks import RunningNorm, training
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import DummyVecEnv
except ModuleNotFoundError:
    require("deep", "the deep baselines (gail, airl, bc, dagger)")
    raise

from ioc_envs import ConfigError, DataError, ProblemSpec, SolveError, Trajectory, TrajectoryWithRew
from ioc_envs.data.trajectory import as_trajectory

from baselines.torch_threads import torch_threads
from methods.base import FAILED, OPTIMAL, Estimator, FittedResult
from methods.rollout import policy_rollout
from methods.validation import check

__all__ = ["AIRL", "BC", "DAgger", "ExpertPolicy", "GAIL", "PolicyResult", "policy_rollout", "to_imitation"]


# ---------------------------------------------------------------------------- results
@dataclasses.dataclass
class PolicyResult(FittedResult):
    """Result of a policy-learning estimator (``params`` is empty).

    Attributes
    ----------
    reward_net : imitation.rewards.reward_nets.RewardNet or None
        The learned reward of GAIL/AIRL (``reward_net.predict(obs, acts, next_obs, dones)``);
        None for BC and DAgger.
    """

    reward_net: Any = None

    def plan(self, x0) -> np.ndarray:
        """Inputs (T, n_u) the learned policy applies in closed loop from ``x0`` (its prediction).

        Raises
        ------
        SolveError
            If the fit failed.
        """
        if not self.ok:
            raise SolveError(f"{self.method} fit has status {self.status!r}; no policy", self.status)
        return policy_rollout(self.problem, self.policy, x0)[1]


# ---------------------------------------------------------------------------- env plumbing
class _CountSteps(gym.Wrapper):
    """Counts the transitions taken in the env (``data_used["env_steps"]``)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.steps = 0

    def step(self, action):
        self.steps += 1
        return self.env.step(action)


def _env_factory(problem: ProblemSpec):
    return lambda: _CountSteps(gym.make(problem.env_id, **dict(problem.env_kwargs)))


def _make_venv(problem: ProblemSpec, n_envs: int, seed: int) -> DummyVecEnv:
    venv = DummyVecEnv([_env_factory(problem)] * n_envs)
    if venv.observation_space.shape != (problem.obs_dim,) or venv.action_space.shape != (problem.n_u,):
        raise DataError(f"env {problem.env_id} has spaces {venv.observation_space}, {venv.action_space}, "
                        f"which do not match the spec {problem.name}")
    venv.seed(seed)
    return venv


def _env_steps(venv: DummyVecEnv) -> int:
    return int(sum(env.steps for env in venv.envs))


def _spaces(problem: ProblemSpec) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """Observation and action spaces: the env's if the spec has one, else from the spec."""
    if problem.env_id is not None:
        env = gym.make(problem.env_id, **dict(problem.env_kwargs))
        spaces = env.observation_space, env.action_space
        env.close()
        return spaces
    lo, hi = problem.input_bounds or (np.full(problem.n_u, -np.inf), np.full(problem.n_u, np.inf))
    return (gym.spaces.Box(-np.inf, np.inf, (problem.obs_dim,), dtype=np.float64),
            gym.spaces.Box(lo, hi, dtype=np.float64))


@contextlib.contextmanager
def _quiet(folder: str):
    """An ``imitation`` logger that prints nothing, without progress bars or logging warnings.

    DAgger stores its aggregated data with Hugging Face ``datasets`` (one progress bar and
    jsonpickle deprecation notice per trajectory), and BC's logger converts a loss tensor that
    requires grad to a float.
    """
    bars_were_on = not datasets.are_progress_bars_disabled()
    datasets.disable_progress_bars()
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Converting a tensor with requires_grad=True", UserWarning)
            warnings.filterwarnings("ignore", "keys will default to True in jsonpickle", DeprecationWarning)
            yield imitation_logger.configure(folder, format_strs=[])
    finally:
        if bars_were_on:
            datasets.enable_progress_bars()


class ExpertPolicy(BasePolicy):
    """An :class:`ioc_envs.Expert` as a deterministic SB3 policy (DAgger's oracle).

    ``predict`` evaluates :meth:`ioc_envs.Expert.act` in float64 on every observation row:
    the exact optimal input of the remaining problem.
    """

    def __init__(self, observation_space, action_space, expert):
        super().__init__(observation_space, action_space)
        self.expert = expert

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        obs = np.asarray(observation, dtype=float)
        actions = np.stack([self.expert.act(o) for o in obs.reshape(-1, obs.shape[-1])])
        return (actions if obs.ndim > 1 else actions[0]), state

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return th.as_tensor(self.predict(observation.cpu().numpy())[0])


# ---------------------------------------------------------------------------- shared base
@dataclasses.dataclass
class _ImitationEstimator(Estimator):
    """Common plumbing: support rule, seeding, threads, trajectories, result.

    ``net_arch`` are the hidden layers of the policy; ``torch_threads`` the intra-op threads
    of the fit (1 by default: the networks are tiny, and torch 2.13 spends ~15 ms in every
    ``logsigmoid`` call of GAIL's reward with 2 threads, 3 us with 1).
    """

    #: learns by interacting with the problem's env (GAIL, AIRL, DAgger)
    needs_env: ClassVar[bool] = True
    net_arch: tuple[int, ...] = (32, 32)
    torch_threads: int = 1

    def __post_init__(self):
        check(self.name, "positive integer", torch_threads=self.torch_threads)
        check(self.name, "layer widths", net_arch=self.net_arch)

    def fit(self, problem, data, *, seed=None, oracle=None):
        """:meth:`methods.Estimator.fit` with ``torch_threads`` torch threads."""
        with torch_threads(self.torch_threads):
            return super().fit(problem, data, seed=seed, oracle=oracle)

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        if cls.needs_env and problem.env_id is None:
            return (f"{cls.name} learns by interacting with the problem's Gymnasium env, and {problem.name} "
                    "was built by hand without one; use the spec of a registered env (ioc_envs.spec(...))")
        return super().unsupported_reason(problem)

    @staticmethod
    def _seed(rng: np.random.Generator) -> int:
        seed = int(rng.integers(2**31 - 1))
        set_random_seed(seed)  # Python, NumPy and torch
        return seed

    def _result(self, problem, policy, env_steps: int, diagnostics: dict, reward_net=None) -> PolicyResult:
        return PolicyResult(self.name, problem, {}, OPTIMAL, diagnostics=diagnostics,
                            data_used={"env_steps": int(env_steps)}, policy=policy, reward_net=reward_net)


def to_imitation(traj: Trajectory) -> imitation_types.Trajectory:
    """The ``imitation`` trajectory (with rewards if ``traj`` has them) of an ``ioc_envs`` trajectory.

    ``ioc_envs`` has its own torch-free :class:`~ioc_envs.data.trajectory.Trajectory` with the
    fields of ``imitation``'s; the algorithms of ``imitation`` test for their own class, so
    demonstrations are converted here, at the boundary of the deep baselines.
    """
    traj = as_trajectory(traj)
    fields = dict(obs=traj.obs, acts=traj.acts, infos=traj.infos, terminal=traj.terminal)
    if isinstance(traj, TrajectoryWithRew):
        return imitation_types.TrajectoryWithRew(**fields, rews=traj.rews)
    return imitation_types.Trajectory(**fields)


def _trajectories(problem: ProblemSpec, demos) -> list[imitation_types.Trajectory]:
    """``imitation`` trajectories of the validated ``(states, inputs)`` pairs of a fit."""
    return [to_imitation(problem.trajectory(states, inputs)) for states, inputs in demos]


@dataclasses.dataclass
class _Supervised(_ImitationEstimator):
    """The BC learner of BC and DAgger: a Gaussian MLP policy fitted by maximum likelihood."""

    batch_size: int = 32
    learning_rate: float = 3e-3
    ent_weight: float = 1e-3
    l2_weight: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        check(self.name, "positive integer", batch_size=self.batch_size)
        check(self.name, "positive", learning_rate=self.learning_rate)
        check(self.name, "non-negative", ent_weight=self.ent_weight, l2_weight=self.l2_weight)

    def _bc_trainer(self, observation_space, action_space, batch_size: int, seed: int, logger, demonstrations=None):
        policy = ActorCriticPolicy(observation_space, action_space, lambda _: self.learning_rate,
                                   net_arch=list(self.net_arch))
        return imitation_bc.BC(observation_space=observation_space, action_space=action_space,
                               rng=np.random.default_rng(seed), policy=policy, demonstrations=demonstrations,
                               batch_size=batch_size, optimizer_kwargs={"lr": self.learning_rate},
                               ent_weight=self.ent_weight, l2_weight=self.l2_weight, custom_logger=logger)


# ---------------------------------------------------------------------------- BC
@dataclasses.dataclass
class BC(_Supervised):
    """Behavioural cloning (``imitation`` BC): maximum likelihood of the demonstrated inputs.

    Parameters
    ----------
    n_epochs : int
        Passes over the demonstrated transitions.
    batch_size : int
        Minibatch size (capped at the number of transitions).
    learning_rate : float
        Adam step size.
    ent_weight, l2_weight : float
        Entropy bonus and L2 penalty of the BC loss.
    net_arch : tuple of int
        Hidden layers of the policy (and value) MLP.
    torch_threads : int
        Torch intra-op threads during the fit (restored afterwards).
    """

    name: ClassVar[str] = "bc"
    needs_env: ClassVar[bool] = False
    exact_horizon: ClassVar[bool] = False
    n_epochs: int = 400

    def __post_init__(self):
        super().__post_init__()
        check(self.name, "positive integer", n_epochs=self.n_epochs)

    def _fit(self, problem, demos, rng) -> PolicyResult:
        seed = self._seed(rng)
        transitions = rollout.flatten_trajectories(_trajectories(problem, demos))
        batch = min(self.batch_size, len(transitions))
        with tempfile.TemporaryDirectory() as tmp, _quiet(tmp) as logger:
            trainer = self._bc_trainer(*_spaces(problem), batch, seed, logger, transitions)
            trainer.train(n_epochs=self.n_epochs, progress_bar=False, log_interval=10**9)
        return self._result(problem, trainer.policy, 0, {"batch_size": batch, "epochs": self.n_epochs})


# ---------------------------------------------------------------------------- DAgger
@dataclasses.dataclass
class DAgger(_Supervised):
    """DAgger (``imitation`` SimpleDAggerTrainer) with the exact expert as the interactive oracle.

    The demonstrator it queries is ``fit``'s ``oracle`` (``ioc_envs.expert(env_id, **env_kwargs)``).

    Parameters
    ----------
    rounds : int
        Data-aggregation rounds (each: rollouts, expert labels, BC refit).
    episodes_per_round : int
        Episodes rolled out per round (rounded up to a multiple of ``n_envs``).
    beta_rampdown_rounds : int
        beta_i = max(0, 1 - i / beta_rampdown_rounds): probability of executing the expert's
        input in round i (1 in round 0).
    n_envs : int
        Parallel envs of the rollouts.
    bc_batches_per_round : int
        BC gradient steps on the aggregated data after every round (warm-started, so the
        cost of a round does not grow with the data).
    batch_size, learning_rate, ent_weight, l2_weight, net_arch, torch_threads
        As for :class:`BC`.
    """

    name: ClassVar[str] = "dagger"
    interactive: ClassVar[bool] = True
    rounds: int = 5
    episodes_per_round: int = 8
    beta_rampdown_rounds: int = 3
    n_envs: int = 4
    bc_batches_per_round: int = 300

    def __post_init__(self):
        super().__post_init__()
        check(self.name, "positive integer", rounds=self.rounds, episodes_per_round=self.episodes_per_round,
              beta_rampdown_rounds=self.beta_rampdown_rounds, n_envs=self.n_envs,
              bc_batches_per_round=self.bc_batches_per_round)

    def _fit(self, problem, demos, rng, oracle) -> PolicyResult:
        if not _same_plant(getattr(oracle, "problem", None), problem):
            raise DataError(f"dagger: the oracle is for {getattr(oracle.problem, 'name', None)!r}, "
                            f"not for {problem.name!r} (another env, horizon or dynamics)")
        seed = self._seed(rng)
        venv = _make_venv(problem, self.n_envs, seed)
        batch = min(self.batch_size, sum(len(u) for _, u in demos))
        expert_policy = ExpertPolicy(venv.observation_space, venv.action_space, oracle)
        episodes = math.ceil(self.episodes_per_round / self.n_envs) * self.n_envs
        per_round = episodes * problem.horizon
        with tempfile.TemporaryDirectory() as tmp, _quiet(tmp) as logger:
            trainer = imitation_dagger.SimpleDAggerTrainer(
                venv=venv, scratch_dir=tmp, expert_policy=expert_policy, rng=np.random.default_rng(seed),
                expert_trajs=_trajectories(problem, demos), custom_logger=logger,
                beta_schedule=imitation_dagger.LinearBetaSchedule(self.beta_rampdown_rounds),
                bc_trainer=self._bc_trainer(venv.observation_space, venv.action_space, batch, seed, logger))
            try:
                trainer.train(self.rounds * per_round, rollout_round_min_episodes=episodes,
                              rollout_round_min_timesteps=per_round,
                              bc_train_kwargs={"n_batches": self.bc_batches_per_round, "progress_bar": False,
                                               "log_rollouts_venv": None, "log_interval": 10**9})
            except SolveError as exc:  # the expert could not solve a remaining problem
                return PolicyResult(self.name, problem, {}, exc.status, diagnostics={"error": str(exc)},
                                    data_used={"env_steps": _env_steps(venv)})
        return self._result(problem, trainer.policy, _env_steps(venv),
                            {"rounds": trainer.round_num, "batch_size": batch})


def _same_plant(theirs, problem: ProblemSpec, draws: int = 5) -> bool:
    """Whether an oracle's problem is ``problem``'s env with the same dimensions and dynamics
    (its spec may state more than the family, e.g. the pendulum expert's torque bound)."""
    if not isinstance(theirs, ProblemSpec) or theirs.env_id != problem.env_id:
        return False
    if (theirs.n_x, theirs.n_u, theirs.horizon, theirs.obs_dim) != (problem.n_x, problem.n_u, problem.horizon,
                                                                     problem.obs_dim):
        return False
    rng = np.random.default_rng(0)
    points = [(rng.standard_normal(problem.n_x), rng.standard_normal(problem.n_u)) for _ in range(draws)]
    return all(np.allclose(theirs.step(x, u), problem.step(x, u), rtol=1e-12, atol=1e-12) for x, u in points)


# ---------------------------------------------------------------------------- GAIL / AIRL
@dataclasses.dataclass
class _Adversarial(_ImitationEstimator):
    """Shared configuration and loop of GAIL and AIRL (PPO generator, discriminator rounds).

    Parameters
    ----------
    total_timesteps : int
        Env-step budget of the generator; ``total_timesteps // (n_steps * n_envs)`` rounds.
    n_envs, n_steps : int
        PPO rollout: ``n_steps`` per env and round.
    batch_size, n_epochs, learning_rate, gamma, gae_lambda, ent_coef
        PPO hyper-parameters.
    net_arch : tuple of int
        Hidden layers of the PPO policy and value MLPs.
    torch_threads : int
        Torch intra-op threads during the fit (restored afterwards).
    demo_batch_size : int
        Expert (and as many generator) samples per discriminator update (capped at the number
        of demonstrated transitions and at the generator's rollout size).
    n_disc_updates_per_round : int
        Discriminator steps per round.
    disc_learning_rate : float
        Adam step size of the discriminator.
    reward_hidden : tuple of int
        Hidden layers of the reward MLP.
    """

    total_timesteps: int = 8192
    n_envs: int = 4
    n_steps: int = 128
    batch_size: int = 64
    n_epochs: int = 10
    learning_rate: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    demo_batch_size: int = 64
    n_disc_updates_per_round: int = 4
    disc_learning_rate: float = 1e-3
    reward_hidden: tuple[int, ...] = (32, 32)

    trainer_class: ClassVar[type]

    def __post_init__(self):
        super().__post_init__()
        check(self.name, "positive integer", total_timesteps=self.total_timesteps, n_envs=self.n_envs,
              n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
              demo_batch_size=self.demo_batch_size, n_disc_updates_per_round=self.n_disc_updates_per_round)
        check(self.name, "positive", learning_rate=self.learning_rate, disc_learning_rate=self.disc_learning_rate)
        check(self.name, "non-negative", ent_coef=self.ent_coef)
        check(self.name, "unit interval", gamma=self.gamma, gae_lambda=self.gae_lambda)
        check(self.name, "layer widths", reward_hidden=self.reward_hidden)
        rollout_size = self.n_steps * self.n_envs
        if self.total_timesteps < rollout_size:
            raise ConfigError(f"{self.name}: total_timesteps={self.total_timesteps} is less than one PPO rollout "
                              f"(n_steps * n_envs = {rollout_size})")
        if rollout_size % self.batch_size:
            raise ConfigError(f"{self.name}: batch_size={self.batch_size} must divide n_steps * n_envs = "
                              f"{rollout_size}")

    @classmethod
    def unsupported_reason(cls, problem: ProblemSpec) -> str | None:
        bounds = problem.input_bounds
        if bounds is None or not (np.isfinite(bounds[0]).all() and np.isfinite(bounds[1]).all()):
            return (f"{cls.name}'s PPO learner (stable-baselines3) needs finite input bounds in the spec; "
                    f"{problem.name} has {bounds}")
        return super().unsupported_reason(problem)

    @abc.abstractmethod
    def _reward_net(self, venv):
        """The reward (GAIL: discriminator logit) network of the method."""

    def _fit(self, problem, demos, rng) -> PolicyResult:
        seed = self._seed(rng)
        venv = _make_venv(problem, self.n_envs, seed)
        rollout_size = self.n_steps * self.n_envs
        demo_batch = min(self.demo_batch_size, sum(len(u) for _, u in demos), rollout_size)
        learner = PPO("MlpPolicy", venv, n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
                      learning_rate=self.learning_rate, gamma=self.gamma, gae_lambda=self.gae_lambda,
                      ent_coef=self.ent_coef, policy_kwargs={"net_arch": list(self.net_arch)}, seed=seed,
                      device="cpu")
        with tempfile.TemporaryDirectory() as tmp, _quiet(tmp) as logger:
            trainer = self.trainer_class(
                demonstrations=_trajectories(problem, demos), demo_batch_size=demo_batch, venv=venv,
                gen_algo=learner, reward_net=self._reward_net(venv), gen_train_timesteps=rollout_size,
                n_disc_updates_per_round=self.n_disc_updates_per_round, log_dir=tmp,
                disc_opt_kwargs={"lr": self.disc_learning_rate}, custom_logger=logger)
            rounds, stats = self.total_timesteps // rollout_size, {}
            for _ in range(rounds):  # alternate generator (PPO) and discriminator updates
                trainer.train_gen(rollout_size)
                with training(trainer.reward_train):
                    for _ in range(self.n_disc_updates_per_round):
                        stats = trainer.train_disc()
        diagnostics = {"rounds": rounds, "demo_batch_size": demo_batch,
                       "disc_loss": stats["disc_loss"], "disc_acc": stats["disc_acc"]}
        if not np.isfinite(diagnostics["disc_loss"]):
            return PolicyResult(self.name, problem, {}, FAILED, diagnostics=diagnostics,
                                data_used={"env_steps": _env_steps(venv)})
        return self._result(problem, learner.policy, _env_steps(venv), diagnostics, trainer.reward_test)


@dataclasses.dataclass
class GAIL(_Adversarial):
    """GAIL (``imitation`` GAIL, PPO generator): the policy maximises -log(1 - D(s, a)).

    See :class:`_Adversarial` for the parameters; ``reward_net`` of the result is the
    discriminator's reward ``-log(1 - D)``.
    """

    name: ClassVar[str] = "gail"
    trainer_class: ClassVar[type] = ImitationGAIL

    def _reward_net(self, venv):
        return BasicRewardNet(venv.observation_space, venv.action_space, hid_sizes=self.reward_hidden,
                              normalize_input_layer=RunningNorm)


@dataclasses.dataclass
class AIRL(_Adversarial):
    """AIRL (``imitation`` AIRL, PPO generator): shaped reward g(s,a) + gamma h(s') - h(s).

    See :class:`_Adversarial` for the parameters; ``reward_net`` of the result is the
    unshaped learned reward g.
    """

    name: ClassVar[str] = "airl"
    trainer_class: ClassVar[type] = ImitationAIRL

    def _reward_net(self, venv):
        return BasicShapedRewardNet(venv.observation_space, venv.action_space, reward_hid_sizes=self.reward_hidden,
                                    potential_hid_sizes=self.reward_hidden, discount_factor=self.gamma,
                                    normalize_input_layer=RunningNorm)
