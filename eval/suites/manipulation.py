"""Tasks on ``ioc_envs/ManipulationChain-v0`` (P1 §4, a human arm correcting a passive object).

Per synthetic subject (1, 2, 3): 14 corrections of 1.2 s (e = 65 steps, P1 §4.2, the training
set of one leave-one-out model of the thesis) per run, in the acceleration form of the env so
that the subject's rate limits are stage bounds a method can learn; the plan window is the
env's default 20 steps (0.37 s) plus the infinite-horizon cost-to-go.  Three data
conditions: ``clean`` — the subject's exact predictive corrections; ``mocap`` — the
motion-capture recordings (reactive corrections after 1.4 s do not enter 1.2 s; measurement
noise, smoothing and finite-difference inputs do); ``misspecified`` — minimum-jerk reaches.
Held-out states are few because every expert plan solves a 275-step NLP (seconds); the tasks
are not part of ``ioc-bench quick``.

The env clips the accelerations a(k) to the subject's limits (the action space of the
acceleration form), not the velocities u(k) = u(k-1) + Ts a(k): a learned plan can exceed the
true velocity limits, which counts in ``constraint_violations``.  One that ends with a joint
velocity beyond v_max + Ts a_max (or unable to brake before an angle limit) leaves no feasible
continuation of (P1-2): its cost-to-go is +inf (:mod:`ioc_envs.envs.manipulation.feasibility`,
an analytic check, not the solver's verdict), so its regret is inf and it counts as a
violation (``eval.metrics.NO_CONTINUATION``), not as a plan failure.

Versions: 1 — first release; 2 — the scoring above (an end state without feasible
continuation, and true state constraints checked at the end state too).
"""

from eval.tasks import Task, register

ENV = "ioc_envs/ManipulationChain-v0"
VERSION = 2
_METRICS = ("input_error", "param_error", "regret", "state_error", "constraint_violations", "constraint_precision",
            "constraint_recall")

for _subject in (1, 2, 3):
    _kw = {"subject": _subject, "demo_seconds": 1.2, "form": "acceleration"}
    _what = f"P1 §4: arm + passive object, subject {_subject}, 14 corrections of 1.2 s"
    register(Task(name=f"manipulation-s{_subject}-clean", env_id=ENV, env_kwargs=_kw, n_demos=14, heldout=3,
                  metrics=_METRICS, quick=False, version=VERSION, description=f"{_what}, noise-free"))
    register(Task(name=f"manipulation-s{_subject}-mocap", env_id=ENV, env_kwargs={**_kw, "recording": "mocap"},
                  n_demos=14, heldout=3, metrics=_METRICS, quick=False, version=VERSION,
                  description=f"{_what}, motion capture (noise 0.2°, smoothed, finite-difference inputs)"))
    register(Task(name=f"manipulation-s{_subject}-misspecified", env_id=ENV, env_kwargs=_kw, n_demos=14, heldout=3,
                  demonstrator="misspecified", metrics=_METRICS, quick=False, version=VERSION,
                  description=f"{_what}, minimum-jerk reaches"))
