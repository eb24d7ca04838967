"""The numba form of :meth:`fem.contact.RigidWall.evaluate` (imported only when it is used).

One loop over the slave nodes and their segments gives the pair gaps, forces, stick points
and slip states, and each node's force, stiffness and dominant pair: the same equations, in
the same order per pair, as the vectorised reference :meth:`fem.contact.RigidWall.evaluate_numpy`
(``tests/test_kernels.py`` compares the two on random states to 1e-10).
"""

import numba
import numpy as np


@numba.njit(cache=True, error_model="numpy")
def _node_pairs(i, u0, u1, x_ref, s_ref, anchor, area, vertices, normal, direction, length,
                lo, hi, scale, free_start, closed_gap, penalty, tangential_penalty, friction,
                slip_length, edge_allowance, store, frozen, pair_gap, normal_force, tangential,
                new_anchor, pair_candidate, pair_edge, pair_active, slipping):
    """Node ``i`` at displacement (u0, u1) against every segment: its force, stiffness and
    dominant pairs (f0, f1, k00, k01, k10, k11, dom_force, dom_gap, any_active); the pair
    arrays of row i filled when ``store``; with ``frozen`` the pairs' candidate and edge
    flags are read from ``pair_candidate`` and ``pair_edge`` instead of found at u."""
    nseg = s_ref.shape[1]
    k00 = k01 = k10 = k11 = 0.0
    f0 = f1 = 0.0
    best_force, best_gap = -1.0, np.inf
    any_active, dom_force, dom_gap = False, 0, 0
    for s in range(nseg):
        r0, r1 = x_ref[i, 0] - vertices[s, 0], x_ref[i, 1] - vertices[s, 1]
        n0, n1, t0, t1 = normal[s, 0], normal[s, 1], direction[s, 0], direction[s, 1]
        gap_ref = r0 * n0 + r1 * n1
        if abs(gap_ref) < closed_gap:
            gap_ref = 0.0
        gap = gap_ref + (u0 * n0 + u1 * n1)
        offset = r0 * t0 + r1 * t1
        u_t = u0 * t0 + u1 * t1
        along = offset + u_t
        slide = (offset - s_ref[i, s]) + u_t
        xi = along / length[s]
        from_end = xi * length[s]
        if frozen:
            candidate, edge = pair_candidate[i, s], pair_edge[i, s]
        else:
            candidate = xi >= lo[s] and xi < hi[s] and scale[s] > 0
            edge = candidate and free_start[s] and gap < 0.0 and \
                -gap > from_end + edge_allowance
        active = candidate and gap <= 0.0 and not edge
        k_n = penalty * area[i] * scale[s]
        nf = k_n * max(-gap, 0.0) if active else 0.0
        if slip_length > 0:
            k_t = friction * nf / slip_length
        else:
            k_t = tangential_penalty * area[i] * scale[s]
        t_trial = -k_t * (slide - anchor[i, s]) if active else 0.0
        limit = friction * nf
        slip = active and abs(t_trial) >= limit
        sign = 1.0 if t_trial > 0 else (-1.0 if t_trial < 0 else 0.0)
        tf = limit * sign if slip else t_trial
        c_nn = k_n if active else 0.0
        c_tt = (k_t if active and not slip else 0.0) + (k_n if edge else 0.0)
        if slip_length > 0:
            c_tn = k_n * (tf / nf if nf > 0 else 0.0) if active else 0.0
        else:
            c_tn = friction * k_n * sign if slip else 0.0
        k00 += c_nn * n0 * n0 + c_tt * t0 * t0 + c_tn * t0 * n0
        k01 += c_nn * n0 * n1 + c_tt * t0 * t1 + c_tn * t0 * n1
        k10 += c_nn * n1 * n0 + c_tt * t1 * t0 + c_tn * t1 * n0
        k11 += c_nn * n1 * n1 + c_tt * t1 * t1 + c_tn * t1 * n1
        edge_force = k_n * from_end if edge else 0.0
        f0 += nf * n0 + tf * t0 - edge_force * t0
        f1 += nf * n1 + tf * t1 - edge_force * t1
        any_active = any_active or active
        if nf > best_force:
            best_force, dom_force = nf, s
        if candidate and gap < best_gap:
            best_gap, dom_gap = gap, s
        if store:
            if active:
                new_anchor[i, s] = slide + (tf / k_t if k_t > 0 else 0.0)
            else:
                new_anchor[i, s] = slide
            pair_gap[i, s], pair_candidate[i, s], pair_edge[i, s] = gap, candidate, edge
            normal_force[i, s], tangential[i, s] = nf, tf
            pair_active[i, s], slipping[i, s] = active, slip
    return f0, f1, k00, k01, k10, k11, dom_force, dom_gap, any_active


@numba.njit(cache=True, error_model="numpy")
def pair_forces(x_ref, u, s_ref, anchor, area, vertices, normal, direction, length, s_vertex,
                lo, hi, scale, free_start, closed_gap, penalty, tangential_penalty, friction,
                slip_length, edge_allowance,
                pair_gap, normal_force, tangential, new_anchor, pair_candidate, pair_edge,
                pair_active, slipping, stiffness, force, dominant, s_on):
    """Fill the (ns, nseg) pair arrays, ``stiffness`` (ns, 2, 2), ``force`` (ns, 2),
    ``dominant`` (ns,) and ``s_on`` (ns,) as :meth:`fem.contact.RigidWall.evaluate_numpy`
    forms them."""
    for i in range(s_ref.shape[0]):
        f0, f1, k00, k01, k10, k11, dom_force, dom_gap, any_active = _node_pairs(
            i, u[i, 0], u[i, 1], x_ref, s_ref, anchor, area, vertices, normal, direction,
            length, lo, hi, scale, free_start, closed_gap, penalty, tangential_penalty,
            friction, slip_length, edge_allowance, True, False, pair_gap, normal_force,
            tangential, new_anchor, pair_candidate, pair_edge, pair_active, slipping)
        stiffness[i, 0, 0], stiffness[i, 0, 1] = k00, k01
        stiffness[i, 1, 0], stiffness[i, 1, 1] = k10, k11
        force[i, 0], force[i, 1] = f0, f1
        dom = dom_force if any_active else dom_gap
        dominant[i] = dom
        along = ((x_ref[i, 0] - vertices[dom, 0]) * direction[dom, 0]
                 + (x_ref[i, 1] - vertices[dom, 1]) * direction[dom, 1]) + \
            (u[i, 0] * direction[dom, 0] + u[i, 1] * direction[dom, 1])
        s_on[i] = s_vertex[dom] + min(max(along / length[dom], 0.0), 1.0) * length[dom]


@numba.njit(cache=True, error_model="numpy")
def implicit_positions(p, c, tolerance, iterations, x_ref, s_ref, anchor, area, vertices,
                       normal, direction, length, lo, hi, scale, free_start, closed_gap,
                       penalty, tangential_penalty, friction, slip_length, edge_allowance,
                       pair_gap, normal_force, tangential, new_anchor, pair_candidate,
                       pair_edge, pair_active, slipping, damp, start, u):
    """u (ns, 2) with u = p + c ⊙ (f(u) − D (u − u_s)), node by node by Newton's method with
    the contact tangent, each node's candidate segments and edge flags those at p, D = ``damp``
    (ns, 2, 2) and u_s = ``start`` (ns, 2) a linear dashpot's (zeros: none)
    (:func:`fem.implicit_contact.implicit_contact_positions`, the reference, iterates all
    nodes together); returns (most iterations of a node, largest final residual)."""
    most, worst = 0, 0.0
    for i in range(p.shape[0]):
        u0, u1 = p[i, 0], p[i, 1]
        g_max = np.inf
        for k in range(iterations + 1):
            f0, f1, k00, k01, k10, k11, _, _, _ = _node_pairs(
                i, u0, u1, x_ref, s_ref, anchor, area, vertices, normal, direction, length,
                lo, hi, scale, free_start, closed_gap, penalty, tangential_penalty, friction,
                slip_length, edge_allowance, k == 0, k > 0, pair_gap, normal_force,
                tangential, new_anchor, pair_candidate, pair_edge, pair_active, slipping)
            d0, d1 = u0 - start[i, 0], u1 - start[i, 1]
            g0 = u0 - p[i, 0] - c[i, 0] * (f0 - (damp[i, 0, 0] * d0 + damp[i, 0, 1] * d1))
            g1 = u1 - p[i, 1] - c[i, 1] * (f1 - (damp[i, 1, 0] * d0 + damp[i, 1, 1] * d1))
            g_max = max(abs(g0), abs(g1))
            if g_max <= tolerance or not np.isfinite(g_max) or k == iterations:
                most = max(most, k)
                break
            a00, a01 = 1.0 + c[i, 0] * (k00 + damp[i, 0, 0]), c[i, 0] * (k01 + damp[i, 0, 1])
            a10, a11 = c[i, 1] * (k10 + damp[i, 1, 0]), 1.0 + c[i, 1] * (k11 + damp[i, 1, 1])
            det = a00 * a11 - a01 * a10
            u0 -= (a11 * g0 - a01 * g1) / det
            u1 -= (a00 * g1 - a10 * g0) / det
        u[i, 0], u[i, 1] = u0, u1
        if not g_max <= worst:
            worst = g_max
    return most, worst
