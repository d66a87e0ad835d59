"""methods — the thesis estimators behind one interface, and the estimator registry.

::

    import ioc_envs, methods
    spec = ioc_envs.spec("ioc_envs/ConstrainedLQ-v0")
    demos = ioc_envs.demonstrations("ioc_envs/ConstrainedLQ-v0", 5, seed=0)
    result = methods.make("kkt-relaxed").fit(spec, demos)
    result.params["theta"], result.status, result.plan(demos[0].obs[0, :2])
"""

from methods.base import (
    FAILED,
    ILL_POSED,
    INADMISSIBLE,
    INACCURATE,
    INFEASIBLE,
    OK_STATUSES,
    OPTIMAL,
    Estimator,
    FittedResult,
)
from methods.registry import ENTRY_POINT_GROUP, get, make, names, register, unavailable

__all__ = ["ENTRY_POINT_GROUP", "Estimator", "FAILED", "FittedResult", "ILL_POSED", "INACCURATE", "INADMISSIBLE",
           "INFEASIBLE", "OK_STATUSES", "OPTIMAL", "get", "make", "names", "register",
           "unavailable"]
