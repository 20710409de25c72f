"""Support polygons of flat feet: the convex hull of the sole corners, signed margins, projection.

A sole is the rectangle ``(lxp, lxn, lyp, lyn)`` of :class:`wbc.tasks.contact.Contact6D` in its foot
frame; a foot on the floor at ``(x, y, yaw)`` puts its 4 corners at ``p + R(yaw) c``. The support
polygon of the feet in contact is the convex hull of their corners (Andrew's monotone chain,
counter-clockwise). The signed margin of a point is its distance to the nearest edge, positive
inside and negative outside (the ZMP criterion of Vukobratovic: the ZMP must stay inside).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def sole_corners_world(pose, sole) -> np.ndarray:
    """4 x 2 world corners of a sole ``(lxp, lxn, lyp, lyn)`` of a foot at ``pose`` = (x, y, yaw)."""
    lxp, lxn, lyp, lyn = sole
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    C = np.array([[lxp, lyp], [lxp, -lyn], [-lxn, -lyn], [-lxn, lyp]], dtype=float)
    return np.array([float(pose[0]), float(pose[1])]) + C @ np.array([[c, s], [-s, c]])


def convex_hull(points) -> np.ndarray:
    """Counter-clockwise convex hull (k x 2) of 2D points (collinear points dropped)."""
    P = sorted({(float(x), float(y)) for x, y in np.asarray(points, float)})
    if len(P) <= 2:
        return np.asarray(P)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(P):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1])


def support_polygon(poses, sole) -> np.ndarray:
    """Convex hull of the corners of the soles at ``poses`` (a list of (x, y, yaw))."""
    return convex_hull(np.vstack([sole_corners_world(p, sole) for p in poses]))


def _inside_distance(x, P) -> float:
    """Smallest signed distance of ``x`` to the edge lines of the CCW polygon ``P`` (> 0 inside)."""
    n = len(P)
    d = math.inf
    for i in range(n):
        ax, ay = P[i]
        ex, ey = P[(i + 1) % n][0] - ax, P[(i + 1) % n][1] - ay
        d = min(d, (ex * (x[1] - ay) - ey * (x[0] - ax)) / math.hypot(ex, ey))
    return d


def polygon_margin(point, poly) -> float:
    """Signed distance (m) from ``point`` to the boundary of the convex CCW polygon ``poly``:
    > 0 inside, < 0 outside (then minus the distance to the polygon)."""
    x = np.asarray(point, float)[:2]
    P = np.asarray(poly, float).tolist()
    d = _inside_distance(x.tolist(), P)
    if d >= 0:
        return float(d)
    q = _nearest_on_boundary(x.tolist(), P)
    return -math.hypot(x[0] - q[0], x[1] - q[1])


def shrink_polygon(poly, margin: float) -> np.ndarray:
    """The convex CCW polygon ``poly`` with every edge offset inward by ``margin`` (m): vertex i is
    the intersection of the offset edges i-1 and i (valid while ``margin`` < the inradius)."""
    return np.asarray(_shrink(np.asarray(poly, float).tolist(), float(margin)))


def _shrink(P: list, margin: float) -> list:
    n = len(P)
    lines = []
    for i in range(n):
        ax, ay = P[i]
        ex, ey = P[(i + 1) % n][0] - ax, P[(i + 1) % n][1] - ay
        L = math.hypot(ex, ey)
        ex, ey = ex / L, ey / L
        lines.append((ax - margin * ey, ay + margin * ex, ex, ey))  # a point of the offset edge, its direction
    out = []
    for i in range(n):
        a1x, a1y, e1x, e1y = lines[i - 1]
        a2x, a2y, e2x, e2y = lines[i]
        dx, dy = a2x - a1x, a2y - a1y
        s = (dx * e2y - dy * e2x) / (e1x * e2y - e1y * e2x)
        out.append((a1x + s * e1x, a1y + s * e1y))
    return out


def _nearest_on_boundary(x, P) -> tuple[float, float]:
    n = len(P)
    best, bd = None, math.inf
    for i in range(n):
        ax, ay = P[i]
        ex, ey = P[(i + 1) % n][0] - ax, P[(i + 1) % n][1] - ay
        u = min(max((ex * (x[0] - ax) + ey * (x[1] - ay)) / (ex * ex + ey * ey), 0.0), 1.0)
        qx, qy = ax + u * ex, ay + u * ey
        d = math.hypot(x[0] - qx, x[1] - qy)
        if d < bd:
            best, bd = (qx, qy), d
    return best


@dataclass(frozen=True, eq=False)
class ShrunkPolygon:
    """A convex CCW polygon with its edges offset inward by a margin, ready for projections:
    ``vertices`` the shrunk polygon (Python floats), ``centroid`` the original vertices' mean,
    ``empty`` whether the margin is beyond the inradius (every projection is then the centroid)."""

    vertices: list
    centroid: np.ndarray
    empty: bool


def shrunk(poly, margin: float = 0.0) -> ShrunkPolygon:
    """``poly`` (a convex CCW polygon, k x 2) shrunk by ``margin`` (m) for :func:`project_to_shrunk`;
    a walking controller keeps it while the soles stay (they move only at a touchdown)."""
    Pa = np.asarray(poly, float)
    P = Pa.tolist()
    c = Pa.mean(axis=0)
    if margin > 0:
        P = _shrink(P, float(margin))
        return ShrunkPolygon(P, c, _inside_distance(c.tolist(), P) <= 0)
    return ShrunkPolygon(P, c, False)


def project_to_shrunk(point, sp: ShrunkPolygon) -> np.ndarray:
    """The point of the shrunk polygon ``sp`` nearest ``point`` (a new array: ``point`` itself,
    copied, when inside; the centroid when the polygon is empty)."""
    if sp.empty:
        return sp.centroid.copy()
    x = np.asarray(point, float)[:2].copy()
    xl = x.tolist()
    if _inside_distance(xl, sp.vertices) >= 0:
        return x
    return np.array(_nearest_on_boundary(xl, sp.vertices))


def project_to_polygon(point, poly, margin: float = 0.0) -> np.ndarray:
    """The point of the convex CCW polygon ``poly`` shrunk by ``margin`` (m) nearest ``point``
    (``point`` itself when inside). The shrunk polygon's edges are offset inward by ``margin``;
    a margin beyond the inradius gives the centroid. (On Python floats: a polygon has at most 8
    vertices, where numpy's per-call cost dominated: 140 -> 15 us on a double-support polygon.)
    For many points on one polygon: :func:`shrunk` once, then :func:`project_to_shrunk`."""
    return project_to_shrunk(point, shrunk(poly, margin))
