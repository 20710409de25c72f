"""Support polygons of flat feet: the convex hull of the sole corners, signed margins, projection.

A sole is the rectangle ``(lxp, lxn, lyp, lyn)`` of :class:`wbc.tasks.contact.Contact6D` in its foot
frame; a foot on the floor at ``(x, y, yaw)`` puts its 4 corners at ``p + R(yaw) c``. The support
polygon of the feet in contact is the convex hull of their corners (Andrew's monotone chain,
counter-clockwise). The signed margin of a point is its distance to the nearest edge, positive
inside and negative outside (the ZMP criterion of Vukobratovic: the ZMP must stay inside).
"""

from __future__ import annotations

import numpy as np

from .footsteps import foot_point


def sole_corners_world(pose, sole) -> np.ndarray:
    """4 x 2 world corners of a sole ``(lxp, lxn, lyp, lyn)`` of a foot at ``pose`` = (x, y, yaw)."""
    lxp, lxn, lyp, lyn = sole
    return np.array([foot_point(pose, c) for c in ((lxp, lyp), (lxp, -lyn), (-lxn, -lyn), (-lxn, lyp))])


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


def polygon_margin(point, poly) -> float:
    """Signed distance (m) from ``point`` to the boundary of the convex CCW polygon ``poly``:
    > 0 inside, < 0 outside (then minus the distance to the polygon)."""
    x = np.asarray(point, float)[:2]
    n = len(poly)
    inside_d = np.inf
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        e = b - a
        L = float(np.hypot(*e))
        # left of the edge (inside for a CCW polygon) is positive
        d = (e[0] * (x[1] - a[1]) - e[1] * (x[0] - a[0])) / L
        inside_d = min(inside_d, d)
    if inside_d >= 0:
        return float(inside_d)
    return -float(np.linalg.norm(x - project_to_polygon(x, poly)))


def project_to_polygon(point, poly, margin: float = 0.0) -> np.ndarray:
    """The point of the convex CCW polygon ``poly`` shrunk by ``margin`` (m) nearest ``point``
    (``point`` itself when inside). The shrunk polygon's edges are offset inward by ``margin``."""
    x = np.asarray(point, float)[:2].copy()
    P = np.asarray(poly, float)
    if margin > 0:
        c = P.mean(axis=0)
        # offset each edge inward, intersect consecutive edges (valid while margin < the inradius)
        n = len(P)
        lines = []
        for i in range(n):
            a, b = P[i], P[(i + 1) % n]
            e = (b - a) / np.linalg.norm(b - a)
            nin = np.array([-e[1], e[0]])
            lines.append((a + margin * nin, e))
        Q = []
        for i in range(n):
            (a1, e1), (a2, e2) = lines[i - 1], lines[i]
            A = np.array([e1, -e2]).T
            s = np.linalg.solve(A, a2 - a1)
            Q.append(a1 + s[0] * e1)
        P = np.asarray(Q)
        if polygon_margin(c, P) <= 0:  # margin beyond the inradius: the centroid
            return c
    n = len(P)
    inside = True
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        if (b[0] - a[0]) * (x[1] - a[1]) - (b[1] - a[1]) * (x[0] - a[0]) < 0:
            inside = False
            break
    if inside:
        return x
    best, bd = None, np.inf
    for i in range(n):
        a, b = P[i], P[(i + 1) % n]
        e = b - a
        u = min(max(float(e @ (x - a)) / float(e @ e), 0.0), 1.0)
        q = a + u * e
        d = float(np.linalg.norm(x - q))
        if d < bd:
            best, bd = q, d
    return best
