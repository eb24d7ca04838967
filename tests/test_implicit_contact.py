"""The wall's penalty springs integrated implicitly inside central differences
(fem/implicit_contact.py).

References: the nodal update u = p + c f(u) against its closed form for a frictionless flat
wall (the gap scales by 1/(1 + c k)); the compiled node-by-node Newton against the vectorised
numpy reference on random states; the partitioned scheme (Newmark, β = 0 and γ = ½ for the
rest, β_c and γ_c for the springs; Hughes & Liu 1978) on linear systems: stable up to the
critical step of the rest alone whatever the springs, where central differences with the
springs explicit diverge; a unilateral spring (a node touching and leaving the wall) stays
bounded with the scheme's β_c = ½, γ_c = 1 where the average-acceleration choice blows up;
first order with it, second order with γ_c = ½.
"""

from __future__ import annotations

import numpy as np
import pytest

from fem import kernels
from fem.contact import RigidWall
from fem.implicit_contact import CONTACT_BETA, CONTACT_GAMMA, implicit_contact_positions
from fem.time_integration import Kinematics, central_difference_steps


def flat_wall(friction=0.0, penalty=1e6):
    """The plane z = 0 from r = −1 to 2 (one outlet segment, the grain above it)."""
    return RigidWall([[-1.0, 0.0], [2.0, 0.0]], ["outlet"], friction=friction,
                     penalty=penalty)


@pytest.mark.parametrize("backend", kernels.BACKENDS)
def test_frictionless_node_meets_the_closed_form(backend, monkeypatch):
    """A node predicted at the gap g̃ < 0 below a frictionless plane: k_N g = k_N g̃/(1 + c k_N)
    with k_N = ε A (the implicit spring, c = β h²/m); a node predicted above it keeps p."""
    monkeypatch.setenv(kernels.ENVIRONMENT, backend)
    wall = flat_wall()
    x_ref = np.array([[0.5, 0.0], [1.0, 0.2]])
    area = np.array([0.3, 0.3])
    p = np.array([[0.01, -2e-3], [0.0, -0.1]])        # the second stays 0.1 above the wall
    c = np.full((2, 2), 4e-6)
    s_ref = wall.reference_offsets(x_ref)
    u, _, worst = wall.implicit_positions(x_ref, p, s_ref, np.zeros((2, 1)), area, c, 1e-14, 30)
    k = 1e6 * 0.3
    assert worst <= 1e-14
    assert u[0, 1] == pytest.approx(-2e-3 / (1 + 4e-6 * k), rel=1e-12)
    assert u[0, 0] == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_array_equal(u[1], p[1])


def test_compiled_update_equals_the_numpy_reference(monkeypatch):
    """Random predictors around a cone–cylinder wall with friction (stick and slip), its
    outlet removed (the edge face), stick points off the slides: the compiled node-by-node
    Newton and the reference iterating all nodes together reach the same displacements to
    1e-10 relative, both within the tolerance."""
    rng = np.random.default_rng(7)
    wall = RigidWall([[0.0, 0.0], [0.25, 0.0], [2.0, 1.75], [2.0, 5.0]],
                     ["outlet", "hopper", "cylinder"], friction=0.3, penalty=5e7,
                     edge_allowance=0.01)
    wall.set_part_scale("outlet", 0.0)
    s = rng.uniform(0.3, 4.0, 40)
    on_hopper = s < 2.47
    x_ref = np.where(on_hopper[:, None],
                     np.column_stack([0.25 + s / np.sqrt(2), s / np.sqrt(2)]),
                     np.column_stack([np.full(40, 2.0), 1.75 + (s - 2.47)]))
    x_ref[:3] = [[0.26, 0.002], [0.255, -0.004], [0.30, 0.04]]    # at the outlet edge
    area = rng.uniform(0.05, 0.2, 40)
    s_ref = wall.reference_offsets(x_ref)
    anchor = s_ref * 0 + rng.normal(0.0, 2e-4, s_ref.shape)
    p = rng.normal(0.0, 1e-3, (40, 2)) + np.array([0.0, -5e-4])
    c = rng.uniform(1e-9, 4e-8, (40, 2))
    c[5, 0] = 0.0                                         # a fixed dof keeps its predictor
    tol = 1e-13
    got, _, worst_got = wall.implicit_positions(x_ref, p, s_ref, anchor, area, c, tol, 30)
    monkeypatch.setenv(kernels.ENVIRONMENT, "numpy")
    ref, _, worst_ref = wall.implicit_positions(x_ref, p, s_ref, anchor, area, c, tol, 30)
    assert worst_got <= tol and worst_ref <= tol
    moved = np.abs(ref - p).max()
    assert moved > 1e-5                                   # the springs act on some nodes
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    assert got[5, 0] == p[5, 0]
    n = wall.normal[np.argmin(np.abs(s_ref), axis=1)]          # a dashpot on some normal
    damp = rng.uniform(0.0, 1e6, 40)[:, None, None] * n[:, :, None] * n[:, None, :]
    start = p + rng.normal(0.0, 2e-4, p.shape)
    monkeypatch.setenv(kernels.ENVIRONMENT, "numba")
    got, _, worst_got = wall.implicit_positions(x_ref, p, s_ref, anchor, area, c, tol, 30,
                                                damp=damp, start=start)
    monkeypatch.setenv(kernels.ENVIRONMENT, "numpy")
    ref_d, _, worst_ref = wall.implicit_positions(x_ref, p, s_ref, anchor, area, c, tol, 30,
                                                  damp=damp, start=start)
    assert worst_got <= tol and worst_ref <= tol
    assert np.abs(ref_d - ref).max() > 1e-7                # the dashpot acts
    np.testing.assert_allclose(got, ref_d, rtol=0, atol=1e-10 * np.abs(ref_d).max())


@pytest.mark.parametrize("backend", kernels.BACKENDS)
def test_a_dashpot_in_the_nodal_update_meets_the_closed_form(backend, monkeypatch):
    """A node predicted at p below a frictionless plane with a normal dashpot D = d n nᵀ from
    the start u_s: u_z = p_z + c(−k u_z − d (u_z − u_s,z)), so u_z = (p_z + c d u_s,z) /
    (1 + c k + c d), and u_r = p_r (the dashpot acts on the normal only)."""
    monkeypatch.setenv(kernels.ENVIRONMENT, backend)
    wall = flat_wall()
    x_ref = np.array([[0.5, 0.0]])
    p, start = np.array([[0.01, -2e-3]]), np.array([[0.0, -5e-4]])
    c, k, d = 4e-6, 1e6 * 0.3, 2e5
    damp = np.array([[[0.0, 0.0], [0.0, d]]])
    u, _, worst = wall.implicit_positions(x_ref, p, wall.reference_offsets(x_ref),
                                          np.zeros((1, 1)), np.array([0.3]), np.full((1, 2), c),
                                          1e-14, 30, damp=damp, start=start)
    assert worst <= 1e-14
    assert u[0, 1] == pytest.approx((-2e-3 + c * d * -5e-4) / (1 + c * k + c * d), rel=1e-12)
    assert u[0, 0] == pytest.approx(0.01, rel=1e-12)


def test_nonconvergence_is_reported():
    """A Newton that cannot meet the tolerance in the iterations allowed says so (residual
    returned above the tolerance), instead of returning as converged."""
    def evaluate(u):
        return -np.sign(u) * 1e6 * np.abs(u) ** 0.5, np.zeros(u.shape + (2,))  # no tangent
    u, k, worst = implicit_contact_positions(evaluate, np.full((1, 2), -1e-3),
                                             np.full((1, 2), 1e-6), 1e-15, iterations=3)
    assert k == 3 and worst > 1e-15


class LinearSprings:
    """M ü + K_g u + k ⊙ u = 0: the springs k the implicit part, K_g the explicit one."""

    fixed = np.array([], int)
    damping = None

    def __init__(self, k_grain, springs):
        self.k_grain, self.springs = k_grain, springs

    def residual(self, u, t, state):
        return self.k_grain @ u + self.springs * u, u

    def solve(self, p, t, state, c, out=None, start=None, step=0.0):
        return p / (1.0 + c * self.springs)

    def force(self, state, out=None):
        return -self.springs * state


def random_system(rng, n=6):
    m = rng.uniform(0.5, 2.0, n)
    b = rng.normal(size=(n, n))
    k = b @ b.T
    omega_max = np.sqrt(np.max(np.linalg.eigvals(k / m[:, None]).real))
    return m, k / omega_max ** 2        # ω_max of the explicit part = 1 rad/s


def steps(system, m, u0, t_end, h, implicit, beta=CONTACT_BETA, gamma=CONTACT_GAMMA):
    """The accepted states of central differences from rest at u0 with step h."""
    r0, _ = system.residual(u0, 0.0, u0)
    start = Kinematics(0.0, u0, np.zeros_like(u0), -r0 / m, r0, u0)
    for kin, _ in central_difference_steps(system, m, start, t_end, dt=h,
                                           critical_step=lambda kin: np.inf, safety=1.0,
                                           implicit=system if implicit else None,
                                           beta=beta, gamma=gamma):
        yield kin


def integrate(system, m, u0, t_end, h, implicit, **scheme):
    for kin in steps(system, m, u0, t_end, h, implicit, **scheme):
        pass
    return kin


def energy(system, m, kin):
    u, v = kin.u, kin.v
    return 0.5 * v @ (m * v) + 0.5 * u @ (system.k_grain @ u) + 0.5 * u @ (system.springs * u)


def test_springs_add_no_step_limit():
    """At 0.95 of the explicit part's critical step 2/ω_max, with nodal springs up to 4·10⁴
    times stiffer (ω_c h up to 380), the energy stays bounded over 4000 steps: below 1.5 times
    its start (stability; the margin is the O((ωh)²) difference near the step limit between
    the energy and the modified energy the scheme conserves). The same springs integrated
    explicitly grow past 10⁶ times the start within 20 steps."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        m, k = random_system(rng)
        system = LinearSprings(k, rng.uniform(0.0, 1.0, m.size) * 4e4 * m)
        u0 = rng.normal(size=m.size)
        h = 0.95 * 2.0
        e0 = energy(system, m, Kinematics(0.0, u0, 0 * u0, 0 * u0, 0 * u0, u0))
        highest = max(energy(system, m, kin) for kin in steps(system, m, u0, 4000 * h, h, True))
        assert highest < 1.5 * e0
        with np.errstate(all="ignore"):
            blown = integrate(system, m, u0, 20 * h, h, False)
        assert not np.isfinite(energy(system, m, blown)) or energy(system, m, blown) > 1e6 * e0


class UnilateralSprings(LinearSprings):
    """Springs that push only when u < 0 (a node on a wall it may leave), under a constant
    force towards the wall."""

    def __init__(self, k_grain, springs, load):
        super().__init__(k_grain, springs)
        self.load = load

    def spring_force(self, u):
        return np.where(u < 0.0, -self.springs * u, 0.0)

    def residual(self, u, t, state):
        return self.k_grain @ u - self.spring_force(u) - self.load, u

    def solve(self, p, t, state, c, out=None, start=None, step=0.0):
        return np.where(p < 0.0, p / (1.0 + c * self.springs), p)   # exact: p < 0 ⇔ u < 0

    def force(self, state, out=None):
        return self.spring_force(state)

    def energy(self, m, kin):
        u, v = kin.u, kin.v
        return 0.5 * v @ (m * v) + 0.5 * u @ (self.k_grain @ u) + \
            0.5 * np.sum(np.where(u < 0.0, self.springs * u * u, 0.0)) - self.load @ u


@pytest.mark.parametrize("scheme, bounded", [({}, True), ({"beta": 0.25, "gamma": 0.5}, False)])
def test_a_node_leaving_and_touching_the_wall_stays_bounded(scheme, bounded):
    """Unilateral springs with ω_c h = 30 at 0.75 of the rest's critical step, pushed onto the
    wall and bouncing off it: with β_c = ½, γ_c = 1 the energy stays below its start plus the
    work the load can do (it dissipates the springs' oscillation); with the average
    acceleration (β_c = ¼, γ_c = ½), stable for springs that stay on, it grows past 10⁶ times
    its start."""
    rng = np.random.default_rng(11)
    m, k = random_system(rng, 4)
    h = 1.5
    system = UnilateralSprings(k, (30.0 / h) ** 2 * m, np.full(4, -0.01))
    u0 = 0.1 * rng.normal(size=4)
    e0 = system.energy(m, Kinematics(0.0, u0, 0 * u0, 0 * u0, 0 * u0, u0)) + 10.0
    with np.errstate(all="ignore"):
        try:
            highest = max(system.energy(m, kin) + 10.0
                          for kin in steps(system, m, u0, 3000 * h, h, True, **scheme))
        except Exception:      # the integrator stops on non-finite forces
            highest = np.inf
    assert (highest < 1.5 * e0) == bounded
    if not bounded:
        assert not highest < 1e6 * e0


@pytest.mark.parametrize("scheme, ratio", [({"beta": 0.25, "gamma": 0.5}, 4.0), ({}, 2.0)])
def test_order(scheme, ratio):
    """Errors at t = 5 against a run with a step 16 times smaller, for h = 1.5625e-3 and h/2:
    ratio 4 ± 20 % with γ_c = ½ (second order), 2 ± 20 % with the scheme's γ_c = 1 (first
    order in the springs' force; its dissipation of their own oscillation is what the error
    is), springs 100 and 50 times the explicit part's stiffness (ω_c h = 0.016 and 0.011)."""
    rng = np.random.default_rng(5)
    m, k = random_system(rng, 4)
    system = LinearSprings(k, np.array([100.0, 0.0, 50.0, 0.0]) * m)
    u0 = rng.normal(size=4)
    h = 1.5625e-3
    ref = integrate(system, m, u0, 5.0, h / 16, True, **scheme).u
    errors = [np.linalg.norm(integrate(system, m, u0, 5.0, step, True, **scheme).u - ref)
              for step in (h, h / 2)]
    assert errors[0] / errors[1] == pytest.approx(ratio, rel=0.2)


def test_flat_bottom_outlet_edge_node(monkeypatch):
    """The lab silo of scenes/dem_ci.toml (flat bottom, a wall node exactly at the outlet
    edge, springs ω_c h ≈ 8 at the grain's step): its edge node flipped between the bottom's
    force and none, and with the average-acceleration springs the energy grew to 14 times the
    work of gravity by 0.02 s. Now, to 0.005 s at 4.8 times the step of explicit springs: the
    numerical dissipation stays below 5 % of the work of gravity (the first-order springs
    damp their own oscillation; 2 % measured) and the largest wall pressure is within 3 % of
    the explicit springs' run (1 % measured)."""
    from bench import scene
    from fem import dynamic
    from fem.mesh import silo_mesh
    from fem.model import model_from_scene
    from fem.static import solve_static
    sc = scene.load("scenes/dem_ci.toml", ["analysis.integrator=explicit", "analysis.mass=lumped",
                                           "analysis.end_time=0.005",
                                           "analysis.output_times=[0.005]"])
    static = solve_static(sc)

    def run():
        model = model_from_scene(sc, silo_mesh(sc.silo, sc.fill, sc.mesh))
        return dynamic.run_discharge(sc, model, static.u, static.history[-1].trial)

    def largest_pressure(res):
        last = res.snapshots[-1]
        model = last.model
        return float(np.max(last.trial["forces"].normal_force / model.slave_area))

    implicit = run()
    monkeypatch.setattr(dynamic, "EXPLICIT_CONTACT", "explicit")
    explicit = run()
    assert implicit.stop_reason == explicit.stop_reason == "end_time"
    e = implicit.energy
    assert abs(e["numerical_dissipation"][-1]) < 0.05 * e["work_gravity"][-1]
    assert largest_pressure(implicit) == pytest.approx(largest_pressure(explicit), rel=0.03)
    assert implicit.stats["steps"] * 3 < explicit.stats["steps"]
