"""Silo meshes (fem.mesh), element quality (fem.mesh_quality) and field output (fem.vtu)."""

import json
import math

import meshio
import numpy as np
import pytest
import skfem

from bench import scene
from bench.scene import SceneError
from fem import mesh_quality as mq
from fem.mesh import boundary_nodes, pattern_mesh, silo_mesh, surface_heights
from fem.vtu import SeriesWriter, write_vtu

ROUND_OFF = 1e-11  # relative: sums of a few thousand products of O(1) numbers


@pytest.fixture(scope="module")
def reference(root):
    return scene.load(root / "scenes" / "reference.toml")


def _scene(reference, *, angle=45.0, radius=2.0, outlet=0.25, top="level", fill=4.0):
    """The reference scene resized: lengths scale with the radius (fill in radii)."""
    return reference.with_overrides([
        f"silo.hopper_half_angle={angle}", f"silo.radius={radius}",
        f"silo.outlet_radius={outlet * radius / 2.0}", f"silo.cylinder_height={6 * radius}",
        f"fill.height={fill * radius}", f'fill.top="{top}"'])


GEOMETRIES = [dict(angle=a) for a in (10.0, 30.0, 45.0, 60.0, 80.0)] + [
    dict(angle=90.0), dict(angle=90.0, outlet=0.0), dict(angle=45.0, top="pile"),
    dict(angle=80.0, top="pile"), dict(angle=90.0, top="pile"),
    dict(angle=90.0, outlet=0.0, top="pile"), dict(angle=30.0, radius=0.05),
    dict(angle=90.0, radius=0.05), dict(angle=60.0, radius=20.0, top="pile"),
    dict(angle=90.0, radius=20.0, outlet=0.05), dict(angle=10.0, radius=20.0, outlet=1.0)]
IDS = ["-".join(f"{k}{v}" for k, v in g.items()) for g in GEOMETRIES]


def _grain_volume(sc) -> float:
    """Exact volume: cylinder π R² H plus the cone frustum π h (R² + R r_o + r_o²) / 3.

    The pile top has the level top's volume by construction (EN 1991-4 5.2.1 equivalent
    surface), so the same formula holds for it.
    """
    R, ro, h = sc.silo.radius, sc.silo.outlet_radius, sc.silo.hopper_height
    return math.pi * R**2 * sc.fill.height + math.pi * h * (R**2 + R * ro + ro**2) / 3.0


def _revolved_volume(m) -> float:
    basis = skfem.Basis(m, skfem.ElementQuad1(), intorder=4)
    return skfem.Functional(lambda w: 2.0 * np.pi * w.x[0]).assemble(basis)


def test_reference_has_840_elements(reference):
    """The seed's mesh: 840 bilinear quads (Martínez et al. 2002 §2.4), 12 × (50 + 20)."""
    m = silo_mesh(reference.silo, reference.fill, reference.mesh)
    assert isinstance(m, skfem.MeshQuad)
    assert m.nelements == 840
    assert {k: v.size for k, v in m.boundaries.items()} == {
        "axis": 70, "cylinder": 50, "hopper": 20, "outlet": 12, "surface": 12}


@pytest.mark.parametrize("geom", GEOMETRIES, ids=IDS)
def test_volume_is_exact(reference, geom):
    """∫ 2π r dA over the mesh equals the grain volume to round-off (straight exact boundaries)."""
    sc = _scene(reference, **geom)
    m = silo_mesh(sc.silo, sc.fill, sc.mesh)
    assert _revolved_volume(m) == pytest.approx(_grain_volume(sc), rel=ROUND_OFF)


@pytest.mark.parametrize("geom", GEOMETRIES, ids=IDS)
def test_jacobians_positive_and_quality_within_monitor_limits(reference, geom):
    """det J > 0 at every quadrature point (skfem's own mapping), and the fresh mesh passes the
    discharge monitor's default limits (scene mesh.min_jacobian, mesh.min_angle)."""
    sc = _scene(reference, **geom)
    m = silo_mesh(sc.silo, sc.fill, sc.mesh)
    basis = skfem.Basis(m, skfem.ElementQuad1(), intorder=2)
    assert np.all(basis.dx > 0)
    assert np.all(mq.jacobian_ratio(m.p, m.t) > 0)
    check = mq.check_quality(m.p, m.t, sc.mesh.min_jacobian, sc.mesh.min_angle)
    assert check.ok, check


def _on_line(p, a, b, scale):
    """Distance of points p (2, n) from the line through a and b, relative to ``scale``."""
    d = np.subtract(b, a) / np.hypot(*np.subtract(b, a))
    rel = p - np.asarray(a, float)[:, None]
    return np.abs(rel[0] * d[1] - rel[1] * d[0]) / scale


@pytest.mark.parametrize("geom", GEOMETRIES, ids=IDS)
def test_boundary_tags(reference, geom):
    """Each tag lies on its line, tags cover the whole boundary, ends meet at the corners."""
    sc = _scene(reference, **geom)
    s = sc.silo
    R, ro, h = s.radius, s.outlet_radius, s.hopper_height
    z_apex, z_edge = surface_heights(s, sc.fill)
    m = silo_mesh(s, sc.fill, sc.mesh)
    lines = {"axis": ((0, 0), (0, z_apex), (0, 0), (0, z_apex)),
             "cylinder": ((R, h), (R, z_edge), (R, h), (R, z_edge)),
             "surface": ((0, z_apex), (R, z_edge), (0, z_apex), (R, z_edge))}
    if s.flat_bottom:
        lines["bottom"] = ((0, 0), (R, 0), (ro, 0), (R, 0))
        if ro > 0:
            lines["outlet"] = ((0, 0), (R, 0), (0, 0), (ro, 0))
    else:
        lines["hopper"] = ((ro, 0), (R, h), (ro, 0), (R, h))
        lines["outlet"] = ((0, 0), (R, 0), (0, 0), (ro, 0))
    assert set(m.boundaries) == set(lines)
    for name, (a, b, first, last) in lines.items():
        nodes = boundary_nodes(m, name)
        assert nodes.size == m.boundaries[name].size + 1, name
        assert np.all(_on_line(m.p[:, nodes], a, b, R) < 1e-12), name
        along = np.diff(m.p[:, nodes], axis=1).T @ np.subtract(b, a)
        assert np.all(along > 0), name                     # ordered along the boundary
        np.testing.assert_allclose(m.p[:, nodes[0]], first, atol=1e-12 * R, err_msg=name)
        np.testing.assert_allclose(m.p[:, nodes[-1]], last, atol=1e-12 * R, err_msg=name)
    assert np.all(m.p[0, boundary_nodes(m, "axis")] == 0.0)
    tagged = np.concatenate(list(m.boundaries.values()))
    assert np.array_equal(np.sort(tagged), np.sort(m.boundary_facets()))
    assert boundary_nodes(m, "hopper" if s.flat_bottom else "bottom").size == 0


def test_grading_hopper(reference):
    """Hopper wall element heights: geometric, largest/smallest = mesh.grading, smallest first."""
    sc = reference.with_overrides(["mesh.grading=3.5"])
    m = silo_mesh(sc.silo, sc.fill, sc.mesh)
    dz = np.diff(m.p[1, boundary_nodes(m, "hopper")])
    assert dz.size == sc.mesh.n_hopper
    assert dz.max() / dz.min() == pytest.approx(3.5, rel=1e-12)
    assert dz[0] == dz.min() and np.all(np.diff(dz) > 0)
    np.testing.assert_allclose(dz[1:] / dz[:-1], 3.5 ** (1 / (dz.size - 1)), rtol=1e-12)
    cyl = np.diff(m.p[1, boundary_nodes(m, "cylinder")])
    np.testing.assert_allclose(cyl, sc.fill.height / sc.mesh.n_cylinder, rtol=1e-12)


def test_grading_flat_bottom(reference):
    """Flat bottom: a node at r = r_o, the two elements there the narrowest, widths geometric
    with ratio mesh.grading on each side; bottom-layer heights on the axis graded likewise."""
    sc = _scene(reference, angle=90.0, outlet=0.3)
    m = silo_mesh(sc.silo, sc.fill, sc.mesh)
    ro, g = sc.silo.outlet_radius, sc.mesh.grading
    r = m.p[0, boundary_nodes(m, "outlet")]
    assert r[-1] == ro
    out = np.diff(m.p[0, boundary_nodes(m, "bottom")])
    inside = np.diff(r)
    assert out.min() == out[0] and inside.min() == inside[-1]
    for w in (inside, out):
        if w.size > 1:
            assert w.max() / w.min() == pytest.approx(g, rel=1e-12)
    dz = np.diff(m.p[1, boundary_nodes(m, "axis")])[:sc.mesh.n_hopper]
    assert dz.max() / dz.min() == pytest.approx(g, rel=1e-12) and dz[0] == dz.min()


def test_pattern_mesh_fills_the_silo(reference):
    """The pattern mesh spans the whole silo up to the top of the wall (or `top`)."""
    s = reference.silo
    m = pattern_mesh(s, reference.mesh)
    assert m.p[1].max() == pytest.approx(s.hopper_height + s.cylinder_height, rel=1e-14)
    full = reference.with_overrides([f"fill.height={s.cylinder_height}"])
    assert _revolved_volume(m) == pytest.approx(_grain_volume(full), rel=ROUND_OFF)
    assert pattern_mesh(s, reference.mesh, top=5.0).p[1].max() == pytest.approx(5.0)
    with pytest.raises(SceneError, match="above the transition"):
        pattern_mesh(s, reference.mesh, top=1.0)


def test_bad_input_is_refused(reference):
    """A pile whose edge is below the transition, and a flat outlet with one column."""
    sc = reference.with_overrides(['fill.top="pile"', "fill.height=0.3"])
    with pytest.raises(SceneError, match="pile edge"):
        silo_mesh(sc.silo, sc.fill, sc.mesh)
    sc = _scene(reference, angle=90.0).with_overrides(["mesh.n_radial=1"])
    with pytest.raises(SceneError, match="n_radial"):
        silo_mesh(sc.silo, sc.fill, sc.mesh)


QUAD = np.array([[0, 1, 2, 3]]).T


def test_quality_unit_square():
    """Unit square: Jacobian ratio 1, all corners 90°, aspect ratio 1."""
    x = np.array([[0.0, 1, 1, 0], [0, 0, 1, 1]])
    assert mq.jacobian_ratio(x, QUAD) == pytest.approx([1.0], abs=1e-15)
    assert mq.corner_angles(x, QUAD) == pytest.approx(np.full((4, 1), 90.0), abs=1e-12)
    assert mq.min_angle(x, QUAD) == pytest.approx([90.0], abs=1e-12)
    assert mq.aspect_ratio(x, QUAD) == pytest.approx([1.0])


def test_quality_skewed_and_tapered():
    """A 60° rhombus has angles 60/120° and constant det J (ratio 1); the trapezoid with bases
    2 and 1 has det J varying linearly from 2 to 1 times the quarter area, ratio 1/1.5."""
    c, s = math.cos(math.pi / 3), math.sin(math.pi / 3)
    rhombus = np.array([[0.0, 1, 1 + c, c], [0, 0, s, s]])
    assert mq.min_angle(rhombus, QUAD) == pytest.approx([60.0], abs=1e-12)
    assert mq.corner_angles(rhombus, QUAD)[:, 0] == pytest.approx([60, 120, 60, 120], abs=1e-12)
    assert mq.jacobian_ratio(rhombus, QUAD) == pytest.approx([1.0], abs=1e-14)
    trapezoid = np.array([[0.0, 2, 1.5, 0.5], [0, 0, 1, 1]])
    assert mq.jacobian_ratio(trapezoid, QUAD) == pytest.approx([2 / 3], abs=1e-14)


def test_check_quality_finds_the_bad_element():
    """Two elements, the second inverted (clockwise): not ok, and element 1 is reported."""
    x = np.array([[0.0, 1, 1, 0, 2, 2], [0, 0, 1, 1, 0, 1]])
    t = np.array([[0, 1, 2, 3], [1, 2, 5, 4]]).T
    assert mq.jacobian_ratio(x, t)[1] < 0
    check = mq.check_quality(x, t, 0.05, 10.0)
    assert not check.ok and check.element == 1
    ok = mq.check_quality(x, t[:, :1], 0.05, 10.0)
    assert ok.ok and ok.worst == pytest.approx((1.0, 90.0))


def test_vtu_series_round_trip(tmp_path, reference):
    """Two steps with different meshes (as after rezoning) read back with meshio; the index is
    ParaView's file-series JSON."""
    writer = SeriesWriter(tmp_path / "fields", "fem")
    meshes = [silo_mesh(reference.silo, reference.fill, reference.mesh),
              pattern_mesh(reference.silo, reference.mesh)]
    for k, m in enumerate(meshes):
        writer.write(0.01 * k, m.p, m.t, point_data={"u": m.p * 0.5, "T": m.p[1]},
                     cell_data={"eps_p": np.arange(m.nelements, dtype=float)})
    index = json.loads((tmp_path / "fields" / "fem.vtu.series").read_text())
    assert index == {"file-series-version": "1.0", "files": [
        {"name": "step_00000.vtu", "time": 0.0}, {"name": "step_00001.vtu", "time": 0.01}]}
    for entry, m in zip(index["files"], meshes):
        back = meshio.read(tmp_path / "fields" / entry["name"])
        np.testing.assert_array_equal(back.points[:, :2], m.p.T)
        assert np.all(back.points[:, 2] == 0)
        np.testing.assert_array_equal(back.cells_dict["quad"], m.t.T)
        np.testing.assert_array_equal(back.point_data["u"][:, :2], 0.5 * m.p.T)
        np.testing.assert_array_equal(back.point_data["T"], m.p[1])
        np.testing.assert_array_equal(back.cell_data["eps_p"][0], np.arange(m.nelements))
    assert not list((tmp_path / "fields").glob(".*"))  # no temporary files left


def test_write_vtu_rejects_mismatched_field(tmp_path):
    x = np.array([[0.0, 1, 1, 0], [0, 0, 1, 1]])
    with pytest.raises(ValueError, match="point_data"):
        write_vtu(tmp_path / "a.vtu", x, QUAD, point_data={"bad": np.zeros(3)})


def test_a_large_mesh_is_built_without_scikit_fem_warnings(caplog):
    """fem.mesh.quad_mesh hands scikit-fem C-contiguous arrays: a mesh of more than 1000
    elements given as transposed (Fortran-ordered) arrays logs nothing (scikit-fem warns for
    each such mesh otherwise, once per rezoning of a discharge) and is the same mesh."""
    from fem.mesh import quad_mesh
    n = 40
    node = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    xy = np.stack(np.meshgrid(np.arange(n + 1.0), np.arange(n + 1.0)), -1).reshape(-1, 2)
    t = np.stack([node[:-1, :-1].ravel(), node[:-1, 1:].ravel(), node[1:, 1:].ravel(),
                  node[1:, :-1].ravel()], axis=1)
    p_f, t_f = xy.T, t.T                                           # views, not C-contiguous
    assert not p_f.flags["C_CONTIGUOUS"] and t_f.shape[1] > 1000
    with caplog.at_level("WARNING", logger="skfem"):
        m = quad_mesh(p_f, t_f)
    assert not [r for r in caplog.records if r.name.startswith("skfem")]
    assert np.array_equal(m.p, p_f) and np.array_equal(m.t, t_f)
    with caplog.at_level("WARNING", logger="skfem"):
        skfem.MeshQuad(p_f, t_f)
    assert [r for r in caplog.records if r.name.startswith("skfem")]   # the test can fail
