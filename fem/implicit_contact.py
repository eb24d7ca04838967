"""The wall's penalty springs integrated implicitly inside the central-difference step.

An implicit–explicit partition by force (Hughes & Liu, "Implicit-explicit finite elements in
transient analysis: stability theory" and "…: implementation and numerical examples", J. Appl.
Mech. 45, 1978; Belytschko & Mullen, "Stability of explicit-implicit mesh partitions in time
integration", Int. J. Numer. Meth. Eng. 12, 1978): Newmark's method (Newmark 1959) with
β = 0, γ = ½ (central differences) for the grain's internal force and gravity and β_c, γ_c
for the contact force f_c,

    u_{n+1} = u_n + h v_n + ½ h² a_n + β_c h² (a_c,n+1 − a_c,n),
    v_{n+1} = v_n + ½ h (a_n + a_{n+1}) + (γ_c − ½) h (a_c,n+1 − a_c,n),    a_c = M⁻¹ f_c,

with the lumped mass M, so that the step is bounded by the grain alone (the penalty springs
bounded the central-difference step of the reference discharge to 2.4e-4 s, the grain to
5.5e-4 s). β_c = ½, γ_c = 1 (``CONTACT_BETA``, ``CONTACT_GAMMA``): the contact force is taken
at the end of the step, as backward Euler takes it, first order and dissipative for the
penalty springs' own oscillation. The non-dissipative average-acceleration choice
(β_c = ¼, γ_c = ½, second order) is stable for springs that stay linear, but a node that
touches and leaves the wall switches its spring on and off, and then the energy grows
without bound once ω_c h exceeds about 1 (measured in ``tests/test_implicit_contact.py``: a
unilateral spring at ω_c h = 30 blows up, with β_c = ½, γ_c = 1 it stays bounded; a node at
the outlet edge of a flat-bottomed lab silo did so within 0.02 s). Checked there too:
stability up to the grain's own critical step whatever the springs, and the order of each
choice.

The contact force of a slave node depends on that node's position alone (:mod:`fem.contact`:
node to rigid polyline), so the implicit part is one 2 × 2 equation per node,
u = p + c ⊙ f_c(u) with p the predictor and c = β_c h² M⁻¹, solved by Newton's method with the
contact law's tangent (the penalty and its Coulomb return are piecewise linear: once the active
set is right one step is exact). The pairs' discontinuous switches (which segments a node may
touch, and whether it has come round a free edge, :meth:`fem.contact.RigidWall.switches`) are
those of the predictor, held through the node's iterations, as a contact search at the start
of a step is: with them free, a node exactly at the outlet edge flips between the bottom's
force and none and the update has no root. The residual that follows evaluates the contact at
the updated position with its own search.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from fem.time_integration import StepFailure

CONTACT_BETA, CONTACT_GAMMA = 0.5, 1.0
"""β_c, γ_c of the contact force (module docstring): at the end of the step."""

CONTACT_ITERATIONS = 30
"""Newton iterations of the nodal contact update at most (a chosen bound: the active sets of the
reference discharge settle in a few)."""

CONTACT_TOLERANCE = 1e-10
"""The nodal update has converged when no node's residual exceeds this fraction of the wall
element size (a chosen value, orders below the penetration of a resting node, ~1e-4 of it)."""


class ContactUpdateError(StepFailure):
    """The nodal contact update did not converge."""


def implicit_contact_positions(evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                               p: np.ndarray, c: np.ndarray, tolerance: float,
                               iterations: int = CONTACT_ITERATIONS,
                               damp: np.ndarray | None = None, start: np.ndarray | None = None
                               ) -> tuple[np.ndarray, int, float]:
    """Displacements u (ns, 2) of the slave nodes with u = p + c ⊙ f(u), all nodes together:
    (u, Newton iterations, largest final residual in m); with ``damp`` D (ns, 2, 2) and
    ``start`` u_s (ns, 2), f(u) − D (u − u_s) in place of f(u) (a linear dashpot on the
    backward difference of the step, D = C_d/h).

    ``evaluate(u)`` returns the contact force f (ns, 2) and its stiffness K = −∂f/∂u
    (ns, 2, 2); ``c`` (ns, 2) is β_c h² over each dof's mass (0 for a fixed dof, which then
    keeps p). It stops when no node's residual exceeds ``tolerance`` (m), or after
    ``iterations``. The numpy reference of the compiled node-by-node loop
    (:meth:`fem.contact.RigidWall.implicit_positions`).
    """
    u = p.copy()
    eye = np.eye(2)
    for k in range(iterations + 1):
        force, stiffness = evaluate(u)
        if damp is not None:
            force = force - np.einsum("nij,nj->ni", damp, u - start)
            stiffness = stiffness + damp
        g = u - p - c * force
        worst = float(np.max(np.abs(g))) if g.size else 0.0
        if not worst > tolerance or k == iterations:   # converged, not finite, or the last
            return u, k, worst
        jac = eye + c[:, :, None] * stiffness
        u = u - np.linalg.solve(jac, g[:, :, None])[:, :, 0]
    return u, iterations, worst


class WallSprings:
    """The rigid wall's contact forces of a :class:`fem.dynamic.DischargeSystem` as the
    implicit part of central differences (:class:`fem.time_integration.ImplicitPart`)."""

    def __init__(self, system, dashpot=None):
        self.system = system
        self.dashpot = dashpot      # a fem.contact_damping.WallDashpot, or None
        self.damping = None if dashpot is None else dashpot.force
        n = system.model.slave_dofs.shape
        self._p, self._c, self._u = np.empty(n), np.empty(n), np.empty(n)   # slave dofs

    def solve(self, p: np.ndarray, t: float, state, c: np.ndarray,
              out: np.ndarray | None = None, start: np.ndarray | None = None,
              step: float = 0.0) -> np.ndarray:
        system = self.system
        model = system.model
        model.wall.set_part_scale("outlet", system.opening(t))
        dofs = model.slave_dofs
        tolerance = CONTACT_TOLERANCE * model.wall_element_size
        clip = dict(mode="clip")
        damp = u_start = None
        if self.dashpot is not None and start is not None and step > 0:
            damp, u_start = self.dashpot.blocks(state) / step, start[dofs]
        u_s, _, worst = model.wall.implicit_positions(
            model.slave_x0, np.take(p, dofs, out=self._p, **clip), model.slave_s0,
            model.commit(state)["contact"]["anchor"], model.slave_area,
            np.take(c, dofs, out=self._c, **clip), tolerance, CONTACT_ITERATIONS, out=self._u,
            damp=damp, start=u_start)
        if not worst <= tolerance:
            raise ContactUpdateError(
                f"the implicit contact update did not converge in {CONTACT_ITERATIONS} "
                f"iterations (largest nodal residual {worst:.3g} m, tolerance {tolerance:.3g} m)")
        if out is None:
            out = p.copy()
        elif out is not p:
            out[...] = p
        out[dofs] = u_s
        return out

    def force(self, state, out: np.ndarray | None = None) -> np.ndarray:
        return self.system.contact_force(state, out)
