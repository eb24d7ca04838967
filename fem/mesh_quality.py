"""Quality of bilinear quadrilaterals, vectorised over all elements.

Input everywhere: node coordinates ``x`` (2, nnodes) and connectivity ``t`` (4, nel), corners
counter-clockwise. Used by the discharge solver's mesh monitor (scene keys ``mesh.min_jacobian``
and ``mesh.min_angle``) to decide when to rezone.

A degenerate quad (two consecutive corners at one point: the rezoning's triangles, seed §2.2)
is measured as its triangle: at a collapsed corner the edges run to the next and previous
*distinct* corners, its Jacobian ratio is 1 when its area is positive (the ratio of the
triangle's constant Jacobian to its mean) and its angles are the triangle's.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


_NEXT, _PREV, _OPPOSITE = [1, 2, 3, 0], [3, 0, 1, 2], [2, 3, 0, 1]  # corner index maps


def _edges(c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Of corner coordinates ``c`` (2, 4, nel): the edge vectors from every corner to its next
    and its previous distinct corner (the corner after or before a collapsed edge of a
    degenerate quad), each (2, 4, nel), and the number of collapsed edges (nel,)."""
    e1, e2 = c[:, _NEXT] - c, c[:, _PREV] - c
    zero1 = (e1[0] == 0) & (e1[1] == 0)
    n_collapsed = np.sum(zero1, axis=0)
    for e, zero in ((e1, zero1), (e2, (e2[0] == 0) & (e2[1] == 0))):
        if zero.any():  # only degenerate quads; the opposite corner is the next distinct one
            e[:, zero] = (c[:, _OPPOSITE] - c)[:, zero]
    return e1, e2, n_collapsed


def _area(c: np.ndarray) -> np.ndarray:
    d = c[:, _NEXT]
    return 0.5 * np.sum(c[0] * d[1] - c[1] * d[0], axis=0)


def collapsed(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Number of collapsed edges (zero length) of each element, (nel,): 1 for a triangle."""
    c = x[:, t]
    d = c[:, _NEXT] - c
    return np.sum((d[0] == 0) & (d[1] == 0), axis=0)


def signed_area(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Shoelace area of each element's corner polygon, (nel,), positive counter-clockwise."""
    return _area(x[:, t])


def jacobian_ratio(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """min over the corners of det J divided by the element mean of det J, (nel,).

    For the bilinear map of [−1, 1]² the corner determinant is a quarter of the cross product of
    the two corner edges and the mean determinant is a quarter of the area, so the ratio is
    min cross / area: 1 for any parallelogram, < 1 for a tapered element, ≤ 0 for an inverted or
    non-convex one, −inf for zero or negative area. (Not the "scaled Jacobian", which divides by
    the edge lengths.)
    """
    c = x[:, t]
    e1, e2, n_col = _edges(c)
    cross = e1[0] * e2[1] - e1[1] * e2[0]   # 4 det J at each corner
    area = _area(c)
    scale = np.where(n_col == 1, 2.0 * area, area)   # a triangle's corner cross is 2 A
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where((area > 0) & (n_col <= 1), cross.min(axis=0) / scale, -np.inf)


def corner_angles(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Interior corner angles in degrees, (4, nel), in [0°, 360°) (> 180° at a reflex corner)."""
    e1, e2, _ = _edges(x[:, t])
    cross = e1[0] * e2[1] - e1[1] * e2[0]
    dot = e1[0] * e2[0] + e1[1] * e2[1]
    return np.degrees(np.arctan2(cross, dot)) % 360.0


def min_angle(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Smallest corner angle of each element in degrees, (nel,); 0 for a reflex corner."""
    return _min_angle(corner_angles(x, t))


def _min_angle(ang: np.ndarray) -> np.ndarray:
    return np.where(ang.max(axis=0) >= 180.0, 0.0, ang.min(axis=0))


def element_quality(x: np.ndarray, t: np.ndarray, out: tuple | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`jacobian_ratio`, :func:`min_angle`) of every element: by the compiled loop of
    :mod:`fem.mesh_quality_kernel` on the numba backend (:func:`fem.kernels.backend`), into
    ``out`` (two arrays (nel,)) if given, else by the vectorised functions above."""
    from fem import kernels
    if kernels.backend() != "numba":
        return jacobian_ratio(x, t), min_angle(x, t)
    from fem.mesh_quality_kernel import quality
    ratio, angle = (np.empty(t.shape[1]), np.empty(t.shape[1])) if out is None else out
    quality(np.ascontiguousarray(x, float), np.ascontiguousarray(t), ratio, angle)
    return ratio, angle


class QualityCheck(NamedTuple):
    ok: bool
    worst: tuple[float, float]   # (smallest Jacobian ratio, smallest corner angle in degrees)
    element: int                 # element furthest below its limit (or the worst one if ok)


def check_quality(x: np.ndarray, t: np.ndarray, min_jacobian: float,
                  min_angle: float) -> QualityCheck:
    """Whether every element has Jacobian ratio ≥ ``min_jacobian`` and corner angles ≥
    ``min_angle`` (degrees). ``element`` has the smallest margin min(J − J_min, (θ − θ_min)/90°).
    """
    return quality_verdict(*element_quality(x, t), min_jacobian, min_angle)


def quality_verdict(jr: np.ndarray, ang: np.ndarray, min_jacobian: float,
                    min_angle: float, scratch: tuple | None = None) -> QualityCheck:
    """:func:`check_quality` from the elements' Jacobian ratios and smallest corner angles
    (:func:`element_quality`); ``scratch``, two arrays like ``jr``, takes the margins."""
    a, b = (None, None) if scratch is None else scratch
    margin = np.minimum(np.subtract(jr, min_jacobian, out=a),
                        np.divide(np.subtract(ang, min_angle, out=b), 90.0, out=b), out=a)
    worst = (float(jr.min()), float(ang.min()))
    ok = bool(worst[0] > 0 and margin.min() >= 0)
    return QualityCheck(ok, worst, int(np.argmin(margin)))


def aspect_ratio(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Longest over shortest edge of each element, (nel,): 1 for a square."""
    c = x[:, t]
    d = c[:, _NEXT] - c
    length = np.hypot(d[0], d[1])
    shortest = np.where(length > 0, length, np.inf).min(axis=0)
    return length.max(axis=0) / shortest
