"""Gymnasium registration of the ``ioc_envs/*`` environments, and what each declares up front.

``register_envs`` is the ``gymnasium.envs`` entry-point plugin declared in ``pyproject.toml``,
so ``gymnasium.make("ioc_envs/ConstrainedLQ-v0")`` works in a fresh process that never
imported this package.  Importing :mod:`ioc_envs` calls it too, which makes
``gymnasium.make("ioc_envs:ioc_envs/ConstrainedLQ-v0")`` work without the plugin.

Each env id is declared by an :class:`EnvInfo`: where its parameter dataclass and its
Gymnasium class live, and the facts of its problem spec under the default keyword arguments
that listings show (dimensions, horizon, parameter names, description, properties, the
constraints it states) and the data kinds it generates.  Reading them loads no env module and
builds no spec (building one compiles CasADi functions, seconds for some envs), so
``ioc-bench envs`` and ``ioc-bench tasks`` start fast; ``tests/ioc_envs/test_registration.py``
checks every declaration against the spec and the parameter class it describes.

This module is loaded while Gymnasium itself is still initialising, so it imports nothing
but the standard library and the registration module of Gymnasium (``gymnasium.register``
does not exist yet then).
"""

from __future__ import annotations

import dataclasses

from gymnasium.envs.registration import register, registry

__all__ = ["NAMESPACE", "ENVS", "EnvInfo", "register_envs"]

NAMESPACE = "ioc_envs"


@dataclasses.dataclass(frozen=True)
class EnvInfo:
    """The declaration of one env id (its spec's facts are those of the default keyword arguments).

    Attributes
    ----------
    id : str
        The env id with its namespace, e.g. ``"ioc_envs/Pendulum-v0"``.
    params, entry_point : str
        ``"module:attr"`` of the env's :class:`~ioc_envs.EnvParams` dataclass and of its
        Gymnasium env class.
    n_x, n_u, horizon : int
        ``spec.n_x``, ``spec.n_u``, ``spec.horizon``.
    param_names : tuple of str
        ``spec.param_names``.
    description : str
        ``spec.description``.
    properties : frozenset of str
        ``spec.properties`` (the problem classes estimators declare support for).
    constraints : tuple of str
        What the spec states, in words, from ``"input bounds"`` (finite ``spec.input_bounds``),
        ``"state bounds"`` and ``"stage constraints g(x, u) <= 0"``; empty if it states none.
    data_kinds : tuple of str
        ``EnvParams.data_kinds``, the data its synthetic humans generate.
    """

    id: str
    params: str
    entry_point: str
    n_x: int
    n_u: int
    horizon: int
    param_names: tuple[str, ...]
    description: str
    properties: frozenset[str]
    constraints: tuple[str, ...] = ()
    data_kinds: tuple[str, ...] = ("demonstrations",)


_BOX = frozenset({"box-constraints", "linear-constraints"})

_DECLARATIONS = (
    EnvInfo(f"{NAMESPACE}/ConstrainedLQ-v0", "ioc_envs.envs.constrained_lq:ConstrainedLQParams",
            "ioc_envs.envs.constrained_lq:ConstrainedLQEnv", n_x=2, n_u=1, horizon=11,
            param_names=("theta1", "theta2", "theta3", "theta4"),
            description="P2 §6.1 double integrator (linear), |u| <= 1, N = 10",
            properties=_BOX | {"linear-dynamics", "quadratic-cost"}, constraints=("input bounds",)),
    EnvInfo(f"{NAMESPACE}/DrivingTrack-v0", "ioc_envs.envs.driving_track:DrivingTrackParams",
            "ioc_envs.envs.driving_track:DrivingTrackEnv", n_x=5, n_u=2, horizon=1,
            param_names=("Qinv_11", "Qinv_22", "Rinv_11", "Rinv_22", "Rinv_23", "Rinv_33"),
            description="P4 single-track car on a two-lane track, driving logs",
            properties=_BOX | {"stage-cost"}, constraints=("input bounds",), data_kinds=("driving-log",)),
    EnvInfo(f"{NAMESPACE}/LQR-v0", "ioc_envs.envs.lqr:LQRParams", "ioc_envs.envs.lqr:LQREnv", n_x=2, n_u=1,
            horizon=40, param_names=("q1", "q2", "r1"),
            description="chapter IV §3.4 unconstrained LQR, n_x = 2, n_u = 1, diagonal Q, R",
            properties=_BOX | {"linear-dynamics", "quadratic-cost", "stage-cost"}),
    EnvInfo(f"{NAMESPACE}/Pendulum-v0", "ioc_envs.envs.pendulum:PendulumParams",
            "ioc_envs.envs.pendulum:PendulumEnv", n_x=2, n_u=1, horizon=200,
            param_names=("Q11", "Q12", "Q22", "r", "R"),
            description="P1 §3 pendulum, Ts = 0.01 s, stage cost x'Qx + r|u| + u^2",
            properties=_BOX | {"stage-cost"}),
    EnvInfo(f"{NAMESPACE}/GaitSettings-v0", "ioc_envs.envs.gait_settings:GaitSettingsParams",
            "ioc_envs.envs.gait_settings:GaitSettingsEnv", n_x=7, n_u=7, horizon=20,
            param_names=("q_hip_rom", "q_hip_offset", "q_knee_rom", "q_knee_offset", "q_speed", "q_orthosis_speed",
                         "q_bws"),
            description="gait trainer: 7 settings (Table P3-1) -> 48 gait features + therapist ratings (P3)",
            properties=frozenset({"linear-constraints", "linear-dynamics", "quadratic-cost", "stage-cost"}),
            constraints=("input bounds", "state bounds"), data_kinds=("ratings",)),
    EnvInfo(f"{NAMESPACE}/ManipulationChain-v0", "ioc_envs.envs.manipulation.chain_env:ManipulationChainParams",
            "ioc_envs.envs.manipulation.chain_env:ManipulationChainEnv", n_x=8, n_u=4, horizon=20,
            param_names=("Q11", "Q12", "Q22", "R11", "R12", "R13", "R14", "R22", "R23", "R24", "R33", "R34", "R44"),
            description="P1 §4 human arm + passive object, subject 1, Ts = 0.0185 s, stage cost "
                        "(Sx - y_s)'Q(Sx - y_s) + u'Ru, trace(R) = 1, velocity form",
            properties=_BOX | {"stage-cost"}),
)

#: env id -> its declaration
ENVS: dict[str, EnvInfo] = {info.id: info for info in _DECLARATIONS}


def register_envs() -> None:
    """Register every built-in env id (idempotent)."""
    for env_id, info in ENVS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=info.entry_point)
