"""The compiled element kernel (fem.kernels) against its numpy reference (GrainModel.internal_numpy).

Reference: the vectorised numpy path of fem.model, which the rest of the suite verifies (patch
tests, finite-difference tangents, Janssen). Tolerance 1e-10 relative (max norm): the two differ
only in the order of the floating-point operations. The random states put quadrature points
in all three Drucker–Prager modes (elastic, cone, apex), with plastic history, a rezoned
reference volume J_ref and elements that have passed the outlet (zero weight and gradients).
"""

import numpy as np
import pytest
from functools import partial

from bench import scene as scenes
from fem import drucker_prager as dp
from fem import kernels
from fem.mesh import silo_mesh
from fem.model import model_from_scene

COARSE = ["mesh.n_radial=4", "mesh.n_cylinder=10", "mesh.n_hopper=4"]
TOL = 1e-10

pytestmark = pytest.mark.skipif(kernels.backend() != "numba", reason="numba not installed")


def _model(root, overrides):
    sc = scenes.load(root / "scenes" / "reference.toml", COARSE + overrides)
    return model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))


def _random_state(model, rng, strain_scale):
    state = model.initial_state()
    mat = state["material"]
    nel, nqp = model.weight.shape
    for key in ("strain", "plastic_strain"):
        c = rng.normal(scale=strain_scale, size=(4, nel, nqp))
        t = np.zeros((3, 3, nel, nqp))
        t[0, 0], t[1, 1], t[2, 2] = c[0], c[1], c[2]
        t[0, 1] = t[1, 0] = c[3]
        mat[key] = t
    mat["eqps"] = rng.random((nel, nqp)) * strain_scale
    return state


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300)


CASES = {
    "fbar hencky drucker-prager": [],
    "fbar hencky soft grain (seed E = 0.2 MPa)": ["solid.young=200000"],
    "fbar hencky dilatant associated cone": ["solid.dilation_angle=20"],
    "fbar hencky compression meridian": ["solid.dp_match=compression"],
    "standard element": ["fem.element=full"],
    "green-lagrange strain": ["fem.strain_measure=green-lagrange"],
    "linear elastic": ["solid.model=elastic"],
}


@pytest.mark.parametrize("case", list(CASES))
def test_kernel_equals_numpy_reference(root, case):
    model = _model(root, CASES[case])
    rng = np.random.default_rng(11)
    young = model.law.keywords["young"]
    state = _random_state(model, rng, 1e-3)
    nel, nqp = model.weight.shape
    model.reference_jacobian = 1.0 + 0.1 * rng.random((nel, nqp))
    u = rng.normal(scale=3e-3 * (2e6 / young) ** 0.5, size=model.ndofs)
    u[model.fixed_dofs] = 0.0
    # two elements have passed the outlet: no weight, F = I (fem.dynamic.DischargeSystem)
    passed = np.zeros(nel, bool)
    passed[:2] = True
    model.weight = model.weight * (~passed)[:, None]
    model.G = model.G * (~passed)[:, None]
    for tangent in (True, False):
        f0, K0, m0, k0, S0 = model.internal_numpy(u, state, tangent)
        f1, K1, m1, k1, S1 = model.internal(u, state, tangent)
        assert _rel(f0, f1) < TOL and _rel(S0, S1) < TOL
        assert _rel(k0.Fbar, k1.Fbar) < TOL and _rel(k0.jacobian, k1.jacobian) < TOL
        for key in ("strain", "plastic_strain", "eqps"):
            assert _rel(m0[key], m1[key]) < TOL, key
        assert np.array_equal(m0["mode"], m1["mode"])
        if tangent:
            assert _rel(K0.toarray(), K1.toarray()) < TOL
        else:
            assert K0 is None and K1 is None
    if model.law.func is dp.drucker_prager:
        assert set(np.unique(m1["mode"])) == {dp.ELASTIC, dp.CONE, dp.APEX}


def test_environment_selects_the_numpy_path(root, monkeypatch):
    model = _model(root, [])
    calls = []
    monkeypatch.setattr(kernels, "internal", lambda *a: calls.append(a))
    monkeypatch.setenv(kernels.ENVIRONMENT, "numpy")
    assert kernels.backend() == "numpy"
    model.internal(np.zeros(model.ndofs), model.initial_state(), False)
    assert not calls
    monkeypatch.setenv(kernels.ENVIRONMENT, "fortran")
    with pytest.raises(ValueError, match="SILOBENCH_FEM_KERNELS = 'fortran': allowed are "
                                         "numba, numpy"):
        kernels.backend()


def test_a_law_the_kernel_does_not_know_runs_the_numpy_path():
    """Only the laws of fem.materials are compiled; another callable keeps the numpy path."""
    assert kernels.law_parameters(partial(dp.drucker_prager, young=1e6, poisson=0.3,
                                          friction_angle=30.0), "hencky") is not None
    assert kernels.law_parameters(lambda d, s: None, "hencky") is None
    assert kernels.law_parameters(partial(dp.drucker_prager, young=1e6, poisson=0.3,
                                          friction_angle=30.0, hardening=1.0), "hencky") is None


def test_compiled_mesh_quality_equals_the_numpy_functions():
    """Reference: fem.mesh_quality.jacobian_ratio (exact: the same operations) and min_angle
    (to round-off: the kernel takes one atan2, at the corner of largest cotangent), on random
    convex, tapered, non-convex and inverted quads, on degenerate ones (a collapsed edge: a
    triangle; two collapsed edges: refused with −inf) and on a corner of exactly 180° (a
    straight side: angle 0) beside a rectangle (90°)."""
    from fem import mesh_quality as mq
    rng = np.random.default_rng(5)
    n = 400
    square = np.array([[0.0, 1.0, 1.0, 0.0], [0.0, 0.0, 1.0, 1.0]])
    corners = square[:, :, None] + rng.normal(scale=0.35, size=(2, 4, n))
    corners[:, 1, :20] = corners[:, 0, :20]                     # triangles
    corners[:, 2, 20:25] = corners[:, 1, 20:25] = corners[:, 0, 20:25]   # two edges collapsed
    corners[:, :, 25] = [[0.0, 1.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0]]    # corner 1 at 180°
    corners[:, :, 26] = [[0.0, 2.0, 2.0, 0.0], [0.0, 0.0, 1.0, 1.0]]    # a rectangle
    x = corners.transpose(0, 2, 1).reshape(2, -1)                # node 4e + i: corner i of e
    t = np.arange(4 * n).reshape(4, n, order="F")
    ratio, angle = mq.element_quality(x, t)
    assert np.array_equal(ratio, mq.jacobian_ratio(x, t))
    np.testing.assert_allclose(angle, mq.min_angle(x, t), rtol=0, atol=1e-12)
    assert np.all(mq.collapsed(x, t)[:20] == 1) and np.all(mq.collapsed(x, t)[20:25] == 2)
    positive = mq.signed_area(x, t)[:20] > 0                     # a triangle's ratio is 1
    assert positive.any()
    np.testing.assert_allclose(ratio[:20][positive], 1.0, rtol=1e-12)
    assert np.all(np.isinf(ratio[20:25])) and (ratio[25:] <= 0).sum() > 10
    assert angle[25] == 0.0 and angle[26] == pytest.approx(90.0, abs=1e-12)
    from fem.time_integration import quad_characteristic_length, smallest_characteristic_length
    from fem.mesh_quality_kernel import smallest_characteristic_length as compiled
    for cells in (t, t[:, 25:]):     # the smallest among all (0: two collapsed edges), and
        smallest = smallest_characteristic_length(x, cells)     # among the others
        assert smallest == np.min(quad_characteristic_length(x, cells))
    assert smallest > 0
    x_nan = x.copy()
    x_nan[0, 4 * 30] = np.nan
    assert np.isnan(compiled(x_nan, t)) and np.isnan(np.min(quad_characteristic_length(x_nan, t)))


@pytest.mark.parametrize("slip_length", [0.0, 2e-4])
def test_compiled_contact_equals_the_numpy_reference(root, slip_length):
    """Reference: fem.contact.RigidWall.evaluate_numpy (the same operations per pair). The
    reference scene's wall with the outlet removed and the hopper's penalty scaled, slave
    nodes displaced at random into and out of the wall and past the outlet edge, random stick
    points: open, stick, slip and the edge face all occur."""
    from fem.contact import RigidWall
    model = _model(root, [])
    w = model.wall
    wall = RigidWall(w.vertices, w.parts, friction=w.friction, penalty=w.penalty,
                     tangential_ratio=w.tangential_penalty / w.penalty,
                     slip_length=slip_length, edge_allowance=w.edge_allowance)
    wall.set_part_scale("outlet", 0.0)
    wall.set_part_scale("hopper", 0.7)
    rng = np.random.default_rng(3)
    copies = 20                                          # each slave node 20 times
    x_ref = np.tile(model.slave_x0, (copies, 1))
    s_ref, area = np.tile(model.slave_s0, (copies, 1)), np.tile(model.slave_area, copies)
    ns, nseg = x_ref.shape[0], len(wall.parts)
    u = rng.normal(scale=2e-3, size=(ns, 2))
    u[::7] = rng.uniform(-0.5, 0.5, size=u[::7].shape)   # far off: past the edge, outside
    anchor = wall.slides(x_ref, u, s_ref) + rng.normal(size=(ns, nseg)) * \
        10.0 ** rng.uniform(-5, -1, size=(ns, nseg))     # elastic slips 10 µm to 10 cm
    got = wall.evaluate(x_ref, u, s_ref, anchor, area)
    ref = wall.evaluate_numpy(x_ref, u, s_ref, anchor, area)
    assert ref.active.sum() > 50 and (~ref.active).sum() > 50
    assert ref.slipping.sum() > 20 and (ref.active & ~ref.slipping).sum() > 20
    assert np.isnan(ref.pair_gap).any()                  # the removed outlet
    for name in ("gap", "normal", "tangent", "s", "normal_force", "tangential_force", "anchor",
                 "stiffness", "force_vector", "pair_normal_force", "pair_tangential_force"):
        assert _rel(getattr(ref, name), getattr(got, name)) < TOL, name
    for name in ("part", "active", "slipping", "pair_slipping"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    np.testing.assert_array_equal(np.isnan(got.pair_gap), np.isnan(ref.pair_gap))
    assert _rel(np.nan_to_num(ref.pair_gap), np.nan_to_num(got.pair_gap)) < TOL
    # the segment arguments kept between calls follow a part's scale, the penalty set
    # directly (the static solver's continuation) and the arrays given as ``out``
    from fem.contact import output_buffers
    out = output_buffers((ns, nseg))
    wall.set_part_scale("hopper", 1.0)
    wall.penalty *= 0.5
    got = wall.evaluate(x_ref, u, s_ref, anchor, area, out)
    ref = wall.evaluate_numpy(x_ref, u, s_ref, anchor, area)
    assert got.force_vector is out["force"] and got.pair_gap is out["pair_gap"]
    for name in ("normal_force", "force_vector", "stiffness"):
        assert _rel(getattr(ref, name), getattr(got, name)) < TOL, name
    np.testing.assert_array_equal(got.slipping, ref.slipping)


def test_compiled_point_location_equals_the_numpy_reference(monkeypatch):
    """Reference: fem.state_transfer._inverse_map (all Newton iterations, vectorised). The
    compiled form stops a pair at round-off, so the local coordinates agree to 1e-12 and
    every point finds the same element, inside or not: random points in a distorted 6×5
    mesh, on its element edges and nodes (in two elements at once), and outside it."""
    from fem import state_transfer as st
    rng = np.random.default_rng(11)
    r, z = np.meshgrid(np.linspace(0.0, 1.0, 7), np.linspace(0.0, 2.0, 6))
    x = np.stack([r.ravel(), z.ravel()]) + rng.uniform(-0.04, 0.04, (2, r.size))
    t = np.array([[j * 7 + i, j * 7 + i + 1, (j + 1) * 7 + i + 1, (j + 1) * 7 + i]
                  for j in range(5) for i in range(6)]).T
    inside = x[:, t].mean(axis=1)[:, rng.integers(0, t.shape[1], 300)] + \
        rng.uniform(-0.05, 0.05, (2, 300))
    edges = 0.5 * (x[:, t[0]] + x[:, t[1]])
    outside = np.array([[-0.3, 1.4, 0.5], [1.0, 0.5, 2.4]])
    pts = np.concatenate([inside, edges, x, outside], axis=1)
    compiled = st.locate(x, t, pts)
    monkeypatch.setenv(kernels.ENVIRONMENT, "numpy")
    reference = st.locate(x, t, pts)
    assert reference[2].sum() >= 300 + edges.shape[1] and not reference[2][-3:].any()
    np.testing.assert_array_equal(compiled[2], reference[2])
    xi_c, xi_r = (st.interpolate(t, e, xi, x) for e, xi, _ in (compiled, reference))
    np.testing.assert_allclose(xi_c, xi_r, rtol=0, atol=1e-12)    # the same physical point
    same = compiled[0] == reference[0]
    assert same.mean() > 0.9                 # a point on an edge may take either element
    np.testing.assert_allclose(compiled[1][:, same], reference[1][:, same], rtol=0, atol=1e-12)


def test_compiled_energy_terms_equal_the_numpy_forms(root, monkeypatch):
    """Reference: DischargeSystem's numpy conjugate stress, stored energy and plastic work
    (fem/dynamic.py). On random elastic and plastic strains of the reference mesh, with a
    reference Jacobian and a partial element weighting, the compiled forms of
    fem/energy_kernel.py agree to 1e-12 relative (the sums' order differs)."""
    from fem.dynamic import DischargeSystem
    sc = scenes.load(root / "scenes" / "reference_discharge.toml")
    model = model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))
    rng = np.random.default_rng(4)
    shape = (3, 3) + model.weight.shape
    model.reference_jacobian = rng.uniform(0.9, 1.1, model.weight.shape)
    system = DischargeSystem(model, lambda t: 1.0, sc.solid.young, sc.solid.poisson)

    def state():
        e, p = rng.normal(0, 1e-3, shape), rng.normal(0, 1e-3, shape)
        return {"material": {"strain": e + e.transpose(1, 0, 2, 3),
                             "plastic_strain": p + p.transpose(1, 0, 2, 3)}}
    a, b = state(), state()
    fraction = rng.uniform(0.0, 1.0, model.weight.shape[0])
    got = [system.conjugate_state(a), system.conjugate_state(b)]
    values = [system.stored_energy(got[0]), system.stored_energy(got[1], fraction),
              system.plastic_work(*got)]
    monkeypatch.setenv(kernels.ENVIRONMENT, "numpy")
    ref = [system.conjugate_state(a), system.conjugate_state(b)]
    expected = [system.stored_energy(ref[0]), system.stored_energy(ref[1], fraction),
                system.plastic_work(*ref)]
    for g, r in zip(got, ref):
        for x, y in zip(g, r):
            assert _rel(y, x) < 1e-12
    np.testing.assert_allclose(values, expected, rtol=1e-12)
    assert min(abs(v) for v in expected) > 0


def test_a_bad_kernel_choice_is_refused_before_any_work(root, tmp_path, silobench_cmd):
    import os
    import subprocess
    env = dict(os.environ, SILOBENCH_FEM_KERNELS="fortran")
    out = tmp_path / "out"
    res = subprocess.run([*map(str, silobench_cmd), "run", str(root / "scenes" / "reference.toml"),
                          "--out", str(out)], capture_output=True, text=True, env=env,
                         timeout=120)
    assert res.returncode == 2
    assert "SILOBENCH_FEM_KERNELS = 'fortran': allowed are numba, numpy" in res.stderr
    assert "Traceback" not in res.stderr and not out.exists()


def test_compiled_scatter_equals_bincount():
    """Reference: np.bincount of the element values on their dofs, which the compiled loop sums
    in the same order: equal to the bit, on a transposed (non-contiguous) input as the model
    passes it, and into an array holding old values."""
    from fem import element_kernel
    rng = np.random.default_rng(3)
    dofs = rng.integers(0, 50, size=(8, 30))
    fe = rng.normal(size=(30, 8)).T
    out = rng.normal(size=50)
    element_kernel.scatter(fe, dofs, out)
    assert np.array_equal(out, np.bincount(dofs.ravel(), fe.ravel(), 50))
