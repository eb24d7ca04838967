"""Compiled element kernel: internal forces, tangent and law update in one loop over the elements.

The same equations as the vectorised numpy path of :class:`fem.model.GrainModel` (which stays
the reference; ``tests/test_kernels.py`` compares the two on random states to 1e-10), written
per element and quadrature point and compiled with numba:

- kinematics: F = I + Σ_a u_a G_a, the F-bar F̄ = θF with θ = (J̄/J)^{1/3}, Ḡ_a = θ(G_a + w_a F)
  and the F-bar tangent term (:mod:`fem.fbar`; de Souza Neto et al., IJSS 33 (1996) 3277);
- the Green–Lagrange strain, the Hencky strain H = ½ ln C with dh/de and T·d²h/de²
  (:mod:`fem.axisym`; Miehe, Apel & Lambrecht, CMAME 191 (2002) 5383);
- the Drucker–Prager return and its consistent tangent (:mod:`fem.drucker_prager`; de Souza
  Neto, Perić & Owen 2008, §8.3, Box 8.9), or linear elasticity (:mod:`fem.elastic`);
- f_e = Σ_q w_q Bᵀ S̄ and K_e = Σ_q w_q (Bᵀ C B + Ḡᵀ S̄ Ḡ) + the F-bar term (:mod:`fem.model`).

Voigt order (rr, zz, θθ, rz); strains carry the engineering shear, stresses and the law's
strain state the tensor component. The kernel is used for the laws of :mod:`fem.materials`
(Drucker–Prager and linear elastic partials); any other law runs the numpy path. numba is
imported on the first use, not with the package; ``SILOBENCH_FEM_KERNELS=numpy`` (or numba
missing) selects the numpy path everywhere (the benchmark's "before").
"""

from __future__ import annotations

import os
import threading
from functools import lru_cache, partial

import numpy as np

from fem.drucker_prager import APEX_STIFFNESS, cohesion, cone_slope, drucker_prager
from fem.elastic import linear_elastic, shear_bulk

ENVIRONMENT = "SILOBENCH_FEM_KERNELS"
"""Environment variable choosing the element kernels: ``numba`` (default) or ``numpy``."""

BACKENDS = ("numba", "numpy")

PARALLEL = threading.Lock()   # one caller at a time in a threaded loop: numba's fallback
#                               threading layer (workqueue) aborts on concurrent entry


def requested() -> str:
    """The backend ``SILOBENCH_FEM_KERNELS`` asks for (default ``numba``); ValueError naming the
    allowed ones for another value. Imports nothing (the scene check calls it)."""
    wanted = os.environ.get(ENVIRONMENT, "numba")
    if wanted not in BACKENDS:
        raise ValueError(f"{ENVIRONMENT} = {wanted!r}: allowed are {', '.join(BACKENDS)}")
    return wanted


def backend() -> str:
    """The element-kernel backend in use: ``numba`` if requested (the default) and importable."""
    return "numba" if requested() == "numba" and _compiled() is not None else "numpy"


def threads() -> int:
    """Threads of the compiled loops: numba's (``NUMBA_NUM_THREADS``, one in a sweep's worker
    processes), 1 on the numpy backend."""
    return _compiled().numba.get_num_threads() if backend() == "numba" else 1


def law_parameters(law, strain_measure: str):
    """The kernel's parameter vector for ``law`` (a partial of :func:`drucker_prager` or
    :func:`linear_elastic` from :mod:`fem.materials`), or None when the kernel does not cover
    it: (plastic, hencky, G, K, tan β, tan ψ, d, apex stiffness)."""
    if not isinstance(law, partial) or law.args:
        return None
    kw = dict(law.keywords)
    try:
        g, k = shear_bulk(kw.pop("young"), kw.pop("poisson"))
    except KeyError:
        return None
    hencky = strain_measure == "hencky"
    if law.func is linear_elastic and not kw:
        return np.array([0.0, hencky, g, k, 1.0, 0.0, 0.0, 0.0])
    if law.func is not drucker_prager or not set(kw) <= {"friction_angle", "dilation_angle",
                                                          "yield_stress", "match",
                                                          "apex_stiffness"}:
        return None
    phi = kw.get("friction_angle", 0.0)
    if not 0.0 < phi < 90.0:
        return None          # the numpy law raises its message
    match = kw.get("match", "non-associated")
    tan_beta = cone_slope(phi, match)
    tan_psi = cone_slope(kw.get("dilation_angle", 0.0), match)
    d = cohesion(tan_beta, kw.get("yield_stress", 10.0))
    return np.array([1.0, hencky, g, k, tan_beta, tan_psi, d,
                     kw.get("apex_stiffness", APEX_STIFFNESS)])


def gradient_layout(G: np.ndarray) -> np.ndarray:
    """G (nd, 3, 3, nel, nqp) as (nel, nqp, nd, 5): G_rr, G_rz, G_zr, G_zz, G_θθ."""
    return np.ascontiguousarray(np.stack(
        [G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1], G[:, 2, 2]], axis=-1
    ).transpose(1, 2, 0, 3))


class KernelKinematics:
    """What the callers of :meth:`fem.model.GrainModel.internal` read of the kinematics."""

    def __init__(self, Fbar: np.ndarray, jacobian: np.ndarray):
        self.Fbar, self.jacobian = Fbar, jacobian


def output_buffers(nel: int, nqp: int, nd: int) -> dict:
    """Output arrays of :func:`internal` for ``nel`` elements of ``nd`` dofs and ``nqp`` points,
    for a caller that reuses them (``out``): zeroed once, since the kernel writes the same
    entries at every call (the tensors' out-of-plane shear components stay 0). ``ue`` holds the
    element displacements (nel, nd) and ``f`` the assembled force (:func:`scatter`, the caller
    sizes it)."""
    tensors = {k: np.zeros((3, 3, nel, nqp)) for k in ("stress", "F", "strain", "plastic")}
    return dict(tensors, ue=np.zeros((nel, nd)), fe=np.zeros((nel, nd)),
                ke=np.zeros((1, nd, nd)), jacobian=np.zeros((nel, nqp)),
                eqps=np.zeros((nel, nqp)), mode=np.zeros((nel, nqp), np.int8))


@lru_cache(maxsize=8)
def _ones(nel: int, nqp: int) -> np.ndarray:
    ones = np.ones((nel, nqp))
    ones.flags.writeable = False
    return ones


def internal(layout, u_e, weight, volume, reference_jacobian, state, params, tangent,
             out: dict | None = None):
    """f_e (nd, nel), K_e (nel, nd, nd) or None, the law's new state, the kinematics and S̄,
    as :meth:`fem.model.GrainModel.internal` before assembly. ``layout`` is
    :func:`gradient_layout` of the active gradients, ``volume`` F-bar's volume weights (None:
    standard element), ``reference_jacobian`` J_ref (nel, nqp) or None. Without the tangent,
    ``out`` (:func:`output_buffers`) takes the outputs instead of new arrays."""
    compiled = _compiled()
    nel, nqp, nd, _ = layout.shape
    fbar = volume is not None
    vol = np.ascontiguousarray(volume if fbar else weight, float)
    jref = _ones(nel, nqp) if reference_jacobian is None else \
        np.ascontiguousarray(np.broadcast_to(reference_jacobian, (nel, nqp)), float)
    if out is None or tangent:
        out = output_buffers(nel, nqp, nd)
        if tangent:
            out["ke"] = np.zeros((nel, nd, nd))
    fe, ke, stress, Fbar = out["fe"], out["ke"], out["stress"], out["F"]
    strain, plastic, jac = out["strain"], out["plastic"], out["jacobian"]
    eqps, mode = out["eqps"], out["mode"]
    with PARALLEL:
        compiled.element_loop(threads(), layout,
                              np.ascontiguousarray(u_e.T), np.ascontiguousarray(weight, float),
                              vol, jref, state["plastic_strain"],
                              np.ascontiguousarray(state["eqps"], float), params, fbar, tangent,
                              fe, ke, stress, Fbar, jac, strain, plastic, eqps, mode)
    material = {"strain": strain, "plastic_strain": plastic, "eqps": eqps, "mode": mode}
    return fe.T, ke if tangent else None, material, KernelKinematics(Fbar, jac), stress


def scatter(fe: np.ndarray, dofs: np.ndarray, n: int, out: np.ndarray | None = None
            ) -> np.ndarray:
    """Σ of the element values fe (nd, nel) on their dofs (nd, nel): ``np.bincount`` of them
    (the reference, whose order of summation the compiled loop keeps: bit-identical), into
    ``out`` (n,) on the numba backend when it is given."""
    if out is None or backend() != "numba":
        return np.bincount(dofs.ravel(), fe.ravel(), n)
    _compiled().scatter(fe, dofs, out)
    return out


@lru_cache(maxsize=None)
def _compiled():
    """:mod:`fem.element_kernel` (numba compiles it on first use), or None without numba."""
    try:
        from fem import element_kernel
    except ImportError:
        return None
    return element_kernel
