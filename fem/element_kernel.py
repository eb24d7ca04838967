"""The numba element kernel of :mod:`fem.kernels` (imported only when it is used).

Each function is the point-wise form of its numpy reference, named in its docstring; the
element loop is :func:`fem.kernels.internal`'s. Compiled with ``cache=True`` (the machine code
is kept in ``__pycache__`` between processes) and numpy's error model (NaN, not an exception,
where det C ≤ 0: the solvers cut the step back on it, as on the numpy path).
"""

import math

import numba
import numpy as np

from fem.axisym import _SERIES   # below this y, g, g', g'' from their Taylor series
from fem.drucker_prager import APEX, CONE, ELASTIC, YIELD_TOLERANCE

_jit = numba.njit(cache=True, error_model="numpy")


@_jit
def g_series(y):
    """g(y) = atanh(√y)/√y, g' and g'' (fem.axisym._g, _g2)."""
    if y < _SERIES:
        return (1 + y / 3 + y * y / 5 + y ** 3 / 7, 1 / 3 + 2 * y / 5 + 3 * y * y / 7,
                2 / 5 + 6 * y / 7 + 4 * y * y / 3)
    r = math.sqrt(y)
    g = math.atanh(r) / r
    dg = (1 / (1 - y) - g) / (2 * y)
    return g, dg, (1 / (1 - y) ** 2 - 3 * dg) / (2 * y)


@_jit
def invariants(e):
    """C = I + 2E of Voigt e as (c_rr, c_zz, c_θθ, c_rz), m, c_rr − c_zz, δ², y = δ²/m²
    (fem.axisym._cauchy_green_invariants)."""
    crr, czz, ctt, crz = 1 + 2 * e[0], 1 + 2 * e[1], 1 + 2 * e[2], e[3]
    m = 0.5 * (crr + czz)
    dif = crr - czz
    d2 = 0.25 * dif * dif + crz * crz
    return crr, czz, ctt, crz, m, dif, d2, d2 / (m * m)


@_jit
def hencky(e, h, jac):
    """Voigt Hencky strain h and dh/de (jac[J, I]) of Voigt e (fem.axisym._hencky_voigt)."""
    crr, czz, ctt, crz, m, dif, d2, y = invariants(e)
    g, dg, _ = g_series(y)
    a = g / (2 * m)
    det = crr * czz - crz * crz
    b = 0.25 * math.log(det) - m * a
    h[0], h[1], h[2], h[3] = a * crr + b, a * czz + b, 0.5 * math.log(ctt), 2 * a * crz
    mm = m * m
    dym = 2 * d2 / m ** 3 * 0.5
    dam = g / (2 * m * m) * 0.5
    dy0, dy1, dy2 = 0.5 * dif / mm - dym, -0.5 * dif / mm - dym, 2 * crz / mm
    dg2m = dg / (2 * m)
    da0, da1, da2 = dg2m * dy0 - dam, dg2m * dy1 - dam, dg2m * dy2
    det4 = 4 * det
    am = a * 0.5
    db0 = czz / det4 - am - m * da0
    db1 = crr / det4 - am - m * da1
    db2 = -2 * crz / det4 - m * da2
    for i in range(4):
        for j in range(4):
            jac[i, j] = 0.0
    jac[0, 0] = (crr * da0 + a + db0) * 2.0
    jac[0, 1] = (crr * da1 + db1) * 2.0
    jac[0, 3] = crr * da2 + db2
    jac[1, 0] = (czz * da0 + db0) * 2.0
    jac[1, 1] = (czz * da1 + a + db1) * 2.0
    jac[1, 3] = czz * da2 + db2
    jac[3, 0] = 2 * (crz * da0) * 2.0
    jac[3, 1] = 2 * (crz * da1) * 2.0
    jac[3, 3] = 2 * (crz * da2 + a)
    jac[2, 2] = 1.0 / ctt


@_jit
def hencky_second(e, t, out):
    """out[k, l] += T_J d²h_J/de_k de_l (fem.axisym.hencky_second_term)."""
    crr, czz, ctt, crz, m, dif, d2, y = invariants(e)
    g, dg, ddg = g_series(y)
    det = crr * czz - crz * crz
    a_m = -(2 * y * dg + g) / (2 * m * m)
    a_d = dg / (2 * m ** 3)
    a_mm = (g + 5 * y * dg + 2 * y * y * ddg) / m ** 3
    a_md = -(2 * y * ddg + 3 * dg) / (2 * m ** 4)
    a_dd = ddg / (2 * m ** 5)
    grad_m = (0.5, 0.5, 0.0)
    grad_d = (0.5 * dif, -0.5 * dif, 2 * crz)
    hess_d = ((0.5, -0.5, 0.0), (-0.5, 0.5, 0.0), (0.0, 0.0, 2.0))
    grad_det = (czz, crr, -2 * crz)
    hess_det = ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -2.0))
    grad_a = (a_m * grad_m[0] + a_d * grad_d[0], a_m * grad_m[1] + a_d * grad_d[1],
              a_m * grad_m[2] + a_d * grad_d[2])
    tdif = 0.5 * (t[0] - t[1])
    grad_q = (tdif, -tdif, 2 * t[3])
    q = tdif * dif + 2 * t[3] * crz
    s4 = 0.25 * (t[0] + t[1])
    scale = (2.0, 2.0, 1.0)
    col = (0, 1, 3)
    for k in range(3):
        for j in range(k, 3):
            hess_a = (a_mm * grad_m[k] * grad_m[j]
                      + a_md * (grad_m[k] * grad_d[j] + grad_d[k] * grad_m[j])
                      + a_dd * grad_d[k] * grad_d[j] + a_d * hess_d[k][j])
            hess_ln_det = hess_det[k][j] / det - grad_det[k] * grad_det[j] / (det * det)
            h = (q * hess_a + grad_a[k] * grad_q[j] + grad_q[k] * grad_a[j]
                 + s4 * hess_ln_det) * (scale[k] * scale[j])
            out[col[k], col[j]] += h
            if j != k:
                out[col[j], col[k]] += h
    out[2, 2] += -2.0 * t[2] / (ctt * ctt)


@_jit
def law(strain, plastic0, eqps0, params, want_tangent, stress, plastic, cv):
    """Drucker–Prager return (fem.drucker_prager) or linear elasticity at one point: the law's
    stress, plastic strain and Voigt tangent cv (4, 4); returns (Δε̄p, mode)."""
    is_plastic, g, k, tan_beta, tan_psi, d, apex_stiffness = (
        params[0] > 0.5, params[2], params[3], params[4], params[5], params[6], params[7])
    lam = k - 2.0 * g / 3.0
    ee = (strain[0] - plastic0[0], strain[1] - plastic0[1], strain[2] - plastic0[2],
          strain[3] - plastic0[3])
    tr = ee[0] + ee[1] + ee[2]
    trial = (lam * tr + 2 * g * ee[0], lam * tr + 2 * g * ee[1], lam * tr + 2 * g * ee[2],
             2 * g * ee[3])
    p_trial = -(trial[0] + trial[1] + trial[2]) / 3.0
    s = (trial[0] + p_trial, trial[1] + p_trial, trial[2] + p_trial, trial[3])
    s_norm = math.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + 2 * s[3] * s[3])
    q_trial = math.sqrt(1.5) * s_norm
    mode = ELASTIC
    shrink = 0.0
    dgamma = 0.0
    modulus = 3.0 * g + k * tan_beta * tan_psi
    if is_plastic:
        f_trial = q_trial - p_trial * tan_beta - d
        dgamma = max(f_trial, 0.0) / modulus
        if f_trial > YIELD_TOLERANCE * (d + abs(p_trial) * tan_beta):
            mode = CONE if q_trial - 3.0 * g * dgamma >= 0.0 else APEX
    if mode == CONE:
        shrink = 3.0 * g * dgamma / (q_trial if q_trial > 0.0 else 1.0)
        p = p_trial + k * dgamma * tan_psi
        scale = 1.0 - shrink
    elif mode == APEX:
        p, scale = -d / tan_beta, 0.0
    else:
        p, scale = p_trial, 1.0
    for i in range(3):
        stress[i] = scale * s[i] - p
    stress[3] = scale * s[3]
    if mode == ELASTIC:
        for i in range(4):
            plastic[i] = plastic0[i]
    else:
        trs = stress[0] + stress[1] + stress[2]
        for i in range(4):
            comp = stress[i] / (2.0 * g)
            if i < 3:
                comp += trs * (1.0 / (9.0 * k) - 1.0 / (6.0 * g))
            plastic[i] = strain[i] - comp
    dp = 0.0
    for i in range(4):
        di = plastic[i] - plastic0[i]
        dp += di * di * (2.0 if i == 3 else 1.0)
    if not want_tangent:
        return math.sqrt(2.0 / 3.0 * dp), mode
    for i in range(4):
        for j in range(4):
            cv[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            cv[i, j] = lam + (2.0 * g if i == j else 0.0)
    cv[3, 3] = g
    if mode == APEX:
        for i in range(4):
            for j in range(4):
                cv[i, j] *= apex_stiffness
    elif mode == CONE:
        inv = 1.0 / (s_norm if s_norm > 0.0 else 1.0)
        n = (s[0] * inv, s[1] * inv, s[2] * inv, s[3] * inv)
        r6g = math.sqrt(6.0) * g
        for i in range(4):
            one_i = 1.0 if i < 3 else 0.0
            flow = r6g * n[i] + k * tan_psi * one_i
            for j in range(4):
                one_j = 1.0 if j < 3 else 0.0
                if i < 3 and j < 3:
                    dev = (1.0 if i == j else 0.0) - 1.0 / 3.0
                else:
                    dev = 0.5 if i == j else 0.0
                normal = r6g * n[j] + k * tan_beta * one_j
                cv[i, j] = (2.0 * g * (1.0 - shrink) * dev + 2.0 * g * shrink * n[i] * n[j]
                            + k * one_i * one_j - flow * normal / modulus)
    return math.sqrt(2.0 / 3.0 * dp), mode


@_jit
def _put(out, el, q, c):
    """The symmetric tensor of components c (rr, zz, θθ, rz) into out[:, :, el, q]."""
    out[0, 0, el, q], out[1, 1, el, q], out[2, 2, el, q] = c[0], c[1], c[2]
    out[0, 1, el, q] = out[1, 0, el, q] = c[3]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def element_loop(threads, gl, ue, weight, volume, jref, plastic0, eqps0, params, fbar,
                 want_tangent, fe, ke, stress_out, f_out, jac_out, strain_out, plastic_out,
                 eqps_out, mode_out):
    """:func:`element_range` over all elements, in one chunk per thread."""
    nel = gl.shape[0]
    chunks = max(1, min(threads, nel))
    for c in numba.prange(chunks):
        element_range(c * nel // chunks, (c + 1) * nel // chunks, gl, ue, weight, volume,
                      jref, plastic0, eqps0, params, fbar, want_tangent, fe, ke,
                      stress_out, f_out, jac_out, strain_out, plastic_out, eqps_out, mode_out)


@_jit
def element_range(lo, hi, gl, ue, weight, volume, jref, plastic0, eqps0, params, fbar,
                  want_tangent, fe, ke, stress_out, f_out, jac_out, strain_out, plastic_out,
                  eqps_out, mode_out):
    """f_e, K_e, S̄, F̄, det F and the law's new state of elements lo … hi − 1 (the
    arguments of :func:`fem.kernels.internal`)."""
    nqp, nd = gl.shape[1], gl.shape[2]
    use_hencky = params[1] > 0.5
    F = np.empty((nqp, 5))          # F_rr, F_rz, F_zr, F_zz, F_θθ
    theta = np.ones(nqp)
    mw = np.zeros(nqp)
    jq = np.empty(nqp)
    A = np.zeros((nqp, 5, nd))
    ja = np.zeros((nqp, nd))
    ma = np.zeros(nd)
    wa = np.zeros((nqp, nd))
    Gb = np.empty((nd, 5))
    B = np.empty((nd, 4))
    e = np.empty(4)
    h = np.empty(4)
    dh = np.empty((4, 4))
    t = np.empty(4)
    cv = np.zeros((4, 4))
    ct = np.zeros((4, 4))
    sv = np.empty(4)
    BC = np.empty((nd, 4))
    left = np.empty((nd, 9))
    right = np.empty((9, nd))
    kloc = np.zeros((nd, nd))
    pa = np.empty((nqp, nd))
    tw = np.empty(nqp)
    twp = np.empty(nqp)
    ctr = np.empty(nqp)
    sq = np.empty((nqp, 4))
    sl = np.empty(4)
    p0l = np.empty(4)
    pl = np.empty(4)
    for el in range(lo, hi):
        # --- F at every point, J, and F-bar's element means ----------------------------
        vj_sum = 0.0
        vol_sum = 0.0
        for q in range(nqp):
            for c in range(5):
                acc = 0.0
                for a in range(nd):
                    acc += gl[el, q, a, c] * ue[el, a]
                F[q, c] = acc
            F[q, 0] += 1.0
            F[q, 3] += 1.0
            F[q, 4] += 1.0
            jq[q] = (F[q, 0] * F[q, 3] - F[q, 1] * F[q, 2]) * F[q, 4]
            jac_out[el, q] = jq[q]
            vj_sum += volume[el, q] * jq[q]
            vol_sum += volume[el, q]
        if fbar:
            total = vj_sum if vj_sum != 0.0 else 1.0
            jbar = vj_sum / vol_sum if vol_sum > 0 else 1.0
            for a in range(nd):
                ma[a] = 0.0
            for q in range(nqp):
                mw[q] = volume[el, q] * jq[q] / total
                theta[q] = np.cbrt(jbar / jq[q])
                det2 = F[q, 0] * F[q, 3] - F[q, 1] * F[q, 2]
                i00, i01 = F[q, 3] / det2, -F[q, 1] / det2
                i10, i11 = -F[q, 2] / det2, F[q, 0] / det2
                for a in range(nd):
                    g00, g01, g10, g11 = gl[el, q, a, 0], gl[el, q, a, 1], \
                        gl[el, q, a, 2], gl[el, q, a, 3]
                    A[q, 0, a] = i00 * g00 + i01 * g10
                    A[q, 1, a] = i00 * g01 + i01 * g11
                    A[q, 2, a] = i10 * g00 + i11 * g10
                    A[q, 3, a] = i10 * g01 + i11 * g11
                    A[q, 4, a] = gl[el, q, a, 4] / F[q, 4]
                    ja[q, a] = A[q, 0, a] + A[q, 3, a] + A[q, 4, a]
                    ma[a] += ja[q, a] * mw[q]
            for q in range(nqp):
                for a in range(nd):
                    wa[q, a] = (ma[a] - ja[q, a]) / 3.0
        if want_tangent:
            kloc[:, :] = 0.0
        for a in range(nd):
            fe[el, a] = 0.0
        for q in range(nqp):
            w = weight[el, q]
            th = theta[q]
            f00, f01, f10, f11, f22 = th * F[q, 0], th * F[q, 1], th * F[q, 2], \
                th * F[q, 3], th * F[q, 4]
            f_out[0, 0, el, q], f_out[0, 1, el, q], f_out[1, 0, el, q] = f00, f01, f10
            f_out[1, 1, el, q], f_out[2, 2, el, q] = f11, f22
            for a in range(nd):
                for c in range(5):
                    Gb[a, c] = gl[el, q, a, c]
                    if fbar:
                        Gb[a, c] = th * (Gb[a, c] + wa[q, a] * F[q, c])
                B[a, 0] = f00 * Gb[a, 0] + f10 * Gb[a, 2]
                B[a, 1] = f01 * Gb[a, 1] + f11 * Gb[a, 3]
                B[a, 2] = f22 * Gb[a, 4]
                B[a, 3] = f00 * Gb[a, 1] + f10 * Gb[a, 3] + f01 * Gb[a, 0] + f11 * Gb[a, 2]
            # Ē in Voigt form, then the law's strain (H or Ē with the tensor shear)
            e[0] = 0.5 * (f00 * f00 + f10 * f10 - 1.0)
            e[1] = 0.5 * (f01 * f01 + f11 * f11 - 1.0)
            e[2] = 0.5 * (f22 * f22 - 1.0)
            e[3] = f00 * f01 + f10 * f11
            if use_hencky:
                hencky(e, h, dh)
            else:
                for i in range(4):
                    h[i] = e[i]
            sl[0], sl[1], sl[2], sl[3] = h[0], h[1], h[2], 0.5 * h[3]
            p0l[0], p0l[1] = plastic0[0, 0, el, q], plastic0[1, 1, el, q]
            p0l[2], p0l[3] = plastic0[2, 2, el, q], plastic0[0, 1, el, q]
            deqps, mode = law(sl, p0l, eqps0[el, q], params, want_tangent, t, pl, cv)
            _put(strain_out, el, q, sl)
            _put(plastic_out, el, q, pl)
            eqps_out[el, q] = eqps0[el, q] + deqps
            mode_out[el, q] = mode
            inv_j = 1.0 / jref[el, q]
            for i in range(4):
                t[i] *= inv_j
            if use_hencky:
                for i in range(4):
                    acc = 0.0
                    for j in range(4):
                        acc += dh[j, i] * t[j]
                    sv[i] = acc
            else:
                for i in range(4):
                    sv[i] = t[i]
            for i in range(4):
                sq[q, i] = sv[i]
            _put(stress_out, el, q, sv)
            for a in range(nd):
                acc = 0.0
                for i in range(4):
                    acc += sv[i] * B[a, i]
                fe[el, a] += acc * w
            if not want_tangent or w == 0.0:
                continue
            # material tangent in Voigt form: dhᵀ C dh + T·d²h (Hencky) or C, per J_ref
            if use_hencky:
                for i in range(4):
                    for j in range(4):
                        acc = 0.0
                        for k in range(4):
                            for m in range(4):
                                acc += dh[k, i] * cv[k, m] * dh[m, j]
                        ct[i, j] = acc * inv_j
                hencky_second(e, t, ct)
            else:
                for i in range(4):
                    for j in range(4):
                        ct[i, j] = cv[i, j] * inv_j
            for a in range(nd):
                for j in range(4):
                    acc = 0.0
                    for i in range(4):
                        acc += B[a, i] * ct[i, j]
                    BC[a, j] = acc * w
            s00, s11, s01, s22 = sv[0] * w, sv[1] * w, sv[3] * w, sv[2] * w
            # K_e += L Rᵀ with L = [B C w | Ḡ S̄ w], R = [B | Ḡ] (fem.model.GrainModel.internal)
            for a in range(nd):
                for j in range(4):
                    left[a, j] = BC[a, j]
                    right[j, a] = B[a, j]
                left[a, 4] = Gb[a, 0] * s00 + Gb[a, 1] * s01      # (Ḡ_a S̄)_{k j}, k the row
                left[a, 5] = Gb[a, 0] * s01 + Gb[a, 1] * s11
                left[a, 6] = Gb[a, 2] * s00 + Gb[a, 3] * s01
                left[a, 7] = Gb[a, 2] * s01 + Gb[a, 3] * s11
                left[a, 8] = Gb[a, 4] * s22
                for c in range(5):
                    right[4 + c, a] = Gb[a, c]
            for a in range(nd):
                for c in range(9):
                    lac = left[a, c]
                    for b in range(nd):
                        kloc[a, b] += lac * right[c, b]
        if want_tangent:
            ke[el] = kloc
        if not (want_tangent and fbar):
            continue
        # --- F-bar: Σ_q w_q P̄ : ∂²F̄/∂u_a∂u_b (fem.fbar.Kinematics.extra_tangent) -------
        for q in range(nqp):
            th = theta[q]
            tw[q] = th * weight[el, q]
            s00, s11, s22, s01 = sq[q, 0], sq[q, 1], sq[q, 2], sq[q, 3]
            # P̄ = F̄ S̄ (in-plane block and hoop), P̄:F and P̄:G_a
            p00 = th * (F[q, 0] * s00 + F[q, 1] * s01)
            p01 = th * (F[q, 0] * s01 + F[q, 1] * s11)
            p10 = th * (F[q, 2] * s00 + F[q, 3] * s01)
            p11 = th * (F[q, 2] * s01 + F[q, 3] * s11)
            p22 = th * F[q, 4] * s22
            twp[q] = tw[q] * (p00 * F[q, 0] + p01 * F[q, 1] + p10 * F[q, 2] + p11 * F[q, 3]
                              + p22 * F[q, 4])
            for a in range(nd):
                pa[q, a] = p00 * gl[el, q, a, 0] + p01 * gl[el, q, a, 1] \
                    + p10 * gl[el, q, a, 2] + p11 * gl[el, q, a, 3] + p22 * gl[el, q, a, 4]
        # Σ_q of the terms above, with tr(A_b A_a) = Σ_c A_a[c] A_b[c*] (c* the transposed
        # in-plane component) and ⟨·⟩ = Σ_q mw_q (·): rank-one sums over q, inner loop over b
        x = 0.0
        for q in range(nqp):
            x += twp[q] / 3.0
        for q in range(nqp):
            ctr[q] = twp[q] / 3.0 - mw[q] * x
        for a in range(nd):
            for b in range(nd):
                kloc[a, b] = -x * ma[a] * ma[b]
            for q in range(nqp):
                wq, pq, jq_a, twq = wa[q, a], pa[q, a], ja[q, a] * x * mw[q], tw[q]
                c0, c1, c2, c3, c4 = (ctr[q] * A[q, 0, a], ctr[q] * A[q, 2, a],
                                      ctr[q] * A[q, 1, a], ctr[q] * A[q, 3, a],
                                      ctr[q] * A[q, 4, a])
                for b in range(nd):
                    kloc[a, b] += (wq * (wa[q, b] * twp[q] + pa[q, b] * twq)
                                   + pq * wa[q, b] * twq + jq_a * ja[q, b]
                                   + c0 * A[q, 0, b] + c1 * A[q, 1, b] + c2 * A[q, 2, b]
                                   + c3 * A[q, 3, b] + c4 * A[q, 4, b])
        for a in range(nd):
            for b in range(nd):
                ke[el, a, b] += kloc[a, b]


@_jit
def scatter(fe, dofs, out):
    """out = Σ fe[a, e] on dofs[a, e], summed in np.bincount's order of its ravelled input
    (:func:`fem.kernels.scatter`)."""
    out[:] = 0.0
    nd, nel = dofs.shape
    for a in range(nd):
        for e in range(nel):
            out[dofs[a, e]] += fe[a, e]
