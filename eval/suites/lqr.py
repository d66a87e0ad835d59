"""Tasks on ``ioc_envs/LQR-v0`` (thesis chapter IV §3.4, Riccati-based learning).

The unconstrained double integrator with Q = I, R = 1 on an infinite horizon, whose expert is
the LQR gain.  Demonstrations of 40 steps from z(0) ~ N(0, I); the noisy level adds input
noise sigma_u = 0.01 in closed loop (the noise model of (13)).  Finite-horizon estimators fit
it with the spec's 40-step horizon, a mild misspecification the Riccati methods do not have.
The misspecified task replaces the LQR policy by the sparse-effort demonstrator of
:mod:`ioc_envs.envs.lqr` (cost plus 0.2 ||u||_1, noise-free), which no linear feedback reproduces;
there are no true constraints, so constraints that a method identifies are false discoveries
(constraint precision).  It re-plans at every step (about half a second per demonstration)
and is not part of ``ioc-bench quick``.

Version 2 (contract v2): behaviours are executed through the true plant and
``constraint_violations`` is reported.
"""

from eval.tasks import Task, register

ENV = "ioc_envs/LQR-v0"

register(Task(name="lqr-clean", env_id=ENV, n_demos=2, version=2,
              description="ch. IV §3.4: LQR double integrator, 2 noise-free 40-step demos"))
register(Task(name="lqr-noisy", env_id=ENV, n_demos=2, version=2, sigma_u=0.01,
              description="ch. IV §3.4: LQR double integrator, 2 demos, closed-loop sigma_u = 0.01"))
register(Task(name="lqr-misspecified", env_id=ENV, n_demos=2, version=2, demonstrator="misspecified",
              quick=False,
              metrics=("input_error", "param_error", "regret", "state_error", "constraint_violations",
                       "constraint_precision", "constraint_recall"),
              description="ch. IV §3.4: LQR double integrator, 2 noise-free 40-step demos of a "
                          "sparse-effort (L1) demonstrator"))
