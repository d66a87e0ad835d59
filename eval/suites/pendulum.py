"""Tasks on ``ioc_envs/Pendulum-v0`` (P1 §3, shortest-path IOC with constraint learning).

The pendulum of P1 §3 with Q = 10 I, r = 1 and the torque bound |u| <= 5 Nm, which the spec
does not state (it is learned from candidate constraints).  One 2 s demonstration (200 steps)
of the infinite-horizon expert per run from x(0) = (1.65, 0) + 0.5 U(-1, 1)^2, so the bound is
active at the start of most demonstrations; the noisy level adds sigma_u = 0.001 Nm, the
misspecified task replaces the expert by the minimum-torque-change demonstrator of
:mod:`ioc_envs.envs.pendulum` (noise-free).  Besides the prediction and parameter errors the tasks
score the identified constraints (precision and recall against the bounds the demonstration
touches, P1-11; version 2 added them; version 3 executes behaviours through the true
plant, so a plan that ignores the torque bound is clipped and counted in
``constraint_violations``).  Held-out states are few because every expert plan
solves the infinite-horizon problem (about a second), and the tasks are not part of
``ioc-bench quick``.
"""

from eval.tasks import Task, register

ENV = "ioc_envs/Pendulum-v0"
_KWARGS = {"initial_spread": 0.5}
_METRICS = ("input_error", "param_error", "regret", "state_error", "constraint_violations", "constraint_precision",
            "constraint_recall")
_WHAT = "P1 §3: pendulum, Q = 10 I, r = 1, unknown |u| <= 5, one"

register(Task(name="pendulum-clean", env_id=ENV, env_kwargs=_KWARGS, version=3, heldout=3, metrics=_METRICS,
              quick=False, description=f"{_WHAT} noise-free 2 s demo"))
register(Task(name="pendulum-noisy", env_id=ENV, env_kwargs=_KWARGS, version=3, heldout=3, sigma_u=0.001,
              metrics=_METRICS, quick=False, description=f"{_WHAT} 2 s demo, sigma_u = 0.001"))
register(Task(name="pendulum-misspecified", env_id=ENV, env_kwargs=_KWARGS, version=2, heldout=3,
              demonstrator="misspecified", metrics=_METRICS, quick=False,
              description=f"{_WHAT} noise-free 2 s demo of a minimum-torque-change demonstrator"))
