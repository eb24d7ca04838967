"""Node-to-rigid-polyline frictional contact (penalty, Coulomb, stick/slip, finite sliding).

The wall is a polyline of straight segments ordered from the axis along the wall contour
upward (outlet plate, hopper or bottom, cylinder); the grain lies on its left, so the unit
normal n = (−t_z, t_r) of a segment with direction t points into the grain. A silo's grain
region (plate, cone or flat bottom, cylinder) is convex, so near a vertex where the wall turns
towards the grain (every junction of a silo wall) the solid wall is the union of the two
segments' exterior half-planes. Each slave node is therefore paired with every segment whose
line it may touch: the segment's extent, extended indefinitely past a vertex that turns
towards a present neighbour (and past the polyline ends); re-evaluated every iteration from
the current position, so a node slides from the hopper to the cylinder through the corner with
forces that stay continuous (finite sliding).

Past a free end of the polyline (the outlet edge, once the outlet is removed) the wall is a
plate with an edge face. A node within the segment's range that lies deeper below it than its
distance d from the end plus an allowance δ has come round the edge (from under the plate in
the opening): the edge face pushes it back along −t with k_N d, frictionless (the closest
face of the convex corner; a documented choice). Without it such a node met the top face's
full k_N |g| at once (measured: a node 2.7 mm below the plate kicked to 66 m/s and an element
inverted, a flat-bottomed lab silo of soft grain at 0.105 s). δ (``edge_allowance``, a length;
``EDGE_ALLOWANCE`` of the wall element size in :func:`fem.model.wall_from_scene`) lies far
above the penetration of a node resting on the wall, ~(p_n/M)(h/c), so that the node at the
edge keeps the support it had when the outlet opened.

Per pair: gap g = (x − a)·n, normal force N = k_N ⟨−g⟩ (no force in tension, g > 0);
tangential elastic predictor / slip corrector on the slide along t, with the stick point as
history: T_trial = −k_T (slide − anchor), slip when |T_trial| ≥ μN, then T = μN sign(T_trial)
(Wriggers, *Computational Contact Mechanics*, 2006, §5.2 and §10.3; Laursen 2002, §5). A pair
that first touches (N = T_trial = 0) starts as slipping. k_N = ε_N A and k_T = ε_T A with A the
node's tributary area; the slip linearisation gives an unsymmetric tangent.

Penalty size (a documented choice, research note fem.md §5.4): ε_N = c M / h with c =
``scene.fem.contact_penalty``, M = E(1−ν)/((1+ν)(1−2ν)) the P-wave modulus of the grain and h the
mean length of the grain-element edges on the wall. The penetration it leaves is ~ p_n / ε_N,
i.e. (p_n/M)(h/c), a fraction 1/c of the elastic strain of one wall element; it is reported.
The stick penalty is scaled on the grain's shear modulus G instead, ε_T = c_T c G / h with
c_T = ``STICK_SHEAR_RATIO`` (:func:`tangential_ratio` gives ε_T/ε_N = c_T G/M): the stick spring
acts in series with the shear of the wall elements, and M/G = 2(1−ν)/(1−2ν) grows without bound
as ν → ½ (51 at ν = 0.49). Tied to M, the stick spring was 500× the shear stiffness of a wall
element there, so that a slide error of round-off size flipped stick and slip and Newton cycled
between active sets from the first increment. c_T = 0.6 gives ε_T/ε_N = 0.1 at ν = 0.4.

Alternatively (``slip_length`` γ > 0, scene key ``fem.stick_slip_length``) the stick spring of
each pair is k_T = μN/γ, so that a sticking pair reaches the Coulomb limit after the same
elastic slip γ whatever its pressure and the grain's stiffness: the "stiffness method for
sticking friction" of ABAQUS/Standard's penalty friction, whose allowable elastic slip is an
absolute distance or a fraction of a characteristic contact length (Abaqus/CAE User's Guide,
"Configuring tangential behavior using the Penalty friction formulation", Elastic Slip; the
stiffness rule μ·N over the permitted elastic slip as in the Nastran BFRIC entry, remark 3).
Then T_trial = −(μN/γ)(slide − anchor), and in stick as in slip d(−T)/dx = k_T t + (T/N) k_N n.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WALL_PARTS = ("outlet", "hopper", "bottom", "cylinder")
PART_LABEL = f"<U{max(map(len, WALL_PARTS))}"   # the dtype of ContactForces.part
CLOSED_GAP = 1e-10  # reference offsets below this fraction of the wall length are round-off
TANGENTIAL_RATIO = 0.1  # default ε_T / ε_N of a RigidWall built directly
STICK_SHEAR_RATIO = 0.6  # ε_T h / (c G): the stick spring against the grain's shear modulus


def p_wave_modulus(young: float, poisson: float) -> float:
    """M = E(1−ν)/((1+ν)(1−2ν)), the constrained (oedometric) modulus."""
    return young * (1 - poisson) / ((1 + poisson) * (1 - 2 * poisson))


def tangential_ratio(poisson: float) -> float:
    """ε_T/ε_N = STICK_SHEAR_RATIO · G/M = STICK_SHEAR_RATIO (1 − 2ν)/(2(1 − ν))."""
    return STICK_SHEAR_RATIO * (1 - 2 * poisson) / (2 * (1 - poisson))


@dataclass
class ContactForces:
    """Per-slave-node contact state of one evaluation (forces act on the grain)."""

    position: np.ndarray      # (ns, 2) current node positions
    gap: np.ndarray           # (ns,) signed normal gap of the dominant pair, < 0 = penetration
    normal: np.ndarray        # (ns, 2) wall normal into the grain of the dominant pair
    tangent: np.ndarray       # (ns, 2) wall direction (increasing s) of the dominant pair
    s: np.ndarray             # (ns,) arc length of the wall point along the polyline
    part: np.ndarray          # (ns,) part label of the wall point
    normal_force: np.ndarray  # (ns,) ΣN ≥ 0 over the node's pairs
    tangential_force: np.ndarray  # (ns,) ΣT, each along its +tangent (upward along the wall)
    active: np.ndarray        # (ns,) bool, some gap closed
    slipping: np.ndarray      # (ns,) bool, every closed pair on the Coulomb limit
    anchor: np.ndarray        # (ns, nseg) trial stick points as slides (history to commit)
    stiffness: np.ndarray     # (ns, 2, 2) d(−force)/dx
    force_vector: np.ndarray  # (ns, 2) total contact force on each grain node
    pair_normal_force: np.ndarray      # (ns, nseg) per node–segment pair
    pair_tangential_force: np.ndarray  # (ns, nseg)
    pair_slipping: np.ndarray          # (ns, nseg)
    pair_gap: np.ndarray               # (ns, nseg), NaN where the pair is not considered

    @property
    def force(self) -> np.ndarray:
        """(ns, 2) total contact force on each grain node."""
        return self.force_vector

    @property
    def max_penetration(self) -> float:
        pen = -np.nan_to_num(self.pair_gap, nan=np.inf)[self.pair_normal_force > 0]
        return float(pen.max()) if pen.size else 0.0


def _pair_buffers(shape: tuple) -> list[np.ndarray]:
    """The compiled loops' (ns, nseg) pair arrays: gap, normal force, tangential force, stick
    point; candidate, edge, active and slipping flags."""
    return [np.empty(shape) for _ in range(4)] + [np.empty(shape, bool) for _ in range(4)]


def output_buffers(shape: tuple) -> dict:
    """Arrays for :meth:`RigidWall.evaluate`'s ``out``, for ``shape`` = (ns, nseg): the pair
    arrays, each node's stiffness, force, dominant pair and arc length, and the
    :class:`ContactForces` fields derived from them."""
    ns = shape[0]
    return dict(pair=_pair_buffers(shape), stiffness=np.empty((ns, 2, 2)),
                force=np.empty((ns, 2)), dom=np.empty(ns, np.int64), s_on=np.empty(ns),
                position=np.empty((ns, 2)), gap=np.empty(ns), normal=np.empty((ns, 2)),
                tangent=np.empty((ns, 2)), part=np.empty(ns, PART_LABEL),
                normal_force=np.empty(ns), tangential_force=np.empty(ns),
                active=np.empty(ns, bool), slipping=np.empty(ns, bool),
                pair_gap=np.empty(shape))


class RigidWall:
    """A rigid polyline wall with Coulomb friction and penalty contact.

    ``vertices`` (nv, 2) ordered from the axis along the wall upward, ``parts`` one label per
    segment (one of WALL_PARTS), ``friction`` μ, ``penalty`` ε_N in Pa/m, ``slip_length`` γ
    in m (> 0: the stick spring μN/γ instead of ε_T; module docstring), ``edge_allowance`` δ in
    m (past a free end, module docstring).
    """

    def __init__(self, vertices, parts, *, friction: float, penalty: float,
                 tangential_ratio: float = TANGENTIAL_RATIO, slip_length: float = 0.0,
                 edge_allowance: float = 0.0):
        parts = tuple(parts)
        bad = sorted(set(parts) - set(WALL_PARTS))
        if bad:
            raise ValueError(f"wall parts {bad} are not among {WALL_PARTS}")
        self.parts = parts
        self._labels = np.asarray(parts, dtype=PART_LABEL)
        self.friction = float(friction)
        self.penalty = float(penalty)
        self.tangential_penalty = float(penalty) * tangential_ratio
        if slip_length < 0:
            raise ValueError(f"slip length {slip_length} < 0")
        self.slip_length = float(slip_length)
        self.edge_allowance = float(edge_allowance)
        self.scale = {p: 1.0 for p in set(parts)}
        self._scratch = {}       # the compiled loops' temporaries, per number of nodes
        self.set_vertices(vertices)

    def set_vertices(self, vertices) -> None:
        """Replace the vertex positions (same number), e.g. by a deformed shell."""
        v = np.asarray(vertices, float)
        if v.shape != (len(self.parts) + 1, 2):
            raise ValueError(f"wall needs {len(self.parts) + 1} vertices, got {v.shape}")
        d = np.diff(v, axis=0)
        self.length = np.hypot(d[:, 0], d[:, 1])
        if np.any(self.length <= 0):
            raise ValueError("wall polyline has a zero-length segment")
        self.vertices = v
        self.direction = d / self.length[:, None]
        self.normal = np.column_stack([-self.direction[:, 1], self.direction[:, 0]])
        self.s_vertex = np.concatenate([[0.0], np.cumsum(self.length)])
        cross = self.direction[:-1, 0] * self.direction[1:, 1] - \
            self.direction[:-1, 1] * self.direction[1:, 0]
        self.concave = cross > 0  # interior vertex turning towards the grain
        self._law_arrays = None   # the compiled loops' segment arguments, until a change

    def set_part_scale(self, part: str, factor: float) -> None:
        """Scale the penalty of every segment of ``part`` by ``factor`` in [0, 1] (0 = removed)."""
        if part not in self.scale:
            raise ValueError(f"wall has no part {part!r}; parts: {sorted(self.scale)}")
        if not 0.0 <= factor <= 1.0:
            raise ValueError(f"part scale {factor} outside [0, 1]")
        if self.scale[part] != float(factor):
            self.scale[part] = float(factor)
            self._law_arrays = None

    def part_start(self, part: str) -> float:
        """Arc length of the first vertex of ``part``."""
        return float(self.s_vertex[self.parts.index(part)])

    def _segment_scale(self) -> np.ndarray:
        return np.array([self.scale[p] for p in self.parts])

    def _pair_ranges(self):
        """Parameter range [lo, hi) of each segment: extended past vertices that turn towards
        a present neighbour and past the polyline ends."""
        nseg = len(self.parts)
        present = self._segment_scale() > 0
        lo, hi = np.zeros(nseg), np.ones(nseg)
        lo[0], hi[-1] = -np.inf, np.inf
        for k in range(nseg - 1):          # vertex k + 1 joins segments k and k + 1
            if self.concave[k] and present[k] and present[k + 1]:
                hi[k], lo[k + 1] = np.inf, -np.inf
        return lo, hi

    def _free_starts(self) -> np.ndarray:
        """Segments whose first vertex is a free end: present, after a removed segment."""
        present = self._segment_scale() > 0
        return np.concatenate([[False], present[1:] & ~present[:-1]])

    def reference_offsets(self, x_ref: np.ndarray) -> np.ndarray:
        """(x_ref − a_k)·t_k of each point and segment (n, nseg): the zero of the slides."""
        return np.einsum("nsk,sk->ns", x_ref[:, None, :] - self.vertices[None, :-1, :],
                         self.direction)

    def slides(self, x_ref: np.ndarray, u: np.ndarray, s_ref: np.ndarray) -> np.ndarray:
        """(ns, nseg) slide of each node along each segment since its reference offset; a stick
        point (anchor) equal to it means no elastic slip, T_trial = 0."""
        return (self.reference_offsets(x_ref) - s_ref) + u @ self.direction.T

    def evaluate(self, x_ref: np.ndarray, u: np.ndarray, s_ref: np.ndarray,
                 anchor: np.ndarray, area: np.ndarray, out: dict | None = None
                 ) -> ContactForces:
        """Contact forces and their stiffness for slave nodes at x = x_ref + u (ns, 2).

        ``s_ref`` are the :meth:`reference_offsets` of ``x_ref`` and ``anchor`` (ns, nseg) the
        committed stick points as slides; ``area`` the tributary areas (reference
        configuration) that turn ε into nodal stiffnesses. Gaps and slides are formed as
        reference offsets plus ``u``·n or ``u``·t, so that their round-off scales with the
        displacement, not with the coordinates. Evaluated by the compiled loop of
        :mod:`fem.contact_kernel` on the numba backend (:func:`fem.kernels.backend`), else by
        :meth:`evaluate_numpy`, its reference; on the compiled path into ``out``
        (:func:`output_buffers`) if given, the returned forces' arrays being those.
        """
        from fem import kernels
        if kernels.backend() != "numba":
            return self.evaluate_numpy(x_ref, u, s_ref, anchor, area)
        from fem.contact_kernel import pair_forces
        out = output_buffers(s_ref.shape) if out is None else out
        pair, stiffness, force = out["pair"], out["stiffness"], out["force"]
        dom, s_on = out["dom"], out["s_on"]
        c = np.ascontiguousarray
        ranges, law = self._kernel_arguments()
        pair_forces(c(x_ref, float), c(u, float), c(s_ref, float), c(anchor, float),
                    c(area, float), self.vertices, self.normal, self.direction, self.length,
                    self.s_vertex, *ranges, *law, *pair, stiffness, force, dom, s_on)
        return self._forces(np.add(x_ref, u, out=out["position"]), *pair[:5], *pair[6:],
                            stiffness, force, dom, s_on, out)

    def _kernel_arguments(self) -> tuple[tuple, tuple]:
        """The compiled loops' (:mod:`fem.contact_kernel`) segment ranges (:meth:`_pair_ranges`)
        and their segment scales, free starts and contact law, in their argument order. The
        arrays are kept until the vertices or a part's scale change; the law's numbers are
        read at each call (the static solver's penalty continuation sets them)."""
        if self._law_arrays is None:
            self._law_arrays = (self._pair_ranges(), self._segment_scale(), self._free_starts())
        ranges, scale, free_starts = self._law_arrays
        return ranges, (scale, free_starts, CLOSED_GAP * float(self.s_vertex[-1]), self.penalty,
                        self.tangential_penalty, self.friction, self.slip_length,
                        self.edge_allowance)

    def _temporaries(self, ns: int) -> dict:
        """Scratch of the compiled loops and of :meth:`_forces` for ``ns`` nodes (read only
        within one call)."""
        if ns not in self._scratch:
            shape = (ns, len(self.parts))
            self._scratch[ns] = dict(pair=_pair_buffers(shape), pairs=np.empty(shape, bool),
                                     nodes=np.empty(ns, bool), flat=np.empty(ns, np.int64),
                                     index=np.arange(ns) * shape[1],
                                     no_damp=np.zeros((ns, 2, 2)), no_start=np.zeros((ns, 2)))
        return self._scratch[ns]

    def implicit_positions(self, x_ref: np.ndarray, p: np.ndarray, s_ref: np.ndarray,
                           anchor: np.ndarray, area: np.ndarray, c: np.ndarray,
                           tolerance: float, iterations: int, out: np.ndarray | None = None,
                           damp: np.ndarray | None = None, start: np.ndarray | None = None
                           ) -> tuple[np.ndarray, int, float]:
        """Displacements u (ns, 2) of the slave nodes with u = p + c ⊙ f(u), f the contact
        force of :meth:`evaluate` with the :meth:`switches` of the predictor p held
        (:mod:`fem.implicit_contact`): (u, most Newton iterations, largest final residual in
        m); with ``damp`` D (ns, 2, 2) and ``start`` u_s, f(u) − D (u − u_s) in place of f(u)
        (a dashpot). Node by node in the compiled loop of :mod:`fem.contact_kernel` on the
        numba backend (u into ``out`` if given), else all nodes together by
        :func:`fem.implicit_contact.implicit_contact_positions`, its reference."""
        from fem import kernels
        if kernels.backend() != "numba":
            from fem.implicit_contact import implicit_contact_positions
            switches = self.switches(x_ref, p)

            def evaluate(u):
                cf = self.evaluate_numpy(x_ref, u, s_ref, anchor, area, switches)
                return cf.force, cf.stiffness
            return implicit_contact_positions(evaluate, p, c, tolerance, iterations, damp,
                                              start)
        from fem.contact_kernel import implicit_positions
        tmp = self._temporaries(s_ref.shape[0])
        u = np.empty((s_ref.shape[0], 2)) if out is None else out
        cc = np.ascontiguousarray
        ranges, law = self._kernel_arguments()
        if damp is None:
            damp, start = tmp["no_damp"], tmp["no_start"]
        most, worst = implicit_positions(
            cc(p, float), cc(c, float), float(tolerance), int(iterations), cc(x_ref, float),
            cc(s_ref, float), cc(anchor, float), cc(area, float), self.vertices, self.normal,
            self.direction, self.length, *ranges, *law, *tmp["pair"], cc(damp, float),
            cc(start, float), u)
        return u, int(most), float(worst)

    def _forces(self, position, gap, normal_force, tangential, anchor, candidate, active,
                slipping, stiffness, force, dom, s_on, out: dict | None = None
                ) -> ContactForces:
        """The :class:`ContactForces` of the pair arrays and each node's dominant pair, its
        derived fields written into ``out`` (:func:`output_buffers`; new arrays if None): the
        dominant pair's gap, normal, tangent and part, the node's sums over its pairs, whether
        some pair is closed and whether every closed one slips, the gaps of the candidate
        pairs (NaN for the others)."""
        out = output_buffers(gap.shape) if out is None else out
        tmp = self._temporaries(dom.size)
        flat = np.add(tmp["index"], dom, out=tmp["flat"])
        take = dict(mode="clip")
        any_active = np.any(active, axis=1, out=out["active"])
        held = np.logical_and(active, np.logical_not(slipping, out=tmp["pairs"]), out=tmp["pairs"])
        slips = np.logical_not(np.any(held, axis=1, out=tmp["nodes"]), out=tmp["nodes"])
        pair_gap = out["pair_gap"]
        np.copyto(pair_gap, gap)
        np.copyto(pair_gap, np.nan, where=np.logical_not(candidate, out=tmp["pairs"]))
        return ContactForces(
            position=position, gap=np.take(gap, flat, out=out["gap"], **take),
            normal=np.take(self.normal, dom, axis=0, out=out["normal"], **take),
            tangent=np.take(self.direction, dom, axis=0, out=out["tangent"], **take), s=s_on,
            part=np.take(self._labels, dom, out=out["part"], **take),
            normal_force=np.sum(normal_force, axis=1, out=out["normal_force"]),
            tangential_force=np.sum(tangential, axis=1, out=out["tangential_force"]),
            active=any_active, slipping=np.logical_and(any_active, slips, out=out["slipping"]),
            anchor=anchor, stiffness=stiffness, force_vector=force,
            pair_normal_force=normal_force, pair_tangential_force=tangential,
            pair_slipping=slipping, pair_gap=pair_gap)

    def _geometry(self, x_ref: np.ndarray, u: np.ndarray):
        """Gaps and local coordinates ξ (ns, nseg) of the points x_ref + u on every segment."""
        rel = x_ref[:, None, :] - self.vertices[None, :-1, :]            # (ns, nseg, 2)
        gap_ref = np.einsum("nsk,sk->ns", rel, self.normal)
        gap_ref[np.abs(gap_ref) < CLOSED_GAP * float(self.s_vertex[-1])] = 0.0  # on the wall
        gap = gap_ref + u @ self.normal.T
        along = np.einsum("nsk,sk->ns", rel, self.direction) + u @ self.direction.T
        return gap, along / self.length

    def switches(self, x_ref: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pairs' discontinuous switches at x_ref + u, (candidate, edge) (ns, nseg): which
        segments a node may touch (its ξ within the segment's range, the segment present),
        and whether past a free end (the outlet edge once the outlet is open) it lies deeper
        below the segment than its distance from the end (+ δ), having come round the edge:
        the edge face then holds it (module docstring)."""
        gap, xi = self._geometry(x_ref, u)
        lo, hi = self._pair_ranges()
        candidate = (xi >= lo) & (xi < hi) & (self._segment_scale() > 0)
        edge = candidate & self._free_starts()[None, :] & (gap < 0.0) & \
            (-gap > xi * self.length + self.edge_allowance)
        return candidate, edge

    def evaluate_numpy(self, x_ref: np.ndarray, u: np.ndarray, s_ref: np.ndarray,
                       anchor: np.ndarray, area: np.ndarray,
                       switches: tuple[np.ndarray, np.ndarray] | None = None) -> ContactForces:
        """:meth:`evaluate` vectorised over the (node, segment) pairs: the reference of the
        compiled loop; ``switches`` (candidate, edge) held instead of found at u (the
        implicit update, :meth:`implicit_positions`)."""
        ns = x_ref.shape[0]
        gap, xi = self._geometry(x_ref, u)
        slide = self.slides(x_ref, u, s_ref)
        scale = self._segment_scale()
        candidate, edge = self.switches(x_ref, u) if switches is None else switches
        from_end = xi * self.length
        active = candidate & (gap <= 0.0) & ~edge

        k_n = self.penalty * area[:, None] * scale[None, :]
        normal_force = np.where(active, k_n * np.maximum(-gap, 0.0), 0.0)
        if self.slip_length > 0:
            k_t = self.friction * normal_force / self.slip_length
        else:
            k_t = self.tangential_penalty * area[:, None] * scale[None, :]
        t_trial = np.where(active, -k_t * (slide - anchor), 0.0)
        limit = self.friction * normal_force
        slipping = active & (np.abs(t_trial) >= limit)
        direction = np.sign(t_trial)
        tangential = np.where(slipping, limit * direction, t_trial)
        new_anchor = np.where(active, slide + np.divide(tangential, k_t,
                                                        out=np.zeros_like(k_t), where=k_t > 0),
                              slide)

        n, t = self.normal, self.direction
        nn = np.einsum("si,sj->sij", n, n)
        tt = np.einsum("si,sj->sij", t, t)
        tn = np.einsum("si,sj->sij", t, n)
        coef_nn = np.where(active, k_n, 0.0)
        coef_tt = np.where(active & ~slipping, k_t, 0.0)
        if self.slip_length > 0:   # T ∝ N in stick as in slip: d(−T)/dx ∋ (T/N) k_N n
            coef_tn = np.where(active, k_n * np.divide(tangential, normal_force,
                                                       out=np.zeros_like(k_n),
                                                       where=normal_force > 0), 0.0)
        else:
            coef_tn = np.where(slipping, self.friction * k_n * direction, 0.0)
        coef_tt = coef_tt + np.where(edge, k_n, 0.0)
        stiffness = (np.einsum("ns,sij->nij", coef_nn, nn) + np.einsum("ns,sij->nij", coef_tt, tt)
                     + np.einsum("ns,sij->nij", coef_tn, tn))
        edge_force = np.where(edge, k_n * from_end, 0.0)
        force = normal_force @ n + tangential @ t - edge_force @ t

        gap_c = np.where(candidate, gap, np.inf)
        dom = np.where(active.any(axis=1), np.argmax(normal_force, axis=1),
                       np.argmin(gap_c, axis=1))
        s_on = self.s_vertex[dom] + np.clip(xi[np.arange(ns), dom], 0.0, 1.0) * self.length[dom]
        return self._forces(x_ref + u, gap, normal_force, tangential, new_anchor, candidate,
                            active, slipping, stiffness, force, dom, s_on)
