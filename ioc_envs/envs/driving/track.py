"""Track geometry of P4 §9 and §11: the two-lane oval and the circular tracks, with Frenet projection.

A track is a closed reference line made of straight and circular segments (tangent
continuous), driven anticlockwise.  The reference line is the centerline of the **right
lane** (lane 0); the left lane (lane 1) is offset by one lane width to the left.  Every
point :math:`p = (p_X, p_Y)` has Frenet coordinates

* the **progress** :math:`s \\in [0, L)`, the arc length of its projection on the reference
  line from the start (the beginning of a straight, where the ego vehicle starts, Table P4-2),
* the **lateral offset** :math:`n`, positive to the left of the reference line,

so that the distance to the centerline of lane :math:`\\ell` is :math:`n - \\ell w` (w the lane
width) and the centerline requirement of P4 §7 is its square :math:`h^l = (n - \\ell w)^2`.
On a straight :math:`\\partial n/\\partial p` is the left normal; on an arc of radius r about
the centre c, :math:`n = r - \\|p - c\\|` and :math:`\\partial n/\\partial p = -(p-c)/\\|p-c\\|`,
again the left normal of the projection; :math:`\\partial s/\\partial p = t / (1 - \\kappa n)`
with the unit tangent t and the curvature :math:`\\kappa` (1/r on arcs, 0 on straights).

Tracks of P4: :func:`oval` — two 200 m straights joined by two 180° turns of radius 53.6 m
at the right lane's centerline, lanes 3.6 m (P4 §9; length :math:`400 + 2\\pi 53.6` m);
:func:`circle` — the circular tracks of radius 500/100/50/25 m (Table P4-5).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ioc_envs.errors import ConfigError

__all__ = ["Frenet", "Segment", "Track", "oval", "circle", "track_by_name", "LANE_WIDTH", "OVAL_STRAIGHT",
           "OVAL_RADIUS", "CIRCLE_RADII"]

LANE_WIDTH = 3.6
OVAL_STRAIGHT = 200.0
OVAL_RADIUS = 53.6
#: radii of the circular tracks of Table P4-5 (m)
CIRCLE_RADII = (500.0, 100.0, 50.0, 25.0)


@dataclasses.dataclass(frozen=True)
class Segment:
    """One piece of the reference line: a straight (``curvature == 0``) or an arc to the left.

    Parameters
    ----------
    start : tuple of float
        (p_X, p_Y) where the segment begins (m).
    heading : float
        Direction of travel at the start (rad).
    length : float
        Arc length (m).
    curvature : float
        0 for a straight, 1/r > 0 for an anticlockwise arc of radius r.
    """

    start: tuple[float, float]
    heading: float
    length: float
    curvature: float = 0.0

    def end(self) -> tuple[tuple[float, float], float]:
        """End point and heading, from which the next segment starts."""
        s, n = self.length, np.array([0.0])
        point, heading = self.point(np.array([s]), n)
        return (float(point[0, 0]), float(point[0, 1])), float(heading[0])

    def point(self, s_local: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cartesian points (m, 2) and reference headings (m,) at local progress and offset."""
        x0, y0 = self.start
        if self.curvature == 0.0:
            t = np.array([math.cos(self.heading), math.sin(self.heading)])
            normal = np.array([-t[1], t[0]])
            points = np.array([x0, y0]) + s_local[:, None] * t + n[:, None] * normal
            return points, np.full(len(s_local), self.heading)
        r = 1.0 / self.curvature
        centre = np.array([x0 - r * math.sin(self.heading), y0 + r * math.cos(self.heading)])
        heading = self.heading + s_local * self.curvature
        radial = np.stack([np.sin(heading), -np.cos(heading)], axis=1)   # from the centre outwards
        return centre + (r - n)[:, None] * radial, heading

    def project(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local progress, offset and distance outside the segment's range of points (m, 2)."""
        x0, y0 = self.start
        if self.curvature == 0.0:
            t = np.array([math.cos(self.heading), math.sin(self.heading)])
            d = p - np.array([x0, y0])
            s_local = d @ t
            n = d @ np.array([-t[1], t[0]])
            outside = np.maximum(-s_local, 0.0) + np.maximum(s_local - self.length, 0.0)
            return s_local, n, outside
        r = 1.0 / self.curvature
        centre = np.array([x0 - r * math.sin(self.heading), y0 + r * math.cos(self.heading)])
        dx, dy = p[:, 0] - centre[0], p[:, 1] - centre[1]          # contiguous columns for arctan2, hypot
        start = self.heading - math.pi / 2
        angle = np.arctan2(dy, dx) - start
        # mod 2 pi; for |start| < pi the angle lies in (-2 pi, 2 pi), where np.mod adds 2 pi to the
        # negative angles only (bit-identical, cheaper)
        angle = np.where(angle < 0, angle + 2 * math.pi, angle) if abs(start) < math.pi else np.mod(angle, 2 * math.pi)
        sweep = self.length * self.curvature
        if sweep >= 2 * math.pi - 1e-12:
            outside = np.zeros(len(p))
        else:     # past the end, or before the start (angle wrapped to just below 2 pi)
            past = angle - sweep
            before = 2 * math.pi - angle
            outside = np.where(angle <= sweep, 0.0, r * np.minimum(past, before))
        return angle * r, r - np.hypot(dx, dy), outside


@dataclasses.dataclass(frozen=True)
class Frenet:
    """Frenet coordinates of points on a track (arrays of one length m).

    Attributes
    ----------
    progress : ndarray
        :math:`s` (m), in [0, L).
    offset : ndarray
        :math:`n` (m), positive to the left of the reference line (right lane's centerline).
    heading : ndarray
        Direction of the reference line at the projection (rad).
    curvature : ndarray
        :math:`\\kappa` of the reference line at the projection (1/m).
    """

    progress: np.ndarray
    offset: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray

    @property
    def tangent(self) -> np.ndarray:
        """Unit tangents (m, 2) of the reference line."""
        return np.stack([np.cos(self.heading), np.sin(self.heading)], axis=1)

    @property
    def normal(self) -> np.ndarray:
        """Unit left normals (m, 2) = :math:`\\partial n / \\partial p`."""
        return np.stack([-np.sin(self.heading), np.cos(self.heading)], axis=1)

    def progress_gradient(self) -> np.ndarray:
        """:math:`\\partial s / \\partial p = t / (1 - \\kappa n)`, shape (m, 2)."""
        return self.tangent / (1.0 - self.curvature * self.offset)[:, None]


@dataclasses.dataclass(frozen=True)
class Track:
    """A closed two-lane track (reference line = right lane's centerline), driven anticlockwise.

    Parameters
    ----------
    name : str
        Identifier used in :class:`ioc_envs.TrafficContext` (e.g. ``"oval"``, ``"circle-r50"``).
    segments : tuple of Segment
        Tangent-continuous pieces from the start (progress 0), closing the loop.
    lane_width : float
        Width of each of the two lanes (m).
    """

    name: str
    segments: tuple[Segment, ...]
    lane_width: float = LANE_WIDTH

    @property
    def length(self) -> float:
        """Lap length L (m) of the reference line."""
        return float(sum(seg.length for seg in self.segments))

    @property
    def _offsets(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum([seg.length for seg in self.segments])])

    def lane_offset(self, lane) -> np.ndarray:
        """Lateral offset of lane ``lane``'s centerline (0 for the right lane, w for the left)."""
        return np.asarray(lane, dtype=float) * self.lane_width

    def project(self, points) -> Frenet:
        """Frenet coordinates of points (m, 2) (or one point (2,)).

        Each point goes to the segment whose range contains its projection (nearest reference
        line on ties); the arrays are vectorised over points and segments.
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        offsets = self._offsets
        s_all, n_all, out_all = zip(*(seg.project(p) for seg in self.segments))
        s_all, n_all, out_all = np.array(s_all), np.array(n_all), np.array(out_all)   # (n_seg, m)
        cost = out_all * 1e6 + np.abs(n_all)
        best, low = np.zeros(p.shape[0], dtype=int), cost[0]    # argmin over the few segments, first on ties
        for i in range(1, len(cost)):
            better = cost[i] < low
            best[better], low = i, np.where(better, cost[i], low)
        cols = np.arange(p.shape[0])
        length, start_heading, curvature = (np.array([getattr(seg, name) for seg in self.segments])[best]
                                            for name in ("length", "heading", "curvature"))
        s_local = np.clip(s_all[best, cols], 0.0, length)
        progress = offsets[best] + s_local             # in [0, L]: mod L only maps L to 0
        progress[progress >= self.length] -= self.length
        return Frenet(progress, n_all[best, cols], start_heading + s_local * curvature, curvature)

    def point(self, progress, offset=0.0) -> tuple[np.ndarray, np.ndarray]:
        """Cartesian points (m, 2) and headings (m,) at Frenet coordinates (progress wraps at L)."""
        s = np.mod(np.atleast_1d(np.asarray(progress, dtype=float)), self.length)
        n = np.broadcast_to(np.asarray(offset, dtype=float), s.shape).astype(float)
        offsets = self._offsets
        index = np.clip(np.searchsorted(offsets, s, side="right") - 1, 0, len(self.segments) - 1)
        points, headings = np.zeros((len(s), 2)), np.zeros(len(s))
        for i, seg in enumerate(self.segments):
            rows = index == i
            if rows.any():
                points[rows], headings[rows] = seg.point(s[rows] - offsets[i], n[rows])
        return points, headings

    def casadi_offset(self, px, py):
        """The lateral offset n of a point on CasADi symbols (the segment selection of :meth:`project`)."""
        import casadi as ca

        best_n, best_cost = None, None
        for seg in self.segments:
            (x0, y0), h0 = seg.start, seg.heading
            if seg.curvature == 0.0:
                along = (px - x0) * math.cos(h0) + (py - y0) * math.sin(h0)
                n = -(px - x0) * math.sin(h0) + (py - y0) * math.cos(h0)
                outside = ca.fmax(-along, 0) + ca.fmax(along - seg.length, 0)
            else:
                r = 1.0 / seg.curvature
                dx, dy = px - (x0 - r * math.sin(h0)), py - (y0 + r * math.cos(h0))
                angle = ca.fmod(ca.atan2(dy, dx) - (h0 - math.pi / 2) + 4 * math.pi, 2 * math.pi)
                sweep = seg.length * seg.curvature
                n = r - ca.sqrt(dx ** 2 + dy ** 2)
                outside = 0 if sweep >= 2 * math.pi - 1e-12 else ca.if_else(
                    angle <= sweep, 0, r * ca.fmin(angle - sweep, 2 * math.pi - angle))
            cost = outside * 1e6 + ca.fabs(n)
            if best_n is None:
                best_n, best_cost = n, cost
            else:
                best_n, best_cost = ca.if_else(cost < best_cost, n, best_n), ca.fmin(cost, best_cost)
        return best_n

    def gap(self, ahead, behind) -> np.ndarray:
        """Forward progress from ``behind`` to ``ahead`` along the lap, in [0, L)."""
        d, L = np.asarray(ahead, dtype=float) - np.asarray(behind, dtype=float), self.length
        if d.size and -L < d.min() and d.max() < L:       # progresses of one lap: mod L adds L to d < 0 only
            return np.where(d < 0, d + L, d)
        return np.mod(d, L)


def _closed(name: str, pieces: list[tuple[float, float]]) -> Track:
    """A track from (length, curvature) pieces starting at the origin heading east."""
    segments, start, heading = [], (0.0, 0.0), 0.0
    for length, curvature in pieces:
        seg = Segment(start, heading, length, curvature)
        segments.append(seg)
        start, heading = seg.end()
    return Track(name, tuple(segments))


def oval(straight: float = OVAL_STRAIGHT, radius: float = OVAL_RADIUS) -> Track:
    """The oval of P4 §9: two straights joined by two 180° left turns (radius at the right lane)."""
    _positive(straight, "straight")
    _positive(radius, "radius")
    return _closed("oval", [(straight, 0.0), (math.pi * radius, 1.0 / radius)] * 2)


def circle(radius: float) -> Track:
    """A circular track of Table P4-5 (radius at the right lane's centerline)."""
    _positive(radius, "radius")
    if radius <= LANE_WIDTH:
        raise ConfigError(f"a circular track needs a radius above the lane width {LANE_WIDTH} m, got {radius}")
    return _closed(f"circle-r{radius:g}", [(2 * math.pi * radius, 1.0 / radius)])


def track_by_name(name: str) -> Track:
    """The track called ``name``: ``"oval"`` or ``"circle-r<radius>"`` (e.g. ``"circle-r50"``).

    Raises
    ------
    ConfigError
        For another name.
    """
    if name == "oval":
        return oval()
    if isinstance(name, str) and name.startswith("circle-r"):
        try:
            radius = float(name[len("circle-r"):])
        except ValueError:
            radius = float("nan")
        if math.isfinite(radius):
            return circle(radius)
    raise ConfigError(f"unknown track {name!r}; valid: 'oval' or 'circle-r<radius in m>' "
                      f"(Table P4-5: {', '.join(f'circle-r{r:g}' for r in CIRCLE_RADII)})")


def _positive(value, what: str) -> None:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0):
        raise ConfigError(f"track {what} must be a positive number of metres, got {value!r}")
