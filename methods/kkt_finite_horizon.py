"""Finite-horizon KKT IOC (P1 §3.1, Remark 2), registered as ``kkt-finite-horizon``.

Math
----
The inverse KKT method of [14] treats a segment as the solution of a *finite-horizon* problem
over the segment, :math:`\\min_U \\sum_{i=0}^{e-1} l(F_i(U, x(k)), u_i)` with a free end state
(plus the spec's terminal cost, if any).  Its Lagrangian is (P1-8) without the end-point term
:math:`\\nu^T(F_e(U, x(k)) - x(k+e))`, i.e. the shortest-path method with :math:`\\nu = 0`
(Remark 2): the end costate is :math:`p_e = \\nabla\\phi_T(x_e)^T\\theta` instead of a free
:math:`\\nu`.  Everything else — the relaxed problem (P1-12), the subgradients of nonsmooth
features, the candidate constraints and their identification by :math:`\\Lambda_j` (P1-11) —
is shared with :mod:`methods.shortest_path`.

On segments of an infinite-horizon demonstration the free-end assumption is wrong: the data
end with a non-zero costate, so the method is biased unless the segment reaches
stationarity (Figures P1-1 and P1-2, bottom).  Its biased θ is far from the truth's scale
(10 to 30 times it on the 2 s segments after the pendulum's saturation), and so are its multipliers:
candidates are identified by the *scaled* :math:`\\tilde\\Lambda_j \\ge \\bar\\Lambda = 10^{-3}`, the
constraint's share of the cost's terms in the stationarity equations (:mod:`methods.shortest_path`),
which removes the spurious bound the raw :math:`\\Lambda_j` found there ("u <= 4.035",
:math:`\\Lambda = 0.40`, share :math:`5\\cdot10^{-4}`).  The misfit itself is the other source of
spurious bounds: the fits leave residuals of 1–7 on those segments, and a candidate's multiplier
at a data extreme takes up the misfit of its stage ("u >= -0.2246" from 2.2 s: 0.328 at the first
step, share :math:`3.3\\cdot10^{-3}`, while the next step, where no candidate acts, is left with 0.369;
"u <= 1.665" from 1.1 s: share :math:`1.4\\cdot10^{-3}`).  :math:`\\tilde\\Lambda_j` counts only force
beyond the misfit the fit leaves at the neighbouring free stages
(:func:`methods.stationarity.constraint_forces`), so that on Figure P1-2's segments the method
identifies u <= 5 where the data touch it (:math:`t_i < 0.96` s, :math:`\\tilde\\Lambda` = 0.01–0.3, as
the thesis reports) and nothing after.  On whole demonstrations of a finite-horizon
problem with a free end state it is right, e.g. ``ConstrainedLQ-v0`` through its stage form
(the lifted state of :class:`ioc_envs.StageForm`, as for ``shortest-path``).
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

from methods.shortest_path import ShortestPath

__all__ = ["KKTFiniteHorizon"]


@dataclasses.dataclass
class KKTFiniteHorizon(ShortestPath):
    """Finite-horizon KKT IOC: :class:`~methods.shortest_path.ShortestPath` with ν = 0 (Remark 2).

    Same configuration as ``shortest-path``.
    """

    name: ClassVar[str] = "kkt-finite-horizon"
    end_point: ClassVar[bool] = False
