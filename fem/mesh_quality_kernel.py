"""The numba form of :mod:`fem.mesh_quality` (imported only when it is used).

One loop over the elements gives each element's Jacobian ratio and smallest corner angle,
the two numbers the discharge's mesh monitor and its inversion check read every step (the
angle by one atan2 per element, at the corner whose cotangent dot/cross is largest); the
vectorised functions of :mod:`fem.mesh_quality` are the reference (``tests/test_kernels.py``
compares the two on random and degenerate quads).
"""

import math

import numba
import numpy as np

_NEXT, _PREV, _OPPOSITE = (1, 2, 3, 0), (3, 0, 1, 2), (2, 3, 0, 1)


@numba.njit(cache=True, error_model="numpy")
def quality(x, t, ratio, smallest_angle):
    """ratio[e] = :func:`fem.mesh_quality.jacobian_ratio`, smallest_angle[e] =
    :func:`fem.mesh_quality.min_angle` of every element (the same degenerate-quad rules)."""
    nel = t.shape[1]
    cx = np.empty(4)
    cy = np.empty(4)
    for el in range(nel):
        for i in range(4):
            cx[i], cy[i] = x[0, t[i, el]], x[1, t[i, el]]
        area = 0.0
        collapsed = 0
        for i in range(4):
            j = _NEXT[i]
            area += 0.5 * (cx[i] * cy[j] - cy[i] * cx[j])
            if cx[j] - cx[i] == 0.0 and cy[j] - cy[i] == 0.0:
                collapsed += 1
        cross_min = np.inf
        reflex = False       # a corner at 180° or more: the element's angle is 0
        flat = False         # a corner at 0° (cross 0, edges the same way)
        best, best_dot, best_cross = -1, 0.0, 1.0
        for i in range(4):
            n, p, o = _NEXT[i], _PREV[i], _OPPOSITE[i]
            e1x, e1y = cx[n] - cx[i], cy[n] - cy[i]
            if e1x == 0.0 and e1y == 0.0:
                e1x, e1y = cx[o] - cx[i], cy[o] - cy[i]
            e2x, e2y = cx[p] - cx[i], cy[p] - cy[i]
            if e2x == 0.0 and e2y == 0.0:
                e2x, e2y = cx[o] - cx[i], cy[o] - cy[i]
            cross = e1x * e2y - e1y * e2x
            dot = e1x * e2x + e1y * e2y
            cross_min = min(cross_min, cross)
            if cross < 0.0 or (cross == 0.0 and dot < 0.0):
                reflex = True
            elif cross == 0.0:
                flat = True
            elif best < 0 or dot * best_cross > best_dot * cross:   # larger cot: smaller angle
                best, best_dot, best_cross = i, dot, cross
        scale = 2.0 * area if collapsed == 1 else area
        ratio[el] = cross_min / scale if area > 0 and collapsed <= 1 else -np.inf
        if reflex or flat:
            smallest_angle[el] = 0.0
        else:       # one atan2, at the corner of largest cot (the angles lie in (0°, 180°))
            smallest_angle[el] = math.degrees(math.atan2(best_cross, best_dot))


@numba.njit(cache=True, error_model="numpy")
def smallest_characteristic_length(x, t):
    """min over the elements of :func:`fem.time_integration.quad_characteristic_length`,
    A_e / max diagonal (the same operations; NaN if any is, as ``np.min``)."""
    out = np.inf
    for el in range(t.shape[1]):
        a, b, c, d = t[0, el], t[1, el], t[2, el], t[3, el]
        d13x, d13y = x[0, c] - x[0, a], x[1, c] - x[1, a]
        d24x, d24y = x[0, d] - x[0, b], x[1, d] - x[1, b]
        area = 0.5 * abs(d13x * d24y - d13y * d24x)
        length = area / max(math.hypot(d13x, d13y), math.hypot(d24x, d24y))
        if length != length:
            return length
        out = min(out, length)
    return out
