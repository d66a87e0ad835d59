"""DrivingTrack (P4 §9–11): track geometry, traffic, vehicle, requirements and synthetic drivers.

* :mod:`.track` — the two-lane oval and the circular tracks, Frenet projection;
* :mod:`.traffic` — obstacle vehicles (Table P4-2) and the separation to the relevant one;
* :mod:`.vehicle` — the kinematic single-track model in the form (P4-3), its discretisation;
* :mod:`.requirements` — the requirement function :math:`h_\\theta` (P4 §7) and its Jacobians;
* :mod:`.drivers` — Table P4-3's drivers, the stochastic driver model (P4-6)–(P4-8), a
  misspecified driver;
* :mod:`.simulate` — drives of a driver recorded as :class:`ioc_envs.DrivingLog`;
* :mod:`.planner` — the particle-filter motion planner (P4 §11, Remark 1).
"""
