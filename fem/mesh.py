"""Structured, graded quadrilateral meshes of the grain in an axisymmetric silo.

Coordinates: r = x[0], z = x[1] upward, origin at the centre of the outlet plane (DESIGN §3).
The grain region is one logical block of ``n_radial`` × ``n_rows`` bilinear quads. Node (i, j),
i = 0 … n_radial across, j = 0 … n_rows upward, lies on the straight *row line* j from the axis
point (0, a_j) to the wall point W_j: x = (0, a_j) + ξ_i (W_j − (0, a_j)). Row 0 is the outlet
plane (z = 0), the last row is the free surface, column 0 the axis and column ``n_radial`` the
wall, so every boundary is a set of logical indices.

Rows are not horizontal: they run from the axis height a_j to the wall height z_j.
- Hopper: the wall heights are a geometric progression over the hopper (largest/smallest =
  ``mesh.grading``, smallest at the outlet) and a_j = z_j (1 + δ_T/h) with δ_T = R tan(α/2), so
  that the row through the cylinder–hopper corner bisects the obtuse wall angle 180° − α (both
  wall elements there get 90° − α/2 instead of 90° and 90° − α).
- Flat bottom: radially, the outlet edge r_o is a node and element widths shrink geometrically
  towards it from both sides (the same grading). A bottom layer of ``n_hopper`` rows lies below
  the cylinder rows: uniform at the wall over h_w = R/2, graded geometrically on the axis over
  h_a ≤ h_w chosen so that its first row is as tall as the elements at the outlet edge are wide
  (h_a = h_w for a closed bottom). Elements are so small and square at the outlet, and not
  needlessly flat at the far wall.
- Cylinder: ``n_cylinder`` uniform rows at the wall; the axis offset a − z goes linearly to the
  surface value (0 for a level top, R tan φ_r for the pile, whose surface is one straight row).
Straight row lines make the boundaries exact, so the meshed volume equals the grain volume to
round-off. Both ends of the rows rise with j, so rows never cross (positive Jacobians).
"""

from __future__ import annotations

import math

import numpy as np
import skfem

from bench.scene import Fill, Mesh, SceneError, Silo

#: Height of that layer at the wall (and on the axis for a closed bottom), as a fraction of R.
BOTTOM_LAYER_MAX_RADII = 0.5
#: Bound on the bottom layer height and on the transition row offset, as a fraction of the fill
#: height at the wall, so that the cylinder rows keep at least half their height on the axis.
ROW_OFFSET_MAX_FILL = 0.5

BOUNDARY_NAMES = ("axis", "cylinder", "hopper", "outlet", "bottom", "surface")


def geometric_sizes(n: int, total: float, ratio: float) -> np.ndarray:
    """``n`` sizes summing to ``total``, growing geometrically with largest/smallest = ratio."""
    if n == 1 or ratio == 1.0:
        return np.full(n, total / n)
    q = ratio ** (1.0 / (n - 1))
    sizes = q ** np.arange(n)
    return total * sizes / sizes.sum()


def surface_heights(silo: Silo, fill: Fill) -> tuple[float, float]:
    """Heights above the outlet of the free surface on the axis and at the wall.

    Level top: both at the fill height. Pile: a full cone at the repose angle φ_r whose edge lies
    h_o = R tan φ_r / 3 below the equivalent level surface (EN 1991-4:2006 5.2.1, eq. (5.78):
    h_o = d_c/6 · tan φ_r), so its apex is 2/3 R tan φ_r above it and the volumes are equal.
    """
    level = silo.hopper_height + fill.height
    if fill.top == "level":
        return level, level
    t = silo.radius * math.tan(math.radians(fill.repose_angle))
    return level + 2.0 * t / 3.0, level - t / 3.0


def _radial_fractions(silo: Silo, mesh: Mesh) -> tuple[np.ndarray, int]:
    """Column positions ξ_i ∈ [0, 1] along the row lines and the column index of the outlet edge.

    Hopper: uniform (the outlet edge is the wall column). Flat bottom with an outlet: the outlet
    edge r_o is a node; element widths shrink geometrically towards it from both sides with the
    mesh grading, and the split of columns makes the two smallest widths closest.
    """
    n = mesh.n_radial
    if not silo.flat_bottom:
        return np.linspace(0.0, 1.0, n + 1), n
    R, ro = silo.radius, silo.outlet_radius
    if ro <= 0.0:
        return np.linspace(0.0, 1.0, n + 1), 0
    if n < 2:
        raise SceneError(f"[mesh] n_radial = {n}: a flat bottom with an outlet needs "
                         "n_radial >= 2 (a node at the outlet edge)")
    best = None
    for n_in in range(1, n):
        inside = geometric_sizes(n_in, ro, mesh.grading)[::-1]    # smallest at r_o
        outside = geometric_sizes(n - n_in, R - ro, mesh.grading)  # smallest at r_o
        mismatch = abs(math.log(inside[-1] / outside[0]))
        if best is None or mismatch < best[0]:
            best = (mismatch, n_in, inside, outside)
    _, n_in, inside, outside = best
    r = np.concatenate([[0.0], np.cumsum(inside), ro + np.cumsum(outside)])
    r[n_in], r[-1] = ro, R
    return r / R, n_in


def _row_ends(silo: Silo, fill: Fill, mesh: Mesh,
              outlet_width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-line ends: axis heights a_j, wall radii r_j and wall heights z_j (each n_rows + 1).

    Both ends rise monotonically with j, so straight row lines never cross. The lower block
    (``n_hopper`` rows) is the hopper, or the bottom layer of a flat bottom; the upper block
    (``n_cylinder`` rows) is uniform at the wall, and its axis offset δ = a − z goes linearly from
    the value at the top of the lower block to the surface value.
    """
    R, ro, nl = silo.radius, silo.outlet_radius, mesh.n_hopper
    z_axis, z_edge = surface_heights(silo, fill)
    if z_edge <= silo.hopper_height:
        raise SceneError(f"[fill] height = {fill.height:g} m with [fill] top = 'pile': the pile "
                         f"edge lies {silo.hopper_height - z_edge:g} m below the "
                         f"{'bottom' if silo.flat_bottom else 'transition'}; the mesh needs "
                         "the grain surface to meet the cylinder wall (raise the fill height "
                         "above R tan(repose_angle)/3)")
    if silo.flat_bottom:
        # Bottom layer: graded on the axis, first row as tall as the elements at the outlet
        # edge are wide; uniform and taller at the wall.
        h_wall = min(BOTTOM_LAYER_MAX_RADII * R, ROW_OFFSET_MAX_FILL * z_edge)
        unit = geometric_sizes(nl, 1.0, mesh.grading)
        h_axis = min(outlet_width / unit[0], h_wall) if ro > 0 else h_wall
        z_low = np.linspace(0.0, h_wall, nl + 1)
        a_low = np.concatenate([[0.0], np.cumsum(h_axis * unit)])
        a_low[-1] = h_axis
        r_low = np.full(nl + 1, R)
    else:
        h = silo.hopper_height
        alpha = math.radians(silo.hopper_half_angle)
        delta_t = min(R * math.tan(alpha / 2.0),
                      z_axis - z_edge + ROW_OFFSET_MAX_FILL * (z_edge - h))
        z_low = np.concatenate([[0.0], np.cumsum(geometric_sizes(nl, h, mesh.grading))])
        z_low[-1] = h
        a_low = z_low * (1.0 + delta_t / h)
        r_low = ro + z_low * math.tan(alpha)
        r_low[-1] = R
    h_top = z_low[-1]
    z_up = np.linspace(h_top, z_edge, mesh.n_cylinder + 1)
    d0, d1 = a_low[-1] - h_top, z_axis - z_edge
    a_up = z_up + d0 + (d1 - d0) * (z_up - h_top) / (z_edge - h_top)
    a_up[-1] = z_axis
    return (np.concatenate([a_low, a_up[1:]]), np.concatenate([r_low, np.full(mesh.n_cylinder, R)]),
            np.concatenate([z_low, z_up[1:]]))


def _facets(m: skfem.MeshQuad, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices into ``m.facets`` of the edges (a[k], b[k])."""
    n = m.p.shape[1]
    keys = m.facets.min(axis=0).astype(np.int64) * n + m.facets.max(axis=0)
    order = np.argsort(keys)
    want = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    return order[np.searchsorted(keys, want, sorter=order)]


facet_indices = _facets   # public name: the rezoning tags the boundaries of its new meshes


def quad_mesh(p: np.ndarray, t: np.ndarray) -> skfem.MeshQuad:
    """``skfem.MeshQuad(p, t)`` of C-contiguous arrays (given others, scikit-fem copies them and
    logs a warning for every mesh of more than 1000 nodes or elements)."""
    return skfem.MeshQuad(np.ascontiguousarray(p), np.ascontiguousarray(t))


def silo_mesh(silo: Silo, fill: Fill, mesh: Mesh) -> skfem.MeshQuad:
    """Graded structured mesh of the grain with tagged boundaries (see the module docstring).

    Boundaries: "axis" (r = 0), "cylinder" (r = R), "hopper" (cone wall, hoppers only),
    "outlet" (z = 0, r ≤ r_o; absent for a closed flat bottom), "bottom" (z = 0, r_o ≤ r ≤ R,
    flat bottoms only), "surface" (free top). Tagged by logical (i, j) indices.
    """
    xi, i_out = _radial_fractions(silo, mesh)
    width = silo.radius * np.diff(xi)
    a, r_wall, z_wall = _row_ends(silo, fill, mesh, width[max(i_out - 1, 0):i_out + 1].min())
    nr, ny = mesh.n_radial, a.size - 1
    r = xi[None, :] * r_wall[:, None]                                  # (ny+1, nr+1)
    zz = a[:, None] + xi[None, :] * (z_wall - a)[:, None]
    p = np.vstack([r.ravel(), zz.ravel()])
    node = np.arange((ny + 1) * (nr + 1)).reshape(ny + 1, nr + 1)
    t = np.vstack([node[:-1, :-1].ravel(), node[:-1, 1:].ravel(),
                   node[1:, 1:].ravel(), node[1:, :-1].ravel()])
    m = quad_mesh(p, t)
    jt = mesh.n_hopper
    chains = {"axis": node[:, 0], "surface": node[-1, :]}
    if silo.flat_bottom:
        chains["cylinder"] = node[:, -1]
        chains["bottom"] = node[0, i_out:]
        if i_out > 0:
            chains["outlet"] = node[0, :i_out + 1]
    else:
        chains["cylinder"] = node[jt:, -1]
        chains["hopper"] = node[:jt + 1, -1]
        chains["outlet"] = node[0, :]
    return m.with_boundaries({name: _facets(m, c[:-1], c[1:]) for name, c in chains.items()})


def pattern_mesh(silo: Silo, mesh: Mesh, top: float | None = None) -> skfem.MeshQuad:
    """Fixed mesh of the whole silo volume for rezoning (DESIGN §1, seed §2.2).

    The same structure as :func:`silo_mesh` with a level top at ``top`` (height above the outlet
    plane; default the top of the wall) and ``mesh.n_cylinder`` rows in the cylinder.
    """
    top = silo.hopper_height + silo.cylinder_height if top is None else top
    bottom = silo.hopper_height
    if top <= bottom:
        raise SceneError(f"pattern mesh top = {top:g} m must be above the transition at "
                         f"{bottom:g} m")
    return silo_mesh(silo, Fill(height=top - bottom, top="level"), mesh)


def boundary_nodes(m: skfem.MeshQuad, name: str) -> np.ndarray:
    """Node indices on the tagged boundary ``name``, ordered along it.

    Order: upward along the axis, the hopper and the cylinder; outward from the axis along the
    outlet, the bottom and the surface. Node numbers of :func:`silo_mesh` grow in that direction
    (node (i, j) is j (n_radial + 1) + i), so the order is topological and survives any
    deformation of the coordinates. Empty for a boundary the mesh does not have.
    """
    if name not in BOUNDARY_NAMES:
        raise ValueError(f"unknown boundary {name!r}; allowed: {', '.join(BOUNDARY_NAMES)}")
    if m.boundaries is None or name not in m.boundaries:
        return np.empty(0, dtype=np.int64)
    return np.unique(m.facets[:, m.boundaries[name]])
