"""The gait-trainer plant of P3: a subject walked by the orthosis on the treadmill (MuJoCo).

One evaluation of a setting vector (Table P3-1) builds the subject's model
(:mod:`ioc_envs.envs.gait.mjcf`), places the legs on their reference posture with the lower
foot on the belt, and rolls out ``n_cycles`` gait cycles open loop (the orthosis' reference
trajectories :mod:`ioc_envs.envs.gait.orthosis`, the belt speed and the bodyweight support
are the controls) with :func:`mujoco.rollout.rollout`.  What the Lokomat measures — hip and
knee angle, interaction torque (the servo torque) and power (torque times joint rate) — is
recorded per step together with what a therapist sees (feet, pelvis, belt).  The gait index
of the left leg drives the segmentation (Figure P3-5).  Nothing here is a response surface:
slipping, dragging, clearance, buckling and bouncing follow from contact physics.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import TYPE_CHECKING

import numpy as np

from ioc_envs.envs.gait.anthropometry import Body
from ioc_envs.envs.gait.mjcf import CONTACT_RADIUS, FOOT_SITES, SERVO_JOINTS, Orthosis, mjcf
from ioc_envs.envs.gait.orthosis import cycle_period, references
from ioc_envs.envs.gait.settings import check_settings

if TYPE_CHECKING:
    import mujoco

__all__ = ["Walk", "GaitPlant", "GRAVITY"]

GRAVITY = 9.81


@dataclasses.dataclass(frozen=True)
class Walk:
    """The recorded steady-state gait cycles of one evaluation (noise-free signals).

    Attributes
    ----------
    phase : ndarray, shape (T,)
        Gait index of the left leg in [0, 1).
    cycle : ndarray of int, shape (T,)
        Index of the gait cycle of each sample (0 = first steady-state cycle).
    angle, rate, torque : ndarray, shape (T, 4)
        Joint angle [rad], rate [rad/s] and interaction torque [Nm] of (hip L, knee L, hip R, knee R).
    reference : ndarray, shape (T, 4)
        The orthosis' reference angles [rad].
    pelvis : ndarray, shape (T,)
        Pelvis height relative to upright standing [m].
    feet, feet_velocity : ndarray, shape (T, 4, 2)
        Position and velocity (x forward, z up) of heel L, toe L, heel R, toe R [m, m/s].
    belt_velocity : ndarray, shape (T,)
        Belt velocity [m/s] (negative: the belt runs backwards).
    dt : float
        Sampling time [s].
    """

    phase: np.ndarray
    cycle: np.ndarray
    angle: np.ndarray
    rate: np.ndarray
    torque: np.ndarray
    reference: np.ndarray
    pelvis: np.ndarray
    feet: np.ndarray
    feet_velocity: np.ndarray
    belt_velocity: np.ndarray
    dt: float

    @property
    def power(self) -> np.ndarray:
        """Joint power [W] delivered by the orthosis, torque times joint rate, (T, 4)."""
        return self.torque * self.rate

    @property
    def n_cycles(self) -> int:
        return int(self.cycle.max()) + 1

    def in_contact(self, tolerance: float = 0.004) -> np.ndarray:
        """Whether each of heel L, toe L, heel R, toe R touches the belt, (T, 4) bool."""
        return self.feet[:, :, 1] < CONTACT_RADIUS + tolerance


@dataclasses.dataclass(frozen=True)
class GaitPlant:
    """A subject's body in the gait trainer.

    Parameters
    ----------
    body : Body
        Height and weight (segments by Winter's table).
    orthosis : Orthosis
        Servo, foot lifter and frame parameters.
    strap : float
        Strap tightness in (0, 1] of the session (scales the servo gains).
    timestep : float
        Simulation step [s].
    """

    body: Body
    orthosis: Orthosis = Orthosis()
    strap: float = 1.0
    timestep: float = 0.004

    @functools.cached_property
    def model(self) -> mujoco.MjModel:
        import mujoco  # on first use: listing the gait tasks imports this module, not the engine

        return mujoco.MjModel.from_xml_string(mjcf(self.body, self.orthosis, strap=self.strap,
                                                  timestep=self.timestep))

    @functools.cached_property
    def _data(self) -> mujoco.MjData:
        import mujoco

        return mujoco.MjData(self.model)

    def _initial_state(self, settings: np.ndarray, q0: np.ndarray, dq0: np.ndarray) -> np.ndarray:
        """Full physics state: legs on the reference, the lower foot on the belt, belt at speed."""
        import mujoco

        m, d = self.model, self._data
        mujoco.mj_resetData(m, d)
        joint = {j: m.joint(j).qposadr[0] for j in (*SERVO_JOINTS, "pelvis_z", "belt")}
        for i, j in enumerate(SERVO_JOINTS):
            d.qpos[joint[j]], d.qvel[m.joint(j).dofadr[0]] = q0[i], dq0[i]
        mujoco.mj_kinematics(m, d)
        lowest = min(d.site(s).xpos[2] for s in FOOT_SITES)
        d.qpos[joint["pelvis_z"]] = CONTACT_RADIUS - lowest
        d.qvel[m.joint("belt").dofadr[0]] = -settings[4] / 3.6
        state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        return state

    def walk(self, settings, *, n_cycles: int = 15, transient: int = 3, sample_every: int = 2) -> Walk:
        """Walk the subject at ``settings`` and record the steady-state cycles.

        Parameters
        ----------
        settings : array_like, shape (7,)
            Table P3-1 settings (:mod:`ioc_envs.envs.gait.settings`).
        n_cycles : int
            Gait cycles simulated, the first ``transient`` of them discarded.
        transient : int
            Cycles until the gait is in steady state (P3 §4.2 waits about 15 s).
        sample_every : int
            Record every this many simulation steps.

        Raises
        ------
        DataError
            Settings outside Table P3-1.
        ConfigError
            Fewer than one steady-state cycle.
        """
        from ioc_envs.errors import ConfigError

        s = check_settings(settings)
        if not (isinstance(n_cycles, int) and isinstance(transient, int) and 0 <= transient < n_cycles):
            raise ConfigError(f"need integers 0 <= transient < n_cycles, got {transient}, {n_cycles}")
        period, dt = cycle_period(s[5]), self.timestep
        n_steps = int(np.ceil(n_cycles * period / dt))
        t = dt * np.arange(n_steps + 1)
        phi = (t / period) % 1.0
        q_ref, dq_ref = references(phi, s)
        o = self.orthosis
        lead = np.array([o.damping_ratio] * 4)          # kd / kp, the same for all servos
        control = np.empty((n_steps, 6))
        # the control of step k acts from t_k to t_{k+1}: reference at t_{k+1} (servo target at the step's end)
        control[:, :4] = q_ref[1:] + lead * dq_ref[1:]
        control[:, 4] = -s[4] / 3.6
        control[:, 5] = s[6] * GRAVITY
        state0 = self._initial_state(s, q_ref[0], dq_ref[0])
        from mujoco import rollout

        _, sensors = rollout.rollout(self.model, self._data, state0[None], control[None])
        sensors = sensors[0]
        keep = np.arange(0, n_steps, sample_every)
        time_after = t[1:][keep]
        steady = time_after >= transient * period
        keep, time_after = keep[steady], time_after[steady]
        x = sensors[keep]
        cycle = np.floor(time_after / period).astype(int) - transient
        return Walk(phase=phi[1:][keep], cycle=cycle - cycle.min(), angle=x[:, 0:4], rate=x[:, 4:8],
                    torque=x[:, 8:12], reference=q_ref[1:][keep], pelvis=x[:, 12] - 0.0,
                    feet=x[:, 14:26].reshape(-1, 4, 3)[:, :, [0, 2]],
                    feet_velocity=x[:, 26:38].reshape(-1, 4, 3)[:, :, [0, 2]], belt_velocity=x[:, 13],
                    dt=dt * sample_every)
