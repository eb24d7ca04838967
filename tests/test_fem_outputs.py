"""FE outputs in one configuration, per wall segment, without the grain that has left, and
honest stops (fem.post, fem.dynamic, fem.discharge_output).

References: the frictionless column under gravity, σ_zz = ρ0 g × (material depth) exactly at
finite strain (the weight above a material point per unit area is unchanged by uniaxial
compression against a rigid frictionless wall), and σ_rr = ν/(1−ν) σ_zz exactly for a
Hencky-driven linear law in uniaxial strain (H_rr = 0, T coaxial: research note fem.md §3.1,
oracle 3); so p_n = ν/(1−ν) ρ0 g × material depth on the archived wall points.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import scene as sc
from bench import schema
from fem import post
from fem.static import solve_static


def column(root, *more):
    return sc.load(root / "scenes" / "reference.toml", [
        "solid.model=elastic", "mesh.grading=1.0", "silo.hopper_half_angle=90",
        "silo.outlet_radius=0", "wall.friction=0.0", *more])


@pytest.mark.parametrize("young", [2e5, 2e7])
@pytest.mark.parametrize("element", ["fbar", "full"])
@pytest.mark.parametrize("radius, height, nu", [(2.0, 10.0, 0.4), (0.8, 4.0, 0.3)])
def test_frictionless_column_archived_p_n_on_material_depth(root, young, element, radius,
                                                            height, nu):
    """The archived p_n itself against ν/(1−ν) ρ0 g × depth within 1 %, at the seed's
    E = 0.2 MPa (vertical strain up to ~19 %, the surface settles ~0.9 m on the 10 m column)
    and on stiff grain. The two end points of the cylinder (the free-surface node, where
    p → 0, and the corner node, whose nodal force lumps a stress concentration of the
    frictionless corner, and its neighbour, +2.8 % on this coarse mesh) are left out: a nodal
    force over a tributary area is exact for a linear pressure at interior nodes only. ``depth_current`` is the depth below the settled
    surface: it differs from ``depth`` by the settlement on soft grain."""
    s = column(root, f"solid.young={young}", f"fem.element={element}", f"silo.radius={radius}",
               f"silo.cylinder_height={height}", f"fill.height={height}",
               f"solid.poisson={nu}", "mesh.n_radial=4",
               f"mesh.n_cylinder={int(round(4 * height / radius))}", "mesh.n_hopper=1")
    ds = post.wall_profile_dataset(s, solve_static(s))
    assert schema.check(ds) == []
    cyl = np.flatnonzero(ds.part.values == "cylinder")[2:-1]
    depth = ds.depth.values[cyl]
    expected = nu / (1 - nu) * s.unit_weight * depth
    np.testing.assert_allclose(ds.p_n.values[0, cyl], expected, rtol=0.01)
    settle = ds.depth.values[cyl] - ds.depth_current.values[cyl]
    if young < 1e6:
        assert settle.max() > 0.02 * height        # soft grain: the configurations differ
    else:
        assert np.abs(settle).max() < 1e-3 * height


def test_corners_have_one_point_per_segment(root):
    """At the transition and at a flat bottom's edge every wall segment has its own point
    (DESIGN §3): the corner node appears twice in s (at least ``schema.CORNER_JUMP`` apart),
    once as the
    lower part and once as the cylinder, and the two sides carry different pressures (the
    hopper side of the transition carries the hopper's normal, not a sum over both walls)."""
    for extra, lower in ((("silo.hopper_half_angle=45",), "hopper"),
                         (("silo.hopper_half_angle=90", "silo.outlet_radius=0"), "bottom")):
        s = sc.load(root / "scenes" / "reference.toml", ["mesh.n_radial=4", "mesh.n_cylinder=10",
                                                         "mesh.n_hopper=4", *extra])
        ds = post.wall_profile_dataset(s, solve_static(s))
        assert schema.check(ds) == []
        part = ds.part.values
        i = np.flatnonzero(part == "cylinder")[0]
        assert part[i - 1] == lower
        # the same node projected on each segment: apart by its penetration (< 1 mm here)
        assert 0 < ds.s.values[i] - ds.s.values[i - 1] < 1e-3
        assert ds.r.values[i] == pytest.approx(ds.r.values[i - 1], abs=1e-3)
        assert ds.y.values[i] == pytest.approx(ds.y.values[i - 1], abs=1e-3)
        assert abs(ds.p_n.values[0, i] - ds.p_n.values[0, i - 1]) > 0.05 * ds.p_n.values[0, i]


def test_janssen_fit_records_its_assumptions(root):
    """The fit uses the material depth from one radius below the surface and stores the
    friction it assumes; μ > tan φ (the wall sticks, the grain shears) flags it meaningless."""
    s = sc.load(root / "scenes" / "reference.toml", ["mesh.n_radial=4", "mesh.n_cylinder=10",
                                                     "mesh.n_hopper=4"])
    ds = post.wall_profile_dataset(s, solve_static(s))
    assert ds.attrs["janssen_friction"] == s.wall.friction
    assert ds.attrs["janssen_min_depth_m"] == s.silo.radius
    assert ds.attrs["janssen_fit_meaningful"] == 1
    fitted = np.isfinite(ds.p_n_janssen.values[0])
    assert ds.depth.values[fitted].min() >= s.silo.radius
    _, _, _, _, attrs = post.cylinder_janssen_fit(
        s.with_overrides(["wall.friction=0.5"]), ds.part.values, ds.depth.values,
        ds.p_n.values[0])
    assert attrs["janssen_fit_meaningful"] == 0   # tan 23.8° = 0.44 < 0.5


MONITOR = ["mesh.n_radial=4", "mesh.n_cylinder=10", "mesh.n_hopper=5", "solid.young=2e7",
           "analysis.end_time=0.01", "analysis.dt=1e-3", "analysis.output_times=[0.005, 0.01]",
           "analysis.max_rezonings=0", "mesh.min_jacobian=0.999", "fem.output_fields=false",
           "sources.run=[\"fem\"]"]


def test_early_stop_exits_1_with_complete_0(root, tmp_path, capsys):
    """A discharge cut short by the mesh monitor with no rezoning left is a failure: the CLI
    exits 1 and names the cause and the time, and the archive holds the states up to then with
    ``complete = 0``; asked for (``analysis.stop_on_monitor = true``) the same stop is a
    complete run."""
    from bench.cli import main
    path = str(root / "scenes" / "reference_discharge.toml")
    args = ["run", path, "--out", str(tmp_path)] + [a for m in MONITOR for a in ("--set", m)]
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "stopped at t =" in err and "mesh monitor" in err
    ds = schema.read(tmp_path / "reference_discharge" / "fem_discharge.nc")
    assert ds.attrs["complete"] == 0 and ds.attrs["stop_reason"] == "mesh_quality"
    assert float(ds.attrs["last_time_s"]) < 0.01
    assert main(args + ["--set", "analysis.stop_on_monitor=true", "--force"]) == 0
    ds = schema.read(tmp_path / "reference_discharge" / "fem_discharge.nc")
    assert ds.attrs["complete"] == 1


def test_passed_elements_are_absent_from_the_fields(root):
    """The nodes that elements which have passed the outlet share with the grain inside carry
    neither their mass nor their weight; the nodes of passed elements alone keep both."""
    from fem.dynamic import DischargeSystem, discharge_mass, passed_free_dofs
    from fem.mesh import silo_mesh
    from fem.model import model_from_scene
    s = sc.load(root / "scenes" / "reference_discharge.toml", MONITOR[:3])
    model = model_from_scene(s, silo_mesh(s.silo, s.fill, s.mesh))
    lowest = np.argsort(model.x0[1, model.mesh.t].max(axis=0))[:2]
    passed = np.zeros(model.mesh.t.shape[1], bool)
    passed[lowest] = True
    system = DischargeSystem(model, lambda t: 0.0, s.solid.young, s.solid.poisson)
    f_before = model.f_gravity.copy()
    system.set_passed(passed)
    free = passed_free_dofs(model, passed)
    shared = np.zeros(model.ndofs, bool)
    shared[model.element_dofs[:, lowest].ravel()] = True
    shared &= ~free
    gravity_passed = np.bincount(model.element_dofs[:, lowest].ravel(),
                                 model.element_gravity[:, lowest].ravel(), model.ndofs)
    np.testing.assert_allclose(model.f_gravity[shared],
                               (f_before - gravity_passed)[shared], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(model.f_gravity[free], f_before[free], rtol=1e-12)
    lumped = discharge_mass(model, "lumped", passed)
    inside_only = discharge_mass(model, "lumped", np.zeros_like(passed))
    assert np.all(lumped[shared] < inside_only[shared])


def janssen_finite_strain(depth, stretch, k, *, unit_weight, radius, friction):
    """Janssen's slice balance (Janssen 1895; DESIGN §6) written on the material depth Z of a
    column that the grain's weight compresses: a slice dZ keeps its mass ρ0 π R² dZ and its
    section π R² (rigid wall), but touches the wall over the current height λ dZ, λ = dz/dZ the
    vertical stretch at the wall, so dσ_v/dZ = γ0 − (2μK/R) λ σ_v, p_n = K σ_v. For λ = 1 this
    is the usual curve; integrated by the trapezoidal rule on the wall points from the surface."""
    a = 2 * friction * k / radius * stretch
    A = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(depth))])
    g = unit_weight * np.exp(A)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(depth))])
    return k * np.exp(-A) * integral


@pytest.mark.parametrize("young", [2e5, 2e8])
@pytest.mark.parametrize("radius, height, nu, mu, angle, outlet", [
    (1.0, 6.0, 0.4, 0.3, 90.0, 0.0), (1.5, 6.0, 0.35, 0.25, 60.0, 0.2),
    (0.5, 2.5, 0.35, 0.2, 30.0, 0.1), (2.0, 8.0, 0.4, 0.4, 45.0, 0.25)])
def test_sliding_wall_janssen_k_at_finite_strain(root, young, radius, height, nu, mu, angle,
                                                 outlet):
    """Elastic grain on a sliding frictional wall: K of Janssen's slice balance on the
    deformed wall (:func:`janssen_finite_strain`, λ from the wall points' current heights)
    fitted to the archived p_n between one radius below the surface and one radius above the
    transition is within 3 % of ν/(1−ν), at the seed's E = 0.2 MPa (λ down to 0.85) and on stiff
    grain, for flat bottoms and hoppers of 30–60°. (The small-strain curve fitted to the soft
    flat-bottom column gives K/K0 = 1.043: the shortened wall carries less friction.)"""
    from scipy.optimize import minimize_scalar
    nr = 6
    s = sc.load(root / "scenes" / "reference.toml", [
        "solid.model=elastic", "mesh.grading=1.0", f"silo.radius={radius}",
        f"silo.cylinder_height={height}", f"fill.height={height}", f"solid.poisson={nu}",
        f"solid.young={young}", f"wall.friction={mu}", f"mesh.n_radial={nr}",
        f"mesh.n_cylinder={int(round(nr * height / radius))}", "mesh.n_hopper=4",
        f"silo.hopper_half_angle={angle}", f"silo.outlet_radius={outlet}"])
    ds = post.wall_profile_dataset(s, solve_static(s))
    cyl = ds.part.values == "cylinder"
    order = np.argsort(ds.depth.values[cyl])
    z, y = ds.depth.values[cyl][order], ds.y.values[cyl][order]
    p = ds.p_n.values[0, cyl][order]
    stretch = -np.gradient(y, z)
    use = (z >= radius) & (y - s.silo.hopper_height >= radius)
    k = minimize_scalar(lambda k: np.sum((janssen_finite_strain(
        z, stretch, k, unit_weight=s.unit_weight, radius=radius, friction=mu)[use] - p[use]) ** 2),
        bounds=(1e-3, 5.0), method="bounded").x
    assert k == pytest.approx(nu / (1 - nu), rel=0.03)
    if young < 1e6:
        assert stretch.min() < 0.97               # finite strain indeed


def test_a_mesh_too_coarse_is_warned(root, tmp_path):
    """Fewer than four elements across the radius runs, with a warning that states the error
    measured on the reference silo; four or more run silently."""
    import warnings
    from fem.run import source
    s = sc.load(root / "scenes" / "reference.toml", ["mesh.n_radial=2", "mesh.n_cylinder=6",
                                                     "mesh.n_hopper=2", "fem.output_fields=false"])
    with pytest.warns(UserWarning, match="n_radial = 2: fewer than 4 elements"):
        source(s, outdir=tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        source(s.with_overrides(["mesh.n_radial=4"]), outdir=tmp_path)
