"""Discharge: the static filling state, then the outlet opens and the grain flows (seed §4).

The static step (:func:`fem.static.solve_static`) is the initial state (u, v = 0, committed
history). At t = 0 the outlet plate's contact is released — at once, or ramped linearly over
``analysis.opening_time`` — through the wall's part scale (``wall.set_part_scale("outlet",
s)``), and M a + C v + R(u, t) = 0 is integrated by :mod:`fem.time_integration` with HHT-α
(consistent or lumped mass) or explicit central differences (lumped mass, stable step enforced
from the mesh and the P-wave speed). Wall profiles and fields are recorded at
``analysis.output_times``; the energy balance at every step.

Grain that has passed the outlet keeps its elements (seed §4, Fig. 6) but cannot load the silo:
an element whose nodes are all below z = −``PASSED_CLEARANCE`` is *passed* for the rest of the
run; its volume weight is set to zero (no internal force, no stiffness), its mass is lumped
(no inertial coupling to its neighbours) onto the nodes that no element still inside shares,
and its weight acts there only. So a passed element transmits no force to the grain above,
and the nodes it shares with the grain inside carry neither its mass nor its weight. Passed elements are left out of the mesh monitor and the stable step, and their
kinematics out of the force evaluation: falling freely they may fold or invert, and a zero
weight times the NaN of their Hencky tangent is still NaN (it made the iteration matrix
singular), so they are evaluated with zero shape gradients (F = I) and their material state
is frozen at the last committed one. When the set of passed elements grows, the integration
goes on from the same state (u, v, a) with the residual of the new set, so HHT-α keeps its
history (counted as ``restarts`` in the solver stats); the energy the passed elements take out
is its own term of the energy balance.

The mesh monitor (:func:`fem.mesh_quality.check_quality` with ``mesh.min_jacobian`` and
``mesh.min_angle``, active elements only) fires when the mesh is too distorted to continue.
Then, up to ``analysis.max_rezonings`` times, the last state that passed the check is rezoned
(seed §2.2; :mod:`fem.rezone`): a new mesh is cut from the pattern mesh
(:func:`discharge_pattern`) along the deformed boundary, the state is mapped onto it, its
acceleration's axial resultant balanced, its stress projected onto equilibrium and a few
equilibrium iterations made
(:func:`fem.rezone.restore_equilibrium`), and the integration resumes on the new mesh (a new
:class:`_Phase`: model, system, mass, energy account) from the same time. Without rezonings
left, the run stops and the last good state is recorded and written.

An explicit step makes no array of the mesh's size (``REUSE_ARRAYS``): the integrator, the
force evaluation (:meth:`DischargeSystem.residual_reusing`), the mesh monitor and the energy
account write into arrays made once, two sets used in turn where a state is kept. The run
keeps only the accepted state and the one before it (the last good state for a rezoning);
the recorded snapshots are copies.

The recorded states (:class:`DischargeResult`) are written out by :mod:`fem.discharge_output`
(the wall-profile dataset, the ``.vtu`` series); :func:`discharge_datasets` is the discharge
step of the FE source and turns a run cut short into :class:`bench.schema.SourceError`.
The grain model passed in is modified (outlet scale, weights of passed elements).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any, Callable

import numpy as np

from fem.contact import p_wave_modulus
from fem.contact_chatter import ChatterCount, outlet_edge_s
from fem.contact_damping import WallDashpot
from fem.elastic import elastic_stress, shear_bulk
from fem.implicit_contact import CONTACT_BETA, CONTACT_GAMMA, WallSprings
from fem.mass import consistent_mass, lumped_mass
from fem.mesh_quality import check_quality, element_quality, quality_verdict
from fem.time_integration import (IntegrationError, IterationMatrix, Kinematics, StepControl,
                                  StepFailure, central_difference_steps, critical_time_step,
                                  hht_steps, initial_kinematics)

PASSED_CLEARANCE = 0.0   # m below the outlet plane that an element must have fully passed
EXPLICIT_SAFETY = 0.8    # fraction of the critical step used by central differences
STABLE_STEP_EVERY = 10   # explicit: re-evaluate the critical step every this many steps
REUSE_ARRAYS = True      # explicit: the step's arrays reused (central_difference_steps'
#   reuse_arrays; no array of the mesh's size made in a step), or made anew as a reference
EXPLICIT_CONTACT = "implicit"   # central differences: the wall's penalty springs integrated
#   implicitly (fem/implicit_contact.py; the step is the grain's alone), or "explicit" like the
#   grain (the step bounded by the springs, 2.4e-4 s against 5.5e-4 s on the reference discharge)


def outlet_scale(t: float, opening_time: float) -> float:
    """Penalty scale of the outlet plate at time t: 0 at once (t ≥ 0), or 1 − t/T_open."""
    if opening_time <= 0.0:
        return 0.0
    return float(min(1.0, max(0.0, 1.0 - t / opening_time)))


def passed_elements(x: np.ndarray, cells: np.ndarray, clearance: float = PASSED_CLEARANCE,
                    scratch: tuple | None = None) -> np.ndarray:
    """Elements whose nodes all lie below z = −clearance (they have left the silo); into
    ``scratch`` (bool arrays (nnodes,), cells' shape and (nel,), the last returned) if given."""
    below, corners, out = (None, None, None) if scratch is None else scratch
    below = np.less(x[1], -clearance, out=below)
    return np.logical_and.reduce(np.take(below, cells, out=corners, mode="clip"), axis=0,
                                 out=out)


class DischargeSystem:
    """The grain model as a :class:`fem.time_integration.DynamicSystem` during discharge.

    The integrators' state object is the model's *trial* state of the accepted step; it is
    committed (:meth:`GrainModel.commit`) when the next step starts from it. ``opening`` maps
    time to the outlet penalty scale.
    """

    def __init__(self, model, opening: Callable[[float], float], young: float, poisson: float,
                 gravity_factor: float = 1.0):
        self.model = model
        self.opening = opening
        self.young, self.poisson = young, poisson
        self.fixed = model.fixed_dofs
        self._weight = model.weight.copy()
        self._element_gravity = model.element_gravity * gravity_factor
        self._gradients = model.G
        self._active_gradients = model.G
        self.passed = np.zeros(model.mesh.t.shape[1], bool)
        self._active_cells = model.mesh.t
        # arrays of the system's own, so that an explicit step makes none of the mesh's size
        self._turns, self._turn = None, 0   # residual_reusing's two sets of output arrays
        self._positions, self._positions_of = np.empty_like(model.x0), None
        self._nodal_dofs = model.basis.nodal_dofs.astype(np.intp)   # (index arrays of numpy's
        cells = self._cells = model.mesh.t.astype(np.intp)          # own type: no conversion)
        self._passed_scratch = (np.empty(model.x0.shape[1], bool), np.empty(cells.shape, bool),
                                np.empty(cells.shape[1], bool))
        self._volume_weight = None   # ((weight, J_ref), dV0 / J_ref) of the last call
        self._active_arrays()
        if gravity_factor != 1.0:
            self.set_passed(self.passed)

    def _active_arrays(self) -> None:
        """Whether any element has passed, and the arrays of the mesh monitor, one value per
        active element; no element quality kept."""
        self._any_passed = bool(self.passed.any())
        n_active = self._active_cells.shape[1]
        self._quality_out = (np.empty(n_active), np.empty(n_active))
        self.quality_scratch = (np.empty(n_active), np.empty(n_active))   # quality_verdict's
        self._quality = None     # (u, element_quality at u) of the last evaluation

    def set_passed(self, passed: np.ndarray) -> None:
        """Mark ``passed`` elements: no internal force or stiffness, and their weight only on
        the nodes that no element still inside shares (:func:`passed_free_dofs`)."""
        self.passed = passed.copy()
        model = self.model
        model.weight = self._weight * (~passed)[:, None]
        fe = self._element_gravity * (~passed[None, :] | passed_free_dofs(model, passed)[
            model.element_dofs])
        model.f_gravity = np.bincount(model.element_dofs.ravel(), fe.ravel(), model.ndofs)
        self._active_gradients = self._gradients * (~passed)[:, None]
        self._active_cells = np.ascontiguousarray(model.mesh.t[:, ~passed])
        self._active_arrays()

    def newly_passed(self, u) -> np.ndarray | None:
        """The passed set with the elements that have passed the outlet at ``u``
        (:func:`passed_elements`) if it grows, else None; in the system's own arrays."""
        out = passed_elements(self.positions(u), self._cells, scratch=self._passed_scratch)
        np.logical_or(out, self.passed, out=out)
        return out.copy() if np.count_nonzero(out) > np.count_nonzero(self.passed) else None

    @property
    def active_cells(self) -> np.ndarray:
        return self._active_cells

    def element_quality(self, u) -> tuple[np.ndarray, np.ndarray]:
        """:func:`fem.mesh_quality.element_quality` of the active elements at ``u``, kept from
        the last evaluation when ``u`` is the array it was made at (an accepted step's)."""
        if self._quality is None or self._quality[0] is not u:
            self._quality = (u, element_quality(self.positions(u), self._active_cells,
                                                self._quality_out))
        return self._quality[1]

    def positions(self, u) -> np.ndarray:
        """Current nodal coordinates (2, nnodes) at ``u``, in an array of the system's that a
        call with another ``u`` overwrites (kept while ``u`` is the array it was made at)."""
        if self._positions_of is not u:
            np.add(np.take(u, self._nodal_dofs, out=self._positions, mode="clip"),
                   self.model.x0, out=self._positions)
            self._positions_of = u
        return self._positions

    def _evaluate(self, u, t, trial_prev, tangent, out=None):
        """R, K and the trial state at u, or :class:`StepFailure` if an active element inverts
        (corner Jacobians or det F at a quadrature point) or a force is not finite; ``out`` as
        in :meth:`fem.model.GrainModel.residual_and_tangent`."""
        model = self.model
        ratio = self.element_quality(u)[0]
        if ratio.size and ratio.min() <= 0.0:
            raise StepFailure(f"an element inverts at t = {t:.6g} s")
        model.wall.set_part_scale("outlet", self.opening(t))
        committed = model.commit(trial_prev)
        model.G = self._active_gradients   # passed elements: F = I (module docstring)
        try:
            r, k, trial = model.residual_and_tangent(u, committed, 1.0, tangent=tangent,
                                                     out=out)
        finally:
            model.G = self._gradients
        if trial["min_jacobian"] <= 0.0:
            raise StepFailure(f"an element inverts at a quadrature point at t = {t:.6g} s "
                              f"(det F = {trial['min_jacobian']:.3g})")
        if not math.isfinite(float(np.add.reduce(r))):   # a NaN or ±inf reaches the sum (the
            raise StepFailure(f"non-finite forces at t = {t:.6g} s")  # tangent: integrators)
        if self._any_passed:
            trial["material"] = _frozen(trial["material"], committed["material"], self.passed)
        return r, k, trial

    def residual_and_tangent(self, u, t, state):
        return self._evaluate(u, t, state, True)

    def residual(self, u, t, state):
        r, _, trial = self._evaluate(u, t, state, False)
        return r, trial

    def residual_reusing(self, u, t, state):
        """:meth:`residual` into two sets of the system's own arrays used in turn
        (:class:`fem.time_integration.DynamicSystem`): central differences keep the accepted
        state and the one before it, never an older one, so an explicit step allocates no
        array of the mesh's size."""
        if self._turns is None:
            self._turns = [self.model.output_buffers() for _ in range(2)]
        self._turn ^= 1
        self._quality = self._positions_of = None   # u: an array evaluated before, rewritten
        r, _, trial = self._evaluate(u, t, state, False, self._turns[self._turn])
        return r, trial

    # --- quantities for the energy balance and the output ----------------------------------
    def contact_force(self, trial, out: np.ndarray | None = None) -> np.ndarray:
        """Contact force on the grain as a dof vector (into ``out`` if given)."""
        f = np.empty(self.model.ndofs) if out is None else out
        f[...] = 0.0
        f[self.model.slave_dofs] = trial["forces"].force     # each slave dof once
        return f

    def elastic_energy(self, trial, fraction: np.ndarray | None = None) -> float:
        """Stored energy ∫ ½ σ:(ε − ε_p) dV0 / J_ref of the active elements, in the law's own
        strain measure ε (Hencky or Green–Lagrange, :mod:`fem.model`) with its linear isotropic
        conjugate stress σ = C(ε − ε_p) (:func:`fem.elastic.elastic_stress`), per unit volume
        of the stress-free grain (J_ref = ``model.reference_jacobian``); each element weighted
        by ``fraction`` (nel,) if given."""
        return self.stored_energy(self.conjugate_state(trial), fraction)

    def stored_energy(self, conjugate, fraction: np.ndarray | None = None) -> float:
        """:meth:`elastic_energy` from the :meth:`conjugate_state` of a trial state."""
        stress, elastic, _ = conjugate
        weight = self.volume_weight()
        if fraction is not None:
            weight = weight * fraction[:, None]
        compiled = _energy_kernel()
        if compiled is not None:
            return float(compiled.stored(*_flat(stress, elastic, weight)))
        return float(np.sum(0.5 * np.einsum("ijeq,ijeq->eq", stress, elastic) * weight))

    def conjugate_state(self, trial, out: tuple | None = None):
        """(σ, ε − ε_p, ε_p) at the quadrature points: the law's stress and elastic and plastic
        strains in its own measure (ε_p = 0 for a law without plastic strain); σ and ε − ε_p
        into ``out`` (two arrays like the strain) if given, on the compiled path."""
        mat = trial["material"]
        plastic = np.asarray(mat["plastic_strain"]) if "plastic_strain" in mat else \
            np.zeros_like(mat["strain"])
        compiled = _energy_kernel()
        if compiled is None:
            elastic = mat["strain"] - plastic
            return elastic_stress(elastic, self.young, self.poisson), elastic, plastic
        g, k = shear_bulk(self.young, self.poisson)
        strain = mat["strain"]
        stress, elastic = (np.empty(strain.shape), np.empty(strain.shape)) if out is None \
            else out
        compiled.conjugate(*_flat(strain, plastic), k - 2.0 * g / 3.0, 2.0 * g,
                           *_flat(stress, elastic))
        return stress, elastic, plastic

    def volume_weight(self) -> np.ndarray:
        """Quadrature weights (nel, nqp) of the stress-free grain's volume, dV0 / J_ref (kept
        while the model's weights and J_ref are the same arrays)."""
        key = (self.model.weight, self.model.reference_jacobian)
        if self._volume_weight is None or any(a is not b for a, b in
                                              zip(self._volume_weight[0], key)):
            j_ref = key[1]
            self._volume_weight = (key, key[0] / (1.0 if j_ref is None else j_ref))
        return self._volume_weight[1]

    def plastic_work(self, before, after) -> float:
        """Plastic dissipation of one step, ∫ ½ (σ_n + σ_{n+1}) : (ε_p,n+1 − ε_p,n) dV0 / J_ref,
        from the law's states alone (trapezoidal in time like the works; with a linear elastic
        law the internal work at the quadrature points is exactly ΔU_e plus this, so the
        balance of the nodal works against it checks the internal forces; Simo & Hughes,
        *Computational Inelasticity*, 1998, §1.2.3 and §2.2: dissipation σ : ε̇_p). ``before``
        and ``after`` are :meth:`conjugate_state` tuples."""
        (s0, _, p0), (s1, _, p1) = before, after
        compiled = _energy_kernel()
        if compiled is not None:
            return float(compiled.plastic_work(*_flat(s0, s1, p0, p1, self.volume_weight())))
        rate = 0.5 * np.einsum("ijeq,ijeq->eq", s0 + s1, p1 - p0)
        return float(np.sum(rate * self.volume_weight()))


def _energy_kernel():
    """:mod:`fem.energy_kernel` on the numba backend (:func:`fem.kernels.backend`), else None
    (the numpy forms of :class:`DischargeSystem`'s energy terms are its reference)."""
    from fem import kernels
    if kernels.backend() != "numba":
        return None
    from fem import energy_kernel
    return energy_kernel


def _flat(*arrays):
    """Tensor fields (3, 3, nel, nqp) as (9, n) and weights (nel, nqp) as (n,), views where
    the arrays are contiguous (the outputs of :meth:`DischargeSystem.conjugate_state`)."""
    return tuple(np.ascontiguousarray(a, float).reshape((9, -1) if a.ndim == 4 else -1)
                 for a in arrays)


def _frozen(trial: dict, committed: dict, passed: np.ndarray) -> dict:
    """The trial material state with the committed one on the ``passed`` elements (every array
    whose last two axes are (element, quadrature point)), written into the trial's arrays:
    the law's new arrays of this evaluation (an array the law passed through from the
    committed state already holds the committed values)."""
    nel = passed.size
    where = passed[:, None]
    for key, new in trial.items():
        old = committed.get(key)
        if isinstance(new, np.ndarray) and new.ndim >= 2 and new.shape[-2] == nel and \
                isinstance(old, np.ndarray) and old.shape == new.shape and new is not old:
            if not new.flags.writeable:      # (a read-only view: a copy)
                new = trial[key] = np.array(new)
            np.copyto(new, old, where=where)
    return trial


def _copied(state):
    """``state`` with its arrays copied, in nested dicts and dataclasses (the contact forces)
    too; other values shared."""
    if isinstance(state, dict):
        return {k: _copied(v) for k, v in state.items()}
    if is_dataclass(state) and not isinstance(state, type):
        return replace(state, **{f.name: _copied(getattr(state, f.name)) for f in fields(state)
                                 if f.init})
    return state.copy() if isinstance(state, np.ndarray) else state


def passed_free_dofs(model, passed: np.ndarray) -> np.ndarray:
    """Dofs of the nodes that belong to passed elements only (bool, ndofs)."""
    inside = np.zeros(model.mesh.p.shape[1], bool)
    inside[model.mesh.t[:, ~passed].ravel()] = True
    out = np.zeros(model.ndofs, bool)
    out[model.basis.nodal_dofs[:, ~inside].ravel()] = True
    return out


def discharge_mass(model, kind: str, passed: np.ndarray):
    """Mass of the grain: consistent (sparse) or lumped (vector) of the elements inside; a
    passed element's lumped mass only on the nodes no element inside shares (so a node on the
    boundary of the grain inside carries none of the grain that has left, nor its weight)."""
    rho = model.density * (~passed)
    outside = lumped_mass(model.mesh, model.density * passed) * passed_free_dofs(model, passed) \
        if np.any(passed) else 0.0
    if kind == "lumped":
        return lumped_mass(model.mesh, rho) + outside
    m = consistent_mass(model.mesh, rho)
    if np.any(passed):
        m.setdiag(m.diagonal() + outside)   # (in place: the mesh's structure is kept)
    return m


@dataclass(frozen=True)
class Snapshot:
    """A recorded state: time since opening, displacement, velocity, trial state, passed mask,
    the model of its mesh (None: the run's first model) and the displacement since the outlet
    opened (None: u − u_static, the first mesh)."""

    t: float
    u: np.ndarray
    v: np.ndarray
    trial: Any
    passed: np.ndarray
    model: Any = None
    u_open: np.ndarray | None = None


@dataclass
class DischargeResult:
    """Recorded states (the static state first, at t = 0), energy series, statistics and the
    rezonings (each a dict: ``record`` (:func:`fem.rezone.transfer` plus the equilibrium
    residuals), ``before`` and ``after`` snapshots at the rezoning time)."""

    snapshots: list[Snapshot]
    energy: dict[str, np.ndarray]
    stats: dict = field(default_factory=dict)
    stop_reason: str = "end_time"
    rezonings: list[dict] = field(default_factory=list)

    @property
    def last_time(self) -> float:
        return self.snapshots[-1].t


class _EnergyAccount:
    """Energy balance per step: kinetic, stored elastic, plastic dissipation, work of gravity and
    of the contact forces, and the remainder (numerical dissipation of the integrator).

    Every term is computed on its own: ΔK from the velocities, ΔU_e and the plastic dissipation
    D from the law's states (:meth:`DischargeSystem.plastic_work`), the works trapezoidal from
    the nodal forces, W = Σ ½ (f_n + f_{n+1})·Δu. Balance:
    ΔK + ΔU_e + D = W_gravity + W_contact − W_damping − E_numerical (W_damping: the mass-proportional
    damping and the contact dashpot, :mod:`fem.contact_damping`), so E_numerical collects
    the integrator's dissipation and any error of the internal forces. The work of the
    internal forces W_int is recorded beside it (W_int − ΔU_e − D checks the internal forces
    against the states). An element that passes the outlet takes its kinetic and stored
    energy out of the grain inside: E_passed, its own term, so that
    ΔK + ΔU_e + D + E_passed = W_gravity + W_contact − W_damping − E_numerical.
    """

    NAMES = ("kinetic", "elastic", "plastic_dissipation", "work_gravity", "work_contact",
             "damping_dissipation", "passed", "internal_work", "numerical_dissipation")

    def __init__(self, system: DischargeSystem, kin: Kinematics, mass):
        self.system = system
        self.prev_u = kin.u.copy()
        # the fields of each record in two sets used in turn (the previous record's are read),
        # and scratch: a record allocates no array of the mesh's size
        n = kin.u.size
        strain = np.shape(kin.state["material"]["strain"])
        self._turns = [(np.empty(n), np.empty(n), (np.empty(strain), np.empty(strain)))
                       for _ in range(2)]
        self._turn = 0
        self._du, self._scratch = np.empty(n), np.empty(n)
        self.restart(kin)
        self.k0 = kin.kinetic_energy(mass)
        self.prev_conjugate = system.conjugate_state(kin.state)
        self.e0 = system.stored_energy(self.prev_conjugate)
        self.w_int = self.w_c = self.w_g = self.d_p = self.e_out = 0.0
        self.w_d0 = kin.work_damping
        self.rows = {k: [] for k in ("time",) + self.NAMES}
        self.record(kin, mass, first=True)

    def inside(self, kin: Kinematics, mass) -> float:
        """Kinetic and stored energy of the grain inside, K + U_e."""
        return kin.kinetic_energy(mass) + self.system.elastic_energy(kin.state)

    def restart(self, kin: Kinematics, mass=None, inside_before: float | None = None) -> None:
        """After a change of the passed set (forces jump, displacements do not): the energy
        the passed elements took out, ``inside_before`` − (K + U_e) now."""
        if inside_before is not None:
            self.e_out += inside_before - self.inside(kin, mass)
        self.prev_fc = self.system.contact_force(kin.state)
        self.prev_fint = kin.residual + self.system.model.f_gravity + self.prev_fc

    def record(self, kin: Kinematics, mass, first: bool = False) -> None:
        f_g = self.system.model.f_gravity
        self._turn ^= 1
        fc_out, fint, conjugate_out = self._turns[self._turn]
        fc = self.system.contact_force(kin.state, fc_out)
        np.add(np.add(kin.residual, f_g, out=fint), fc, out=fint)
        conjugate = self.system.conjugate_state(kin.state, conjugate_out)
        scratch = self._scratch
        if not first:
            du = np.subtract(kin.u, self.prev_u, out=self._du)
            self.w_int += 0.5 * float(np.add(self.prev_fint, fint, out=scratch) @ du)
            self.w_c += 0.5 * float(np.add(self.prev_fc, fc, out=scratch) @ du)
            self.w_g += float(f_g @ du)
            self.d_p += self.system.plastic_work(self.prev_conjugate, conjugate)
        np.copyto(self.prev_u, kin.u)
        self.prev_fc, self.prev_fint = fc, fint
        self.prev_conjugate = conjugate
        k = kin.kinetic_energy(mass, scratch) - self.k0
        e = self.system.stored_energy(conjugate) - self.e0
        w_d = kin.work_damping - self.w_d0
        values = (k, e, self.d_p, self.w_g, self.w_c, w_d, self.e_out, self.w_int,
                  self.w_g + self.w_c - w_d - k - e - self.d_p - self.e_out)
        self.rows["time"].append(kin.t)
        for name, val in zip(self.NAMES, values):
            self.rows[name].append(val)

    def series(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, float) for k, v in self.rows.items()}


def _contact_stiffness(model) -> np.ndarray:
    """Penalty spring of each slave dof (N/m), both directions, for the critical step."""
    wall = model.wall
    k = wall.penalty * max(1.0, wall.tangential_penalty / max(wall.penalty, 1e-300)) \
        * model.slave_area
    out = np.zeros(model.ndofs)
    out[model.slave_dofs[:, 0]] = k
    out[model.slave_dofs[:, 1]] = k
    return out


def wall_dashpot(scene, model, mass) -> WallDashpot | None:
    """The scene's contact damping (``fem.contact_damping``) on this mesh and mass, or None."""
    fraction = scene.fem.contact_damping
    return WallDashpot(model, mass, fraction) if fraction > 0 else None


def _integrator(scene, system: DischargeSystem, start: Kinematics, mass, dashpot, dt: float,
                stats: dict, matrix: IterationMatrix | None = None):
    """The step generator the scene asks for, from ``start``: HHT-α with the scene's step as its
    nominal one (``dt``, the last step taken, only when adaptive: a restart after a cut-back or
    a step clipped to an output time must not lower the nominal step for the rest of the run),
    or central differences with the critical step of the current mesh and contact springs;
    ``dashpot`` the phase's wall dashpot on ``mass`` (:meth:`_Phase.set_mass`), or None."""
    an, fem, model = scene.analysis, scene.fem, system.model
    outputs = sorted(set(float(t) for t in (*an.output_times, *an.rezone_times)))
    if an.integrator == "explicit":
        wave_speed = math.sqrt(p_wave_modulus(scene.solid.young, scene.solid.poisson)
                               / scene.solid.density)
        springs = WallSprings(system, dashpot) if EXPLICIT_CONTACT == "implicit" else None
        if dashpot is not None and springs is None:
            raise ValueError("fem.contact_damping needs the wall springs of central "
                             "differences implicit (fem.dynamic.EXPLICIT_CONTACT)")
        k_contact = None if springs else _contact_stiffness(model)

        def critical(kin):
            return critical_time_step(system.positions(kin.u), system.active_cells, wave_speed,
                                      node_mass=mass, node_stiffness=k_contact)
        if "dt_critical_initial" not in stats:
            stats["dt_critical_initial"] = critical(start)
        return central_difference_steps(system, mass, start, an.end_time, dt=an.dt,
                                        critical_step=critical, safety=EXPLICIT_SAFETY,
                                        damping=an.damping, stop_times=outputs,
                                        check_every=STABLE_STEP_EVERY, implicit=springs,
                                        beta=CONTACT_BETA, gamma=CONTACT_GAMMA,
                                        reuse_arrays=REUSE_ARRAYS)
    control = StepControl(dt=dt if an.adaptive else an.dt, adaptive=an.adaptive,
                          error_tolerance=an.error_tolerance,
                          tolerance=fem.tolerance, max_iterations=fem.max_iterations,
                          max_cutbacks=fem.max_cutbacks,
                          dt_min=0.0 if an.adaptive else an.dt / 2 ** fem.max_cutbacks)
    return hht_steps(system, mass, start, an.end_time, alpha=an.alpha, control=control,
                     reference_force=float(np.linalg.norm(model.f_gravity[model.free_dofs])),
                     damping=an.damping, stop_times=outputs, matrix=matrix, dashpot=dashpot)


class _Phase:
    """The discharge on one mesh: model, system, mass, the current kinematics, its energy
    account, and how its displacement maps to the displacement since the outlet opened
    (u_open = offset + u − u_start)."""

    def __init__(self, scene, model, u0, state0, t0, *, v0=None, offset=None, u_start=None,
                 zero_acceleration: bool = False):
        an = scene.analysis
        opening_time = an.opening_time
        self.model = model
        self.system = DischargeSystem(model, lambda t: outlet_scale(t, opening_time),
                                      scene.solid.young, scene.solid.poisson,
                                      gravity_factor=an.dynamic_gravity_factor)
        self.mass_kind = "lumped" if an.integrator == "explicit" else an.mass
        passed = passed_elements(model.positions(u0), model.mesh.t)
        self.system.set_passed(passed)
        self.scene = scene
        self.set_mass(discharge_mass(model, self.mass_kind, passed))
        self.kin = initial_kinematics(self.system, self.mass, u0, state0, t0, v0=v0,
                                      damping=an.damping, dashpot=self.dashpot)
        if zero_acceleration:
            self.kin = replace(self.kin, a=np.zeros_like(self.kin.a))
        self.energy = _EnergyAccount(self.system, self.kin, self.mass)
        self.offset = np.zeros(model.ndofs) if offset is None else offset
        self.u_start = u0.copy() if u_start is None else u_start

    def set_mass(self, mass) -> None:
        """The phase's mass and the wall dashpot on it (:func:`wall_dashpot`)."""
        self.mass = mass
        self.dashpot = wall_dashpot(self.scene, self.model, mass)

    def snapshot(self, kin: Kinematics) -> Snapshot:
        """The state ``kin`` kept for the outputs: copies (an explicit step reuses its arrays,
        :meth:`DischargeSystem.residual_reusing`)."""
        return Snapshot(kin.t, kin.u.copy(), kin.v.copy(), _copied(kin.state),
                        self.system.passed.copy(), model=self.model,
                        u_open=self.offset + kin.u - self.u_start)


def _joined_energy(accounts: list) -> dict[str, np.ndarray]:
    """Energy series of the phases end to end: each phase's changes continue from the last
    values of the previous one (the jumps at a rezoning are in its record)."""
    parts = [a.series() for a in accounts]
    out = {k: [parts[0][k]] for k in parts[0]}
    for p in parts[1:]:
        for k in p:
            base = 0.0 if k == "time" else out[k][-1][-1]
            out[k].append(p[k][1:] + base if k != "time" else p[k][1:])
    return {k: np.concatenate(v) for k, v in out.items()}


def _rezone(scene, phase: _Phase, kin: Kinematics, pattern):
    """Rezone the state ``kin`` of ``phase`` (:mod:`fem.rezone`): the new phase and the
    rezoning entry of :class:`DischargeResult`."""
    from fem import rezone
    an = scene.analysis
    clock = time.perf_counter()
    before = phase.snapshot(kin)
    active = ~phase.system.passed
    moved = rezone.transfer(scene, phase.model, kin.u, kin.v, kin.a, kin.state,
                            before.u_open, active, pattern, time=kin.t)
    model = moved.model
    probe = DischargeSystem(model, phase.system.opening, scene.solid.young, scene.solid.poisson,
                            gravity_factor=an.dynamic_gravity_factor)
    mass = discharge_mass(model, phase.mass_kind, np.zeros(model.mesh.t.shape[1], bool))
    beta = (1.0 - an.alpha) ** 2 / 4.0 if an.integrator == "hht" else 0.25
    restored = rezone.restore_equilibrium(
        probe, mass, moved.state, kin.t, moved.a, moved.v, young=scene.solid.young,
        poisson=scene.solid.poisson, iterations=an.rezone_equilibrium_iterations, dt=an.dt,
        beta=beta, damping=an.damping)
    trial_eq = restored.trial
    new = _Phase(scene, model, restored.u, trial_eq, kin.t, v0=moved.v, offset=moved.u_open,
                 u_start=np.zeros(model.ndofs))
    quality = check_quality(model.x0, new.system.active_cells, scene.mesh.min_jacobian,
                            scene.mesh.min_angle)
    record = dict(moved.record, scheduled=0,
                  acceleration_correction_z=restored.acceleration_correction_z,
                  equilibrium_residual_before=restored.residual_before,
                  equilibrium_residual_projected=restored.residual_projected,
                  equilibrium_residual_after=restored.residual_after,
                  stored_energy_before_J=phase.system.elastic_energy(kin.state,
                                                                     moved.kept_fraction),
                  stored_energy_transferred_J=probe.elastic_energy(moved.state),
                  stored_energy_after_J=probe.elastic_energy(trial_eq),
                  kinetic_energy_before_J=kin.kinetic_energy(phase.mass),
                  kinetic_energy_after_J=new.kin.kinetic_energy(new.mass),
                  min_jacobian_after=quality.worst[0], min_angle_after_deg=quality.worst[1],
                  wall_time_s=time.perf_counter() - clock)
    return new, {"record": record, "before": before, "after": new.snapshot(new.kin),
                 "mesh_before": (phase.model.positions(kin.u), phase.model.mesh.t),
                 "mesh_after": (model.x0.copy(), model.mesh.t.copy())}


def opening_state(scene, model, u_static: np.ndarray, trial_static):
    """The state the discharge starts from, (u0, trial state0), with the modelling hypotheses
    of ``scene.analysis`` (defaults: the static state as it is):

    - ``start = "undeformed_with_stress"``: u0 = 0, the static stresses kept as initial
      stresses (the law's strain reset to zero and its plastic strain shifted by the same
      amount, ε_p ← ε_p − ε, so that σ = C(ε − ε_p) is unchanged) and no stick history;
    - ``friction_reset``: every stick point at its node's current slide (no elastic slip);
    - ``dynamic_wall_friction`` ≥ 0: the wall's μ from the opening on (the wall object is
      shared by the static model and every rezoned one).
    """
    an = scene.analysis
    u0, state0 = u_static, trial_static
    if an.start == "undeformed_with_stress":
        mat = dict(trial_static["material"])
        mat["plastic_strain"] = mat["plastic_strain"] - mat["strain"]
        mat["strain"] = np.zeros_like(mat["strain"])
        u0 = np.zeros_like(u_static)
        state0 = model.reset_friction(u0, dict(trial_static, material=mat))
    if an.friction_reset:
        state0 = model.reset_friction(u0, state0)
    if an.dynamic_wall_friction >= 0.0:
        model.wall.friction = float(an.dynamic_wall_friction)
    return u0, state0


def discharge_pattern(scene, model, u_static: np.ndarray):
    """The pattern mesh of the discharge: :func:`fem.mesh.pattern_mesh` of the silo up to the
    highest point of the grain surface after filling (the grain never rises above it), so
    that its rows match the settled grain's and every boundary vertex finds its own node."""
    from fem.mesh import boundary_nodes, pattern_mesh
    surface = boundary_nodes(model.mesh, "surface")
    top = float(model.positions(u_static)[1, surface].max()) if surface.size else None
    return pattern_mesh(scene.silo, scene.mesh, top=top)


def run_discharge(scene, model, u_static: np.ndarray, trial_static, *, progress=None,
                  on_snapshot: Callable[[Snapshot], None] | None = None,
                  pattern=None) -> DischargeResult:
    """Integrate the discharge of ``scene`` from the static state (``u_static`` and the
    static solver's converged trial state ``trial_static``).

    ``on_snapshot`` is called with every recorded state (static state, output times, and the
    last good state when the run stops early). When the mesh monitor fires and fewer than
    ``analysis.max_rezonings`` rezonings were made, the last good state is rezoned onto a mesh
    cut from ``pattern`` (default :func:`discharge_pattern`; :mod:`fem.rezone`)
    and the run continues. ``stop_reason`` of the result is "end_time", "mesh_quality" (the
    monitor ended the run), "rezone_failure" (a new mesh could not be built) or
    "integrator_failure" (the integrator gave up; ``stats["failure"]`` says why and where).
    """
    from fem.rezone_mesh import RezoneError
    an = scene.analysis
    clock = time.perf_counter()
    if an.max_rezonings > 0 and pattern is None:
        pattern = discharge_pattern(scene, model, u_static)
    u0, state0 = opening_state(scene, model, u_static, trial_static)
    phase = _Phase(scene, model, u0, state0, 0.0,
                   zero_acceleration=an.initial_acceleration == "zero")
    kin = phase.kin
    accounts = [phase.energy]
    snapshots = [Snapshot(0.0, u_static.copy(), kin.v.copy(), trial_static,
                          phase.system.passed.copy(), model=model,
                          u_open=np.zeros_like(u_static))]
    if on_snapshot is not None:
        on_snapshot(snapshots[0])
    outputs = sorted(set(float(t) for t in an.output_times))
    stats = dict(integrator=an.integrator, mass=phase.mass_kind, steps=0, newton_iterations=0,
                 cutbacks=0, rejected_steps=0, dt_min=math.inf, dt_max=0.0, restarts=0,
                 passed_elements=int(phase.system.passed.sum()), max_penetration_m=0.0,
                 wall_element_size_m=model.wall_element_size)
    rezonings: list[dict] = []
    stop_reason, dt_next, last_good = "end_time", an.dt, kin
    last_rezone_time = -math.inf
    scheduled = sorted(set(float(t) for t in an.rezone_times))
    if scheduled and pattern is None:
        pattern = discharge_pattern(scene, model, u_static)

    matrix = IterationMatrix()   # HHT-α's, kept through the restarts
    chatter, edge_s = ChatterCount(), outlet_edge_s(model.wall)
    gen = _integrator(scene, phase.system, kin, phase.mass, phase.dashpot, dt_next, stats,
                      matrix)
    while True:
        try:
            kin, info = next(gen)
        except StopIteration:
            break
        except IntegrationError as exc:
            stop_reason = "integrator_failure"
            stats["failure"] = str(exc)
            break
        stats["steps"] += 1
        stats["newton_iterations"] += info.iterations
        stats["cutbacks"] += info.cutbacks
        stats["rejected_steps"] += info.rejected
        stats["dt_min"] = min(stats["dt_min"], info.dt)
        stats["dt_max"] = max(stats["dt_max"], info.dt)
        dt_next = info.dt
        system, mdl = phase.system, phase.model
        quality = quality_verdict(*system.element_quality(kin.u), scene.mesh.min_jacobian,
                                  scene.mesh.min_angle, system.quality_scratch)
        rezone_from, on_schedule = None, False
        if not quality.ok:
            monitored = sum(1 for e in rezonings if not e["record"].get("scheduled"))
            if not (monitored < an.max_rezonings and last_good.t > last_rezone_time):
                stop_reason = "mesh_quality"
                stats["mesh_quality_at_stop"] = {"time_s": kin.t,
                                                 "min_jacobian": quality.worst[0],
                                                 "min_angle_deg": quality.worst[1]}
                break
            rezone_from = last_good
        else:
            phase.energy.record(kin, phase.mass)
            stats["max_penetration_m"] = max(stats["max_penetration_m"],
                                             float(kin.state["forces"].max_penetration))
            last_good = kin
            chatter.update(kin.state["forces"], edge_s)
            if any(abs(kin.t - t) <= 1e-9 * max(1.0, t) for t in outputs):
                snap = phase.snapshot(kin)
                snapshots.append(snap)
                if on_snapshot is not None:
                    on_snapshot(snap)
            if scheduled and abs(kin.t - scheduled[0]) <= 1e-9 * max(1.0, scheduled[0]):
                scheduled.pop(0)
                rezone_from, on_schedule = kin, True
        if rezone_from is not None:
            try:
                phase, entry = _rezone(scene, phase, rezone_from, pattern)
            except (RezoneError, StepFailure, np.linalg.LinAlgError) as exc:
                stop_reason = "rezone_failure"
                stats["failure"] = (f"{'scheduled ' if on_schedule else ''}rezoning at "
                                    f"t = {rezone_from.t:.6g} s: {exc}")
                break
            entry["record"]["scheduled"] = int(on_schedule)
            rezonings.append(entry)
            accounts.append(phase.energy)
            last_rezone_time = rezone_from.t
            last_good = kin = phase.kin
            chatter.restart()
            gen = _integrator(scene, phase.system, kin, phase.mass, phase.dashpot, dt_next,
                              stats, matrix)
            continue
        if progress is not None:
            progress(kin.t / an.end_time, f"discharge t = {kin.t:.4g} s, dt = {info.dt:.3g} s, "
                                          f"{info.iterations} iterations, "
                                          f"{len(rezonings)} rezonings")
        now_passed = system.newly_passed(kin.u)
        if now_passed is not None and kin.t < an.end_time * (1 - 1e-12):
            inside = phase.energy.inside(kin, phase.mass)
            system.set_passed(now_passed)
            phase.set_mass(discharge_mass(mdl, phase.mass_kind, now_passed))
            residual, trial = system.residual(kin.u, kin.t, kin.state)
            kin = replace(kin, residual=residual, state=trial)
            phase.energy.restart(kin, phase.mass, inside)
            stats["restarts"] += 1
            gen = _integrator(scene, system, kin, phase.mass, phase.dashpot, dt_next, stats,
                              matrix)
    if stop_reason != "end_time" and last_good.t > snapshots[-1].t:
        snap = phase.snapshot(last_good)
        snapshots.append(snap)
        if on_snapshot is not None:
            on_snapshot(snap)
    stats["passed_elements"] = int(phase.system.passed.sum())
    stats["elements_final"] = int(phase.model.mesh.t.shape[1])
    stats["last_time_s"] = last_good.t
    stats["max_penetration_ratio"] = stats["max_penetration_m"] / model.wall_element_size
    stats["stop_reason"] = stop_reason
    stats["rezonings"] = len(rezonings)
    stats.update({f"contact_{k}": n for k, n in chatter.counts.items()})
    stats["wall_time_s"] = time.perf_counter() - clock
    return DischargeResult(snapshots, _joined_energy(accounts), stats, stop_reason, rezonings)


def discharge_datasets(scene, static_result, *, outdir=None, progress=None,
                       name: str = "fem_discharge") -> dict:
    """The discharge step of the FE source: {name: wall-profile dataset with time}.

    Runs from ``static_result`` (:func:`fem.static.solve_static`), writes the ``.vtu`` series
    into ``outdir/fem/discharge/`` when ``scene.fem.output_fields``, and turns an integrator
    failure into :class:`bench.schema.SourceError` whose partial dataset holds every state
    recorded up to the last accepted step.
    """
    from pathlib import Path

    from bench.schema import SourceError
    from fem.discharge_output import discharge_dataset, field_writer
    model = static_result.model
    snaps: list[Snapshot] = []
    callbacks = [snaps.append]
    if outdir is not None and scene.fem.output_fields:
        from fem.vtu import SeriesWriter
        writer = SeriesWriter(Path(outdir) / "fem" / "discharge", "discharge")
        callbacks.append(field_writer(model, scene, writer, static_result.u))

    def on_snapshot(snap):
        for cb in callbacks:
            cb(snap)

    clock = time.perf_counter()
    result = run_discharge(scene, model, static_result.u, static_result.history[-1].trial,
                           progress=progress, on_snapshot=on_snapshot)
    baseline = None
    if scene.analysis.overpressure_baseline == "elastic_static":
        from fem.static import solve_static
        baseline = solve_static(scene.with_overrides(['solid.model="elastic"']))
    ds = discharge_dataset(scene, model, result, run_time_s=time.perf_counter() - clock,
                           static_stats=static_result.stats, baseline=baseline)
    complete = result.stop_reason == "end_time" or (
        result.stop_reason == "mesh_quality" and scene.analysis.stop_on_monitor)
    ds.attrs["complete"] = int(complete)
    if not complete:
        cause = STOP_CAUSES.get(result.stop_reason, result.stop_reason)
        detail = result.stats.get("failure", "")
        raise SourceError(f"FE discharge of scene '{scene.name}' stopped at t = "
                          f"{result.last_time:.4g} s of {scene.analysis.end_time:g} s "
                          f"({cause}{': ' + detail if detail else ''}); the states up to "
                          "then are archived with complete = 0", partial={name: ds})
    return {name: ds}


#: What each early stop of :func:`run_discharge` means, for the message of a run cut short.
STOP_CAUSES = {
    "mesh_quality": "the mesh monitor fired with no rezoning left (raise analysis."
                    "max_rezonings, or set analysis.stop_on_monitor = true to ask for this stop)",
    "rezone_failure": "a rezoning failed",
    "integrator_failure": "the time integrator gave up",
}
