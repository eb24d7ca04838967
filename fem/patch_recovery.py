"""Superconvergent patch recovery of quadrature-point fields at the nodes (Zienkiewicz & Zhu,
IJNME 33 (1992) 1331–1364).

For every node, the patch is the set of elements around it. A linear polynomial
a + b (r − r_n)/h + c (z − z_n)/h is fitted by least squares to the values at all quadrature
points of the patch (2×2 Gauss, the superconvergent points of bilinear quads), and its value at
the node, a, is the recovered nodal value. Every node uses its own patch, on the boundary too
(a one-sided patch there; ZZ 1992 §4 take the boundary values from the neighbouring interior
patch instead; both reproduce a linear field exactly, which is what the rezoning tests check).
Vectorised over nodes: the normal equations are assembled with ``np.add.at`` and solved as a
batch of 3×3 systems. Coordinates are the current (deformed) ones.
"""

from __future__ import annotations

import numpy as np


def node_element_pairs(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique (node, element) incidences of a quad mesh (a degenerate quad's node counted once)."""
    nel = t.shape[1]
    key = np.unique(t.astype(np.int64).ravel() * nel + np.tile(np.arange(nel), t.shape[0]))
    return key // nel, key % nel


def recover(x: np.ndarray, t: np.ndarray, x_qp: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Nodal values (k, nnodes) of the quadrature-point fields ``values`` (k, nel, nqp) located
    at ``x_qp`` (2, nel, nqp), on the mesh (x (2, nnodes), t (4, nel))."""
    values = np.asarray(values, float)
    pn, pe = node_element_pairs(t)
    n = x.shape[1]
    rel = x_qp[:, pe, :] - x[:, pn, None]                          # (2, npairs, nqp)
    h = np.zeros(n)
    np.maximum.at(h, pn, np.hypot(rel[0], rel[1]).max(axis=1))
    h = np.where(h > 0, h, 1.0)
    rel = rel / h[pn][None, :, None]
    P = np.stack([np.ones_like(rel[0]), rel[0], rel[1]])           # (3, npairs, nqp)
    A = np.zeros((n, 3, 3))
    np.add.at(A, pn, np.einsum("ipq,jpq->pij", P, P))
    B = np.zeros((n, 3, values.shape[0]))
    np.add.at(B, pn, np.einsum("ipq,kpq->pik", P, values[:, pe, :]))
    unused = np.bincount(pn, minlength=n) == 0       # nodes of no element: value 0
    A[unused] = np.eye(3)
    coef = np.linalg.solve(A, B)                                   # (n, 3, k)
    return coef[:, 0, :].T


def zz_error(x: np.ndarray, t: np.ndarray, x_qp: np.ndarray, values: np.ndarray,
             weight: np.ndarray, nodal: np.ndarray, shape_values: np.ndarray) -> float:
    """Zienkiewicz–Zhu error indicator ‖σ* − σ_h‖ / ‖σ_h‖ (L2 over the mesh, all components),
    with σ* the recovered field interpolated by the bilinear shape functions ``shape_values``
    (4, nel, nqp) at the quadrature points and ``weight`` (nel, nqp) the volume weights."""
    star = np.einsum("kae,aeq->keq", nodal[:, t], shape_values)
    diff = np.sum((star - values) ** 2, axis=0)
    norm = np.sum(values ** 2, axis=0)
    return float(np.sqrt(np.sum(diff * weight) / max(np.sum(norm * weight), 1e-300)))
