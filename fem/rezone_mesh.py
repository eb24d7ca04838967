"""The new mesh of a rezoning, cut from the fixed pattern mesh along the deformed boundary.

The seed's algorithm (Martínez, Alfaro & Doblaré 2002, §2.2 and Fig. 3), step by step:

1. The boundary of the deformed old mesh is a closed polyline whose vertices are its boundary
   nodes, counter-clockwise (grain on the left), each segment carrying the old boundary tag.
2. The pattern node closest to each polyline vertex is moved onto the vertex (Fig. 3b). A node
   closest to several vertices goes to the one that leaves its elements least distorted (the
   largest smallest Jacobian ratio, :func:`fem.mesh_quality.jacobian_ratio`). A wall vertex
   left without a node whose loss would move the boundary (it is not on the chord of its
   neighbours) then takes a nearby wall node, free or held by a vertex whose loss moves
   nothing (an addition to the seed's rule: grain that slid over half a pattern element along
   the hopper wall lost the vertex next to the transition, the new boundary left the wall by
   3 mm, and 0.59 of the weight was out of balance after the stress projection). Vertices
   outside the pattern region (grain that has flowed below the outlet plane) attract no node.
3. Every pattern node is classified as inside, on or outside the polyline; "on" means within
   ``ON_TOLERANCE`` times the node's shortest pattern edge of it, and such a node is placed on
   the polyline (its closest point), so a node on the rigid wall follows the grain's slight
   penetration of it.
4. Every pattern element gets the seed's three-digit code (nodes inside, on, outside).
5. Mixed elements (some nodes inside and some outside) are transformed: an outside node that
   shares an edge with an inside node is moved onto the polyline (211 → 220, 301 → 310,
   202 → 220, Fig. 3c–d); what remains mixed is 121 with the outside node opposite the inside
   one, which becomes the triangle 120 (Fig. 3e), a degenerate quad whose outside corner is
   collapsed onto the next corner (seed: "triangular elements are defined as degenerated
   four-noded elements").
6. Elements with no inside node are removed, except all-"on" elements whose centre lies inside
   the polyline; unused nodes are removed (Fig. 3f).
7. Boundary tags (axis, outlet, hopper, bottom, cylinder, surface) are carried over: a new
   boundary edge lying on the polyline takes the tag of the old segment under its midpoint (the
   seed's group rule: a node between two nodes of a group belongs to it), any other (the cut of
   the outlet plane) the pattern's tag.

The pattern mesh (:func:`fem.mesh.pattern_mesh`) ends at the outlet plane z = 0: grain below it
is dropped by the rezoning (it has left the silo, and passed elements carry no load already,
:mod:`fem.dynamic`); its mass is accounted by :func:`clipped_volumes`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import skfem
from scipy.spatial import cKDTree

from fem.mesh import BOUNDARY_NAMES
from fem.mesh_quality import jacobian_ratio
from fem.patch_recovery import node_element_pairs

#: A node within this fraction of its shortest pattern edge of the polyline is "on" it. A value
#: no source settled: it must exceed the penalty penetration of the wall (~1e-3 of a wall
#: element, :mod:`fem.contact`) and stay well below one element.
ON_TOLERANCE = 0.05
INSIDE, ON, OUTSIDE = 0, 1, 2


class RezoneError(RuntimeError):
    """The new mesh could not be built (an element would invert)."""


# --- polyline geometry, vectorised over points × segments -------------------------------------

def boundary_loop(t: np.ndarray) -> np.ndarray:
    """Boundary nodes of a quad mesh (degenerate quads allowed) in counter-clockwise order.

    Boundary edges are the element edges met once; the elements are counter-clockwise, so each
    boundary edge a → b has the grain on its left and the loop follows them head to tail.
    """
    a, b = t.ravel(), np.roll(t, -1, axis=0).ravel()
    keep = a != b
    a, b = a[keep], b[keep]
    n = int(t.max()) + 1
    key = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    uniq, count = np.unique(key, return_counts=True)
    once = np.isin(key, uniq[count == 1])
    nxt = np.full(n, -1)
    nxt[a[once]] = b[once]
    start = int(a[once][0])
    loop = [start]
    for _ in range(int(once.sum())):   # a linked list: sequential by nature, O(boundary)
        nxt_node = int(nxt[loop[-1]])
        if nxt_node == start:
            break
        loop.append(nxt_node)
    if len(loop) != int(once.sum()):
        raise RezoneError(f"the mesh boundary is not one closed loop ({len(loop)} of "
                          f"{int(once.sum())} boundary edges reached)")
    return np.array(loop)


def segment_projection(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distance (n, m) of points p (2, n) to segments a → b (2, m), and the parameter ∈ [0, 1]
    of the closest point."""
    d = b - a
    rel = p[:, :, None] - a[:, None, :]
    len2 = np.maximum(d[0] ** 2 + d[1] ** 2, 1e-300)
    tau = np.clip((rel[0] * d[0] + rel[1] * d[1]) / len2, 0.0, 1.0)
    diff = rel - tau[None] * d[:, None, :]
    return np.hypot(diff[0], diff[1]), tau


def closest_points(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Closest point (2, n) on the polyline a → b of each point, its distance and segment."""
    dist, tau = segment_projection(p, a, b)
    seg = np.argmin(dist, axis=1)
    idx = np.arange(p.shape[1])
    t = tau[idx, seg]
    return a[:, seg] + t * (b - a)[:, seg], dist[idx, seg], seg, t


def inside_polygon(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Even–odd rule: whether each point (2, n) lies inside the closed polygon a → b."""
    y = p[1][:, None]
    crosses = (a[1][None] > y) != (b[1][None] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xr = a[0][None] + (y - a[1][None]) * (b[0] - a[0])[None] / (b[1] - a[1])[None]
    return np.sum(crosses & (p[0][:, None] < xr), axis=1) % 2 == 1


def polyline(x: np.ndarray, t: np.ndarray):
    """Boundary polyline of the mesh (x, t): loop node indices, segment starts and ends."""
    loop = boundary_loop(t)
    return loop, x[:, loop], x[:, np.roll(loop, -1)]


def edge_tags(mesh: skfem.MeshQuad, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The boundary tag of each edge (a[k], b[k]) of ``mesh`` ("" if untagged)."""
    n = mesh.p.shape[1]
    want = np.minimum(a, b).astype(np.int64) * n + np.maximum(a, b)
    out = np.full(a.shape, "", dtype=object)
    for name, facets in (mesh.boundaries or {}).items():
        f = mesh.facets[:, facets]
        keys = np.minimum(f[0], f[1]).astype(np.int64) * n + np.maximum(f[0], f[1])
        out[np.isin(want, keys)] = name
    return out


# --- the rezoning steps ------------------------------------------------------------------------

def _node_elements(t: np.ndarray, n: int) -> np.ndarray:
    """Elements of each node, (n, max degree) padded with −1."""
    nodes, elems = node_element_pairs(t)
    deg = np.bincount(nodes, minlength=n)
    out = np.full((n, max(int(deg.max()), 1)), -1)
    start = np.concatenate([[0], np.cumsum(deg)[:-1]])
    out[nodes, np.arange(nodes.size) - start[nodes]] = elems
    return out


def _quality_if_moved(p: np.ndarray, t: np.ndarray, inc: np.ndarray, node: np.ndarray,
                      target: np.ndarray) -> np.ndarray:
    """Smallest Jacobian ratio of the elements of each ``node`` if it were moved to ``target``
    (2, k), for k candidate moves at once."""
    elems = inc[node]                                           # (k, deg)
    valid = elems >= 0
    corners = t[:, np.where(valid, elems, 0)]                   # (4, k, deg)
    c = p[:, corners]                                           # (2, 4, k, deg)
    moved = corners == node[None, :, None]
    c = np.where(moved[None], target[:, None, :, None], c)
    c = c.reshape(2, 4, -1)                                     # elements (k, deg) flattened
    n_el = c.shape[2]
    flat_x = c.transpose(0, 2, 1).reshape(2, -1)                # corner j of element e: 4e + j
    flat_t = np.arange(4 * n_el).reshape(n_el, 4).T
    jr = jacobian_ratio(flat_x, flat_t).reshape(elems.shape)
    return np.where(valid, jr, np.inf).min(axis=1)


SNAP_CANDIDATES = 4
"""Pattern boundary nodes a cut-off wall vertex may take in step 2, its nearest ones (a chosen
number, not from a source)."""

CUT_OFF_TOLERANCE = 0.005
"""A vertex without a node is cut off when it lies farther than this fraction of the local
pattern edge from the chord of its neighbours (a chosen value, not from a source: above the
penalty penetration, ~1e-3 of a wall element, and below the 3.8 mm (0.024 of the edge) that
put 0.59 of the weight out of balance next to the 18° hopper's transition)."""

RESCUE_MIN_JACOBIAN = 0.3
"""A cut-off vertex takes a node only where the node's elements keep a Jacobian ratio of at
least this (a chosen value, not from a source; new meshes of the reference discharge start at
0.5–0.67)."""


def cut_off_distance(verts: np.ndarray) -> np.ndarray:
    """Distance of each vertex of a closed polyline (2, nv) from the chord of its two
    neighbours: how far the boundary moves where the vertex gets no node."""
    prev, nxt = np.roll(verts, 1, axis=1), np.roll(verts, -1, axis=1)
    chord = nxt - prev
    cross = chord[0] * (verts[1] - prev[1]) - chord[1] * (verts[0] - prev[0])
    return np.abs(cross) / np.maximum(np.hypot(*chord), 1e-300)


def _snap(p: np.ndarray, t: np.ndarray, verts: np.ndarray, usable: np.ndarray,
          eligible: np.ndarray, boundary: np.ndarray, cut_off: np.ndarray):
    """Step 2: move the pattern node closest to each usable vertex onto it (conflicts resolved
    by the least distortion), then give a node to the ``eligible`` (cut-off wall) vertices left
    without one (:func:`_keep_cut_off`). Returns the moved coordinates and the moved node
    indices."""
    p = p.copy()
    vidx = np.flatnonzero(usable)
    if vidx.size == 0:
        return p, np.empty(0, int)
    _, near = cKDTree(p.T).query(verts[:, vidx].T)
    inc = _node_elements(t, p.shape[1])
    quality = _quality_if_moved(p, t, inc, near, verts[:, vidx])
    order = np.lexsort((-quality, near))                        # per node, best move first
    nodes, first = np.unique(near[order], return_index=True)
    chosen = vidx[order[first]]
    nodes, chosen = _keep_cut_off(p, t, inc, verts, nodes, chosen, eligible, boundary,
                                  cut_off)
    old = p[:, nodes].copy()
    p[:, nodes] = verts[:, chosen]
    for _ in range(3):                                          # undo moves that invert
        bad = jacobian_ratio(p, t) <= 0.0
        undo = np.isin(nodes, t[:, bad]) & np.any(p[:, nodes] != old, axis=0)
        if not undo.any():
            break
        p[:, nodes[undo]] = old[:, undo]
    moved = nodes[np.any(p[:, nodes] != old, axis=0)]
    return p, moved


def _keep_cut_off(p, t, inc, verts, nodes, chosen, eligible, boundary, cut_off):
    """The moves (``nodes`` onto the vertices ``chosen``) with a node for each ``eligible``
    vertex left without one: the nearest of its ``SNAP_CANDIDATES`` nearest pattern
    ``boundary`` nodes that is free, else held by a vertex that is not ``cut_off`` and whose
    neighbours keep their nodes (it then loses it, and the boundary does not move), where the
    move keeps ``RESCUE_MIN_JACOBIAN``; one node to a vertex, the nearest first."""
    n_v = verts.shape[1]
    kept = np.zeros(n_v, bool)
    kept[chosen] = True
    lost = np.flatnonzero(eligible & ~kept)
    if lost.size == 0:
        return nodes, chosen
    owner = np.full(p.shape[1], -1)
    owner[nodes] = chosen
    k = min(SNAP_CANDIDATES, boundary.size)
    dist, cand = cKDTree(p[:, boundary].T).query(verts[:, lost].T, k=k)
    dist, cand = dist.reshape(lost.size, k), boundary[cand.reshape(lost.size, k)]
    own = owner[cand]
    prev, nxt = (own - 1) % n_v, (own + 1) % n_v
    v = lost[:, None]
    harmless = ~cut_off[own] & (kept[prev] | (prev == v)) & (kept[nxt] | (nxt == v))
    snapped = p.copy()
    snapped[:, nodes] = verts[:, chosen]
    quality = _quality_if_moved(snapped, t, inc, cand.ravel(), np.repeat(verts[:, lost], k,
                                                                        axis=1))
    allowed = ((own < 0) | harmless) & (quality.reshape(cand.shape) >= RESCUE_MIN_JACOBIAN)
    score = np.where(allowed, dist + (own >= 0) * (dist.max() + 1.0), np.inf)  # free first
    pick = np.argmin(score, axis=1)
    row = np.arange(lost.size)
    has = np.isfinite(score[row, pick])
    node, d, lost = cand[row, pick][has], dist[row, pick][has], lost[has]
    order = np.lexsort((d, node))
    node, first = np.unique(node[order], return_index=True)
    stay = ~np.isin(nodes, node)
    return np.concatenate([nodes[stay], node]), np.concatenate([chosen[stay], lost[order[first]]])


def _shortest_edge(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Shortest non-degenerate pattern edge at each node."""
    a, b = t.ravel(), np.roll(t, -1, axis=0).ravel()
    length = np.hypot(*(p[:, b] - p[:, a]))
    ok = length > 0
    h = np.full(p.shape[1], np.inf)
    np.minimum.at(h, a[ok], length[ok])
    np.minimum.at(h, b[ok], length[ok])
    return h


def element_codes(state: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The seed's three-digit code of each element: 100 n_inside + 10 n_on + n_outside (the
    corners of a degenerate quad counted once)."""
    distinct = np.ones(t.shape, bool)
    distinct[1:] = t[1:] != t[:-1]
    distinct[0] = t[0] != t[-1]
    s = state[t]
    count = [np.sum((s == k) & distinct, axis=0) for k in (INSIDE, ON, OUTSIDE)]
    return 100 * count[0] + 10 * count[1] + count[2]


@dataclass
class RezonedMesh:
    """The new mesh and what the rezoning did to the pattern."""

    mesh: skfem.MeshQuad
    pattern_nodes: np.ndarray          # pattern node of each new node
    polygon: np.ndarray                # (2, nv) the deformed boundary polyline
    codes: dict = field(default_factory=dict)   # pattern element codes before step 5
    snapped: int = 0                   # nodes moved onto a vertex (step 2)
    projected: int = 0                 # nodes placed on the polyline (steps 3 and 5)
    triangles: int = 0                 # degenerate quads (step 5)
    removed: int = 0                   # pattern elements removed (step 6)


def rezone_mesh(x_old: np.ndarray, old_mesh: skfem.MeshQuad, pattern: skfem.MeshQuad,
                *, cells: np.ndarray | None = None,
                on_tolerance: float = ON_TOLERANCE) -> RezonedMesh:
    """The new mesh: the part of ``pattern`` inside the boundary of the old mesh at positions
    ``x_old`` (2, n_old), by the steps of the module docstring; ``cells`` the old elements
    that count (default all; the discharge passes the active ones)."""
    t_old = old_mesh.t if cells is None else cells
    loop, a, b = polyline(x_old, t_old)
    seg_tag = edge_tags(old_mesh, loop, np.roll(loop, -1))
    p0, t = pattern.p.astype(float), pattern.t.copy()
    h = _shortest_edge(p0, t)
    # step 2 (vertices inside the pattern region or within tolerance of its boundary)
    pattern_loop, pa, pb = polyline(p0, t)
    _, d_pat, _, _ = closest_points(a, pa, pb)
    _, near_h = cKDTree(p0.T).query(a.T)
    on_boundary = d_pat <= on_tolerance * h[near_h]
    usable = inside_polygon(a, pa, pb) | on_boundary
    cut_off = cut_off_distance(a) > CUT_OFF_TOLERANCE * h[near_h]
    p, snapped = _snap(p0, t, a, usable, on_boundary & cut_off, pattern_loop, cut_off)
    # step 3
    cp, dist, _, _ = closest_points(p, a, b)
    on = dist <= on_tolerance * h
    on[snapped] = True
    state = np.where(on, ON, np.where(inside_polygon(p, a, b), INSIDE, OUTSIDE))
    projected = on.copy()
    projected[snapped] = False
    p[:, projected] = cp[:, projected]
    # step 4
    code = element_codes(state, t)
    codes = {f"{c:03d}": int(n) for c, n in zip(*np.unique(code, return_counts=True))}
    # step 5a: outside nodes sharing an edge with an inside node go onto the polyline
    mixed = (code // 100 > 0) & (code % 10 > 0)
    s = state[t]
    nxt, prv = np.roll(s, -1, axis=0), np.roll(s, 1, axis=0)
    move = (s == OUTSIDE) & ((nxt == INSIDE) | (prv == INSIDE)) & mixed[None]
    move_nodes = np.unique(t[move])
    p[:, move_nodes] = cp[:, move_nodes]
    state[move_nodes] = ON
    # step 5b: 121 → triangle 120, the outside corner collapsed onto the next corner
    code = element_codes(state, t)
    mixed = (code // 100 > 0) & (code % 10 > 0)
    s = state[t]
    collapse = (s == OUTSIDE) & mixed[None]
    if collapse.any():
        k, e = np.nonzero(collapse)
        t[k, e] = t[(k + 1) % 4, e]
    code = element_codes(state, t)
    # step 6
    distinct = np.ones(t.shape, bool)
    distinct[1:] = t[1:] != t[:-1]
    distinct[0] = t[0] != t[-1]
    n_distinct = distinct.sum(axis=0)
    centre = p[:, t].mean(axis=1)
    all_on = (code // 100 == 0) & (code % 10 == 0)
    keep = (n_distinct >= 3) & (code % 10 == 0) & \
        ((code // 100 > 0) | (all_on & inside_polygon(centre, a, b)))
    t_new = t[:, keep]
    jr = jacobian_ratio(p, t_new)
    if np.any(jr <= 0.0):
        raise RezoneError(f"{int(np.sum(jr <= 0))} element(s) of the new mesh would invert "
                          f"(worst Jacobian ratio {jr.min():.3g})")
    used = np.unique(t_new)
    renumber = np.full(p.shape[1], -1)
    renumber[used] = np.arange(used.size)
    t_new = renumber[t_new]
    p_new = p[:, used]
    mesh = _tagged_mesh(p_new, t_new, pattern, used, a, b, seg_tag,
                        on_tolerance * h[used])
    return RezonedMesh(mesh, used, a.copy(), codes, int(snapped.size),
                       int(projected.sum() + move_nodes.size),
                       int(np.sum(n_distinct[keep] == 3)), int(np.sum(~keep)))


def _tagged_mesh(p, t, pattern, pattern_nodes, a, b, seg_tag, tol) -> skfem.MeshQuad:
    """Step 7: a MeshQuad of (p, t) with the boundary tags carried over."""
    from fem.mesh import facet_indices, quad_mesh
    m = quad_mesh(p, t)
    loop = boundary_loop(t)
    ea, eb = loop, np.roll(loop, -1)
    mid = 0.5 * (p[:, ea] + p[:, eb])
    _, dist, seg, _ = closest_points(mid, a, b)
    on_old = dist <= np.minimum(tol[ea], tol[eb])
    tags = np.where(on_old, seg_tag[seg], "")
    pattern_tag = edge_tags(pattern, pattern_nodes[ea], pattern_nodes[eb])
    tags = np.where((tags == "") | ~on_old, pattern_tag, tags)
    tags = np.where(tags == "", "surface", tags)
    bounds = {}
    for name in BOUNDARY_NAMES:
        sel = tags == name
        if sel.any():
            bounds[name] = facet_indices(m, ea[sel], eb[sel])
    return m.with_boundaries(bounds)


def clipped_volumes(x: np.ndarray, t: np.ndarray, z_min: float = 0.0) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Axisymmetric volume 2π∫r dA of each straight-edged element (x, t) and of its part above
    z = z_min, by Green's theorem on the boundary, ∫r dA = −∮ r (z − z_min) dr, whose integrand
    vanishes on the cut line, so the clipped part needs only the edges' parts above it."""
    c = x[:, t]                                   # (2, 4, nel)
    d = np.roll(c, -1, axis=1)

    def edge_integral(p, q):
        # −∫ r (z − z_min) dr along p → q, exact for a straight edge (Simpson is exact: cubic)
        m = 0.5 * (p + q)
        f = lambda y: y[0] * (y[1] - z_min)
        return -(q[0] - p[0]) * (f(p) + 4 * f(m) + f(q)) / 6.0

    full = edge_integral(c, d).sum(axis=0)
    za, zb = c[1] - z_min, d[1] - z_min
    with np.errstate(divide="ignore", invalid="ignore"):
        cut = np.where(za != zb, za / (za - zb), 0.0)    # parameter where the edge meets z_min
    cut_pt = c + cut[None] * (d - c)
    lo = np.where(za >= 0, c, cut_pt)
    hi = np.where(zb >= 0, d, cut_pt)
    both_below = (za < 0) & (zb < 0)
    part = np.where(both_below, 0.0, edge_integral(lo, hi)).sum(axis=0)
    return 2 * np.pi * full, 2 * np.pi * part
