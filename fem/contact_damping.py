"""Viscous contact damping on the wall normal: a dashpot beside each node's penalty spring.

The penalty spring k_N = ε_N A of a wall node in contact (:mod:`fem.contact`) and the node's
mass m form an oscillator of frequency √(k_N/m) that the grain model does not damp; HHT-α's
numerical dissipation removes it at a step of ωΔt ≳ 1 but not at the small steps of a step
study, and central differences never do. Contact damping adds to each node in contact a
normal force opposing its normal velocity, 2B√(m k_N) times that velocity, B a fraction of
critical damping (ABAQUS Keywords Reference, *CONTACT DAMPING, DEFINITION = CRITICAL DAMPING
FRACTION: "used to damp oscillations when using penalty ... contact", constant while the
surfaces are in contact and zero otherwise; ABAQUS/Explicit applies B = 0.03 to penalty contact
by default). The wall is rigid and at rest, so the relative velocity is the node's.

Here f_d = c (n·v) n on each slave node with c = 2B√(m k_N), n the wall normal of its dominant
pair and m its row-sum (lumped) mass, on the nodes in contact at the start of the step (the
committed state), held through the step: f_d = C_w v is linear in v within a step, and
C_w = Σ c n nᵀ is symmetric positive semi-definite, so it only dissipates. Its work enters the
energy account with the mass-proportional damping's. It acts on the normal only (ABAQUS's
tangent fraction 0); p_n, the wall pressure of the outputs, is the penalty spring's.

Central differences take it with the wall springs, in their implicit part
(:mod:`fem.implicit_contact`): f_I = f_c(u_{n+1}) − C_w (u_{n+1} − u_n)/h, on the step's
backward difference, so that each node's update stays one 2 × 2 Newton and the dashpot needs no
step of its own. Taken explicitly on the mid-step velocity, beside springs whose √(k_N/m) the
step does not resolve, it diverged: with B = 0.2 an element of the reference discharge inverted
at 0.088 s (and with the dashpot's exact decay over a step, (m/h)(1 − e^{−c h/m}), as its
coefficient the energy balance gained 90 J by 0.06 s).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def critical_coefficient(fraction: float, mass: np.ndarray, stiffness: np.ndarray
                         ) -> np.ndarray:
    """c = 2B√(m k) of each node (ABAQUS *CONTACT DAMPING, critical damping fraction B)."""
    return 2.0 * fraction * np.sqrt(np.asarray(mass) * np.asarray(stiffness))


class WallDashpot:
    """C_w of a mesh's wall nodes (module docstring) for the contact damping ``fraction`` B,
    from the model's slave nodes, tributary areas and penalty and the ``mass`` (a lumped
    vector, or the consistent matrix whose row sums are the lumped mass)."""

    def __init__(self, model, mass, fraction: float):
        row = np.asarray(mass.sum(axis=1)).ravel() if sp.issparse(mass) else np.asarray(mass)
        self.dofs = model.slave_dofs
        self.coefficient = critical_coefficient(fraction, row[self.dofs[:, 0]],
                                                model.wall.penalty * model.slave_area)
        self.ndofs = row.size
        self._pattern = model._pattern

    def _active(self, state) -> tuple[np.ndarray, np.ndarray]:
        forces = state["forces"]
        return np.where(forces.active, self.coefficient, 0.0), forces.normal

    def blocks(self, state) -> np.ndarray:
        """c n nᵀ (ns, 2, 2) of each slave node in contact in ``state`` (0 for the others)."""
        c, n = self._active(state)
        return c[:, None, None] * n[:, :, None] * n[:, None, :]

    def added_to(self, k: sp.csr_matrix, factor: float, state) -> sp.csr_matrix:
        """k + factor · C_w of ``state`` (a tangent of the model's sparsity pattern, whose
        structure the node blocks keep: :meth:`fem.sparsity.SparsityPattern.add_node_blocks`)."""
        return self._pattern.add_node_blocks(k, self.dofs, factor * self.blocks(state))

    def force(self, state, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """C_w v, the dashpot forces (a dof vector, into ``out`` if given)."""
        c, n = self._active(state)
        f = np.empty(self.ndofs) if out is None else out
        f.fill(0.0)
        f[self.dofs] = (c * np.einsum("nk,nk->n", v[self.dofs], n))[:, None] * n
        return f
