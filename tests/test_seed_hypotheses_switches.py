"""The modelling hypotheses of the discharge as scene switches (sweeps/seed_hypotheses.toml):
each switch does what its key says, and the defaults are the model.

A coarse reference silo (4 × 10 + 5 quads, E = 2e7 Pa) as in test_dynamics_discharge.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import scene
from fem import post
from fem.contact import RigidWall
from fem.dynamic import DischargeSystem, _Phase, discharge_datasets, opening_state, run_discharge
from fem.mesh import silo_mesh
from fem.model import model_from_scene
from fem.static import solve_static

COARSE = ["mesh.n_radial=4", "mesh.n_cylinder=10", "mesh.n_hopper=5", "solid.young=2e7",
          "analysis.end_time=0.004", "analysis.dt=1e-3", "analysis.output_times=[0.004]",
          "analysis.max_rezonings=0", "fem.output_fields=false"]


def coarse_scene(*more):
    return scene.load("scenes/reference_discharge.toml", COARSE + list(more))


@pytest.fixture(scope="module")
def static():
    return solve_static(coarse_scene())


def fresh(sc):
    return model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))


# --- fem.stick_slip_length: the stick law with a fixed elastic slip -------------------------
def slip_wall(gamma, mu=0.3):
    v = np.array([[0, 0], [0.25, 0], [2.0, 1.75], [2.0, 11.75]])
    return RigidWall(v, ["outlet", "hopper", "cylinder"], friction=mu, penalty=1e8,
                     slip_length=gamma)


@pytest.mark.parametrize("penetration", [1e-4, 1e-3])
def test_slip_length_reaches_the_coulomb_limit_at_gamma_whatever_the_pressure(penetration):
    """k_T = μN/γ: T = −μN (slide − anchor)/γ below γ, then μN (ABAQUS penalty friction)."""
    gamma, mu = 1e-3, 0.3
    wall = slip_wall(gamma, mu)
    x0 = np.array([[2.0, 5.0]])
    for slide, slips in [(0.5 * gamma, False), (0.99 * gamma, False), (1.01 * gamma, True)]:
        cf = wall.evaluate(x0, np.array([[penetration, -slide]]), wall.reference_offsets(x0),
                           np.zeros((1, 3)), np.ones(1))
        n = cf.normal_force[0]
        assert n == pytest.approx(1e8 * penetration)
        assert cf.slipping[0] == slips
        expected = mu * n if slips else mu * n * slide / gamma
        assert cf.tangential_force[0] == pytest.approx(expected)


@pytest.mark.parametrize("slide", [3e-4, 3e-3])
def test_slip_length_stiffness_against_finite_differences(slide):
    """d(−force)/dx in stick (T ∝ N couples the normal) and in slip, by central differences."""
    wall = slip_wall(1e-3)
    x0 = np.array([[2.0, 5.0]])
    u = np.array([[1e-3, -slide]])
    s_ref, anchor, area = wall.reference_offsets(x0), np.zeros((1, 3)), np.ones(1)
    cf = wall.evaluate(x0, u, s_ref, anchor, area)
    h = 1e-9
    fd = np.zeros((2, 2))
    for j in range(2):
        e = np.zeros((1, 2))
        e[0, j] = h
        fd[:, j] = -(wall.evaluate(x0, u + e, s_ref, anchor, area).force[0]
                     - wall.evaluate(x0, u - e, s_ref, anchor, area).force[0]) / (2 * h)
    np.testing.assert_allclose(cf.stiffness[0], fd, rtol=1e-5, atol=1e-2)


def test_slip_length_default_is_the_shear_modulus_spring():
    sc = coarse_scene()
    assert sc.fem.stick_slip_length == 0.0 and fresh(sc).wall.slip_length == 0.0
    assert fresh(coarse_scene("fem.stick_slip_length=0.002")).wall.slip_length == 0.002


# --- analysis.friction_reset ----------------------------------------------------------------
def test_friction_reset_zeroes_the_stick_state(static):
    """After the reset no pair has elastic slip: at the same position every friction force
    is zero, where the static state carries the wall's share of the weight."""
    sc = coarse_scene("analysis.friction_reset=true")
    model = fresh(sc)
    trial = static.history[-1].trial
    _, state = opening_state(sc, model, static.u, trial)
    before = model.contact(static.u, model.commit(trial))
    after = model.contact(static.u, model.commit(state))
    assert np.abs(before.tangential_force).max() > 0
    np.testing.assert_allclose(after.tangential_force, 0.0, atol=1e-9 * np.abs(
        before.tangential_force).max())
    np.testing.assert_allclose(after.normal_force, before.normal_force)
    _, untouched = opening_state(coarse_scene(), model, static.u, trial)
    assert untouched is trial


# --- analysis.start = "undeformed_with_stress" ----------------------------------------------
def test_undeformed_start_keeps_the_static_stresses_on_the_undeformed_mesh(static):
    sc = coarse_scene('analysis.start="undeformed_with_stress"')
    model = fresh(sc)
    trial = static.history[-1].trial
    u0, state = opening_state(sc, model, static.u, trial)
    assert not np.any(u0)
    _, _, new = model.residual_and_tangent(u0, model.commit(state), 1.0, tangent=False)
    law_stress = DischargeSystem(model, lambda t: 0.0, 2e7, 0.4).conjugate_state
    before, after = law_stress(trial)[0], law_stress(new)[0]   # the law's T (= S at u = 0)
    np.testing.assert_allclose(after, before, rtol=1e-9, atol=1e-9 * np.abs(before).max())
    np.testing.assert_allclose(new["stress"], after, rtol=1e-9, atol=1e-9 * np.abs(before).max())
    assert not np.any(state["contact"]["anchor"])


# --- analysis.initial_acceleration, dynamic_wall_friction, dynamic_gravity_factor -----------
def test_zero_initial_acceleration(static):
    trial = static.history[-1].trial
    for key, zero in [("equilibrium", False), ("zero", True)]:
        sc = coarse_scene(f'analysis.initial_acceleration="{key}"')
        phase = _Phase(sc, fresh(sc), static.u, trial, 0.0, zero_acceleration=zero)
        assert (np.abs(phase.kin.a).max() == 0.0) == zero


def test_dynamic_wall_friction_applies_from_the_opening(static):
    sc = coarse_scene("analysis.dynamic_wall_friction=0.1")
    model = fresh(sc)
    assert model.wall.friction == pytest.approx(0.308)
    opening_state(sc, model, static.u, static.history[-1].trial)
    assert model.wall.friction == pytest.approx(0.1)
    with pytest.raises(scene.SceneError, match="dynamic_wall_friction"):
        coarse_scene("analysis.dynamic_wall_friction=-0.5")


def test_gravity_factor_scales_the_weight_of_the_discharge():
    sc = coarse_scene()
    model = fresh(sc)
    g1 = model.f_gravity.copy()
    DischargeSystem(model, lambda t: 0.0, 2e7, 0.4, gravity_factor=2.0)
    np.testing.assert_allclose(model.f_gravity, 2.0 * g1)


def test_a_run_with_the_switches_starts_from_their_state(static):
    """Doubled gravity accelerates the grain from rest at g (every node's a_z ≈ −g at t = 0
    where the model's equilibrium start has a ≈ 0 away from the outlet)."""
    sc = coarse_scene("analysis.dynamic_gravity_factor=2.0")
    res = run_discharge(sc, fresh(sc), static.u, static.history[-1].trial)
    assert res.stop_reason == "end_time"
    top = res.snapshots[-1]
    model = fresh(sc)
    uz = top.u[model.basis.nodal_dofs[1]] - static.u[model.basis.nodal_dofs[1]]
    base = run_discharge(coarse_scene(), fresh(sc), static.u, static.history[-1].trial)
    uz0 = base.snapshots[-1].u[model.basis.nodal_dofs[1]] - static.u[model.basis.nodal_dofs[1]]
    surface = model.x0[1] > model.x0[1].max() - 1e-9
    t = top.t
    # free fall of the top by ½ g t² against the static step's rest (an elastic column lags it)
    assert np.mean(uz[surface]) < -0.25 * 9.81 * t ** 2
    assert abs(np.mean(uz0[surface])) < 0.05 * 9.81 * t ** 2


# --- analysis.overpressure_baseline ---------------------------------------------------------
def test_elastic_baseline_divides_by_an_elastic_static_solve(static):
    sc = coarse_scene('analysis.overpressure_baseline="elastic_static"')
    ds = discharge_datasets(sc, solve_static(sc))["fem_discharge"]
    assert ds.p_n_static.attrs["baseline"] == "elastic_static"
    p0 = ds.p_n.isel(time=0).values
    assert not np.allclose(ds.p_n_static.values, p0)
    ok = np.isfinite(ds.overpressure.isel(time=0).values)
    np.testing.assert_allclose(ds.overpressure.isel(time=0).values[ok],
                               p0[ok] / ds.p_n_static.values[ok])
    elastic_sc = sc.with_overrides(['solid.model="elastic"'])
    el = post.wall_profile_dataset(elastic_sc, solve_static(elastic_sc))
    cyl = (ds.part.values == "cylinder") & ok
    expected = np.interp(ds.s.values[cyl], el.s.values, el.p_n.isel(time=0).values)
    np.testing.assert_allclose(ds.p_n_static.values[cyl], expected, rtol=0.02)


def test_a_restart_keeps_the_scenes_step(static):
    """After a cut-back or a step clipped to an output time, the integrator restarted on a new
    phase (a rezoning, a change of the passed set) goes on with the scene's step, not the last
    one taken (a 0.01 s rezoning schedule had ratcheted Δt from 1e-3 down to 1e-5 s)."""
    from fem.dynamic import _integrator
    sc = coarse_scene()
    phase = _Phase(sc, fresh(sc), static.u, static.history[-1].trial, 0.0)
    gen = _integrator(sc, phase.system, phase.kin, phase.mass, phase.dashpot,
                      sc.analysis.dt / 16, {})
    _, info = next(gen)
    assert info.dt == pytest.approx(sc.analysis.dt)
    adaptive = coarse_scene("analysis.adaptive=true")
    phase = _Phase(adaptive, fresh(adaptive), static.u, static.history[-1].trial, 0.0)
    _, info = next(_integrator(adaptive, phase.system, phase.kin, phase.mass, phase.dashpot,
                               adaptive.analysis.dt / 16, {}))
    assert info.dt <= adaptive.analysis.dt / 8
