"""Static filling: gravity in load increments, Newton–Raphson with line search, cut-back.

Convergence of an increment needs both (Bathe, *Finite Element Procedures*, 1996, §8.4.4):
- residual: ‖R_free‖ ≤ tol · ‖λ f_gravity‖;
- energy: |R_k · K⁻¹ R_k| ≤ tol² · |f · K⁻¹ f| with f = λ f_gravity (the work of the next
  correction against that of the whole load, the square of the residual measure; K⁻¹ is the
  last factorisation, so no extra solve).

A line search guards each Newton step: the full step is taken if it reduces the residual norm
by ``LINE_SEARCH_ACCEPT`` or more; otherwise the step lengths 1, ½, … (``LINE_SEARCH_STEPS``
halvings, more while a trial inverts an element) are tried and the one with the smallest
residual norm is taken, except that when that is the shortest step (the search would crawl)
the full step is taken if it stays below the largest of the last ``NONMONOTONE_WINDOW``
residual norms (non-monotone acceptance, Grippo, Lampariello & Lucidi, SIAM J. Numer. Anal. 23
(1986) 707: the stick/slip and elastic/plastic switches make the residual rough, and a full
step that briefly raises it is often the one that finds the right active set; on the slumping
pile top it halves the solve time, on the reference it changes nothing). A
failed increment (iteration cap, a non-finite residual, an inverted element or a diverging
residual) is retried from the last converged state with half the load increment, up to
``scene.fem.max_cutbacks`` consecutive halvings; after that :class:`bench.schema.SourceError`
names the increment, load factor, iteration, residual, the node where the residual is largest
and, when the scene data point to one, the likely physical cause.
"""

from __future__ import annotations

import time
import weakref
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from bench.schema import SourceError
from fem.contact_chatter import contact_status
from fem.time_integration import INADMISSIBLE_HALVINGS, IterationMatrix, OrderedFactor

LINE_SEARCH_STEPS = 4
LINE_SEARCH_ACCEPT = 0.5  # a full step that halves the residual is taken without a search
DIVERGENCE_RATIO = 1e8  # a residual this many times the load is a divergence
NONMONOTONE_WINDOW = 5  # a crawling search takes the full step below the largest of
#                         this many last residual norms
NONMONOTONE_DECREASE = 1e-4  # ... by this fraction (Grippo, Lampariello & Lucidi 1986)
PENALTY_CONTINUATION = (0.1, 0.01)  # contact penalty factors of a failed Newton solve's
#                                     continuation, softest last (newton_with_penalty_...)
STALL_ITERATIONS = 5  # a first attempt whose residual is still above its start's after this
#                       many iterations goes to the penalty continuation at once (a chosen
#                       number: on the 14 static scenes that solve, 5 instead of 10 gives the
#                       same p_n bit for bit, with 5 fewer iterations on the Drucker–Prager
#                       rigid-wall ones, 3 fewer on the E = 200 MPa one and as many elsewhere;
#                       3 was worse on the 18° hopper: 32 iterations against 27)
PENETRATION_LIMIT = 0.5  # a converged state whose wall penetration exceeds this fraction of the
#                          wall element size is refused (the penalty is too soft: the grain
#                          passes through the wall and the wall profile loses its ordering)


@dataclass
class Increment:
    """A converged load increment."""

    number: int
    load_factor: float
    u: np.ndarray
    state: dict          # committed state
    trial: dict          # trial state of the converged iterate (contact forces, ...)
    iterations: int
    residual: float      # relative residual norm at convergence
    cutbacks: int        # cut-backs spent on this increment


@dataclass
class StaticResult:
    model: object
    u: np.ndarray
    state: dict
    forces: object       # fem.contact.ContactForces of the final state
    stats: dict = field(default_factory=dict)
    history: list = field(default_factory=list)


class _NoConvergence(Exception):
    def __init__(self, reason: str, iteration: int, residual: float, node: int,
                 chattering: bool = False):
        super().__init__(reason)
        self.reason, self.iteration, self.residual, self.node = reason, iteration, residual, node
        self.chattering = chattering  # wall nodes still switched contact status at the end


def _worst_node(R: np.ndarray, free: np.ndarray, ndofs: int) -> int:
    r = np.zeros(ndofs)
    r[free] = np.nan_to_num(np.abs(R[free]), nan=np.inf)
    return int(np.argmax(r) // 2)


_FREE_BLOCKS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _free_block(model) -> IterationMatrix:
    """The model's K[free][:, free] gatherer, kept while the model lives."""
    block = _FREE_BLOCKS.get(model)
    if block is None:
        block = _FREE_BLOCKS[model] = IterationMatrix()
    return block


def newton(model, u: np.ndarray, state: dict, load_factor: float, *, tolerance: float,
           max_iterations: int, monitor=None, stall_limit: int | None = None):
    """Equilibrium at ``load_factor`` from the start ``u``; returns (u, trial, iterations,
    relative residual). Raises _NoConvergence, also after ``stall_limit`` iterations if given
    and the residual is still above the start's. ``monitor(iteration, residual, energy ratio,
    line-search step, trial)`` is called after every iteration if given."""
    free = model.free_dofs
    ref = max(np.linalg.norm(load_factor * model.f_gravity[free]), np.finfo(float).tiny)
    R, K, trial = model.residual_and_tangent(u, state, load_factor)
    energy0 = None
    recent = [np.linalg.norm(R[free])]
    start_norm = recent[0]
    switched = 0  # wall nodes whose contact status (open, stick, slip) the last step changed
    for it in range(1, max_iterations + 1):
        try:
            lu = OrderedFactor(_free_block(model)(None, K, 0.0, 1.0, free))
        except RuntimeError as exc:
            raise _NoConvergence(f"singular tangent ({exc})", it, np.linalg.norm(R[free]) / ref,
                                 _worst_node(R, free, model.ndofs)) from None
        du_f = -lu.solve(R[free])
        if energy0 is None:
            load = load_factor * model.f_gravity[free]
            energy0 = max(abs(load @ lu.solve(load)), np.finfo(float).tiny)
        norm0 = np.linalg.norm(R[free])
        alpha, best, tried, full = 1.0, None, 0, None
        for step in range(LINE_SEARCH_STEPS + INADMISSIBLE_HALVINGS + 1):
            trial_u = u.copy()
            trial_u[free] += alpha * du_f
            Rn, Kn, tn = model.residual_and_tangent(trial_u, state, load_factor,
                                                    tangent=step == 0)
            normn = np.linalg.norm(Rn[free])
            ok = np.isfinite(normn) and tn["min_jacobian"] > 0
            tried += ok
            if ok and (best is None or normn < best[0]):
                best = (normn, trial_u, Rn, Kn, tn, alpha)
            if ok and step == 0:
                full = best
                if normn <= LINE_SEARCH_ACCEPT * norm0:
                    break
            if tried > LINE_SEARCH_STEPS:
                break
            alpha *= 0.5
        if best is None:
            reason = "non-finite residual" if not np.isfinite(normn) else \
                f"inverted element (min det F = {tn['min_jacobian']:.3g})"
            raise _NoConvergence(reason, it, normn / ref, _worst_node(Rn, free, model.ndofs))
        if best is not None and full is not None and best[5] <= 0.5 ** LINE_SEARCH_STEPS \
                and full[0] <= (1 - NONMONOTONE_DECREASE) * max(recent):
            best = full  # crawling: take the full step the recent residuals allow
        switched = _status_changes(trial["forces"], best[4]["forces"])
        normn, u, R, K, trial, alpha = best
        recent = (recent + [normn])[-NONMONOTONE_WINDOW:]
        if K is None:
            R, K, trial = model.residual_and_tangent(u, state, load_factor)
        rel = normn / ref
        if rel > DIVERGENCE_RATIO:
            raise _NoConvergence("diverging residual", it, rel, _worst_node(R, free, model.ndofs))
        energy = abs(R[free] @ lu.solve(R[free]))
        if monitor is not None:
            monitor(it, rel, energy / energy0, alpha, trial)
        if rel <= tolerance and energy <= tolerance ** 2 * energy0:
            return u, trial, it, rel
        if stall_limit is not None and it >= stall_limit and normn >= start_norm:
            raise _NoConvergence(f"no progress in {it} iterations", it, rel,
                                 _worst_node(R, free, model.ndofs))
    chatter = (f" (contact chattering: {switched} wall nodes still switched between open, "
               "stick and slip in the last iteration; a softer fem.contact_penalty eases it)"
               if switched else "")
    raise _NoConvergence(f"no convergence in {max_iterations} iterations{chatter}",
                         max_iterations, rel, _worst_node(R, free, model.ndofs), bool(switched))


@contextmanager
def _scaled_penalty(wall, factor: float):
    """The wall's normal and stick penalties times ``factor`` inside the block."""
    normal, stick = wall.penalty, wall.tangential_penalty
    wall.penalty, wall.tangential_penalty = normal * factor, stick * factor
    try:
        yield
    finally:
        wall.penalty, wall.tangential_penalty = normal, stick


def newton_with_penalty_continuation(model, u, state, load_factor, *, first_increment: bool,
                                     **options):
    """:func:`newton`, and where it fails, a continuation in the contact penalty
    (``PENALTY_CONTINUATION``; Wriggers, *Computational Contact Mechanics*, 2006, §10.3): the
    increment is solved with the penalties softened by each factor in turn until one
    converges, then re-solved from there with the penalties stiffened back to the scene's.

    A stiff penalty against a soft or nearly incompressible grain makes the open/stick/slip
    status of the wall nodes switch from one iteration to the next when the start is far from
    the solution (the first increment, from the stress-free state); the softer problem
    converges, and its solution is a start close enough for the stiff one. The committed
    history is the same for every solve, so the converged state is the scene's own. In the
    first increment every failure goes through the continuation (its first attempt gives up
    after ``STALL_ITERATIONS`` if the residual is still above its start's); in later ones only
    a failure with the wall nodes still switching (any other is cut back at once). Returns
    the iterations of every solve made; raises the first failure if none converges."""
    try:
        return newton(model, u, state, load_factor, **options,
                      stall_limit=STALL_ITERATIONS if first_increment else None)
    except _NoConvergence as first:
        wall = model.wall
        if not (hasattr(wall, "penalty") and hasattr(wall, "tangential_penalty")) or \
                not (first_increment or first.chattering):
            raise
        failure, spent = first, first.iteration
    for depth, factor in enumerate(PENALTY_CONTINUATION):
        try:
            with _scaled_penalty(wall, factor):
                start, _, its, _ = newton(model, u, state, load_factor, **options)
            spent += its
        except _NoConvergence as fail:
            spent += fail.iteration
            continue
        try:
            for back in reversed(PENALTY_CONTINUATION[:depth]):
                with _scaled_penalty(wall, back):
                    start, _, its, _ = newton(model, start, state, load_factor, **options)
                spent += its
            u_new, trial, its, rel = newton(model, start, state, load_factor, **options)
            return u_new, trial, spent + its, rel
        except _NoConvergence as fail:
            failure = fail
            break
    raise failure


def _status_changes(before, after) -> int:
    """Number of wall nodes whose contact status (open, stick, slip) differs."""
    return int(np.count_nonzero(contact_status(before) != contact_status(after)))


def static_increments(model, fem, *, u0=None, state0=None, progress=None, coupler=None):
    """Apply gravity from λ = 0 to 1 in ``fem.load_steps`` increments; yield an
    :class:`Increment` after each converged one (couplers may act between increments).

    Each increment starts from the linear extrapolation of the last converged one (none after
    a cut-back). ``coupler(model, state, load_factor, result, solve)``, if given, is called
    once an increment has converged, with ``state`` the committed state it started from,
    ``result = (u, trial, iterations, residual)`` and ``solve(u_start, state)`` the Newton
    equilibrium at the same load factor (same return); it returns the coupled ``result``. A
    non-convergence inside ``solve`` cuts the increment back like any other."""
    u = np.zeros(model.ndofs) if u0 is None else u0.copy()
    state = model.initial_state() if state0 is None else state0
    nominal = 1.0 / fem.load_steps
    step, lam, number, halvings = nominal, 0.0, 0, 0
    du_last, step_last = None, None
    while lam < 1.0 - 1e-12:
        step = min(step, 1.0 - lam)
        start = u if du_last is None else u + (step / step_last) * du_last
        target = lam + step

        def solve(u_start, st, target=target, first=lam == 0.0):
            return newton_with_penalty_continuation(
                model, u_start, st, target, first_increment=first, tolerance=fem.tolerance,
                max_iterations=fem.max_iterations)

        try:
            result = solve(start, state)
            if coupler is not None:
                result = coupler(model, state, target, result, solve)
            u_new, trial, its, rel = result
        except _NoConvergence as fail:
            halvings += 1
            du_last = None
            if halvings > fem.max_cutbacks:
                x = model.x0[:, fail.node]
                raise SourceError(
                    f"static filling failed at increment {number + 1}, load factor "
                    f"{lam + step:.6g} (from {lam:.6g}, increment halved {halvings - 1} times): "
                    f"{fail.reason} at Newton iteration {fail.iteration}, relative residual "
                    f"{fail.residual:.3g}, largest at node {fail.node} (r = {x[0]:.4g} m, "
                    f"z = {x[1]:.4g} m)") from None
            step *= 0.5
            continue
        penetration = trial["forces"].max_penetration
        if penetration > PENETRATION_LIMIT * model.wall_element_size:
            raise SourceError(
                f"static filling stopped at increment {number + 1}, load factor {lam + step:.6g}:"
                f" the grain penetrates the wall by {penetration:.3g} m, "
                f"{100 * penetration / model.wall_element_size:.0f} % of the wall element "
                f"(limit {100 * PENETRATION_LIMIT:g} %): the contact penalty "
                f"{model.wall.penalty:.3g} Pa/m is too soft (raise fem.contact_penalty)")
        number += 1
        lam += step
        du_last, step_last = u_new - u, step
        u, state = u_new, model.commit(trial)
        if progress is not None:
            progress(lam, f"increment {number}: load factor {lam:.4g}, {its} Newton iterations")
        yield Increment(number, lam, u, state, trial, its, rel, halvings)
        halvings = 0
        step = min(2 * step, nominal)


def solve_static(scene, progress=None, *, model=None, coupler=None) -> StaticResult:
    """Static filling of ``scene``: mesh, model, load stepping. ``model`` overrides the one
    built from the scene (its mesh by :func:`fem.mesh.silo_mesh`); ``coupler`` is passed to
    :func:`static_increments`."""
    t0 = time.perf_counter()
    if model is None:
        from fem.mesh import silo_mesh
        from fem.model import model_from_scene
        model = model_from_scene(scene, silo_mesh(scene.silo, scene.fill, scene.mesh))
    history = []
    try:
        for inc in static_increments(model, scene.fem, progress=progress, coupler=coupler):
            history.append(inc)
    except SourceError as exc:
        hint = _failure_hint(scene)
        err = SourceError(f"{exc}{'; ' + hint if hint else ''}", partial=exc.partial)
        err.last_result = _result(model, history, t0) if history else None
        raise err from None
    return _result(model, history, t0)


def _failure_hint(scene) -> str:
    """The likely physical cause of a non-convergence, from the scene data ('' if none)."""
    import math

    solid, hints = scene.solid, []
    if solid.model == "drucker-prager":
        tan_phi = math.tan(math.radians(solid.friction_angle))
        if scene.wall.friction > tan_phi:
            hints.append(
                f"the wall friction μ = {scene.wall.friction:g} exceeds the grain's internal "
                f"friction tan φ = {tan_phi:.3g}: the wall cannot mobilise it, the grain must "
                "shear plastically in a layer along the wall (perfect plasticity, no "
                "hardening), which the static Newton iteration does not resolve")
        if scene.fill.top == "pile" and scene.fill.repose_angle > solid.friction_angle:
            hints.append(
                f"the pile slope {scene.fill.repose_angle:g}° is steeper than the grain's "
                f"friction angle φ = {solid.friction_angle:g}°: it has no static equilibrium "
                "near its initial shape and must slump plastically first")
    return "; ".join(hints)


def _result(model, history: list, t0: float) -> StaticResult:
    last = history[-1]
    forces = last.trial["forces"]
    stats = {
        "increments": len(history),
        "newton_iterations": int(sum(h.iterations for h in history)),
        "cutbacks": int(sum(h.cutbacks for h in history)),
        "max_penetration_m": max(h.trial["forces"].max_penetration for h in history),
        "wall_element_size_m": model.wall_element_size,
        "contact_penalty_Pa_per_m": model.wall.penalty,
        "final_residual": last.residual,
        "elements": int(model.mesh.t.shape[1]),
        "dofs": int(model.ndofs),
        "wall_time_s": time.perf_counter() - t0,
    }
    stats["max_penetration_ratio"] = stats["max_penetration_m"] / model.wall_element_size
    return StaticResult(model=model, u=last.u, state=last.state, forces=forces, stats=stats,
                        history=history)
