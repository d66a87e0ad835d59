"""Gymnasium registration of the ``ioc_envs/*`` environments.

``register_envs`` is the ``gymnasium.envs`` entry-point plugin declared in ``pyproject.toml``,
so ``gymnasium.make("ioc_envs/ConstrainedLQ-v0")`` works in a fresh process that never
imported this package.  Importing :mod:`ioc_envs` calls it too, which makes
``gymnasium.make("ioc_envs:ioc_envs/ConstrainedLQ-v0")`` work without the plugin.

This module is loaded while Gymnasium itself is still initialising, so it imports nothing
but the registration module of Gymnasium (``gymnasium.register`` does not exist yet then).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

__all__ = ["NAMESPACE", "ENVS", "register_envs"]

NAMESPACE = "ioc_envs"

#: env id -> (parameter dataclass, Gymnasium entry point), both as "module:attr" strings.
ENVS: dict[str, tuple[str, str]] = {
    f"{NAMESPACE}/ConstrainedLQ-v0": ("ioc_envs.envs.constrained_lq:ConstrainedLQParams",
                                      "ioc_envs.envs.constrained_lq:ConstrainedLQEnv"),
    f"{NAMESPACE}/DrivingTrack-v0": ("ioc_envs.envs.driving_track:DrivingTrackParams",
                                     "ioc_envs.envs.driving_track:DrivingTrackEnv"),
    f"{NAMESPACE}/LQR-v0": ("ioc_envs.envs.lqr:LQRParams", "ioc_envs.envs.lqr:LQREnv"),
    f"{NAMESPACE}/Pendulum-v0": ("ioc_envs.envs.pendulum:PendulumParams", "ioc_envs.envs.pendulum:PendulumEnv"),
    f"{NAMESPACE}/GaitSettings-v0": ("ioc_envs.envs.gait_settings:GaitSettingsParams",
                                     "ioc_envs.envs.gait_settings:GaitSettingsEnv"),
    f"{NAMESPACE}/ManipulationChain-v0": ("ioc_envs.envs.manipulation.chain_env:ManipulationChainParams",
                                          "ioc_envs.envs.manipulation.chain_env:ManipulationChainEnv"),
}


def register_envs() -> None:
    """Register every built-in env id (idempotent)."""
    for env_id, (_, entry_point) in ENVS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point)
