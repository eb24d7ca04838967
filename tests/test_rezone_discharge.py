"""Rezoning inside the discharge (fem.dynamic with fem.rezone): the wall pressure through a
rezoning, and a coarse discharge that rezones and carries on.

The silo is the reference stand-in (seed's wheat) on a coarse 6 × 26 mesh, with the scene's
step (2.5e-4 s, the explicit step's ceiling too) and contact damping; its discharge reaches
the mesh monitor and is rezoned twice by 0.3 s with central differences (0.092, 0.239 s) and
twice with HHT-α (0.088, 0.224 s).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import scene, schema
from fem import discharge_output as output
from fem import dynamic as dyn
from fem import rezone
from fem.static import solve_static

COARSE = ["mesh.n_radial=6", "mesh.n_cylinder=16", "mesh.n_hopper=10",
          "analysis.integrator=\"explicit\"", "analysis.end_time=0.3",
          "analysis.output_times=[0.1, 0.2, 0.3]", "analysis.max_rezonings=5"]
EDGE_ZONE = 0.3   # m above the outlet edge left out of the jump tolerance (module docstring)


def coarse_scene(*more):
    return scene.load("scenes/reference_discharge.toml", COARSE + list(more))


@pytest.fixture(scope="module")
def static():
    sc = coarse_scene()
    return sc, solve_static(sc)


def transferred_static(sc, res):
    """The static state transferred onto the discharge pattern with the outlet closed: (the
    transfer, its dynamic system, its consistent mass)."""
    model, trial = res.model, res.history[-1].trial
    zero = np.zeros_like(res.u)
    moved = rezone.transfer(sc, model, res.u, zero, zero, trial, zero,
                            np.ones(model.mesh.t.shape[1], bool),
                            dyn.discharge_pattern(sc, model, res.u))
    system = dyn.DischargeSystem(moved.model, lambda t: 1.0, sc.solid.young, sc.solid.poisson)
    mass = dyn.discharge_mass(moved.model, "consistent",
                              np.zeros(moved.model.mesh.t.shape[1], bool))
    return moved, system, mass


def rezoned_static(sc, res, iterations):
    """The static (equilibrium) state rezoned onto the discharge pattern with the outlet
    closed, then (``iterations`` not None) the stress projection and that many equilibrium
    iterations, as the discharge does: (before, after) snapshots and the residuals, as
    transferred and at the end."""
    model, trial = res.model, res.history[-1].trial
    zero = np.zeros_like(res.u)
    moved, system, mass = transferred_static(sc, res)
    if iterations is None:      # the transfer alone
        u, trial_eq, r0, r1 = rezone.equilibrate(system, mass, moved.state, 0.0, moved.a,
                                                 moved.v, iterations=0, dt=sc.analysis.dt,
                                                 beta=(1 - sc.analysis.alpha) ** 2 / 4)
    else:                       # as the discharge does: the projection, then the iterations
        restored = rezone.restore_equilibrium(
            system, mass, moved.state, 0.0, moved.a, moved.v, young=sc.solid.young,
            poisson=sc.solid.poisson, iterations=iterations, dt=sc.analysis.dt,
            beta=(1 - sc.analysis.alpha) ** 2 / 4)
        u, trial_eq = restored.u, restored.trial
        r0, r1 = restored.residual_before, restored.residual_after
    before = dyn.Snapshot(0.0, res.u, zero, trial, np.zeros(model.mesh.t.shape[1], bool),
                          model=model)
    after = dyn.Snapshot(0.0, u, moved.v, trial_eq,
                         np.zeros(moved.model.mesh.t.shape[1], bool), model=moved.model)
    return before, after, r0, r1


def jump(sc, model, before, after, grid=None):
    """Largest |p_n after − p_n before| over the wall and above the edge zone, as fractions of
    the largest p_n before."""
    base, rows = output._profiles_on_grid(sc, model, [before, after], grid)
    s = base["s"] if grid is None else grid
    d = np.abs(rows["p_n"][1] - rows["p_n"][0])
    top = rows["p_n"][0].max()
    return d.max() / top, d[s > EDGE_ZONE].max() / top


def test_wall_pressure_is_carried_exactly_through_the_transfer(static):
    """Without equilibrium iterations the new wall nodes sit on the old boundary with the old
    penetrations and penalty areas (fem.rezone.transfer_wall): p_n is unchanged to round-off
    away from the corners. At a corner (outlet edge, transition) p_n is the traction of the
    recovered stress (fem.post.corner_tractions), which the stress transfer carries only to its
    interpolation error (measured 3.3 % of the maximum at the outlet edge)."""
    sc, res = static
    before, after, _, _ = rezoned_static(sc, res, None)
    base, rows = output._profiles_on_grid(sc, res.model, [before, after])
    part = np.asarray(base["part"])
    corner = np.zeros(part.size, bool)
    corner[0] = True                                        # the outlet edge
    edge = np.flatnonzero(part[1:] != part[:-1])            # the two sides of the transition
    corner[edge] = corner[edge + 1] = True
    d = np.abs(rows["p_n"][1] - rows["p_n"][0])
    assert d[~corner].max() < 1e-9 * rows["p_n"][0].max()
    assert d[corner].max() < 0.05 * rows["p_n"][0].max()


def test_rezoning_the_static_state_keeps_the_wall_pressure(static):
    """The static state is in equilibrium, so every change is the transfer's. The recovered
    stress is not in discrete equilibrium on the new mesh (13.6 % of the weight); the stress
    projection (fem.rezone.project_equilibrium, nodes fixed) and three iterations leave
    4.6e-6 (the projection's regularisation leaves 5.0e-6, first order in κ; the net vertical
    imbalance, which no stress changes, is 3e-7), and the wall pressure
    differs from the static one by < 2 % of its maximum (the rezoning target) at every
    wall point but the outlet edge itself (measured 0.65 %). At the outlet edge, a corner
    whose p_n is the recovered stress's traction while its node touches the closed outlet, the
    iterations' 3e-7 m let the node leave the plate (reported, not bounded)."""
    sc, res = static
    before, after, r0, r1 = rezoned_static(sc, res, 3)
    assert r0 > 0.1 and r1 < 1e-5
    base, rows = output._profiles_on_grid(sc, res.model, [before, after])
    d = np.abs(rows["p_n"][1] - rows["p_n"][0]) / rows["p_n"][0].max()
    assert base["s"][0] < 1e-3 and d[1:].max() < 0.02          # [0]: the outlet edge


def test_the_projection_moves_no_node_and_keeps_the_stored_energy(static):
    """project_equilibrium changes the stress only: u stays zero, its Newton iterations take
    the residual from 13.6 % of the weight to below 1e-5 (measured 5.0e-6 at the default
    κ = 1e-3), and the stored
    energy changes by < 1 % (measured +0.85 % on this coarse mesh, −0.04…+0.01 % per rezoning
    on the reference discharge)."""
    sc, res = static
    moved, system, mass = transferred_static(sc, res)
    state, r0, r1 = rezone.project_equilibrium(system, mass, moved.state, 0.0, moved.a,
                                               moved.v, young=sc.solid.young,
                                               poisson=sc.solid.poisson)
    assert r0 > 0.1 and r1 < 1e-5
    u0 = np.zeros(moved.model.ndofs)
    e0 = system.elastic_energy(system.residual_and_tangent(u0, 0.0, moved.state)[2])
    e1 = system.elastic_energy(system.residual_and_tangent(u0, 0.0, state)[2])
    assert abs(e1 / e0 - 1.0) < 0.01
    assert state["forces"] is moved.state["forces"]            # the contact is not touched


def test_the_balanced_acceleration_keeps_the_axial_momentum_balance(static):
    """fem.rezone.balance_acceleration: the transferred static state given an acceleration
    whose axial resultant is 5 % of the weight too large (a downward pull on half the nodes,
    the others at rest). Balanced, Σ_z (R_0 + M a) over the free dofs is zero to round-off
    (Newton's second law for the whole body), the nodes at rest stay at rest, the radial
    components are untouched, and the mean correction times the mass is the mismatch."""
    sc, res = static
    moved, system, mass = transferred_static(sc, res)
    model = moved.model
    weight = -float(model.f_gravity[1::2].sum())
    nodes = model.ndofs // 2
    a = np.zeros(model.ndofs)
    pulled = np.arange(nodes) % 2 == 0
    a[1::2][pulled] = -1.0
    a *= 0.05 * weight / -float(rezone.apply_mass(mass, a)[1::2].sum())
    u0 = np.zeros(model.ndofs)
    r0 = system.residual_and_tangent(u0, 0.0, moved.state)[0]

    def imbalance(acc):
        return float((r0 + rezone.apply_mass(mass, acc))[1::2].sum()) / weight

    assert abs(imbalance(a)) > 0.04
    balanced, correction = rezone.balance_acceleration(model, mass, r0, a, moved.v)
    assert abs(imbalance(balanced)) < 1e-12
    assert np.all(balanced[1::2][~pulled] == 0.0)
    assert np.array_equal(balanced[0::2], a[0::2])
    total = float(rezone.apply_mass(mass, np.ones(model.ndofs))[1::2].sum())
    assert correction * total == pytest.approx(-imbalance(a) * weight, rel=1e-9)


def test_the_associated_return_is_the_closest_point_of_the_cone():
    """fem.rezone.associated: with ψ = φ the Drucker–Prager return P is the closest point of
    the cone in the energy norm, (T_tr − P):C⁻¹:(Y − P) ≤ 0 for every admissible Y (the
    variational inequality of a projection onto a convex set), for trial stresses on both
    sides of the cone and past its apex; the law's own non-associated return (ψ = 0) is not."""
    from functools import partial
    from fem.drucker_prager import drucker_prager
    from fem.elastic import elastic_compliance
    young, poisson = 2e5, 0.3
    law = partial(drucker_prager, young=young, poisson=poisson, friction_angle=30.0,
                  dilation_angle=0.0, yield_stress=10.0)
    rng = np.random.default_rng(7)

    def returned(f, n):
        t = np.zeros((3, 3, n))
        v = rng.normal(0.0, 1e4, (4, n))
        t[0, 0], t[1, 1], t[2, 2] = v[:3] - 5e3          # mostly compressive
        t[0, 1] = t[1, 0] = v[3]
        state = {"strain": np.zeros_like(t), "eqps": np.zeros(n),
                 "plastic_strain": -elastic_compliance(t, young, poisson)}
        return t, f(np.zeros_like(t), state, tangent=False)[0]

    def energy(x):
        return np.einsum("ij...,ij...->...", elastic_compliance(x, young, poisson), x)

    def cosines(trial, p, y):
        """(T_tr − P):C⁻¹:(Y − P) over the energy norms of T_tr and Y − P."""
        d = y[..., None, :] - p[..., :, None]
        vi = np.einsum("ijn,ijnm->nm", elastic_compliance(trial - p, young, poisson), d)
        return vi / np.maximum(np.sqrt(energy(trial)[:, None] * energy(d)), 1e-300)

    _, y = returned(law, 300)                             # admissible points of the cone
    trial, p = returned(rezone.associated(law), 300)
    assert np.max(cosines(trial, p, y)) < 1e-9
    trial, p = returned(law, 300)
    assert np.max(cosines(trial, p, y)) > 0.1


@pytest.mark.parametrize("opening", [1.0, 0.0], ids=["outlet closed", "outlet open"])
def test_the_projection_solves_its_regularised_least_squares(static, opening):
    """project_equilibrium's stress is the minimiser it states: the Karush–Kuhn–Tucker
    conditions T = P(T_0 + C:Bλ), λ = −r/μ hold to 1e-5 of the stress (converged to
    1e-11 of the weight; measured 3e-7 at most) with the outlet closed (discrete equilibrium
    exists: the residual left, 5e-6 of the weight, is first order in κ, so κ × 10 leaves 10
    times as much, within 10 %: measured 9.8) and open (the plate's reaction gone, no
    admissible stress balances the grain: 3.6e-3 is left)."""
    from fem import axisym
    from fem.time_integration import apply_mass
    sc, res = static
    moved, _, mass = transferred_static(sc, res)
    young, poisson = sc.solid.young, sc.solid.poisson
    system = dyn.DischargeSystem(moved.model, lambda t: opening, young, poisson)
    model = system.model
    free, u0 = model.free_dofs, np.zeros(model.ndofs)
    law = rezone.associated(model.law)
    base = moved.state["material"]
    zero = np.zeros_like(base["strain"])
    stress0 = law(zero, base, tangent=False)[0]
    ref = np.linalg.norm(model.f_gravity[free])
    weight = model.weight / model.reference_jacobian
    kin = model.kinematics(u0)
    B = axisym.voigt_variations(kin.Fbar, kin.Gbar)
    left = {}
    for kappa in (1e-3, 1e-2):
        out, r0, r1 = rezone.project_equilibrium(
            system, mass, moved.state, 0.0, moved.a, moved.v, young=young, poisson=poisson,
            stress_change_weight=kappa, tolerance=1e-11, iterations=60)
        left[kappa] = r1
        r = system.residual_and_tangent(u0, 0.0, out)[0] + apply_mass(mass, moved.a)
        mu = kappa * ref ** 2 / np.sum(weight * rezone._energy(stress0, young, poisson))
        lam = np.zeros(model.ndofs)
        lam[free] = -r[free] / mu
        strain = axisym.tensor_from_voigt_strain(
            np.einsum("aIeq,ae->Ieq", B, lam[model.element_dofs]))
        stress = law(zero, out["material"], tangent=False)[0]
        assert np.abs(law(strain, base, tangent=False)[0] - stress).max() \
            < 1e-5 * np.abs(stress0).max()
    if opening == 1.0:
        assert left[1e-3] < 1e-5 and left[1e-2] / left[1e-3] == pytest.approx(10.0, rel=0.1)
    else:
        assert left[1e-3] > 1e-3


@pytest.fixture(scope="module", params=["explicit", "hht"])
def discharge(static, request):
    """The coarse discharge to 0.3 s with each integrator, on a fresh model (a run modifies
    its model: outlet scale, passed elements)."""
    from fem.mesh import silo_mesh
    from fem.model import model_from_scene
    _, res = static
    sc = coarse_scene(f"analysis.integrator=\"{request.param}\"")
    model = model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))
    out = dyn.run_discharge(sc, model, res.u, res.history[-1].trial)
    return sc, model, out


def test_discharge_rezones_and_reaches_the_end_time(discharge):
    sc, model, out = discharge
    assert out.stop_reason == "end_time" and out.stats["rezonings"] >= 1
    assert out.snapshots[-1].t == pytest.approx(0.3)
    assert out.snapshots[-1].model is not model            # the last state is on a new mesh
    for entry in out.rezonings:
        rec = entry["record"]
        assert abs(rec["mass_change"]) < 5e-3
        assert rec["momentum_after_z"] == pytest.approx(rec["momentum_before_z"], rel=1e-10)
        assert rec["min_angle_after_deg"] >= sc.mesh.min_angle
        assert rec["equilibrium_residual_after"] <= rec["equilibrium_residual_before"]


def test_wall_pressure_jump_at_each_rezoning(discharge):
    """The seed's 'discontinuity' check: p_n just before and just after each rezoning differ
    by < 2 % of the static maximum above the edge zone (the rezoning target; measured 0.6–0.8 %
    with both integrators, 7–9 % before the stress projection)."""
    sc, model, out = discharge
    base, _ = output._profiles_on_grid(sc, model, [out.snapshots[0]])
    top = base["p_n"].max()
    for entry in out.rezonings:
        _, rows = output._profiles_on_grid(sc, model, [entry["before"], entry["after"]],
                                           base["s"])
        d = np.abs(rows["p_n"][1] - rows["p_n"][0])
        assert d[base["s"] > EDGE_ZONE].max() / top < 0.02
        record = entry["record"]
        assert record["equilibrium_residual_projected"] < record["equilibrium_residual_before"] / 10


def test_dataset_carries_the_history_and_the_rezonings(discharge):
    sc, model, out = discharge
    ds = output.discharge_dataset(sc, model, out, run_time_s=1.0)
    assert schema.check(ds) == []
    assert np.allclose(ds.time.values, [0.0, 0.1, 0.2, 0.3])
    assert ds.sizes["rezoning"] == len(out.rezonings)
    assert np.all(np.isfinite(ds.p_n.values))
    for name in ("rezoning_time_s", "rezoning_mass_change", "rezoning_p_n_before",
                 "rezoning_p_n_after", "rezoning_equilibrium_residual_after",
                 "rezoning_mesh_cells", "time_cell_nodes"):
        assert name in ds, name
    last = ds.time_cell_nodes.isel(time=-1).values
    n_cells = int(np.sum(last[:, 0] >= 0))
    assert n_cells == out.snapshots[-1].model.mesh.t.shape[1]


def test_rezoning_figures_from_the_dataset_alone(discharge, tmp_path):
    """The harness hook (bench.figures.discharge) draws the rezoning figures and table."""
    from bench.figures.discharge import make_figures
    sc, model, out = discharge
    ds = output.discharge_dataset(sc, model, out, run_time_s=1.0)
    path = tmp_path / "fem_discharge.nc"
    schema.write(ds, path)
    paths = make_figures({"fem_discharge": schema.read(path)}, tmp_path)
    names = {p.name for p in paths}
    for want in ("fem_discharge_rezoning_meshes.png", "fem_discharge_overpressure_history.png",
                 "fem_discharge_rezoning_jump.png", "fem_discharge_codes.png",
                 "fem_discharge_rezonings.md", "fem_discharge_displacement.png"):
        assert want in names and (tmp_path / want).stat().st_size > 0, want
    assert "| 1 |" in (tmp_path / "fem_discharge_rezonings.md").read_text()


def test_the_mass_account_closes_at_every_output_time(discharge):
    """Grain inside the silo, below the outlet plane and dropped by the rezonings add up to the
    mass filled to 1e-6 (the new mesh's densities are scaled to hold exactly the mass kept),
    and the mass discharged only grows."""
    sc, model, out = discharge
    ds = output.discharge_dataset(sc, model, out, run_time_s=1.0)
    total = ds.mass_inside_kg.values + ds.mass_below_outlet_kg.values + ds.mass_dropped_kg.values
    np.testing.assert_allclose(total, total[0], rtol=1e-6)
    assert ds.mass_dropped_kg.values[-1] > 0.0
    assert np.all(np.diff(ds.mass_discharged_kg.values) >= -1e-6 * total[0])


def test_rezoning_at_scheduled_times(static):
    """``analysis.rezone_times`` rezones at those times even when the mesh monitor is content
    (the seed rezoned at fixed times); the record says which rezonings were scheduled."""
    from fem.mesh import silo_mesh
    from fem.model import model_from_scene
    _, res = static
    sc = coarse_scene("analysis.end_time=0.06", "analysis.output_times=[0.03, 0.06]",
                      "analysis.rezone_times=[0.03]", "analysis.max_rezonings=0",
                      "mesh.min_angle=1.0")
    model = model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))
    out = dyn.run_discharge(sc, model, res.u, res.history[-1].trial)
    assert out.stop_reason == "end_time" and len(out.rezonings) == 1
    assert out.rezonings[0]["record"]["time_s"] == pytest.approx(0.03)
    assert out.rezonings[0]["record"]["scheduled"] == 1
    assert out.snapshots[-1].model is not model


def test_the_outlet_edge_contact_does_not_chatter(discharge):
    """No wall node's contact opens and closes again at the next step, and the three nodes at
    the outlet edge switch and switch back at fewer than 1 % of their steps (fem.contact_chatter;
    the rezoning issue's requirement that the outlet-edge contact must not chatter: a chattering
    node reverses at a large share of its steps; 1 % is a chosen bound, measured 0 in
    1202 steps × 3 nodes with both integrators; 1 and 2 at Δt = 1e-3 s without damping)."""
    _, _, out = discharge
    assert out.stats["contact_reversals_open_closed"] == 0
    assert out.stats["contact_reversals_at_outlet_edge"] < 0.01 * 3 * out.stats["steps"]
    assert out.stats["contact_switches_stick_slip"] > 0      # the counter sees the wall slide
