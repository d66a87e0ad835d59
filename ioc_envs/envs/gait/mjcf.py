"""The MJCF model of a subject in the gait trainer, generated from the subject's body.

A sagittal two-leg model (pelvis, thighs, shanks, feet; segments of
:mod:`ioc_envs.envs.gait.anthropometry`) in MuJoCo:

* the pelvis carries head, arms and trunk and is held by the frame: no horizontal motion and
  no rotation, a vertical slide with the frame's travel and damping;
* the orthosis drives hip and knee of both legs by stiff position servos (guidance 100 %):
  joint torque :math:`\\tau = k_p(q_{ref} - q) + k_d(\\dot q_{ref} - \\dot q)`, an affine MuJoCo
  actuator whose control is :math:`q_{ref} + (k_d / k_p) \\dot q_{ref}`; the strap tightness
  scales both gains;
* the ankles are passive with the foot lifters' spring towards dorsiflexion;
* heel and toe of each foot are spheres in contact with the treadmill belt (friction 0.8), a
  long box on a slide joint driven at the belt speed by a stiff velocity actuator;
* the bodyweight support is a vertical force on the pelvis (a motor on its slide).

Legs do not collide with each other (sagittal model).  Flexion is positive at hip and knee,
dorsiflexion at the ankle.
"""

from __future__ import annotations

import dataclasses

from ioc_envs.envs.gait.anthropometry import Body

__all__ = ["Orthosis", "mjcf", "SERVO_JOINTS", "FOOT_SITES", "CONTACT_RADIUS"]

SERVO_JOINTS = ("hip_L", "knee_L", "hip_R", "knee_R")
FOOT_SITES = ("heel_L", "toe_L", "heel_R", "toe_R")
#: radius [m] of the heel and toe contact spheres
CONTACT_RADIUS = 0.015


@dataclasses.dataclass(frozen=True)
class Orthosis:
    """Mechanical parameters of the orthosis and the frame.

    Parameters
    ----------
    hip_kp, knee_kp : float
        Servo stiffness [Nm/rad] at full strap tightness.
    damping_ratio : float
        Servo damping :math:`k_d = ` ``damping_ratio`` :math:`\\cdot k_p` [Nm s/rad].
    ankle_stiffness, ankle_damping : float
        Foot lifter spring [Nm/rad] and damping [Nm s/rad].
    ankle_rest : float
        Dorsiflexion [deg] the foot lifters hold the unloaded foot at.
    frame_damping : float
        Damping [N s/m] of the pelvis' vertical travel.
    frame_travel : (float, float)
        Travel [m] of the pelvis below and above its standing height.
    friction : float
        Foot-belt friction coefficient.
    """

    hip_kp: float = 1500.0
    knee_kp: float = 1200.0
    damping_ratio: float = 0.04
    ankle_stiffness: float = 150.0
    ankle_damping: float = 1.0
    ankle_rest: float = 10.0
    frame_damping: float = 400.0
    frame_travel: tuple[float, float] = (0.25, 0.06)
    friction: float = 0.8


def _inertial(seg, axis_down: bool = True) -> str:
    z = -seg.com if axis_down else 0.0
    i = max(seg.inertia, 1e-5)
    return f'<inertial pos="0 0 {z:.5f}" mass="{seg.mass:.5f}" diaginertia="{i:.6f} {i:.6f} {i:.6f}"/>'


def _leg(body: Body, side: str, y: float, o: Orthosis) -> str:
    th, sh, ft = body.segment("thigh"), body.segment("shank"), body.segment("foot")
    ah, r = body.ankle_height, CONTACT_RADIUS
    heel, toe = -0.25 * ft.length, 0.75 * ft.length
    foot_inertia = max(ft.inertia, 1e-5)
    return f"""
      <body name="thigh_{side}" pos="0 {y} 0">
        <joint name="hip_{side}" type="hinge" axis="0 -1 0"/>
        {_inertial(th)}
        <geom type="capsule" fromto="0 0 0 0 0 {-th.length:.5f}" size="0.05"/>
        <body name="shank_{side}" pos="0 0 {-th.length:.5f}">
          <joint name="knee_{side}" type="hinge" axis="0 1 0" range="-5 115"/>
          {_inertial(sh)}
          <geom type="capsule" fromto="0 0 0 0 0 {-sh.length:.5f}" size="0.04"/>
          <body name="foot_{side}" pos="0 0 {-sh.length:.5f}">
            <joint name="ankle_{side}" type="hinge" axis="0 -1 0" range="-30 30"
                   stiffness="{o.ankle_stiffness}" springref="{o.ankle_rest}" damping="{o.ankle_damping}"/>
            <inertial pos="{0.25 * ft.length:.5f} 0 {-0.5 * ah:.5f}" mass="{ft.mass:.5f}"
                      diaginertia="{foot_inertia:.6f} {foot_inertia:.6f} {foot_inertia:.6f}"/>
            <geom name="heel_{side}" type="sphere" size="{r}" pos="{heel:.5f} 0 {-ah + r:.5f}" conaffinity="1"/>
            <geom name="toe_{side}" type="sphere" size="{r}" pos="{toe:.5f} 0 {-ah + r:.5f}" conaffinity="1"/>
            <site name="heel_{side}" pos="{heel:.5f} 0 {-ah + r:.5f}"/>
            <site name="toe_{side}" pos="{toe:.5f} 0 {-ah + r:.5f}"/>
          </body>
        </body>
      </body>"""


def mjcf(body: Body, orthosis: Orthosis = Orthosis(), *, strap: float = 1.0, timestep: float = 0.004) -> str:
    """The MJCF text of ``body`` in the gait trainer.

    Parameters
    ----------
    body : Body
    orthosis : Orthosis
    strap : float
        Strap tightness in (0, 1]: scales the servo gains (loose straps couple the leg to the
        orthosis less stiffly).
    timestep : float
        Simulation step [s] (implicit-in-velocity integration, ``implicitfast``).
    """
    below, above = orthosis.frame_travel
    servos = "\n".join(
        f'    <general name="servo_{j}" joint="{j}" gainprm="{kp:.3f}" biastype="affine" '
        f'biasprm="0 {-kp:.3f} {-orthosis.damping_ratio * kp:.3f}"/>'
        for j in SERVO_JOINTS for kp in [strap * (orthosis.hip_kp if j.startswith("hip") else orthosis.knee_kp)])
    sensors = "\n".join(
        [f'    <jointpos joint="{j}"/>' for j in SERVO_JOINTS]
        + [f'    <jointvel joint="{j}"/>' for j in SERVO_JOINTS]
        + [f'    <actuatorfrc actuator="servo_{j}"/>' for j in SERVO_JOINTS]
        + ['    <jointpos joint="pelvis_z"/>', '    <jointvel joint="belt"/>']
        + [f'    <framepos objtype="site" objname="{s}"/>' for s in FOOT_SITES]
        + [f'    <framelinvel objtype="site" objname="{s}"/>' for s in FOOT_SITES])
    legs = _leg(body, "L", 0.1, orthosis) + _leg(body, "R", -0.1, orthosis)
    return f"""<mujoco model="gait-trainer">
  <option timestep="{timestep}" gravity="0 0 -9.81" integrator="implicitfast"/>
  <default><geom contype="0" conaffinity="0" friction="{orthosis.friction} 0.005 0.0001" density="0"/></default>
  <worldbody>
    <body name="belt" pos="0 0 -0.02">
      <joint name="belt" type="slide" axis="1 0 0"/>
      <geom name="belt" type="box" size="200 0.5 0.02" mass="500" contype="1"/>
    </body>
    <body name="pelvis" pos="0 0 {body.hip_height:.5f}">
      <joint name="pelvis_z" type="slide" axis="0 0 1" range="{-below} {above}" limited="true"
             damping="{orthosis.frame_damping}"/>
      <inertial pos="0 0 0" mass="{body.hat_mass:.4f}" diaginertia="1 1 1"/>{legs}
    </body>
  </worldbody>
  <actuator>
{servos}
    <velocity name="belt" joint="belt" kv="50000"/>
    <motor name="bws" joint="pelvis_z" gear="1"/>
  </actuator>
  <sensor>
{sensors}
  </sensor>
</mujoco>
"""
