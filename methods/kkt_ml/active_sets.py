"""Algorithm P2-1: the search over index sets of (P2-7), with its variants.

Math
----
**Algorithm P2-1** avoids solving (P2-7) for all :math:`2^s` index sets with likelihood
bounds (Proposition 1: more constraints never raise a maximum):

1. :math:`\\hat\\theta, p^0` from (P2-7) with idx = 0 (P2-8).
2. For each constraint i, :math:`\\bar p^i = \\max_V \\log p(V|U,\\Sigma)` s.t. :math:`g \\le 0,
   g_i = 0` (P2-9) — the projection of the data onto the constraint set with i active,
   ignoring optimality (:mod:`methods.kkt_ml.projections`).  Constraint i is discarded if
   :math:`\\bar p^i \\le p^0`.
3. For the combinations idx\\ :sup:`j` of retained constraints, the bounds :math:`\\tilde p^j`
   (P2-10), the same projection with all of idx\\ :sup:`j` active, sorted decreasingly (P2-11).
4. With :math:`\\hat p = p^0`, solve (P2-7) for idx\\ :sup:`1`, idx\\ :sup:`2`, ... while
   :math:`\\tilde p^j > \\hat p`, keeping the best solution (lines 5–9).

:math:`\\mathcal D` is generated lazily, in the order of line 5: a priority queue holds
combinations by bound, and a combination enters when the one without its last constraint
leaves (by Proposition 1 that one's bound is at least as high), so the subproblems solved and
their order are exactly those of the algorithm, without building all of :math:`\\mathcal D`;
combinations whose bound is not above :math:`\\hat p` never enter (the loop would stop before
them).  Two bounds on the same input are never active together; ties go to the larger
combination.  Only ``"optimal"`` subproblems count in lines 5–9.

Variants: every feasible combination (``exhaustive``, a reference for small problems), and
the fixed index set of the P2 addendum (``fixed``), which :class:`methods.kkt_ml.KKTML` also
uses when the stopping rule has not ended the loop after ``max_candidates`` subproblems.
"""

from __future__ import annotations

import dataclasses
import heapq
import time
from typing import Any

import numpy as np

from ioc_envs import ConfigError
from methods.base import OPTIMAL
from methods.kkt_ml.subproblem import Solved

__all__ = ["ActiveSetSearch", "BudgetExhausted", "TooManyIndexSets"]


class TooManyIndexSets(Exception):
    """Algorithm P2-1 would examine more than ``max_candidates`` index sets."""


class BudgetExhausted(Exception):
    """The wall-time budget of the search ran out before the next subproblem or bound."""


class ActiveSetSearch:
    """Searches index sets for (P2-7): Algorithm P2-1, exhaustive enumeration, or a fixed set.

    Rows are (demo, constraint) pairs; the bound of a combination is the sum of its
    per-demonstration projection bounds, which are memoised.  Past ``deadline`` (a
    ``time.perf_counter()`` value) the next subproblem or bound raises BudgetExhausted.
    """

    def __init__(self, solve, projection, n_demos: int, n_g: int, *, tol: float, max_candidates: int,
                 deadline: float | None = None):
        self._solve, self.projection = solve, projection
        self.rows = [(d, i) for d in range(n_demos) for i in range(n_g)]
        self.n_demos, self.n_g = n_demos, n_g
        self.tol, self.max_candidates, self.deadline = tol, max_candidates, deadline
        self.log: list[Solved] = []
        self.info: dict[str, Any] = {}  # diagnostics of the search
        self.bounds_computed = 0
        self._memo: dict[tuple[int, tuple[int, ...]], float] = {}

    def _check_budget(self) -> None:
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise BudgetExhausted

    def solve(self, rows, bound: float | None = None) -> Solved:
        self._check_budget()
        active = np.zeros((self.n_demos, self.n_g), dtype=bool)
        for d, i in rows:
            active[d, i] = True
        result = dataclasses.replace(self._solve(active, tuple(rows)), bound=bound)
        self.log.append(result)
        return result

    def bound(self, rows) -> float:
        """Upper bound (P2-9, P2-10) of the log-likelihood with ``rows`` active."""
        total = 0.0
        for d in range(self.n_demos):
            key = (d, tuple(i for dd, i in rows if dd == d))
            if key not in self._memo:
                self._check_budget()
                self._memo[key] = self.projection.bound(*key)
                self.bounds_computed += 1
            total += self._memo[key]
        return total

    def _extensions(self, combo: tuple, rows: list, start: int):
        """combo + (rows[k],) for k >= start, skipping conflicting constraints."""
        for k in range(start, len(rows)):
            d, i = rows[k]
            if not any(dd == d and self.projection.conflicts(i, j) for dd, j in combo):
                yield k, combo + (rows[k],)

    def best(self, status: str = OPTIMAL) -> Solved | None:
        """The most likely solved subproblem with this status."""
        found = [r for r in self.log if r.status == status]
        return max(found, key=lambda r: r.log_likelihood) if found else None

    def algorithm_p2_1(self, incumbent=()) -> None:
        """Lines 1–9 of Algorithm P2-1; raises TooManyIndexSets beyond ``max_candidates`` index sets.

        The candidates of (P2-10, P2-11) are generated lazily in decreasing order of their
        bounds: a combination is created when the combination without its last constraint
        is taken from the queue, which (Proposition 1) has an equal or higher bound.  Those
        with a bound not above the best likelihood so far are never needed (line 5).

        ``incumbent`` is an index set solved first (e.g. Method 1's rule); if it is more likely
        than idx = 0, its likelihood replaces :math:`p^0` as :math:`\\hat p` in lines 2 and 4.  This
        is exact: a bound not above the likelihood of a solved index set cannot hide a better
        one, so only index sets that could not win are skipped.  Every likelihood and bound is at
        most 0 (a log-likelihood of Gaussian residuals), so an incumbent at 0 to the tolerance —
        an exact fit, e.g. noise-free data with the incumbent their active set — ends the search
        before line 1: no index set, idx = 0 included, can be more likely.
        """
        p_hat = -np.inf
        if incumbent:
            first = self.solve(incumbent)
            p_hat = first.log_likelihood if first.valid else -np.inf
        self.info.update(candidates=0, incumbent_solved=bool(incumbent), log_likelihood_incumbent=float(p_hat))
        if p_hat + self.tol >= 0.0:                             # nothing (<= 0) can be more likely
            self.info["constraints_discarded"] = len(self.rows)
            return
        p_0 = self.solve(()).log_likelihood                     # line 1, (P2-8): p^0
        self.info["log_likelihood_unconstrained"] = float(p_0)
        p_hat = max(p_hat, p_0)
        singles = [(r, self.bound((r,))) for r in self.rows]    # line 2, (P2-9)
        kept = [(r, b) for r, b in singles if b > p_hat + self.tol]
        retained = [r for r, _ in kept]
        self.info["constraints_discarded"] = len(self.rows) - len(kept)
        queue = [(-b, -1, (r,), k) for k, (r, b) in enumerate(kept)]
        heapq.heapify(queue)                                    # line 3, D of (P2-11), lazily
        while queue:                                            # line 4: p_hat = p^0
            neg_bound, _, combo, last = heapq.heappop(queue)
            if not -neg_bound > p_hat + self.tol:               # line 5: the rest is less likely
                break
            if self.info["candidates"] == self.max_candidates:
                raise TooManyIndexSets
            result = self.solve(combo, -neg_bound)              # line 6
            self.info["candidates"] += 1
            if result.valid and result.log_likelihood >= p_hat:  # lines 7–8
                p_hat = result.log_likelihood
            for k, child in self._extensions(combo, retained, last + 1):  # (P2-10)
                b = self.bound(child)
                if b > p_hat + self.tol:
                    heapq.heappush(queue, (-b, -len(child), child, k))

    def exhaustive(self) -> None:
        """Solve (P2-7) for idx = 0 and every combination with a feasible projection."""
        combos, stack = [], [((), 0)]
        while stack:  # depth first over all combinations; an infeasible projection ends a branch
            combo, start = stack.pop()
            for k, child in self._extensions(combo, self.rows, start):
                if np.isfinite(self.bound(child)):
                    combos.append(child)
                    if len(combos) > self.max_candidates:
                        raise ConfigError(f"exhaustive enumeration needs more than {self.max_candidates} index "
                                          "sets; raise max_candidates or use enumeration='algorithm'")
                    stack.append((child, k + 1))
        self.solve(())
        for combo in combos:
            self.solve(combo, self.bound(combo))
        self.info["candidates"] = len(combos)

    def fixed(self, rows) -> None:
        """The P2 addendum: (P2-7) with a fixed index set, besides what was solved already."""
        if not any(r.rows == () for r in self.log):
            self.solve(())
        if rows and not any(r.rows == tuple(rows) for r in self.log):
            self.solve(rows)

