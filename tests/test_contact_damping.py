"""Contact damping (fem.contact_damping): the dashpot's matrix and forces, HHT-α with it on an
oscillator against the closed form, and a discharge whose step study it brings together.

References: the damped oscillator ü + 2ξω u̇ + ω² u = 0, u = e^{−ξωt}(cos ω_d t +
(ξω/ω_d) sin ω_d t), ω_d = ω√(1 − ξ²) for u(0) = 1, u̇(0) = 0 (any vibration text, e.g.
Clough & Penzien, *Dynamics of Structures*, 1993, §2-5); ABAQUS *CONTACT DAMPING's critical
damping fraction, c = 2B√(m k); the trapezoidal rule's energy identity for a linear system,
E_{n+1} − E_n = −Δt v̄ᵀ C v̄ with v̄ = (v_n + v_{n+1})/2 (HHT-α with α = 0).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.sparse as sp

from bench import scene as scenes
from fem.contact_damping import WallDashpot, critical_coefficient
from fem.sparsity import SparsityPattern
from fem.time_integration import StepControl, hht_steps, initial_kinematics


def contact_state(active, normal):
    return {"forces": SimpleNamespace(active=np.asarray(active, bool),
                                      normal=np.asarray(normal, float))}


def fake_model(k, dofs, area):
    """Slave nodes with their dofs, tributary areas and penalty; each node's block its own
    "element" of the sparsity pattern."""
    dofs = np.asarray(dofs, np.intp)
    return SimpleNamespace(slave_dofs=dofs, slave_area=np.asarray(area),
                           wall=SimpleNamespace(penalty=k),
                           _pattern=SparsityPattern(dofs.T, int(dofs.max()) + 1))


def test_the_dashpot_acts_on_the_normal_of_the_nodes_in_contact():
    """C_w v = c (n·v) n on each node in contact, 0 on an open node, c = 2B√(m k_N) with m the
    row-sum mass; C_w (as HHT-α adds it to a tangent) is symmetric positive semi-definite, and
    matrix and forces agree."""
    assert critical_coefficient(0.25, 4.0, 9.0) == pytest.approx(2 * 0.25 * 6.0)
    mass = sp.diags([2.0, 2.0, 3.0, 3.0, 5.0, 5.0]).tocsr() + sp.csr_matrix(
        ([1.0, 1.0], ([0, 2], [2, 0])), shape=(6, 6))            # row sums 3, 2, 4, 3, 5, 5
    model = fake_model(10.0, [[0, 1], [2, 3], [4, 5]], [1.0, 2.0, 0.5])
    dash = WallDashpot(model, mass, 0.1)
    assert dash.coefficient == pytest.approx(2 * 0.1 * np.sqrt([3 * 10, 4 * 20, 5 * 5]))
    n = np.array([[1.0, 0.0], [np.sqrt(0.5), -np.sqrt(0.5)], [0.0, 1.0]])
    state = contact_state([True, True, False], n)
    v = np.array([1.0, 2.0, 3.0, -1.0, 4.0, 5.0])
    f = dash.force(state, v)
    c = dash.coefficient
    assert f[:2] == pytest.approx(c[0] * 1.0 * n[0])
    assert f[2:4] == pytest.approx(c[1] * (3.0 + 1.0) * np.sqrt(0.5) * n[1])
    assert f[4:] == pytest.approx([0.0, 0.0])
    mat = dash.added_to(model._pattern.matrix(np.zeros((3, 2, 2))), 1.0, state)   # 0 + C_w
    assert mat @ v == pytest.approx(f)
    dense = mat.toarray()
    assert dense == pytest.approx(dense.T)
    assert np.linalg.eigvalsh(dense).min() >= -1e-12
    assert dash.force(contact_state([False] * 3, n), v) == pytest.approx(np.zeros(6))


class NodeOnSprings:
    """One node of unit mass on springs k = ω² in r and z, nothing fixed; its wall normal n."""

    fixed = np.array([], int)

    def __init__(self, omega, normal):
        self.k = omega ** 2
        self.mass = sp.identity(2, format="csr")
        self.state = contact_state([True], [normal])
        self.tangent = SparsityPattern(np.array([[0], [1]]), 2).matrix(self.k * np.eye(2)[None])

    def residual_and_tangent(self, u, t, state):
        return self.k * u, self.tangent, state

    def residual(self, u, t, state):
        return self.k * u, state


def damped_run(xi, dt, t_end, alpha=0.0, omega=2 * np.pi):
    n = np.array([0.6, 0.8])
    osc = NodeOnSprings(omega, n)
    dash = WallDashpot(fake_model(osc.k, [[0, 1]], [1.0]), osc.mass, xi)
    start = initial_kinematics(osc, osc.mass, np.array([1.0, 1.0]), osc.state, dashpot=dash)
    ctl = StepControl(dt=dt, tolerance=1e-13)
    kin = start
    for kin, _ in hht_steps(osc, osc.mass, start, t_end, alpha=alpha, control=ctl,
                            reference_force=osc.k, dashpot=dash):
        pass
    return osc, n, start, kin


def closed_form(xi, omega, t):
    wd = omega * np.sqrt(1 - xi ** 2)
    return np.exp(-xi * omega * t) * (np.cos(wd * t) + xi * omega / wd * np.sin(wd * t))


@pytest.mark.parametrize("xi", [0.05, 0.3])
def test_hht_with_the_dashpot_follows_the_damped_oscillator(xi):
    """The normal component decays as the damped oscillator with ξ = B, the tangential one
    oscillates undamped; second order in the step (trapezoidal rule: the error falls by 4
    when the step halves). After two periods at ωΔt = 0.063 the trapezoidal phase error
    (ωΔt)²ωt/12 is 4e-3 rad; the bound 2e-3 on u holds it at the end, a cosine's crest
    (measured 2.5e-4 and 4e-6 at ξ = 0.05 and 0.3)."""
    omega, t_end = 2 * np.pi, 2.0
    errors = []
    for dt in (0.01, 0.005):
        _, n, _, kin = damped_run(xi, dt, t_end)
        tangent = np.array([-n[1], n[0]])
        u_n, u_t = kin.u @ n, kin.u @ tangent
        u0 = np.array([1.0, 1.0])
        exact_n = (u0 @ n) * closed_form(xi, omega, t_end)
        exact_t = (u0 @ tangent) * np.cos(omega * t_end)
        errors.append(abs(u_n - exact_n))
        assert u_t == pytest.approx(exact_t, abs=2e-3)
    assert errors[0] < 2e-3
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.15)


def test_the_dashpot_work_closes_the_trapezoidal_energy_identity():
    """α = 0: ½vᵀMv + ½kuᵀu + W_damping is conserved to round-off (the trapezoidal rule's
    discrete identity), and W_damping > 0 takes what the oscillator lost."""
    osc, _, start, kin = damped_run(0.2, 0.01, 1.0)

    def energy(k):
        return 0.5 * k.v @ k.v + 0.5 * osc.k * k.u @ k.u
    assert kin.work_damping > 0.3 * energy(start)
    assert energy(kin) + kin.work_damping == pytest.approx(energy(start), rel=1e-10)


def test_the_contact_damping_is_a_fraction_of_critical_below_1():
    with pytest.raises(scenes.SceneError, match="contact_damping"):
        scenes.load("scenes/reference_discharge.toml", ["fem.contact_damping=1"])


def test_central_differences_take_the_dashpot_with_the_springs():
    """Central differences with B = 0.2 (the dashpot implicit with the wall springs, on the
    backward difference of the step) agree with HHT-α at Δt/2 with the same lumped mass to
    0.02 in C to 0.03 s, no rezoning (measured 0.008; with the dashpot explicit on the
    mid-step velocity an element inverted at 0.088 s, the energy balance 4.6 kJ out), and the
    dashpot's work is in the damping term of both (0.10 J and 0.05 J here)."""
    from bench.benchmarks.fem_discharge import SCENE, run_once
    from bench.benchmarks.fem_fixed_schedule import errors
    base = scenes.load(SCENE, ["analysis.end_time=0.03", "analysis.output_times=[0.01, 0.02, "
                               "0.03]", "analysis.max_rezonings=0", "fem.output_fields=false",
                               "fem.contact_damping=0.2"])
    with tempfile.TemporaryDirectory() as tmp:
        explicit = run_once(base.with_overrides(["analysis.integrator=\"explicit\""]),
                            Path(tmp))[0]
        hht = run_once(base.with_overrides([f"analysis.dt={base.analysis.dt / 2!r}",
                                            "analysis.mass=\"lumped\""]), Path(tmp))[0]
    assert max(e[0] for e in errors(explicit, hht).values()) < 0.02
    assert all(float(ds.energy_damping_dissipation[-1]) > 0 for ds in (explicit, hht))


def test_the_contact_damping_brings_the_small_steps_together():
    """Reference discharge, HHT-α at Δt/8 and Δt/16 (1.25e-4, 6.25e-5 s) to 0.02 s, no
    rezoning: without damping C differs by up to 0.052 at the wall points next to the outlet
    edge (the penalty springs' undamped oscillation, resolved at these steps); with ABAQUS's
    default B = 0.03 by 0.0034 (measured). The step study's target, 0.02, is the bound; the
    run without damping must miss it, or the case shows nothing. The dashpot's work is in the
    energy account's damping term (0.0045 J here), and only with it."""
    from bench.benchmarks.fem_discharge import SCENE, run_once
    from bench.benchmarks.fem_fixed_schedule import errors
    base = scenes.load(SCENE, ["analysis.end_time=0.02", "analysis.output_times=[0.01, 0.02]",
                               "analysis.max_rezonings=0", "fem.output_fields=false"])
    worst = {}
    with tempfile.TemporaryDirectory() as tmp:
        for xi in (0.0, 0.03):
            ds = [run_once(base.with_overrides([f"analysis.dt={base.analysis.dt / k!r}",
                                                f"fem.contact_damping={xi}"]), Path(tmp))[0]
                  for k in (8, 16)]
            worst[xi] = max(e[0] for e in errors(*ds).values())
            dissipated = [float(d.energy_damping_dissipation[-1]) for d in ds]
            assert all(w > 0 if xi else w == 0 for w in dissipated)
    assert worst[0.0] > 0.02
    assert worst[0.03] < 0.02
