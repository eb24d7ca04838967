"""Rezoning of the discharge: a new mesh from the pattern mesh and the state mapped onto it
(seed §2.2, Fig. 3; research note fem.md §5.5).

The new mesh (:func:`fem.rezone_mesh.rezone_mesh`) is cut from the fixed pattern mesh along the
boundary of the deformed active grain; grain below the outlet plane is dropped: the part of
the active elements below it and every element that had passed the outlet before, recorded as
``mass_dropped_kg``. The interpolated element densities of the new mesh are scaled by one
factor (``density_correction``, 1 − 3e-5 typically) so that it holds exactly the mass kept:
grain inside, below the outlet and dropped add up to the initial mass to round-off.

What the total-Lagrangian model (:mod:`fem.model`, :mod:`fem.axisym`) needs. Its reference
configuration is the mesh it is built on, and its law is driven by the strain since that
reference (Hencky H or Green–Lagrange E) with ``state["strain"]`` the strain of the last
converged state and the stress T = C:(H − H_p) (or S = C:(E − E_p)), the Kirchhoff stress of
the stress-free grain (on the filled mesh T ≈ τ = Jσ). After a rezoning the new mesh, at the
current positions, is the new reference (u = 0, F = I). The same material continues: the new
reference has the volume ratio J_ref = J_ref,old det F to the stress-free grain (transferred at
the Gauss points, ``model.reference_jacobian``), the law is given the same elastic strain,
strain = 0 and plastic_strain = −C⁻¹:τ with τ = J_ref σ, so that it returns the same Kirchhoff
stress τ, and the model divides the law's stress and tangent by J_ref (energy per unit mass
kept): σ = τ/J_ref and the stored energy ½ τ:C⁻¹:τ per stress-free volume are continuous, and
rezoning onto the same mesh changes nothing. (Re-basing the law on σ instead, τ → σ, raised the
stored energy by about 1/J² − 1, 7 % at the reference outlet.) The plastic strain of the old
reference has no meaning in the new one and is not carried (the grain is perfectly plastic, so
the stress and the equivalent plastic strain are its whole elasto-plastic state). The mass
density is carried as a field (ρ = ρ_ref / det F), and the new model's mass and dead load use
the new element densities (the new reference volume is the compressed current volume).

The transfer (:mod:`fem.state_transfer`): quadrature fields (Cauchy stress, ε̄_p, density, any
other float history of the law) by superconvergent patch recovery (Zienkiewicz & Zhu 1992) to
the old nodes, then interpolation at the new quadrature points; nodal fields (displacement since
the outlet opened, acceleration, the material height of the grain) by interpolation at the new
nodes; the velocity by its L2 projection onto the new mesh
(:func:`fem.state_transfer.project_velocity`, which never gains kinetic energy), then a local
axial velocity correction in proportion to the speed
(:func:`fem.state_transfer.conserve_momentum`) so that the axial momentum Σ M v_z equals that
of the old grain above the outlet plane (element momenta ∫ ρ v dV0, an element cut by the plane counted by its volume
fraction above it); contact stick points so that each wall node keeps its friction
traction. Each transferred stress is returned onto the Drucker–Prager cone by the law's own
return mapping (:func:`fem.drucker_prager.drucker_prager` with a zero increment). The
recovered stress is not in discrete equilibrium on the new mesh (8–13 % of the weight on the
reference discharge); :func:`project_equilibrium` corrects it with the nodes fixed: the
admissible stress of least squared residual, regularised by the complementary energy of the
change (Newton's method on its convex dual; where equilibrium on the cone exists, in the
elastic range, the stress change of least complementary energy that cancels the residual, as
κ → 0), with the transferred acceleration's axial resultant first corrected to the grain's
momentum balance (:func:`balance_acceleration`: no stress can remove that part of the residual).
Then ``equilibrium_iterations`` Newton iterations on
R(u) + M a + C v = 0, with a that acceleration and the iteration matrix
K + M/(β Δt²) of HHT-α (the inertia term holds the stress-free zones near the outlet, which
have no stiffness); the residuals as transferred, after the projection and after the
iterations, relative to the weight, are recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from types import SimpleNamespace

import numpy as np

from fem import axisym
from fem.elastic import elastic_compliance
from fem.mesh_quality import collapsed
from fem.patch_recovery import zz_error
from fem.rezone_mesh import RezonedMesh, clipped_volumes, closest_points, rezone_mesh
from fem.state_transfer import (conserve_momentum, momentum, project_velocity, quadrature_points,
                                shape_values, transfer_nodal, transfer_quadrature)
from fem.time_integration import IterationMatrix, OrderedFactor, apply_mass

#: Law history entries rebuilt in the new reference rather than transferred (module docstring).
REBUILT_HISTORY = ("strain", "plastic_strain", "mode")


@dataclass
class Transferred:
    """The new model and the state mapped onto it, before the equilibrium iterations."""

    model: object
    rezoned: RezonedMesh
    state: dict                 # trial-like state: material, forces.anchor
    u_open: np.ndarray          # displacement since the outlet opened, new dof vector
    v: np.ndarray
    a: np.ndarray
    record: dict = field(default_factory=dict)
    kept_fraction: np.ndarray | None = None  # (nel_old,) volume share of each old element kept


def element_density(model) -> np.ndarray:
    """Reference density of each element of ``model`` (kg/m³, (nel,))."""
    return np.broadcast_to(np.asarray(model.density, float), (model.mesh.t.shape[1],)).copy()


def quadrature_fields(model, trial) -> tuple[list[str], np.ndarray]:
    """Names and values (k, nel, nqp) of the fields transferred at quadrature points: Cauchy
    stress (rr, zz, θθ, rz), density ρ_ref/det F, the volume ratio to the stress-free grain
    J_ref det F, and the law's other float history."""
    F = trial["F"]
    sigma = axisym.cauchy_stress(F, trial["stress"])
    J = axisym.jacobian(F)
    rho = element_density(model)[:, None] / J
    j_ref = 1.0 if model.reference_jacobian is None else model.reference_jacobian
    names = ["sigma_rr", "sigma_zz", "sigma_tt", "sigma_rz", "density", "reference_jacobian"]
    rows = [sigma[0, 0], sigma[1, 1], sigma[2, 2], sigma[0, 1], rho, j_ref * J]
    for key, val in trial["material"].items():
        if key in REBUILT_HISTORY or not isinstance(val, np.ndarray) or \
                val.shape != rho.shape or not np.issubdtype(val.dtype, np.floating):
            continue
        names.append(key)
        rows.append(val)
    return names, np.stack(rows)


def _along_old_wall(old_model, old_x, new_model, values: np.ndarray) -> np.ndarray:
    """Values (ns_old, ...) of the old wall nodes interpolated linearly along the old wall
    edges at the new wall nodes (ns_new, ...)."""
    where = np.full(old_x.shape[1], -1)
    where[old_model.slave_nodes] = np.arange(old_model.slave_nodes.size)
    fa, fb = old_model._wall_facets
    _, _, seg, s = closest_points(new_model.x0[:, new_model.slave_nodes], old_x[:, fa],
                                  old_x[:, fb])
    s = s.reshape((-1,) + (1,) * (values.ndim - 1))
    return (1 - s) * values[where[fa[seg]]] + s * values[where[fb[seg]]]


def wall_arc_length(wall, x: np.ndarray) -> np.ndarray:
    """Arc length along the wall polyline (:mod:`fem.contact`) of the closest wall point of
    each point (2, n)."""
    v = wall.vertices.T
    _, _, seg, t = closest_points(x, v[:, :-1], v[:, 1:])
    return wall.s_vertex[seg] + t * wall.length[seg]


def contact_share(old_model, old_x, in_contact: np.ndarray, new_model) -> np.ndarray:
    """φ (2, nf) of the new wall facets: the part of each end node's half of each facet, in
    wall arc length s, that lies in the old contact region, for the nodes inside it (1 for
    the others, which carry no force).

    The penalty lumps a node's force on its tributary area (:mod:`fem.contact`), so the old
    mesh's contact region is what the areas of its nodes ``in_contact`` (ns_old,) cover: an
    old facet with both ends in contact, and from the end in contact of a facet to a node out
    of contact its own share of the half (the whole half on a mesh not rezoned: the contact
    front at the facet's midpoint). A new node at the front whose facet to an out-of-contact
    neighbour is long then gets only the part of it in contact, A_k = Σ_f φ_kf ∫_f N_k 2πr ds,
    not the area of the whole half; φ = 1 wherever every facet is in contact, and a rezoning
    onto the same mesh gives every node in contact its old share."""
    wall = new_model.wall
    where = np.full(old_x.shape[1], -1)
    where[old_model.slave_nodes] = np.arange(old_model.slave_nodes.size)
    fa, fb = old_model._wall_facets
    ends = np.stack([wall_arc_length(wall, old_x[:, fa]), wall_arc_length(wall, old_x[:, fb])])
    on = in_contact[where[np.stack([fa, fb])]]
    part = np.where(on[0] & on[1], 1.0, old_model.wall_share)
    front = ends + part * (0.5 * (ends[0] + ends[1]) - ends)
    lo, hi = np.minimum(ends, front)[on], np.maximum(ends, front)[on]   # the old region
    ga, gb = new_model._wall_facets
    s_new = np.stack([wall_arc_length(wall, new_model.x0[:, ga]),
                      wall_arc_length(wall, new_model.x0[:, gb])])
    mid = 0.5 * (s_new[0] + s_new[1])
    h_lo, h_hi = np.minimum(s_new, mid), np.maximum(s_new, mid)          # the new halves
    overlap = np.clip(np.minimum(h_hi[..., None], hi) - np.maximum(h_lo[..., None], lo),
                      0.0, None).sum(axis=-1)
    half = h_hi - h_lo
    share = np.where(half > 0, np.minimum(overlap / np.where(half > 0, half, 1.0), 1.0), 1.0)
    inside = np.any((s_new[..., None] >= lo) & (s_new[..., None] <= hi), axis=-1)
    return np.where(inside, share, 1.0)


def transfer_wall(old_model, old_x, old_trial, new_model
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The contact of the new wall nodes: their penalty areas, stick points (ns_new, nseg) and
    the facet shares of their areas (:func:`contact_share`, ``GrainModel.wall_share``).

    The penalties are per reference area (:mod:`fem.contact`); so that a rezoning changes the
    mesh and not the wall's stiffness, each new wall node's area (its current tributary area
    over the part of its facets in the old contact region, :func:`contact_share`) is scaled
    by the old ratio of reference to current area at its place. The stick points
    reproduce the old friction traction: T = −k_T (slide − anchor) with slide = 0 in the new
    reference, so anchor = τ / ε_T per pair, τ the old traction per reference area (0 where a
    part is removed); with a stick slip length γ (k_T = μN/γ), anchor = γ τ / (μ p), p the old
    normal traction."""
    from fem.model import tributary_areas
    wall = new_model.wall
    forces = old_trial["forces"]
    current = tributary_areas(old_x, old_model._wall_facets,
                              old_model.wall_share)[old_model.slave_nodes]
    ratio = old_model.slave_area / np.where(current > 0, current, 1.0)
    share = contact_share(old_model, old_x, forces.normal_force > 0, new_model)
    current_new = tributary_areas(new_model.x0, new_model._wall_facets, share)
    area = current_new[new_model.slave_nodes] * _along_old_wall(old_model, old_x, new_model,
                                                                ratio)
    tau = forces.pair_tangential_force / old_model.slave_area[:, None]
    value = _along_old_wall(old_model, old_x, new_model, tau)
    if wall.slip_length > 0:
        p = _along_old_wall(old_model, old_x, new_model, forces.pair_normal_force
                            / old_model.slave_area[:, None])
        eps_t = wall.friction * p / wall.slip_length * (wall._segment_scale() > 0)
    else:
        eps_t = wall.tangential_penalty * wall._segment_scale()
    anchor = np.where(eps_t > 0, value / np.where(eps_t > 0, eps_t, 1.0), 0.0)
    return area, anchor, share


def transfer(scene, model, u, v, a, trial, u_open, active, pattern, *,
             time: float = 0.0) -> Transferred:
    """Rezone the state (u, v, a, trial) of ``model`` onto a new mesh cut from ``pattern``.

    ``u_open`` is the displacement since the outlet opened (dof vector of ``model``),
    ``active`` the mask of the elements that still carry load (the others have passed the
    outlet and are dropped). The new model has the scene's law and the same wall object as
    ``model``, so the penalties and the outlet scale carry.
    """
    from fem.model import model_from_scene
    x_old = model.positions(u)
    cells = model.mesh.t[:, active]
    rezoned = rezone_mesh(x_old, model.mesh, pattern, cells=cells)
    mesh = rezoned.mesh
    new = model_from_scene(scene, mesh, law=model.law, initial_state=model._initial_state,
                           wall=lambda _rigid: model.wall)
    x_new = new.x0
    # quadrature fields over the active old elements
    names, values = quadrature_fields(model, trial)
    q_new, nodal_q, q_out = transfer_quadrature(x_old, cells, values[:, active], x_new, mesh.t)
    q = dict(zip(names, q_new))
    w_new = new.weight
    rho_e = np.sum(q["density"] * w_new, axis=1) / np.sum(w_new, axis=1)
    # the grain kept: the old element masses above the outlet plane (an element cut by it by
    # its volume fraction above); the interpolated densities are scaled to hold exactly that
    vol_old, vol_old_kept = clipped_volumes(x_old, cells)
    frac = np.where(vol_old > 0, vol_old_kept / vol_old, 0.0)
    m_old_e = element_density(model)[active] * np.sum(model.weight[active], axis=1)
    m_kept = float(np.sum(m_old_e * frac))
    density_correction = m_kept / float(np.sum(rho_e * np.sum(w_new, axis=1)))
    rho_e = rho_e * density_correction
    new.set_density(rho_e)
    # material state in the new (pre-stressed) reference, returned onto the yield surface
    sigma = np.zeros((3, 3) + w_new.shape)
    sigma[0, 0], sigma[1, 1], sigma[2, 2] = q["sigma_rr"], q["sigma_zz"], q["sigma_tt"]
    sigma[0, 1] = sigma[1, 0] = q["sigma_rz"]
    state = new.initial_state()["material"]
    young, poisson = scene.solid.young, scene.solid.poisson
    new.reference_jacobian = q["reference_jacobian"]
    tau = sigma * new.reference_jacobian            # Kirchhoff stress of the stress-free grain
    state["plastic_strain"] = -elastic_compliance(tau, young, poisson)
    for key in names[6:]:
        if key in state:
            state[key] = q[key]
    stress, _, material = new.law(np.zeros_like(sigma), state)
    returned = material.get("mode", np.zeros(w_new.shape, np.int8)) != 0
    shift = np.sqrt(np.einsum("ij...,ij...->...", stress - tau, stress - tau))
    size = np.sqrt(np.einsum("ij...,ij...->...", tau, tau))
    material = dict(material)
    material["mode"] = np.zeros(w_new.shape, np.int8)
    # nodal fields
    nd_old, nd_new = model.basis.nodal_dofs, new.basis.nodal_dofs
    nodal_old = np.concatenate([u_open[nd_old], a[nd_old], model.material_height[None]])
    used_old = np.unique(cells)
    nodal_new, n_out = transfer_nodal(x_old, cells, nodal_old, x_new)
    u_open_new, a_new = np.zeros(new.ndofs), np.zeros(new.ndofs)
    for k, arr in enumerate((u_open_new, a_new)):
        arr[nd_new[0]] = nodal_new[2 * k]
        arr[nd_new[1]] = nodal_new[2 * k + 1]
    new.material_height = nodal_new[4]
    a_new[new.fixed_dofs] = 0.0
    # momentum of the old grain above the outlet plane: element momenta ∫ ρ v dV0 (2×2 Gauss,
    # exact for ρ v r det J of bilinear fields), the elements cut by the plane by their volume
    # fraction above it
    n_qp = shape_values(x_old, cells)   # reference-element values: the same on any geometry
    v_qp = np.einsum("kae,aeq->keq", v[nd_old][:, cells], n_qp)
    w_old = model.weight[active] * element_density(model)[active][:, None]
    target = np.einsum("keq,eq,e->k", v_qp, w_old, frac)
    kinetic_old = 0.5 * float(np.einsum("keq,keq,eq,e->", v_qp, v_qp, w_old, frac))
    from fem.mass import consistent_mass
    mass = consistent_mass(mesh, rho_e)
    v_new = project_velocity(x_old, cells, v[nd_old], mesh, rho_e, mass, new.free_dofs)
    before = momentum(v_new, mass)
    v_new, correction = conserve_momentum(v_new, mass, target, new.free_dofs)
    new.slave_area, anchor, new.wall_share = transfer_wall(model, x_old, trial, new)
    # bookkeeping: masses and volumes (current configuration), transfer error indicators
    m_new = float(np.sum(rho_e * np.sum(w_new, axis=1)))
    reference_volume = axisym.volume_weight(model.basis).sum(axis=1)  # passed ones included
    m_passed = float(np.sum(element_density(model)[~active] * reference_volume[~active]))
    v_new_total = float(np.sum(w_new))
    qp_old = quadrature_points(x_old, cells)
    w_old_cur = model.weight[active] * axisym.jacobian(trial["F"])[active]
    zz = zz_error(x_old, cells, qp_old, values[:4, active], w_old_cur, nodal_q[:4], n_qp)
    p_old = -np.sum(values[:3, active], axis=0) / 3.0
    p_new = -(q["sigma_rr"] + q["sigma_zz"] + q["sigma_tt"]) / 3.0
    old_load = float(np.sum(p_old * w_old_cur * frac[:, None]))
    new_load = float(np.sum(p_new * w_new))
    v_scale = max(float(np.abs(v).max()), 1e-300)
    record = dict(
        time_s=time, elements_before=int(model.mesh.t.shape[1]),
        active_elements_before=int(active.sum()), elements_after=int(mesh.t.shape[1]),
        nodes_before=int(used_old.size), nodes_after=int(mesh.p.shape[1]),
        triangles_after=int(np.sum(collapsed(x_new, mesh.t) == 1)),
        snapped_nodes=rezoned.snapped, projected_nodes=rezoned.projected,
        removed_pattern_elements=rezoned.removed,
        volume_before_m3=float(np.sum(vol_old_kept)), volume_after_m3=v_new_total,
        volume_change=v_new_total / float(np.sum(vol_old_kept)) - 1.0,
        mass_before_kg=m_kept, mass_after_kg=m_new, mass_change=m_new / m_kept - 1.0,
        mass_dropped_kg=float(np.sum(m_old_e * (1 - frac))) + m_passed,
        mass_dropped_passed_kg=m_passed, density_correction=density_correction,
        momentum_before_z=float(target[1]), momentum_after_z=float(momentum(v_new, mass)[1]),
        velocity_correction_z=float(correction[1]),
        kinetic_energy_old_field_J=kinetic_old,
        velocity_correction_ratio=float(np.abs(correction).max() / v_scale),
        momentum_mismatch_before_correction=float(abs(before[1] - target[1])
                                                  / max(abs(target[1]), 1e-300)),
        zz_stress_error=zz, pressure_integral_change=new_load / old_load - 1.0
        if old_load != 0 else 0.0,
        points_outside_old_mesh=int(q_out + n_out),
        yield_returns=int(returned.sum()),
        max_return_ratio=float(np.max(np.where(size > 0, shift / np.maximum(size, 1e-300),
                                                0.0))),
        element_codes=rezoned.codes)
    new.mass_dropped_kg = model.mass_dropped_kg + record["mass_dropped_kg"]
    state_out = {"material": material, "forces": SimpleNamespace(anchor=anchor)}
    kept = np.zeros(model.mesh.t.shape[1])
    kept[active] = frac
    return Transferred(new, rezoned, state_out, u_open_new, v_new, a_new, record, kept)


PROJECTION_ITERATIONS = 40
"""Newton iterations of :func:`project_equilibrium` at most (a chosen bound, not from a source;
4 on the rezoned static state of the tests, 9–26 on saved rezonings of the reference discharge
and its run to 2 s, where the cone's apex points switch in and out; with 20, one rezoning of
the 2 s run stopped unconverged at 1.9e-3 of the weight, 4.9e-4 converged)."""

PROJECTION_TOLERANCE = 1e-6
"""The projection stops when ‖∇Φ‖ is below this fraction of the weight: the residual is then
optimal to this accuracy (a chosen value, three orders below the rezoning target of 1e-3)."""

PROJECTION_HALVINGS = 20
"""Halvings of a Newton step of the projection until Φ falls enough (Armijo's rule with the
constant 1e-4; Nocedal & Wright, *Numerical Optimization*, 2nd ed., 2006, §3.1); where none
does the projection stops (a chosen number, not from a source)."""

STRESS_CHANGE_WEIGHT = 1e-3
"""κ of :func:`project_equilibrium`: the weight of the stress change's complementary energy,
relative to that of the transferred stress, against the squared residual relative to the
weight (a regularisation parameter, not from a source). Where discrete equilibrium on the cone
exists the residual left is first order in κ (on the rezoned static state of the tests
5.0e-6 of the weight at 1e-3, 4.9e-5 at 1e-2); where it does not (near the open outlet the
grain's tension limit and the net axial imbalance of the transferred acceleration), κ bounds
the stress change."""


def associated(law):
    """``law`` with its flow associated with its yield surface (a Drucker–Prager partial: ψ
    set to φ), so that its return is the closest point of the cone in the energy norm
    ½ (T − T_tr):C⁻¹:(T − T_tr) (the return mapping of associated plasticity as a
    closest-point projection: Simo & Hughes, *Computational Inelasticity*, 1998, ch. 3); a law
    without a friction angle (elastic) is returned as it is."""
    keywords = getattr(law, "keywords", {})
    if "friction_angle" in keywords:
        return partial(law, dilation_angle=keywords["friction_angle"])
    return law


def _energy(stress, young, poisson):
    """T:C⁻¹:T at each point."""
    return np.einsum("ij...,ij...->...", stress, elastic_compliance(stress, young, poisson))


def project_equilibrium(system, mass, state, t: float, a: np.ndarray, v: np.ndarray, *,
                        young: float, poisson: float, damping: float = 0.0,
                        iterations: int = PROJECTION_ITERATIONS,
                        tolerance: float = PROJECTION_TOLERANCE,
                        stress_change_weight: float = STRESS_CHANGE_WEIGHT,
                        matrix: IterationMatrix | None = None):
    """The transferred stress T_0 corrected towards discrete equilibrium on the new mesh, the
    nodes fixed: (state, residual before, residual after), residuals relative to the weight W.

    At u = 0 the internal force is linear in the stress, f(T) = Σ_q w_q Bᵀ T/J_ref, and the
    residual is r(T) = R_0 + f(T) − f(T_0) + M a + c M v. The stress is the regularised least
    squares over the law's cone K

        T = argmin_{T ∈ K} ½ ‖r(T)‖² + ½ μ Σ_q (w_q/J_ref) (T − T_0):C⁻¹:(T − T_0),
        μ = κ ‖W‖² / Σ_q (w_q/J_ref) T_0:C⁻¹:T_0,

    i.e. (‖r‖/‖W‖)² + κ times the stress change's complementary energy relative to that of
    T_0 (κ ``stress_change_weight``): a residual that no admissible stress removes is left,
    not chased. It is solved in its dual. The stationarity condition is T = P(T_0 + C:Bλ)
    with λ = −r/μ, P the closest point of K in the energy norm (the associated return,
    :func:`associated`), and λ minimises the strongly convex

        Φ(λ) = Σ_q (w_q/J_ref) ψ(Bλ) + (R_0 − f(T_0) + M a + c M v)·λ + ½ μ |λ|²,
        ψ(Δε) = ½ T_tr:C⁻¹:T_tr − ½ (T_tr − P):C⁻¹:(T_tr − P),  T_tr = T_0 + C:Δε,

    whose gradient is r(T(λ)) + μλ, since ∂ψ/∂Δε = P (the Moreau envelope's gradient; Moreau,
    *Bull. Soc. Math. France* 93, 1965, 273–299). Newton's method with the return's consistent
    tangent, K_t + μ I, and Armijo's backtracking on Φ (``PROJECTION_HALVINGS``) converges from
    λ = 0. In the elastic range and for κ → 0 this is the stress change of least
    complementary energy that cancels the residual (Washizu, *Variational Methods in
    Elasticity and Plasticity*, 3rd ed., 1982, §2.3). λ is a multiplier, not a
    displacement: no node moves, so the outlet nodes stay where the transfer put them, and the
    plastic strain of the fictitious increment is not counted in ε̄_p. The result is rebased
    at u = 0 as the transfer does (plastic strain −C⁻¹:T); should the iterations stop
    unconverged with a residual above the transferred one (the optimum never has one), the
    transferred state is returned. ``matrix`` assembles the iteration matrices (one shared with
    :func:`equilibrate` builds the sum's pattern once)."""
    model = system.model
    free = model.free_dofs
    ref = max(float(np.linalg.norm(model.f_gravity[free])), 1e-300)
    u0 = np.zeros(model.ndofs)
    inertia = apply_mass(mass, a) + damping * apply_mass(mass, v)
    kin = model.kinematics(u0)
    j_ref = 1.0 if model.reference_jacobian is None else model.reference_jacobian
    weight = model.weight / j_ref
    B = np.ascontiguousarray(np.moveaxis(axisym.voigt_variations(kin.Fbar, kin.Gbar),
                                         (2, 3), (0, 1)))                  # (e, q, a, I)
    Bw = B * weight[:, :, None, None]
    dofs = model.element_dofs
    matrix = IterationMatrix() if matrix is None else matrix
    law = associated(model.law)
    base = state["material"]

    def internal(stress):
        fe = np.einsum("eqaI,Ieq->ae", Bw, axisym.voigt_stress(stress), optimize=True)
        return np.bincount(dofs.ravel(), fe.ravel(), model.ndofs)

    r0, _, _ = system.residual_and_tangent(u0, t, state)
    stress0, _, _ = law(np.zeros_like(base["plastic_strain"]), base, tangent=False)
    offset = r0 - internal(stress0) + inertia
    mu = stress_change_weight * ref * ref / max(
        float(np.sum(weight * _energy(stress0, young, poisson))), 1e-300)

    def evaluate(lam):
        """T(λ), its tangent, r(T), Φ(λ) and ∇Φ on the free dofs; ψ = P:E_tr − ½ P:C⁻¹:P
        with E_tr = C⁻¹:T_tr the trial elastic strain."""
        d_strain = axisym.tensor_from_voigt_strain(
            np.einsum("eqaI,ae->Ieq", B, lam[dofs], optimize=True))
        stress, stiffness, _ = law(d_strain, base)
        elastic = base["strain"] + d_strain - base["plastic_strain"]
        psi = np.einsum("ij...,ij...->...", stress, elastic) - 0.5 * _energy(stress, young,
                                                                               poisson)
        r = offset + internal(stress)
        phi = (float(np.sum(weight * psi)) + float(offset[free] @ lam[free])
               + 0.5 * mu * float(lam[free] @ lam[free]))
        return stress, stiffness, r, phi, r[free] + mu * lam[free]

    lam = np.zeros(model.ndofs)
    stress, stiffness, r, phi, grad = evaluate(lam)
    first = float(np.linalg.norm(r[free])) / ref
    for _ in range(iterations):
        if float(np.linalg.norm(grad)) <= tolerance * ref:
            break
        d = np.ascontiguousarray(np.moveaxis(axisym.voigt_tangent(stiffness), (2, 3), (0, 1)))
        ke = np.einsum("eqaI,eqIJ,eqbJ->eab", Bw, d, B, optimize=True)
        kk = matrix(mass, model._pattern.matrix(ke), 0.0, 1.0, free)
        kk.setdiag(kk.diagonal() + mu)
        step = np.zeros(model.ndofs)
        step[free] = -OrderedFactor(kk).solve(grad)
        slope = float(grad @ step[free])
        for _ in range(PROJECTION_HALVINGS + 1):
            trial = evaluate(lam + step)
            if trial[3] <= phi + 1e-4 * slope:
                break
            step, slope = 0.5 * step, 0.5 * slope
        else:
            break                                       # no descent: keep the best so far
        lam = lam + step
        stress, stiffness, r, phi, grad = trial
    rebased = dict(base, strain=np.zeros_like(stress),
                   plastic_strain=-elastic_compliance(stress, young, poisson))
    out = dict(state, material=rebased)
    r, _, _ = system.residual_and_tangent(u0, t, out)
    after = float(np.linalg.norm((r + inertia)[free])) / ref
    if not after <= first:      # stopped unconverged above the start (the optimum never is)
        return state, first, first
    return out, first, after


def balance_acceleration(model, mass, r0: np.ndarray, a: np.ndarray, v: np.ndarray, *,
                         damping: float = 0.0) -> tuple[np.ndarray, float]:
    """The transferred acceleration with its axial resultant corrected to the momentum balance
    of the grain kept, Σ (M a)_z = −Σ_z (R_0 + c M v) over the free dofs, R_0 = ``r0`` the
    residual at u = 0 (Newton's second law for the whole body: gravity, wall contact and
    damping; the internal forces of
    any stress have no axial resultant, an axial translation being a rigid motion, so no
    stress removes a mismatch, and the interpolation does not keep it: on the reference
    discharge at Δt = 2.5e-4 s, 3 % of the weight at one rezoning). The correction is that of
    the velocity's momentum, :func:`fem.state_transfer.conserve_momentum` (Δa_z ∝ |a_z| on the
    free dofs, grain at rest stays at rest). Returns (a, the mean added axial acceleration,
    m/s²); a model with a fixed axial dof, whose reaction takes any resultant, is returned as
    it is."""
    axial = np.arange(1, model.ndofs, 2)
    if np.isin(axial, model.fixed_dofs).any():
        return a, 0.0
    free_axial = axial[np.isin(axial, model.free_dofs)]
    imbalance = float((r0 + apply_mass(mass, a) + damping * apply_mass(mass, v))[free_axial].sum())
    target = np.array([0.0, momentum(a, mass)[1] - imbalance])
    balanced, correction = conserve_momentum(a, mass, target, model.free_dofs)
    return balanced, float(correction[1])


@dataclass
class Restored:
    """The state after :func:`restore_equilibrium`: displacement and trial state at it, the
    acceleration's mean axial correction (m/s²) and the residuals relative to the weight as
    transferred, after the projection and after the iterations."""

    u: np.ndarray
    trial: dict
    acceleration_correction_z: float
    residual_before: float
    residual_projected: float
    residual_after: float


def restore_equilibrium(system, mass, state, t: float, a: np.ndarray, v: np.ndarray, *,
                        young: float, poisson: float, iterations: int, dt: float, beta: float,
                        damping: float = 0.0) -> Restored:
    """The transferred acceleration balanced (:func:`balance_acceleration`), then
    :func:`project_equilibrium` and ``iterations`` Newton iterations of :func:`equilibrate`
    from its state; the residual before is that of the transfer as it came (the interpolated
    acceleration)."""
    model = system.model
    free = model.free_dofs
    matrix = IterationMatrix()
    r0, _ = system.residual(np.zeros(model.ndofs), t, state)
    res0 = float(np.linalg.norm((r0 + apply_mass(mass, a) + damping * apply_mass(mass, v))[free])
                 ) / max(float(np.linalg.norm(model.f_gravity[free])), 1e-300)
    balanced, correction = balance_acceleration(model, mass, r0, a, v, damping=damping)
    projected, _, res_projected = project_equilibrium(
        system, mass, state, t, balanced, v, young=young, poisson=poisson, damping=damping,
        matrix=matrix)
    u, trial, _, res = equilibrate(system, mass, projected, t, balanced, v,
                                   iterations=iterations, dt=dt, beta=beta, damping=damping,
                                   matrix=matrix)
    return Restored(u, trial, correction, res0, res_projected, res)


EQUILIBRIUM_HALVINGS = 4
"""Halvings of a step of :func:`equilibrate` whose residual does not fall (a chosen number, not
from a source: where a contact closes or a pair slips within the step, the full Newton step
overshoots; on stiff grain, E = 20 MPa, every first step did, and the iterations stopped at
the projection's 0.022 of the weight, 0.0083 with the halvings)."""


def equilibrate(system, mass, state, t: float, a: np.ndarray, v: np.ndarray, *,
                iterations: int, dt: float, beta: float, damping: float = 0.0,
                matrix: IterationMatrix | None = None):
    """``iterations`` Newton iterations on R(u) + M a + c M v = 0 from u = 0 (module
    docstring), a step that does not lower the residual halved up to ``EQUILIBRIUM_HALVINGS``
    times (the iterations stop where none does); returns u, the trial state at u, and the
    residual norms (relative to the weight) before and after. ``matrix`` as in
    :func:`project_equilibrium`."""
    model = system.model
    free = model.free_dofs
    mv = apply_mass(mass, a)
    cv = damping * apply_mass(mass, v)
    ref = max(float(np.linalg.norm(model.f_gravity[free])), 1e-300)
    matrix = IterationMatrix() if matrix is None else matrix
    u = np.zeros(model.ndofs)
    r, k, trial = system.residual_and_tangent(u, t, state)
    res0 = float(np.linalg.norm((r + mv + cv)[free])) / ref
    res = res0
    for _ in range(iterations):
        kk = matrix(mass, k, 1.0 / (beta * dt * dt), 1.0, free)
        du = np.zeros_like(u)
        du[free] = OrderedFactor(kk).solve(-(r + mv + cv)[free])
        for _ in range(EQUILIBRIUM_HALVINGS + 1):
            u_try = u + du
            r_try, k_try, trial_try = system.residual_and_tangent(u_try, t, state)
            res_try = float(np.linalg.norm((r_try + mv + cv)[free])) / ref
            if np.isfinite(res_try) and res_try <= res:
                break
            du = 0.5 * du
        else:
            break
        u, r, k, trial, res = u_try, r_try, k_try, trial_try, res_try
    return u, trial, res0, res
