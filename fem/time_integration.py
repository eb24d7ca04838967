"""Time integrators for M a + C v + R(u, t) = 0: implicit HHT-α and explicit central differences.

``R(u, t)`` is the static residual of the model (internal + contact − external forces), so a
static solver's callback drives the dynamics unchanged; ``C = damping · M`` is optional
mass-proportional damping, to which HHT-α adds a ``dashpot``'s C_d(state) if given (the wall's
contact damping, :class:`fem.contact_damping.WallDashpot`: ``force(state, v)`` = C_d v, and
``added_to(K, c, state)`` = K + c C_d in K's structure for the iteration matrix), taken at the state a step starts from and held through the
step (its work is trapezoidal in the damping forces of the equations at t_n and t_n+1, each
with its own step's C_d: the trapezoidal rule's energy identity at α = 0), and central
differences an implicit part's (:class:`ImplicitPart`). Both integrators are generators:
they yield a :class:`Kinematics` (the accepted state) and a :class:`StepInfo` after every accepted step, and the caller decides
what to write and when to stop. Path-dependent state at quadrature points is an opaque object
passed in and out of the callbacks and replaced only when a step is accepted.

- HHT-α: Hilber, Hughes & Taylor, *Earthq. Eng. Struct. Dyn.* 5 (1977) 283–292, eqs (5)–(7):
  M a_{n+1} + (1+α)(R_{n+1} + C v_{n+1}) − α (R_n + C v_n) = 0 with Newmark's updates,
  α ∈ [−1/3, 0], β = (1−α)²/4, γ = 1/2 − α (unconditionally stable, second order). Each step is
  solved by Newton's method with a backtracking line search (contact-impact); a trial the
  model cannot evaluate (an inverted element, :class:`StepFailure`) or with a non-finite
  residual or tangent is halved, as in the static Newton, so no NaN reaches the iteration
  matrix; the step is cut back on non-convergence and, optionally, adapted from the local error estimate of Zienkiewicz & Xie,
  *Earthq. Eng. Struct. Dyn.* 20 (1991) 871–887, eq. (11): e = Δt² (β − 1/6)(a_{n+1} − a_n).
- Central differences with a lumped mass: Belytschko, Liu & Moran, *Nonlinear Finite Elements
  for Continua and Structures* (2000), Box 6.1 (velocity form, variable step). The step is held
  below the critical step of :func:`critical_time_step` at every step. Optionally a part of R
  whose forces act on each node alone (the wall's penalty springs) is integrated implicitly
  with Newmark's β_c and γ_c (:mod:`fem.implicit_contact`), and the step is then bounded by
  the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Protocol, Sequence

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

ROUND_OFF = 64 * np.finfo(float).eps  # a Newton correction this small relative to u is converged
LINE_SEARCH_FLOOR = 1e3  # no line search once ‖G‖ < this × tolerance (quadratic regime; below
#                          it the residual norm is not monotone at round-off), and the HHT-α
#                          trial is evaluated without its tangent, the next iterate being
#                          expected to converge (the tangent follows where it does not)
INADMISSIBLE_HALVINGS = 8  # halvings of a Newton correction whose trial inverts an element or
#                           is not finite (static and dynamic Newton)
BANDED_MAX_FRACTION = 0.1  # OrderedFactor: a band LU when the ordered half-bandwidth is at most this
#                           fraction of the order (a parameter, not from a source: a narrow band)
BANDED_MAX_BYTES = 256e6  # … and the band storage at most this (a memory bound, not from a source)
PATTERN_CACHE = 4  # sparsity patterns per matrix size, and sizes, whose ordering OrderedFactor
#                    keeps (a sweep over many meshes does not grow the cache)

# ---------------------------------------------------------------------------------------------
# problem definition


class DynamicSystem(Protocol):
    """What the integrators need from a model (all vectors of length ``n_dofs``)."""

    fixed: np.ndarray  # indices of dofs held at zero displacement

    def residual_and_tangent(self, u: np.ndarray, t: float, state: Any
                             ) -> tuple[np.ndarray, sp.spmatrix, Any]:
        """Static residual R(u, t), its tangent dR/du, and the trial state at u."""

    def residual(self, u: np.ndarray, t: float, state: Any) -> tuple[np.ndarray, Any]:
        """Static residual R(u, t) and the trial state at u (no tangent)."""

    # optional: residual_reusing(u, t, state), the same into arrays of the system's own that it
    # reuses every second call (central differences keep the accepted state and the one
    # before it, no older one; :func:`central_difference_steps` uses it where it exists)


class ImplicitPart(Protocol):
    """Forces of R that act on each node alone, integrated implicitly by central differences
    (:func:`central_difference_steps`)."""

    def solve(self, p: np.ndarray, t: float, state: Any, c: np.ndarray,
              out: np.ndarray | None = None, start: np.ndarray | None = None,
              step: float = 0.0) -> np.ndarray:
        """u = p + c ⊙ (f(u) − C_d (u − start)/step) at time t from the committed ``state``
        (dof vectors; C_d the part's dashpot at ``state``, none: f(u) alone): ``out`` (which
        may be ``p``) written and returned, or a new array (the integrator copies it)."""

    def force(self, state: Any, out: np.ndarray | None = None) -> np.ndarray:
        """f of an evaluated (trial) state as a dof vector, into ``out`` as for :meth:`solve`."""

    #: ``damping(state, v, out=None)``, C_d v of the part's dashpot at ``state`` (into ``out``),
    #: or None for a part without a dashpot.
    damping: Callable[..., np.ndarray] | None


class StepFailure(ArithmeticError):
    """Raised by a model when it cannot evaluate a trial state (e.g. an inverted element);
    the integrator then cuts the step back."""


class IntegrationError(RuntimeError):
    """The integrator gave up; the message names the time, the step and the cause.
    ``last`` is the last accepted :class:`Kinematics`."""

    def __init__(self, message: str, last: "Kinematics"):
        super().__init__(message)
        self.last = last


@dataclass(frozen=True)
class Kinematics:
    """An accepted state at time ``t``: displacement, velocity, acceleration, the static residual
    R(u, t), the quadrature-point state, and the cumulative work of R and of the damping."""

    t: float
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    residual: np.ndarray
    state: Any
    work_residual: float = 0.0  # ∫ R · du (trapezoidal)
    work_damping: float = 0.0   # ∫ C v · du, dissipated by the damping
    damping_force: np.ndarray | None = None  # C v in the equation of motion at t, with a
    #                                          dashpot's C_d as formed there (None: c M v)

    def kinetic_energy(self, mass, scratch: np.ndarray | None = None) -> float:
        """½ vᵀ M v with M a sparse matrix or a lumped vector (M v into ``scratch`` if given,
        for a lumped M)."""
        mv = np.multiply(mass, self.v, out=scratch) if np.ndim(mass) == 1 else mass @ self.v
        return 0.5 * float(self.v @ mv)


@dataclass(frozen=True)
class StepInfo:
    """What one accepted step cost and how accurate it was."""

    t: float
    dt: float
    iterations: int = 1       # Newton iterations (1 residual evaluation for explicit)
    cutbacks: int = 0         # failed attempts before this step was accepted
    rejected: int = 0         # steps rejected by the error estimate
    error: float = float("nan")   # relative local error estimate (adaptive HHT)
    residual: float = float("nan")  # final relative residual norm


@dataclass(frozen=True)
class HHTParameters:
    """α ∈ [−1/3, 0] and Newmark's β = (1−α)²/4, γ = 1/2 − α (HHT 1977, eq. (7))."""

    alpha: float
    beta: float
    gamma: float

    @classmethod
    def from_alpha(cls, alpha: float) -> "HHTParameters":
        if not -1.0 / 3.0 - 1e-12 <= alpha <= 0.0:
            raise ValueError(f"HHT alpha = {alpha:g} is outside [-1/3, 0]")
        return cls(alpha, (1.0 - alpha) ** 2 / 4.0, 0.5 - alpha)


@dataclass(frozen=True)
class StepControl:
    """Step-size and Newton control of the implicit integrator.

    ``dt`` is the nominal step (the initial one when adaptive). Adaptive control keeps the
    Zienkiewicz–Xie estimate ‖e‖ / max(‖u − u_start‖, displacement_floor) near
    ``error_tolerance``; the new step is Δt (safety · tol/η)^{1/3}, clipped to
    [shrink_limit, growth_limit] Δt and to [dt_min, dt_max]. A Newton failure halves the step
    up to ``max_cutbacks`` times in a row before :class:`IntegrationError`.
    """

    dt: float
    adaptive: bool = False
    dt_min: float = 0.0            # 0 → dt / 2**max_cutbacks
    dt_max: float = math.inf
    error_tolerance: float = 1e-3
    displacement_floor: float = 1e-6   # m; keeps the relative error finite at the start
    reject_factor: float = 2.0     # a step is rejected when η > reject_factor · tolerance
    safety: float = 0.9
    growth_limit: float = 2.0
    shrink_limit: float = 0.25
    tolerance: float = 1e-8        # Newton: ‖G‖ ≤ tolerance · reference force
    max_iterations: int = 30
    max_cutbacks: int = 6
    line_search: int = 4           # backtracking halvings of the Newton update

    @property
    def smallest_step(self) -> float:
        return self.dt_min if self.dt_min > 0 else self.dt / 2 ** self.max_cutbacks


class OrderedFactor:
    """LU factors of a sparse matrix under a reverse Cuthill–McKee ordering (George & Liu,
    *Computer Solution of Large Sparse Positive Definite Systems*, 1981, §4.3; rooted at the
    far end of the mesh where that narrows the band, :func:`fem.band_ordering.band_ordering`),
    computed once per sparsity pattern and cached. ``solve(b)`` solves A x = b.

    scipy cannot reuse a symbolic factorisation; what it allows is to skip the fill-reducing
    ordering: the permuted pattern and the map of its entries into the original data array are
    built on the first matrix of a pattern, and every later matrix with the same pattern is
    permuted by one gather. The ordered matrix is then factorised

    - as a band matrix by LAPACK's ``dgbtrf`` (LU with partial pivoting; Anderson et al.,
      *LAPACK Users' Guide*, 3rd ed., 1999, §2.4.2 and §5.3.2) when its RCM half-bandwidth is at
      most ``BANDED_MAX_FRACTION`` of its order and the band storage at most
      ``BANDED_MAX_BYTES``: the structured silo meshes keep a narrow band, where this is 2–3
      times faster than SuperLU on the same ordering (``bench/benchmarks/speed`` measures it);
    - else by SuperLU (``scipy.sparse.linalg.splu``) in the natural order of the permuted
      matrix, which on the banded FE matrices halves the factorisation time of COLAMD.

    The solution is the same to round-off either way.
    """

    _patterns: dict = {}   # (n, nnz) -> [(indptr, indices, perm, map, permuted indptr, indices,
    #                                       band (kl, rows, cols) or None)]

    def __init__(self, A):
        A = sp.csc_matrix(A)
        A.sum_duplicates()
        entry = self._pattern(A)
        perm, gather, indptr, indices, band = entry[2:]
        self.perm = perm
        if band is not None:
            kl, rows, cols = band
            ab = np.zeros((3 * kl + 1, A.shape[0]))
            ab[rows, cols] = A.data[gather]
            self.band, self.pivots, info = _lapack().dgbtrf(ab, kl, kl, overwrite_ab=True)
            if info > 0:
                raise RuntimeError("Factor is exactly singular")
            self.kl = kl
            return
        self.band = None
        permuted = sp.csc_matrix((A.data[gather], indices, indptr), shape=A.shape)
        self.lu = spla.splu(permuted, permc_spec="NATURAL")

    @classmethod
    def _pattern(cls, A):
        key = (A.shape[0], A.nnz)
        for entry in cls._patterns.get(key, []):
            if np.array_equal(entry[0], A.indptr) and np.array_equal(entry[1], A.indices):
                return entry
        from fem.band_ordering import band_ordering
        n = A.shape[0]
        pattern = sp.csc_matrix((np.ones(A.nnz), A.indices, A.indptr), shape=A.shape)
        perm = band_ordering((pattern + pattern.T).tocsr())
        label = sp.csc_matrix((np.arange(1, A.nnz + 1, dtype=float), A.indices, A.indptr),
                              shape=A.shape)[perm][:, perm].tocsc()
        label.sort_indices()
        cols = np.repeat(np.arange(n), np.diff(label.indptr))
        kl = int(np.max(np.abs(label.indices - cols), initial=0))
        band = None
        if kl <= BANDED_MAX_FRACTION * n and (3 * kl + 1) * n * 8 <= BANDED_MAX_BYTES:
            band = (kl, 2 * kl + label.indices - cols, cols)
        entry = (A.indptr.copy(), A.indices.copy(), perm, label.data.astype(np.int64) - 1,
                 label.indptr, label.indices, band)
        cls._patterns.setdefault(key, []).append(entry)
        if len(cls._patterns[key]) > PATTERN_CACHE:
            cls._patterns[key].pop(0)
        while len(cls._patterns) > PATTERN_CACHE:   # oldest sizes first (dicts keep order)
            cls._patterns.pop(next(iter(cls._patterns)))
        return entry

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = np.empty_like(b, dtype=float)
        rhs = np.ascontiguousarray(b[self.perm], dtype=float)
        if self.band is None:
            x[self.perm] = self.lu.solve(rhs)
        else:
            x[self.perm] = _lapack().dgbtrs(self.band, self.kl, self.kl, rhs, self.pivots)[0]
        return x


def _lapack():
    from scipy.linalg import lapack
    return lapack


def _free_mask(n: int, fixed) -> np.ndarray:
    free = np.ones(n, bool)
    free[np.asarray(fixed, int)] = False
    return free


def initial_kinematics(system: DynamicSystem, mass, u0: np.ndarray, state0: Any, t0: float = 0.0,
                       v0: np.ndarray | None = None, damping: float = 0.0,
                       dashpot=None) -> Kinematics:
    """The starting state: R(u0, t0), the state evaluated there from ``state0``, and the
    acceleration that satisfies M a0 = −R0 − C v0 (C with the ``dashpot``'s C_d there)."""
    u0 = np.asarray(u0, float)
    v0 = np.zeros_like(u0) if v0 is None else np.asarray(v0, float)
    r0, trial0 = system.residual(u0, t0, state0)
    free = _free_mask(u0.size, system.fixed)
    a0 = np.zeros_like(u0)
    cv = damping * apply_mass(mass, v0)
    if dashpot is not None:
        cv = cv + dashpot.force(trial0, v0)
    rhs = -(r0 + cv)[free]
    if np.ndim(mass) == 1:
        a0[free] = rhs / mass[free]
    else:
        a0[free] = OrderedFactor(sp.csc_matrix(mass)[free][:, free]).solve(rhs)
    return Kinematics(t0, u0, v0, a0, r0, trial0,
                      damping_force=None if dashpot is None else cv)


def apply_mass(mass, x):
    """M x for a lumped (vector) or a consistent (sparse matrix) mass."""
    return mass * x if np.ndim(mass) == 1 else mass @ x


def mass_matrix(mass):
    """The mass as a sparse matrix (a lumped vector on the diagonal)."""
    return sp.diags(mass) if np.ndim(mass) == 1 else mass


def _step_targets(t: float, t_end: float, stops: Sequence[float]) -> float:
    """The next time the integrator must land on exactly."""
    later = [s for s in stops if s > t * (1 + 1e-12) + 1e-15 and s < t_end]
    return min(later) if later else t_end


def _clip_to_target(t: float, dt: float, target: float) -> float:
    """A step ≤ dt that lands on the target time without leaving a sliver: within two steps
    of the target, the remaining interval is split into equal steps."""
    gap = target - t
    if gap >= 2.0 * dt:
        return dt
    return gap / math.ceil(gap / dt * (1.0 - 1e-9))


# ---------------------------------------------------------------------------------------------
# HHT-α


@dataclass
class _Attempt:
    ok: bool
    kin: Kinematics | None = None
    iterations: int = 0
    residual: float = float("nan")
    reason: str = ""


class IterationMatrix:
    """The free-dof block of c_m M + c_k K in CSC form (M None: of c_k K), for a tangent K
    whose CSR structure stays the same between evaluations (the model's fixed sparsity
    pattern, :class:`fem.sparsity.SparsityPattern`): the structure of the sum and the positions
    of M's and K's entries in it are built once per (M, structure of K, free set), recognised
    as :class:`OrderedFactor` recognises a pattern (by its index arrays), so each iteration is
    a gather and an add instead of scipy's sum, conversion and two slicings; a new M of the
    same structure (the mass rebuilt when elements pass the outlet) only replaces the mass
    part. A K that is not canonical CSR takes scipy's path; the matrix is the same either way.
    ``free`` is a boolean mask or sorted indices."""

    def __init__(self):
        self._key = None

    def __call__(self, mass, k, c_m: float, c_k: float, free: np.ndarray):
        if free.dtype != bool:
            mask = np.zeros(k.shape[0], bool)
            mask[free] = True
            free = mask
        if not (sp.isspmatrix_csr(k) and k.has_canonical_format):
            total = c_k * k if mass is None else c_m * mass_matrix(mass) + c_k * k
            return sp.csc_matrix(total)[free][:, free]
        if self._key is None or not all(np.array_equal(a, b) for a, b in
                                        zip(self._key[1:], (k.indptr, k.indices, free))):
            self._build(mass, k, free)
            self._key = (mass, k.indptr.copy(), k.indices.copy(), free.copy())
        elif self._key[0] is not mass:
            if not self._same_mass_structure(mass):
                self._build(mass, k, free)
            self._key = (mass,) + self._key[1:]
        data = c_m * self._mass_part
        data[self._k_pos] += c_k * k.data[self._k_sel]
        return sp.csc_matrix((data, self._indices, self._indptr), shape=(self._n,) * 2)

    def _build(self, mass, k, free):
        new = np.cumsum(free) - 1                  # free dof -> its row in the free block
        n = int(free.sum())

        def keys(mat):                             # column-major keys of the free entries
            mat = sp.csr_matrix(mat)
            rows = np.repeat(np.arange(mat.shape[0]), np.diff(mat.indptr))
            sel = free[rows] & free[mat.indices]
            return sel, new[mat.indices[sel]].astype(np.int64) * n + new[rows[sel]], mat
        self._k_sel, k_keys, _ = keys(k)
        self._mass_structure = None
        if mass is None:
            union = np.unique(k_keys)
            self._mass_part = np.zeros(union.size)
        else:
            m_sel, m_keys, m = keys(mass_matrix(mass))
            union = np.union1d(m_keys, k_keys)
            m_pos = np.searchsorted(union, m_keys)
            self._mass_part = np.bincount(m_pos, m.data[m_sel], union.size)
            self._mass_structure = (m.indptr.copy(), m.indices.copy(), m_sel, m_pos)
        self._k_pos = np.searchsorted(union, k_keys)
        self._indices = (union % n).astype(np.int32)
        self._indptr = np.searchsorted(union // n, np.arange(n + 1)).astype(np.int32)
        self._n = n

    def _same_mass_structure(self, mass) -> bool:
        """Whether ``mass`` (as CSR) has the structure the sum was built with; if so, its
        values replace the mass part (a mass rebuilt with other densities on the same mesh)."""
        if self._mass_structure is None or mass is None:
            return False
        indptr, indices, m_sel, m_pos = self._mass_structure
        m = sp.csr_matrix(mass_matrix(mass))
        if not (np.array_equal(m.indptr, indptr) and np.array_equal(m.indices, indices)):
            return False
        self._mass_part = np.bincount(m_pos, m.data[m_sel], self._mass_part.size)
        return True


def _hht_attempt(system: DynamicSystem, mass, prev: Kinematics, dt: float, p: HHTParameters,
                 ctl: StepControl, damping: float, free: np.ndarray,
                 reference_force: float, matrix: IterationMatrix, dashpot=None) -> _Attempt:
    """One HHT-α step of size ``dt`` by Newton's method (HHT 1977, eqs (5)–(6)); ``matrix``
    assembles the iteration matrix (kept across the steps of :func:`hht_steps`); the
    ``dashpot``'s C_d of the step's start adds to C."""
    a_, b_, g_ = p.alpha, p.beta, p.gamma
    t1 = prev.t + dt
    un, vn, an = prev.u, prev.v, prev.a
    base = un + dt * vn + dt * dt * (0.5 - b_) * an        # u_{n+1} = base + β Δt² a_{n+1}
    def damping_force(v):
        f = damping * apply_mass(mass, v)
        return f if dashpot is None else f + dashpot.force(prev.state, v)
    old = -a_ * (prev.residual + damping_force(vn))

    def kin_of(u):
        a = (u - base) / (b_ * dt * dt)
        v = vn + dt * ((1.0 - g_) * an + g_ * a)
        return a, v

    def dynamic_residual(u, r):
        a, v = kin_of(u)
        g = apply_mass(mass, a) + (1.0 + a_) * (r + damping_force(v)) + old
        return g, a, v

    def evaluate(u_try, tangent):
        if tangent:
            r_try, k_try, trial_try = system.residual_and_tangent(u_try, t1, prev.state)
        else:
            (r_try, trial_try), k_try = system.residual(u_try, t1, prev.state), None
        g_try, a_try, v_try = dynamic_residual(u_try, r_try)
        return (u_try, r_try, k_try, trial_try, g_try, a_try, v_try,
                np.linalg.norm(g_try[free]) / scale)

    why = []  # the last reason a trial was inadmissible

    def admissible(u_try, tangent=True):
        """evaluate(u_try), or None where the model cannot (an element inverts) or the
        residual or the tangent (if evaluated) is not finite."""
        try:
            ev = evaluate(u_try, tangent)
        except StepFailure as exc:
            why.append(str(exc))
            return None
        k_try = ev[2]
        if np.isfinite(ev[-1]) and (k_try is None or np.all(
                np.isfinite(k_try.data if sp.issparse(k_try) else k_try))):
            return ev
        why.append("non-finite residual or tangent")
        return None

    def admissible_update(u0, du, tangent=True):
        """The first admissible u0 + 2^-j du, j = 0 … INADMISSIBLE_HALVINGS (a trial that
        inverts an element is halved, as in the static Newton), and its step length."""
        step = 1.0
        for _ in range(INADMISSIBLE_HALVINGS + 1):
            ev = admissible(u0 + step * du, tangent)
            if ev is not None:
                return ev, step
            step *= 0.5
        return None, 0.0

    predictor = base + b_ * dt * dt * an                   # a_{n+1} = a_n
    predictor[~free] = un[~free]
    scale = max(reference_force, 1e-300)
    c_mass = 1.0 / (b_ * dt * dt) + (1.0 + a_) * damping * g_ / (b_ * dt)
    try:
        start, _ = admissible_update(un, predictor - un)   # halved towards u_n if inadmissible
        if start is None:
            return _Attempt(False, reason=f"{why[-1]} (predictor, also at 2^-"
                                          f"{INADMISSIBLE_HALVINGS} of it)")
        u, r, k, trial, g, a, v, norm = start
        for it in range(1, ctl.max_iterations + 1):
            if norm <= ctl.tolerance:
                break
            k_d = k if dashpot is None else dashpot.added_to(k, g_ / (b_ * dt), prev.state)
            jac = matrix(mass, k_d, c_mass, 1.0 + a_, free)
            du = np.zeros_like(u)
            try:
                du[free] = -OrderedFactor(jac).solve(g[free])
            except RuntimeError:  # SuperLU: exactly singular
                return _Attempt(False, iterations=it, reason="singular iteration matrix")
            if not np.all(np.isfinite(du)):
                return _Attempt(False, iterations=it, reason="singular iteration matrix")
            if np.linalg.norm(du[free]) <= ROUND_OFF * np.linalg.norm(u[free]):
                break  # the correction is at round-off: G cannot fall further
            quadratic = norm <= LINE_SEARCH_FLOOR * ctl.tolerance
            full, step = admissible_update(u, du, tangent=not quadratic)  # (the next iterate
            if full is None:                                 # is then expected to converge)
                return _Attempt(False, iterations=it, residual=norm,
                                reason=f"{why[-1]} (Newton iteration {it}, also at 2^-"
                                       f"{INADMISSIBLE_HALVINGS} of the correction)")
            best = full
            searches = ctl.line_search if norm > LINE_SEARCH_FLOOR * ctl.tolerance else 0
            for _ in range(searches):
                if best[-1] < norm:
                    break
                step *= 0.5
                cand = admissible(u + step * du)
                if cand is not None and cand[-1] < best[-1]:
                    best = cand
            if not best[-1] < norm:
                best = full  # no descent found: keep the longest admissible update
            u, r, k, trial, g, a, v, norm = best
            if norm > 1e6:
                return _Attempt(False, iterations=it, residual=norm, reason="Newton diverged")
            if k is None and norm > ctl.tolerance:   # not converged after all: the tangent
                ev = admissible(u)                   # at the same state
                if ev is None:
                    return _Attempt(False, iterations=it, residual=norm,
                                    reason=f"{why[-1]} (tangent at Newton iteration {it})")
                k = ev[2]
        else:
            if not norm <= ctl.tolerance:  # the last correction was not checked by the loop
                return _Attempt(False, iterations=ctl.max_iterations, residual=norm,
                                reason=f"no convergence in {ctl.max_iterations} Newton "
                                       f"iterations (relative residual {norm:.2e})")
            it = ctl.max_iterations + 1
        du_e = u - un
        work = prev.work_residual + 0.5 * float((prev.residual + r) @ du_e)
        if dashpot is None:
            kin = Kinematics(t1, u, v, a, r, trial, work,
                             prev.work_damping + float(damping_force(0.5 * (v + vn)) @ du_e))
        else:  # trapezoidal in the forces of the equations at t_n and t_n+1 (C_d may change)
            f1 = damping_force(v)
            f0 = damping_force(vn) if prev.damping_force is None else prev.damping_force
            kin = Kinematics(t1, u, v, a, r, trial, work,
                             prev.work_damping + 0.5 * float((f0 + f1) @ du_e), f1)
        return _Attempt(True, kin, it - 1, norm)
    except StepFailure as exc:  # raised by a model outside the guarded evaluations
        return _Attempt(False, reason=str(exc))


def _zx_error(p: HHTParameters, dt: float, prev: Kinematics, new: Kinematics,
              start_u: np.ndarray, floor: float, free: np.ndarray) -> float:
    """Relative local error, Zienkiewicz & Xie (1991) eq. (11)."""
    e = dt * dt * (p.beta - 1.0 / 6.0) * (new.a - prev.a)
    ref = max(np.linalg.norm((new.u - start_u)[free]), floor)
    return float(np.linalg.norm(e[free]) / ref)


def hht_steps(system: DynamicSystem, mass, start: Kinematics, t_end: float, *,
              alpha: float = -0.2, control: StepControl, reference_force: float,
              damping: float = 0.0, stop_times: Sequence[float] = (),
              matrix: IterationMatrix | None = None, dashpot=None
              ) -> Iterator[tuple[Kinematics, StepInfo]]:
    """Integrate from ``start`` to ``t_end`` with HHT-α, landing exactly on ``stop_times``.

    ``mass`` is a sparse matrix (consistent) or a vector (lumped); ``reference_force`` scales
    the Newton tolerance (e.g. ‖f_gravity‖). Raises :class:`IntegrationError` when a step fails
    ``control.max_cutbacks`` times in a row or would fall below ``control.smallest_step``.
    ``matrix`` keeps the iteration matrix's structure across calls (a restart on the same
    mesh); default a new one. ``dashpot``: the module docstring's C_d.
    """
    p = HHTParameters.from_alpha(alpha)
    free = _free_mask(start.u.size, system.fixed)
    prev, dt = start, control.dt
    nominal = control.dt
    matrix = IterationMatrix() if matrix is None else matrix
    while prev.t < t_end * (1 - 1e-12):
        target = _step_targets(prev.t, t_end, stop_times)
        cutbacks = rejected = iterations = 0
        while True:
            h = _clip_to_target(prev.t, dt, target)
            att = _hht_attempt(system, mass, prev, h, p, control, damping, free, reference_force,
                               matrix, dashpot)
            iterations += att.iterations
            if not att.ok:
                cutbacks += 1
                dt = 0.5 * h
                if cutbacks > control.max_cutbacks or dt < control.smallest_step * (1 - 1e-9):
                    raise IntegrationError(
                        f"HHT-α gave up at t = {prev.t:.6g} s: {att.reason}; the step was cut "
                        f"back {cutbacks - 1} times to {h:.3g} s", prev)
                continue
            err = float("nan")
            if control.adaptive:
                err = _zx_error(p, h, prev, att.kin, start.u, control.displacement_floor, free)
                ratio = control.safety * (control.error_tolerance / max(err, 1e-300)) ** (1 / 3)
                proposal = h * min(control.growth_limit, max(control.shrink_limit, ratio))
                proposal = min(max(proposal, control.smallest_step), control.dt_max)
                if err > control.reject_factor * control.error_tolerance and \
                        h > control.smallest_step * (1 + 1e-9):
                    rejected += 1
                    dt = proposal
                    continue
                dt = proposal
            else:
                dt = min(2.0 * dt, nominal)  # recover the nominal step after a cut-back
            break
        prev = att.kin
        yield prev, StepInfo(prev.t, h, iterations, cutbacks, rejected, err, att.residual)


# ---------------------------------------------------------------------------------------------
# explicit central differences


def quad_characteristic_length(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Characteristic length of each bilinear quad, L_e = A_e / max(diagonal length).

    For a 1-D bar of lumped linear elements ω_max = 2c/h exactly (Hughes 1987, §9.1.4), so
    Δt_crit = L/c with L = h; A_e / max diagonal is h/√2 for a square (the usual 2-D
    reduction) and tends to the small side of a flat rectangle. That it bounds the largest
    eigenvalue of the assembled axisymmetric lumped-mass system (hoop term included, axis
    held) is checked against eigenvalues in ``tests/test_dynamics_stable_step.py``.
    """
    p = x[:, cells]                                   # (2, 4, nel)
    d13 = p[:, 2] - p[:, 0]
    d24 = p[:, 3] - p[:, 1]
    area = 0.5 * np.abs(d13[0] * d24[1] - d13[1] * d24[0])
    diag = np.maximum(np.hypot(*d13), np.hypot(*d24))
    return area / diag


def smallest_characteristic_length(x: np.ndarray, cells: np.ndarray) -> float:
    """min of :func:`quad_characteristic_length`: by the compiled loop of
    :mod:`fem.mesh_quality_kernel` on the numba backend (the same operations, no array
    allocated), else by the numpy function."""
    from fem import kernels
    if kernels.backend() != "numba":
        return float(np.min(quad_characteristic_length(x, cells)))
    from fem.mesh_quality_kernel import smallest_characteristic_length as compiled
    return float(compiled(np.ascontiguousarray(x, float), np.ascontiguousarray(cells)))


def critical_time_step(x: np.ndarray, cells: np.ndarray, wave_speed: float,
                       node_mass: np.ndarray | None = None,
                       node_stiffness: np.ndarray | None = None) -> float:
    """Critical step of central differences with a lumped mass, Δt_crit = 2/ω_max.

    The solid's bound is ω_s = 2 c / min L_e (c = √(M/ρ) the P-wave speed, M the P-wave modulus;
    :func:`quad_characteristic_length`); contact penalty springs k_i on nodes of mass m_i add
    ω_c² = max k_i / m_i (Weyl's inequality: ω_max² ≤ ω_s² + ω_c²).
    """
    omega_s = 2.0 * wave_speed / smallest_characteristic_length(x, cells)
    omega_c2 = 0.0
    if node_stiffness is not None and np.any(node_stiffness > 0):
        k = np.asarray(node_stiffness, float)
        on = k > 0
        omega_c2 = float(np.max(k[on] / node_mass[on]))
    return 2.0 / math.sqrt(omega_s ** 2 + omega_c2)


def _step_note(h: float, critical: float) -> str:
    """The step against the critical step, naming an unstable step as the likely cause."""
    ratio = h / critical
    note = f"step {h:.3g} s = {ratio:.2f} × the critical step {critical:.3g} s"
    return note + ("; a step above the critical step is unstable" if ratio > 1.0 else "")


def _into(out: np.ndarray, value: np.ndarray) -> np.ndarray:
    """``out`` holding ``value`` (an implementation that wrote into ``out`` returned it)."""
    if value is not out:
        np.copyto(out, value)
    return out


def central_difference_steps(system: DynamicSystem, mass: np.ndarray, start: Kinematics,
                             t_end: float, *, dt: float,
                             critical_step: Callable[[Kinematics], float],
                             safety: float = 0.8, damping: float = 0.0,
                             stop_times: Sequence[float] = (), check_every: int = 1,
                             implicit: ImplicitPart | None = None, beta: float = 0.5,
                             gamma: float = 1.0, reuse_arrays: bool = False
                             ) -> Iterator[tuple[Kinematics, StepInfo]]:
    """Integrate with central differences and a lumped mass (BLM 2000, Box 6.1).

    The step is min(dt, safety · critical_step(state)), re-evaluated every ``check_every``
    steps on the current state, so the user's ``dt`` is a ceiling and stability is enforced.
    Mass-proportional damping uses the mid-step velocity. With ``implicit`` its forces f_I
    enter with Newmark's ``beta`` and ``gamma`` (:mod:`fem.implicit_contact`), a_I = M⁻¹ f_I,
    its dashpot's (if any) with them: f_I − C_d (u_{n+1} − u_n)/h, C_d of the step's start,
    whose force C_d (u_{n+1} − u_n)/h joins the damping's (and v0 the start's):
    u_{n+1} = u_n + h v_{n+1/2} + β h² (a_I,n+1 − a_I,n), v_{n+1/2} = v_n + ½ h a_n,
    v_{n+1} = v_{n+1/2} + ½ h a_{n+1} + (γ − ½) h (a_I,n+1 − a_I,n).

    With ``reuse_arrays`` a step allocates no array of the system's size: u, v, a (and the
    residual and state, by the system's ``residual_reusing`` where it has one) of a yielded
    state are rewritten two steps later, so the caller keeps at most the last two states and
    copies what it keeps longer.
    """
    if np.ndim(mass) != 1:
        raise ValueError("central differences need a lumped (vector) mass")
    free = _free_mask(start.u.size, system.fixed)
    inv_m = np.zeros_like(mass)
    inv_m[free] = 1.0 / mass[free]
    evaluate = getattr(system, "residual_reusing", system.residual) if reuse_arrays else \
        system.residual
    # the step's arrays: u, v, a new for each state, or two sets used in turn (the accepted
    # state and the one before it stay intact for the caller); the rest scratch
    n_dofs = start.u.size
    turns = [tuple(np.empty(n_dofs) for _ in range(3)) for _ in range(2)]
    v_half, cv, du, scratch, c_implicit = (np.empty(n_dofs) for _ in range(5))
    c_mass = damping * mass                                        # C = c M, lumped
    a_implicit, a_next, d_force = np.empty(n_dofs), np.empty(n_dofs), np.empty(n_dofs)
    prev, h_stable, n = start, None, 0
    dashpot = None if implicit is None else implicit.damping
    if implicit is not None:
        f_0 = _into(a_implicit, implicit.force(start.state, out=a_implicit))
        d_0 = None if dashpot is None else dashpot(start.state, start.v, out=scratch)
        if d_0 is not None:
            np.subtract(f_0, d_0, out=f_0)
        np.multiply(f_0, inv_m, out=a_implicit)
    while prev.t < t_end * (1 - 1e-12):
        if h_stable is None or n % check_every == 0:
            h_stable = safety * critical_step(prev)
        target = _step_targets(prev.t, t_end, stop_times)
        h = _clip_to_target(prev.t, min(dt, h_stable), target)
        u, v, a = turns[n % 2] if reuse_arrays else (np.empty(n_dofs) for _ in range(3))
        np.add(prev.v, np.multiply(prev.a, 0.5 * h, out=v_half), out=v_half)  # v_n+1/2
        np.add(prev.u, np.multiply(v_half, h, out=u), out=u)          # u_n + h v_n+1/2
        try:
            if implicit is not None:
                coef = beta * h * h
                np.subtract(u, np.multiply(a_implicit, coef, out=scratch), out=u)  # − β h² a_I,n
                c_i = np.multiply(inv_m, coef, out=c_implicit)
                _into(u, implicit.solve(u, prev.t + h, prev.state, c_i, out=u, start=prev.u,
                                        step=h))
            r, trial = evaluate(u, prev.t + h, prev.state)
        except StepFailure as exc:
            raise IntegrationError(f"central differences stopped at t = {prev.t:.6g} s: {exc} "
                                   f"({_step_note(h, h_stable / safety)})", prev) from None
        if not math.isfinite(float(np.add.reduce(r))):   # a NaN or ±inf reaches the sum
            raise IntegrationError(f"central differences: non-finite forces at t = "
                                   f"{prev.t + h:.6g} s ({_step_note(h, h_stable / safety)})",
                                   prev)
        np.subtract(u, prev.u, out=du)
        np.multiply(c_mass, v_half, out=cv)                                    # C v_n+1/2
        d_1 = None if dashpot is None else dashpot(prev.state, np.multiply(du, 1.0 / h,
                                                                             out=scratch),
                                                     out=d_force)     # C_d (u_n+1 − u_n)/h
        if d_1 is not None:
            np.add(cv, d_1, out=cv)
        np.multiply(np.negative(np.add(r, cv, out=a), out=a), inv_m, out=a)  # a_n+1
        np.add(v_half, np.multiply(a, 0.5 * h, out=v), out=v)                # v_n+1
        if implicit is not None:
            f_1 = _into(a_next, implicit.force(trial, out=a_next))
            if d_1 is not None:
                np.subtract(f_1, d_1, out=f_1)
            np.multiply(f_1, inv_m, out=a_next)
            np.multiply(np.subtract(a_next, a_implicit, out=scratch), (gamma - 0.5) * h,
                        out=scratch)
            np.add(v, scratch, out=v)                  # + (γ − ½) h (a_I,n+1 − a_I,n)
            a_implicit, a_next = a_next, a_implicit
        prev = Kinematics(prev.t + h, u, v, a, r, trial,
                          prev.work_residual + 0.5 * float(np.add(prev.residual, r,
                                                                  out=scratch) @ du),
                          prev.work_damping + float(cv @ du))
        n += 1
        yield prev, StepInfo(prev.t, h)


__all__ = ["DynamicSystem", "ImplicitPart", "StepFailure", "IntegrationError", "Kinematics",
           "StepInfo", "HHTParameters", "StepControl", "OrderedFactor", "IterationMatrix", "initial_kinematics",
           "hht_steps",
           "quad_characteristic_length", "critical_time_step", "central_difference_steps"]
