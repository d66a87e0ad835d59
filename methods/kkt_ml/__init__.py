"""P2 Methods 2 and 3: maximum-likelihood IOC with the KKT conditions, by Algorithm P2-1.

Registered as ``kkt-ml`` (Method 2, P2-6b) and ``kkt-ml-x0`` (Method 3, P2-6c).

**Method 2 (P2-6b)** takes :math:`z(0) = x(0)` and maximises :math:`\\log p(V|U,\\Sigma)` over
:math:`\\theta`, where :math:`V` solves the lower-level problem (P2-4) from :math:`x(0)`.
**Method 3 (P2-6c)** also maximises over :math:`z(0)` and adds
:math:`\\log p(z(0)|x(0),\\Sigma_0)`.  Replacing the lower level by its KKT conditions (P2-5)
with an index set of active constraints gives one smooth problem (P2-7) per index set, and
Algorithm P2-1 searches the index sets with likelihood bounds (P2-9, P2-10).

The modules, in reading order (each states its part of the math):

* :mod:`~methods.kkt_ml.fit_data` — the noise model (P2-3) and the parameter cone on the unit sphere;
* :mod:`~methods.kkt_ml.lower_level` — (V, λ) of KKT_{θ,idx} for a fixed index set and their
  derivatives (implicit function theorem, second-order adjoint);
* :mod:`~methods.kkt_ml.subproblem` — (P2-7) for one index set, by SQP;
* :mod:`~methods.kkt_ml.projections` — the likelihood bounds (P2-9, P2-10);
* :mod:`~methods.kkt_ml.active_sets` — Algorithm P2-1, exhaustive enumeration, a fixed index set;
* :mod:`~methods.kkt_ml.estimators` — the estimators ``KKTML`` and ``KKTMLX0``: starts,
  support, statuses.
"""

from methods.kkt_ml.estimators import ENUMERATIONS, KKTML, KKTMLX0

__all__ = ["ENUMERATIONS", "KKTML", "KKTMLX0"]
