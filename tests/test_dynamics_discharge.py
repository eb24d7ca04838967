"""The discharge driver on a coarse silo: dataset, energy balance, passed grain, mesh monitor,
HHT-α against central differences, and damped relaxation to the static solution.

The silo is the reference stand-in on a coarse 4 × 15 mesh with a stiffer grain (E = 2e7 Pa,
so that a few steps of 1 ms resolve the P-wave transit of an element) and the seed's
Drucker–Prager wheat otherwise, without the scene's contact damping (the tests that have it
say so). References are named in each test.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import scene, schema
from fem.contact import p_wave_modulus
from fem.discharge_output import discharge_dataset, overpressure
from fem.dynamic import (DischargeSystem, discharge_mass, outlet_scale, passed_elements,
                         run_discharge)
from fem.mesh_quality import check_quality
from fem.model import model_from_scene
from fem.mesh import silo_mesh
from fem.static import solve_static
from fem.time_integration import StepControl, hht_steps, initial_kinematics

COARSE = ["mesh.n_radial=4", "mesh.n_cylinder=10", "mesh.n_hopper=5", "solid.young=2e7",
          "analysis.end_time=0.01", "analysis.dt=1e-3", "analysis.output_times=[0.005, 0.01]",
          "analysis.max_rezonings=0", "fem.contact_damping=0"]


def coarse_scene(*more):
    return scene.load("scenes/reference_discharge.toml", COARSE + list(more))


@pytest.fixture(scope="module")
def static():
    return solve_static(coarse_scene())


def fresh_model(sc):
    return model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))


def discharge(static, *overrides):
    sc = coarse_scene(*overrides)
    model = fresh_model(sc)
    return sc, model, run_discharge(sc, model, static.u, static.history[-1].trial)


def test_outlet_opening_law():
    assert outlet_scale(0.0, 0.0) == 0.0 and outlet_scale(0.3, 0.0) == 0.0
    assert outlet_scale(0.0, 0.05) == 1.0
    assert outlet_scale(0.025, 0.05) == pytest.approx(0.5)
    assert outlet_scale(0.07, 0.05) == 0.0


def test_dataset_conforms_and_starts_from_the_static_state(static):
    """time = (0, output times); at t = 0 the profile is the static one, so C = 1 where it is
    defined, NaN below the stated floor; the archive round-trips."""
    sc, model, res = discharge(static)
    ds = discharge_dataset(sc, model, res, run_time_s=1.0)
    assert schema.check(ds) == []
    assert np.allclose(ds.time.values, [0.0, 0.005, 0.01])
    c0 = ds.overpressure.isel(time=0).values
    defined = np.isfinite(c0)
    assert np.allclose(c0[defined], 1.0)
    assert np.all(ds.p_n_static.values[~defined] < 0.05 * ds.p_n_static.max().values)
    assert res.stop_reason == "end_time" and res.last_time == pytest.approx(0.01)


def test_overpressure_floor():
    p_static = np.array([0.0, 1.0, 10.0, 100.0])
    c = overpressure(np.array([[0.0, 2.0, 20.0, 150.0]]), p_static, floor=0.05)
    assert np.isnan(c[0, :2]).all() and np.allclose(c[0, 2:], [2.0, 1.5])


def test_energy_balance_closes_with_alpha_zero(static):
    """Every term of the balance computed on its own (ΔK from the velocities, ΔU_e and the
    plastic dissipation D from the law's states, the works from the nodal forces), so the rest
    E_numerical is a check. α = 0 (trapezoidal rule): ΔK = −Σ ½(R_n + R_{n+1})·Δu is an
    identity of the scheme (Hughes 1987 §9.3), and for a linear elastic law the trapezoidal
    internal work at the quadrature points is exactly ΔU_e + D; what is left is the change of
    the strain–displacement relation within a step (finite strain), of second order in the
    step: below 2e-4 of W_gravity at Δt = 1 ms and at least 3 times smaller at Δt/2 (4 for an
    exact second order). The internal work from the nodal forces matches ΔU_e + D as closely.
    With α = −0.2 the rest is HHT's numerical dissipation of the high frequencies that the
    release excites: not sign-definite step by step (HHT 1977 dissipate a modified energy),
    and small: below 1 % of W_gravity by t = 0.05 s."""
    def rest(*overrides):
        e = discharge(static, *overrides)[2].energy
        return e, e["numerical_dissipation"][-1] / e["work_gravity"][-1]

    e, coarse = rest("analysis.alpha=0.0")
    assert e["work_gravity"][-1] > 0 and e["kinetic"][-1] > 0 and e["plastic_dissipation"][-1] > 0
    assert abs(coarse) < 2e-4
    mismatch = e["internal_work"] - e["elastic"] - e["plastic_dissipation"]
    assert abs(mismatch[-1]) < 2e-4 * e["work_gravity"][-1]
    _, fine = rest("analysis.alpha=0.0", "analysis.dt=5e-4")
    assert abs(fine) < abs(coarse) / 3
    e2, _ = rest("analysis.alpha=-0.2", "analysis.end_time=0.05", "analysis.output_times=[0.05]")
    assert np.max(np.abs(e2["numerical_dissipation"])) < 0.01 * abs(e2["work_gravity"][-1])


def test_energy_balance_closes_with_alpha_zero_and_contact_damping(static):
    """With the contact dashpot (B = 0.2) the trapezoidal identity of the test above holds as
    without it: the dashpot's work is ½ (f_d,n + f_d,n+1)·Δu with f_d,n the force of the
    equation at t_n, which the step before formed with its own active set and normals
    (C_d,n−1 v_n). Taken as C_d,n ½ (v_n + v_n+1)·Δu, the matrix of this step, the balance
    missed by 1.8e-2 of W_gravity here, where wall nodes open and close; measured 4.1e-5."""
    e = discharge(static, "analysis.alpha=0.0", "fem.contact_damping=0.2")[2].energy
    assert e["damping_dissipation"][-1] > 0
    assert abs(e["numerical_dissipation"][-1]) < 2e-4 * e["work_gravity"][-1]


def test_passed_grain_takes_its_energy_out_and_the_balance_still_closes():
    """Soft grain (E = 0.2 MPa) on the coarse silo: elements pass the outlet by 0.3 s. Each
    growth of the passed set goes on from the same (u, v, a) with the new set's residual, and
    the kinetic and stored energy the passed elements take out is its own term; with α = 0 the
    rest stays at the second-order level of the test above (below 2e-4 of W_gravity; counting
    the passed grain's energy as numerical dissipation gave 2.8e-2)."""
    more = ["solid.young=2e5", "analysis.end_time=0.3", "analysis.output_times=[0.3]",
            "analysis.stop_on_monitor=true", "analysis.alpha=0.0"]
    _, _, res = discharge(solve_static(coarse_scene(*more)), *more)
    e = res.energy
    assert res.stats["restarts"] >= 1 and e["passed"][-1] > 0.005 * e["work_gravity"][-1]
    assert np.max(np.abs(e["numerical_dissipation"])) < 2e-4 * e["work_gravity"][-1]


def pressure_gap(a, b, t=0.01, above=0.0):
    """max |p_n,a − p_n,b| at time t over the wall above height ``above``, relative to the
    largest static pressure of ``a``."""
    keep = a.y.values > above
    diff = np.abs(a.p_n.sel(time=t).values - b.p_n.sel(time=t).values)[keep]
    return diff.max() / float(a.p_n_static.max())


FINE = ("analysis.dt=2.5e-4",)  # resolves the P-wave transit of a coarse element (1.5 ms)


def test_hht_and_explicit_agree(static):
    """HHT-α and central differences with the same lumped mass solve the same semi-discrete
    equations: wall pressures at t = 0.01 s within 2 % of the largest static pressure (both
    schemes are second order; their difference is the time discretisation, here ~1 %). The
    explicit step stays below the critical one. The wall nodes of the first hopper element
    row next to the outlet are left out: with the F-bar element the outlet-edge element shears
    as soon as the plate is released and the explicit pressure there is not converged in its
    own step (16.0, 17.0, 17.4 kPa at 0.2, 0.8, 0.4 of the critical step), while above it the
    schemes agree to 0.3 %."""
    sc, model, hht = discharge(static, *FINE, "analysis.mass=lumped")
    _, _, exp = discharge(static, "analysis.integrator=explicit")
    a = discharge_dataset(sc, model, hht, run_time_s=0.0)
    b = discharge_dataset(sc, model, exp, run_time_s=0.0)
    assert pressure_gap(a, b, above=float(a.y.values[1])) < 0.02
    assert exp.stats["dt_max"] <= 0.8 * exp.stats["dt_critical_initial"] * 1.01


def test_implicit_springs_agree_with_explicit_springs_at_a_longer_step(static, monkeypatch):
    """Central differences with the wall's penalty springs integrated implicitly (the default,
    ``fem.dynamic.EXPLICIT_CONTACT``, fem/implicit_contact.py) and explicitly: the same
    semi-discrete equations, so wall pressures at t = 0.01 s within 2 % of the largest static
    pressure above the first hopper element row (as HHT-α against explicit above), while the
    implicit springs' step is the grain's alone, at least 1.5 times the other."""
    from fem import dynamic
    sc, model, imp = discharge(static, "analysis.integrator=explicit")
    monkeypatch.setattr(dynamic, "EXPLICIT_CONTACT", "explicit")
    _, _, exp = discharge(static, "analysis.integrator=explicit")
    a = discharge_dataset(sc, model, imp, run_time_s=0.0)
    b = discharge_dataset(sc, model, exp, run_time_s=0.0)
    assert pressure_gap(a, b, above=float(a.y.values[1])) < 0.02
    assert imp.stats["dt_critical_initial"] > 1.5 * exp.stats["dt_critical_initial"]
    assert imp.stats["dt_max"] > 1.5 * exp.stats["dt_max"]


def test_an_implicit_contact_update_that_fails_stops_the_run_cleanly(static, monkeypatch):
    """No Newton iteration allowed in the wall nodes' implicit update (``CONTACT_ITERATIONS``
    = 0): the first step whose predictor presses a node into the wall cannot meet the update's
    tolerance; the run stops as an integrator failure naming the update, with its last good
    state finite (no NaN reaches a dataset)."""
    from fem import implicit_contact
    monkeypatch.setattr(implicit_contact, "CONTACT_ITERATIONS", 0)
    _, _, run = discharge(static, "analysis.integrator=explicit")
    assert run.stop_reason == "integrator_failure"
    assert "implicit contact update did not converge" in run.stats["failure"]
    last = run.snapshots[-1]
    assert np.all(np.isfinite(last.u)) and np.all(np.isfinite(last.v))


@pytest.mark.parametrize("variant", [("analysis.mass=consistent",),
                                     ("analysis.opening_time=0.004",)])
def test_scene_variants_run(static, variant):
    """Consistent mass and a ramped opening run to the end and give conforming datasets (they
    are other discretisations or other physics, so nothing to agree with to a tolerance)."""
    sc, model, run = discharge(static, *FINE, *variant)
    assert run.stop_reason == "end_time"
    assert schema.check(discharge_dataset(sc, model, run, run_time_s=0.0)) == []


def test_adaptive_steps_agree_with_fixed_steps(static):
    """Adaptive HHT-α (Zienkiewicz–Xie, the default tolerance 1e-3) from the same initial
    step: the step grows, and the wall pressures at t = 0.01 s stay within 2 % of the largest static pressure
    of the fixed-step run (the same semi-discrete equations; the difference is the time
    discretisation error that the tolerance admits)."""
    sc, model, ref = discharge(static, *FINE, "analysis.mass=lumped")
    _, _, run = discharge(static, *FINE, "analysis.mass=lumped", "analysis.adaptive=true")
    assert run.stop_reason == "end_time" and run.stats["dt_max"] > 2.5e-4
    a = discharge_dataset(sc, model, ref, run_time_s=0.0)
    b = discharge_dataset(sc, model, run, run_time_s=0.0)
    assert pressure_gap(a, b) < 0.02


def test_mesh_monitor_ends_the_run_with_the_last_good_state():
    """With small elements at the outlet (grading 8) the smallest Jacobian ratio falls from
    0.81 (static) as the grain starts to flow; a limit of 0.75 stops the run before 0.05 s,
    cleanly, and the last snapshot is the last state that passed the check."""
    finer = ("mesh.n_hopper=8", "mesh.grading=8")
    static = solve_static(coarse_scene(*finer))
    sc, model, res = discharge(static, *finer, "mesh.min_jacobian=0.75",
                               "analysis.end_time=0.05", "analysis.output_times=[0.05]")
    assert res.stop_reason == "mesh_quality"
    assert 0.0 < res.last_time < 0.05
    last = res.snapshots[-1]
    assert last.t == pytest.approx(res.last_time)
    assert check_quality(model.positions(last.u), model.mesh.t[:, ~last.passed],
                         sc.mesh.min_jacobian, sc.mesh.min_angle).ok
    ds = discharge_dataset(sc, model, res, run_time_s=0.0)
    assert schema.check(ds) == [] and ds.attrs["stop_reason"] == "mesh_quality"


def test_passed_grain_does_not_load_the_silo(static):
    """Elements marked as passed transmit nothing: moving the nodes that only they hold leaves
    the residual at every other dof unchanged, and the mass couples no such node to the rest."""
    sc = coarse_scene()
    model = fresh_model(sc)
    system = DischargeSystem(model, lambda t: 0.0, sc.solid.young, sc.solid.poisson)
    cells = model.mesh.t
    passed = np.zeros(cells.shape[1], bool)
    passed[:4] = True  # the first row, at the outlet
    system.set_passed(passed)
    own = np.setdiff1d(np.unique(cells[:, passed]), np.unique(cells[:, ~passed]))
    own_dofs = model.basis.nodal_dofs[:, own].ravel()
    others = np.setdiff1d(np.arange(model.ndofs), own_dofs)
    trial = static.history[-1].trial
    r0, _ = system.residual(static.u, 0.0, trial)
    moved = static.u.copy()
    moved[model.basis.nodal_dofs[1, own]] -= 0.05  # they fall 5 cm
    r1, _ = system.residual(moved, 0.0, trial)
    assert np.allclose(r1[others], r0[others], rtol=0, atol=1e-9 * np.abs(r0).max())
    mass = discharge_mass(model, "consistent", passed).tocsr()
    assert abs(mass[others][:, own_dofs]).max() == 0.0
    x = model.positions(static.u)
    x[1] -= x[1].max() + 1.0
    assert passed_elements(x, cells).all()


def test_damped_dynamics_relaxes_to_the_static_solution(static):
    """Gravity ramped over 5 periods of the fundamental column mode with critical mass-
    proportional damping (c = 2ω₁), then held for 20/ω₁: the state matches the static
    solution (Newton at 10 load increments) to 1 % in displacement and wall normal force.
    The remaining difference is the path of the frictional and plastic history (10
    increments against a continuous ramp); the transient has decayed to e^−20."""
    sc = coarse_scene()
    model = fresh_model(sc)

    class RampedGravity(DischargeSystem):
        ramp = 1.0

        def residual_and_tangent(self, u, t, state):
            self.model.wall.set_part_scale("outlet", 1.0)
            return self.model.residual_and_tangent(u, self.model.commit(state),
                                                   min(1.0, t / self.ramp))

        def residual(self, u, t, state):
            r, _, trial = self.residual_and_tangent(u, t, state)
            return r, trial

    system = RampedGravity(model, lambda t: 1.0, sc.solid.young, sc.solid.poisson)
    c = np.sqrt(p_wave_modulus(sc.solid.young, sc.solid.poisson) / sc.solid.density)
    omega1 = np.pi * c / (2 * sc.surface_height)
    period = 2 * np.pi / omega1
    system.ramp = 5 * period
    u0 = np.zeros(model.ndofs)
    _, _, trial0 = model.residual_and_tangent(u0, model.initial_state(), 0.0)
    mass = discharge_mass(model, "consistent", np.zeros(model.mesh.t.shape[1], bool))
    start = initial_kinematics(system, mass, u0, trial0, damping=2 * omega1)
    *_, (last, _) = hht_steps(system, mass, start, system.ramp + 20 / omega1, alpha=-0.2,
                              damping=2 * omega1, control=StepControl(dt=period / 20,
                                                                      tolerance=1e-9),
                              reference_force=float(np.linalg.norm(model.f_gravity)))
    assert np.linalg.norm(last.u - static.u) < 0.01 * np.linalg.norm(static.u)
    n_dyn = last.state["forces"].normal_force
    n_static = static.history[-1].trial["forces"].normal_force
    assert np.abs(n_dyn - n_static).max() < 0.01 * n_static.max()


def test_figures_and_table_from_the_dataset_alone(static, tmp_path):
    """The discharge figures (seed Figs 10a, 13, 15) and the table need the archive only."""
    from bench.figures.discharge import make_figures
    sc, model, res = discharge(static)
    path = schema.write(discharge_dataset(sc, model, res, run_time_s=0.0), tmp_path / "d.nc")
    out = make_figures({"fem_discharge": schema.read(path)}, tmp_path)
    assert sorted(p.name for p in out) == sorted(
        f"fem_discharge_{k}" for k in ("overpressure.png", "friction.png", "displacement.png",
                                       "overpressure.md"))
    table = (tmp_path / "fem_discharge_overpressure.md").read_text()
    assert "| 4 | cylinder |" in table


def test_source_step_writes_fields_and_fails_clearly(tmp_path):
    """discharge_datasets: the .vtu series has one file per recorded state; an integrator that
    gives up (one Newton iteration allowed) raises SourceError naming the cause, with the
    static state as the partial dataset."""
    from bench.schema import SourceError
    from fem.dynamic import discharge_datasets
    sc = coarse_scene()
    out = discharge_datasets(sc, solve_static(sc), outdir=tmp_path)
    series = (tmp_path / "fem" / "discharge" / "discharge.vtu.series").read_text()
    assert series.count('"time"') == out["fem_discharge"].sizes["time"] == 3
    bad = coarse_scene("fem.max_iterations=1", "fem.max_cutbacks=2")
    with pytest.raises(SourceError, match=r"gave up at t = 0 s: no convergence in 1 Newton") \
            as exc:
        discharge_datasets(bad, solve_static(coarse_scene()))
    partial = exc.value.partial["fem_discharge"]
    assert schema.check(partial) == [] and partial.sizes["time"] == 1


def test_an_explicit_step_makes_no_array_of_the_mesh(monkeypatch):
    """The explicit discharge's step (the update, the force evaluation, the mesh monitor, the
    energy account and the outlet check) writes every dof vector, element array and
    quadrature-point field into arrays made at the integrator's start (``reuse_arrays``).
    Measured by tracemalloc from one step to the next on the reference silo to 0.06 s (its
    first rezoning and the restarts as elements pass included): in nine steps of ten (the
    others restart as elements pass, reach an output time or rezone) the peak of new memory
    stays below an eighth of one quadrature-point tensor field, about one scalar field (what
    is new each step: Python objects and a few small arrays of the wall nodes, about
    20 kB, after the rezoning as before it; the arrays made anew were 1.3–1.6 MB), and the
    results equal those with the arrays made anew to the bit, outputs, energy account and
    rezoning records included (an array rewritten while still read would change them)."""
    import tracemalloc
    from fem import dynamic
    sc = scene.load("scenes/reference_discharge.toml",
                    ["analysis.integrator=explicit", "analysis.end_time=0.06",
                     "analysis.output_times=[0.02, 0.05, 0.06]", "fem.output_fields=false"])
    model = fresh_model(sc)
    static_ref = solve_static(sc, model=model)
    steps = dynamic.central_difference_steps
    peaks = []

    def measured(*args, **kwargs):
        gen = steps(*args, **kwargs)
        while True:
            tracemalloc.reset_peak()
            before = tracemalloc.get_traced_memory()[0]
            try:
                item = next(gen)
            except StopIteration:
                return
            yield item
            peaks.append(tracemalloc.get_traced_memory()[1] - before)

    def run(reuse):
        monkeypatch.setattr(dynamic, "REUSE_ARRAYS", reuse)
        fresh = fresh_model(sc)
        return discharge_dataset(sc, fresh, run_discharge(sc, fresh, static_ref.u,
                                                          static_ref.history[-1].trial),
                                 run_time_s=1.0)
    monkeypatch.setattr(dynamic, "central_difference_steps", measured)
    tracemalloc.start()
    try:
        reused = run(True)
    finally:
        tracemalloc.stop()
    assert reused.rezoning_time_s.size >= 1
    tensor_field = 9 * model.weight.size * 8
    in_steps = np.array(peaks[:-1])     # the last reaches the run's end and its outputs
    assert in_steps.size > 100
    assert np.percentile(in_steps, 90) < tensor_field / 8, (np.percentile(in_steps, 90),
                                                            tensor_field)
    made_anew = run(False)
    for name, var in made_anew.data_vars.items():
        np.testing.assert_array_equal(reused[name].values, var.values, err_msg=name)
