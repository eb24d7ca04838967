"""Transfer of nodal and quadrature-point fields from an old (deformed) mesh to a new one
(seed §2.2: "each integration point and node of the new mesh is detected to belong to an
element of the deformed old mesh ... the values ... are obtained by direct interpolation of
the nodal values of the deformed old element to which they belong").

- :func:`locate`: the old element containing each point and its local coordinates, by the
  inverse of the bilinear map (vectorised Newton iterations over candidate elements, the
  ``CANDIDATES`` old elements with the nearest centres). A point in no old element (the new
  boundary cuts a corner of the old one by round-off, or lies in the sliver between the old
  boundary and the wall) takes the candidate closest to containing it, with its local
  coordinates clipped to the element: a constant extrapolation over at most that sliver; the
  count is reported.
- :func:`transfer_nodal`: nodal fields interpolated at the new nodes (exact at a new node that
  is an old node).
- :func:`transfer_quadrature`: quadrature fields recovered to the old nodes
  (:func:`fem.patch_recovery.recover`) and interpolated at the new quadrature points, except on
  new elements that are old elements unchanged (same corners to round-off), which take the old
  values as they are (so rezoning an undeformed mesh onto itself is the identity).
- :func:`project_velocity`: the velocity's L2 projection onto the new mesh (least
  kinetic-energy-norm error).
- :func:`conserve_momentum`: a local, speed-weighted correction of the axial velocity that
  makes the new axial momentum Σ M v_z equal to a target.

Local coordinates ξ ∈ [−1, 1]², corners (−1,−1), (1,−1), (1,1), (−1,1) in the order of ``t``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import skfem
from scipy.spatial import cKDTree

from fem.mass import mass_basis, momentum_load
from fem.patch_recovery import recover
from fem.time_integration import OrderedFactor, apply_mass

CANDIDATES = 12          # old elements tried per point (nearest centres)
NEWTON_ITERATIONS = 12   # inverse bilinear map
CONTAINMENT = 1e-9       # |ξ| ≤ 1 + this counts as inside
CONVERGED = 1e-14        # a correction of ξ below this is at round-off (the compiled form stops)
SAME_NODE = 1e-10        # relative coordinate tolerance of "the same point"

_SR = np.array([-1.0, 1.0, 1.0, -1.0])
_SZ = np.array([-1.0, -1.0, 1.0, 1.0])


def shape_functions(xi: np.ndarray) -> np.ndarray:
    """Bilinear shape functions (4, ...) at local coordinates ξ (2, ...)."""
    return 0.25 * (1 + _SR.reshape((4,) + (1,) * (xi.ndim - 1)) * xi[0]) * \
        (1 + _SZ.reshape((4,) + (1,) * (xi.ndim - 1)) * xi[1])


def _inverse_map(c: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Local coordinates (2, m) of points (2, m) in quads with corners c (2, 4, m)."""
    xi = np.zeros_like(pts)
    sr, sz = _SR[:, None], _SZ[:, None]
    for _ in range(NEWTON_ITERATIONS):
        n = 0.25 * (1 + sr * xi[0]) * (1 + sz * xi[1])
        dn0 = 0.25 * sr * (1 + sz * xi[1])
        dn1 = 0.25 * sz * (1 + sr * xi[0])
        res = np.einsum("kam,am->km", c, n) - pts
        j00, j10 = np.einsum("am,am->m", c[0], dn0), np.einsum("am,am->m", c[1], dn0)
        j01, j11 = np.einsum("am,am->m", c[0], dn1), np.einsum("am,am->m", c[1], dn1)
        det = j00 * j11 - j01 * j10
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        step = np.stack([j11 * res[0] - j01 * res[1], -j10 * res[0] + j00 * res[1]]) / det
        xi = np.clip(xi - step, -3.0, 3.0)    # keep the iteration bounded for far candidates
    return xi


def _candidate_coordinates(x, t, pts, cand) -> np.ndarray:
    """Local coordinates (2, n, k) of each point in each of its candidate elements (n, k):
    :func:`_inverse_map`, or its compiled form (:mod:`fem.locate_kernel`) on the numba
    backend (:func:`fem.kernels.backend`)."""
    from fem import kernels
    n, k = cand.shape
    if kernels.backend() != "numba":
        c = x[:, t[:, cand.ravel()]]                               # (2, 4, n k)
        return _inverse_map(c, np.repeat(pts, k, axis=1)).reshape(2, n, k)
    from fem.locate_kernel import inverse_map
    xi = np.empty((2, n, k))
    with kernels.PARALLEL:
        inverse_map(np.ascontiguousarray(x, float), np.ascontiguousarray(t),
                    np.ascontiguousarray(pts, float), np.ascontiguousarray(cand),
                    NEWTON_ITERATIONS, CONVERGED, xi)
    return xi


def locate(x: np.ndarray, t: np.ndarray, pts: np.ndarray):
    """Old element (n,), local coordinates (2, n) and a containment flag (n,) of each point."""
    from fem import kernels
    centre = x[:, t].mean(axis=1)
    k = min(CANDIDATES, t.shape[1])
    _, cand = cKDTree(centre.T).query(pts.T, k=k, workers=kernels.threads())
    cand = cand.reshape(pts.shape[1], k)
    xi = _candidate_coordinates(x, t, pts, cand)                   # (2, n, k)
    excess = np.abs(xi).max(axis=0)                                # (n, k)
    best = np.argmin(excess, axis=1)
    idx = np.arange(pts.shape[1])
    elem = cand[idx, best]
    xi_best = xi[:, idx, best]
    inside = excess[idx, best] <= 1 + CONTAINMENT
    return elem, np.clip(xi_best, -1.0, 1.0), inside


def interpolate(t: np.ndarray, elem: np.ndarray, xi: np.ndarray, nodal: np.ndarray) -> np.ndarray:
    """Values (k, n) of nodal fields (k, nnodes) at located points."""
    n = shape_functions(xi)                                        # (4, n)
    return np.einsum("kan,an->kn", nodal[:, t[:, elem]], n)


@lru_cache(maxsize=None)
def _reference_shape_values() -> np.ndarray:
    """Bilinear shape functions (4, nqp) at the 2×2 Gauss points of the model's basis
    (:class:`fem.model.GrainModel`, scikit-fem, intorder 2), in its order."""
    element = skfem.ElementQuad1()
    xi, _ = skfem.quadrature.get_quadrature(element.refdom, 2)
    phi = np.stack([element.lbasis(xi, i)[0] for i in range(4)])
    phi.flags.writeable = False      # shared by every caller
    return phi


def quadrature_points(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Positions (2, nel, nqp) of the 2×2 Gauss points of the quads (x, t), in the order of the
    model's basis: the bilinear map of the reference points (scikit-fem's
    ``global_coordinates``, without building a basis)."""
    return np.einsum("kae,aq->keq", x[:, t], _reference_shape_values())


def shape_values(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Bilinear shape functions (4, nel, nqp) at the model's quadrature points (the same on
    every element; a read-only broadcast)."""
    phi = _reference_shape_values()
    return np.broadcast_to(phi[:, None, :], (4, t.shape[1], phi.shape[1]))


def unchanged_elements(x_old, t_old, x_new, t_new) -> np.ndarray:
    """For each new element, the old element with the same corners in the same order (to
    round-off), or −1."""
    scale = SAME_NODE * (1.0 + np.abs(x_old).max())
    key_old = np.round(x_old[:, t_old] / scale).astype(np.int64).transpose(2, 1, 0)
    key_new = np.round(x_new[:, t_new] / scale).astype(np.int64).transpose(2, 1, 0)
    ko = key_old.reshape(key_old.shape[0], -1)
    kn = key_new.reshape(key_new.shape[0], -1)
    allk = np.concatenate([ko, kn])
    _, inv = np.unique(allk, axis=0, return_inverse=True)
    inv = inv.ravel()
    first = np.full(inv.max() + 1, -1)
    first[inv[:ko.shape[0]][::-1]] = np.arange(ko.shape[0])[::-1]
    return first[inv[ko.shape[0]:]]


def transfer_nodal(x_old, t_old, nodal_old, x_new):
    """Nodal fields (k, n_old) at the new nodes x_new: (values (k, n_new), number outside)."""
    elem, xi, inside = locate(x_old, t_old, x_new)
    return interpolate(t_old, elem, xi, nodal_old), int(np.sum(~inside))


def transfer_quadrature(x_old, t_old, values_old, x_new, t_new):
    """Quadrature fields (k, nel_old, nqp) onto the new mesh: (values (k, nel_new, nqp),
    recovered nodal values (k, n_old), number of new points outside the old mesh)."""
    qp_old = quadrature_points(x_old, t_old)
    nodal = recover(x_old, t_old, qp_old, values_old)
    qp_new = quadrature_points(x_new, t_new)
    nel, nqp = qp_new.shape[1:]
    elem, xi, inside = locate(x_old, t_old, qp_new.reshape(2, -1))
    out = interpolate(t_old, elem, xi, nodal).reshape(-1, nel, nqp)
    same = unchanged_elements(x_old, t_old, x_new, t_new)
    keep = same >= 0
    out[:, keep] = values_old[:, same[keep]]
    return out, nodal, int(np.sum(~inside.reshape(nel, nqp)[~keep]))


def project_velocity(x_old, t_old, v_old, mesh, density, mass, free) -> np.ndarray:
    """L2 projection of the old velocity field (2, n_old) onto the new mesh ``mesh``, as a dof
    vector (0 on the dofs not in ``free``): M v = ∫ ρ N v_old 2πr dA, with ``mass`` the new
    consistent mass (:func:`fem.mass.consistent_mass` of ``density``) and the old field taken
    at the points of the same quadrature (:func:`fem.mass.momentum_load`). It is the
    velocity of least ‖v_old − v‖ in the kinetic-energy norm, so it loses ½‖v_old − v‖²_M of
    kinetic energy (Pythagoras) and never gains any, and a field of the new mesh's space
    comes back exactly. Nodal interpolation can lose or gain energy: measured on the
    reference discharge, −0.11…−3.79 % across the rezonings, against −0.43…−1.51 % here."""
    qp = np.asarray(mass_basis(mesh).global_coordinates())
    nel, nqp = qp.shape[1:]
    elem, xi, _ = locate(x_old, t_old, qp.reshape(2, -1))
    rhs = momentum_load(mesh, density,
                        interpolate(t_old, elem, xi, v_old).reshape(2, nel, nqp))
    out = np.zeros(mass.shape[0])
    out[free] = OrderedFactor(mass.tocsc()[free][:, free]).solve(rhs[free])
    return out


def conserve_momentum(v: np.ndarray, mass, target: np.ndarray, free: np.ndarray) -> tuple[
        np.ndarray, np.ndarray]:
    """Velocity (dof vector, r and z interleaved) corrected so that the axial momentum Σ (M v)_z
    equals ``target[1]``; returns it and the correction (2,) as the mean added velocity per
    direction. Only the axial momentum is a conserved component of an axisymmetric body (a
    uniform radial velocity would be a radial expansion, not a translation), so v_r is left
    as interpolated. The correction is local and mass-weighted: Δv_z,i = c |v_z,i| on the free
    dofs, c = (P_target − P)/Σ (M |v_z|), so that grain at rest stays at rest and the kinetic
    energy changes only by the momentum's own mismatch (a uniform Δv moved the resting grain
    too); a field at rest everywhere gets a uniform Δv. ``mass`` is a lumped vector or a sparse
    consistent matrix (Σ M v = 1ᵀ M v, whose column sums are the lumped row-sum masses)."""
    out = v.copy()
    dofs = np.arange(1, v.size, 2)
    dofs_free = dofs[np.isin(dofs, free)]
    weight = np.zeros(v.size)
    weight[dofs_free] = np.abs(v[dofs_free])
    if not np.any(weight > 0):
        weight[dofs_free] = 1.0
    p_now = apply_mass(mass, v)[dofs].sum()
    per_unit = apply_mass(mass, weight)[dofs].sum()
    c = (target[1] - p_now) / per_unit if per_unit > 0 else 0.0
    out += c * weight
    col = apply_mass(mass, np.ones(v.size))[dofs_free].sum()
    return out, np.array([0.0, c * float(apply_mass(mass, weight)[dofs].sum()) / col
                          if col > 0 else 0.0])


def momentum(v: np.ndarray, mass) -> np.ndarray:
    """Total momentum Σ M v per direction (r, z) of a dof vector."""
    mv = apply_mass(mass, v)
    return np.array([mv[0::2].sum(), mv[1::2].sum()])
