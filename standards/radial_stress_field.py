"""Jenike's radial stress field in a conical hopper in steady mass flow.

Spherical coordinates about the (virtual) hopper apex: r from the apex, θ from the upward axis,
the wall at θ = α (the hopper half-angle). Cohesionless Mohr–Coulomb solid at incipient yield
everywhere, passive (converging) state, stresses compression-positive in units of ρ g r
(Jenike 1961, Utah Eng. Exp. Sta. Bull. 108; Jenike 1964, Bull. 123; the formulation of
Nedderman 1992, *Statics and kinematics of granular materials*, ch. 8; the equations below are
derived here from the divergence in spherical coordinates, the book's own were not at hand):

    σ_rr = ρgr q (1 + sin φ cos 2ψ),   σ_θθ = ρgr q (1 − sin φ cos 2ψ),
    τ_rθ = ρgr q sin φ sin 2ψ,         σ_χχ = ρgr q (1 + sin φ)   (Haar–von Kármán: the hoop
                                                                     stress is the major one),

ψ the angle from e_r to the major principal direction. Radial and meridional equilibrium with
gravity −g e_z (e_z = cos θ e_r − sin θ e_θ) give, with c = cos 2ψ, s = sin 2ψ, S = sin φ,

    S s q' + 2 S c q ψ'        = −cos θ − q (1 − S + 4 S c) − S s q cot θ,
    (1 − S c) q' + 2 S s q ψ'  =  sin θ − 4 S s q + S (1 + c) q cot θ,

a regular-singular system at the axis. Axis (θ = 0): τ_rθ = 0 with the major stress horizontal,
ψ = π/2 (passive). Wall (θ = α): the solid slides on the wall, τ_w/σ_w = −tan φ_w (the wall
holds the solid up), whose passive root is ψ_w = π/2 + ε_w, ε_w = (ω + φ_w)/2,
sin ω = sin φ_w / sin φ (the Mohr circle at the wall; Enstad's β). The axis value q(0) is the
shooting parameter; the root taken is the one that tends to the smooth-wall field as φ_w → 0.
The field exists only up to a largest half-angle (:func:`limit_angle`); as q(0) → 0 the wall
condition is last met at Arnold & McLean's closed form of Jenike's mass-flow boundary
(:mod:`.flow_pattern`), and the field exists 0–1.2° beyond it (φ ≥ 30°).

Derived outputs (independent of r): ``s_w`` = σ_w/(ρ g r) (Jenike's dimensionless wall stress,
r the slant distance from the apex), the wall shear s_w tan φ_w, the mean vertical stress over a
horizontal section p̄_v = ρ g x S_v (x the height above the apex), and the wall stress ratio
F = p_n/p̄_v = s_w/(S_v cos α) of that section, the counterpart of EN 1991-4's F_e.

scipy's integrator and root finders are imported where they are used: loading them takes about
0.2 s, which every CLI call that loads the sources (``silobench validate``) would pay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

AXIS_START = 1e-5   # rad: the integration starts off the singular axis by the series of q, ψ
RTOL, ATOL = 1e-10, 1e-12
N_SCAN = 48         # q(0) samples that bracket the shooting root
Q0_LOW = 1e-3       # lowest q(0) scanned, as a fraction of q0_max
WALL_TOLERANCE = 1e-7  # rad: largest accepted miss of the wall condition ψ_w
LIMIT_SCAN = 16      # q(0) samples of limit_angle's coarse scan (the peak in q(0) is smooth)
LIMIT_SEARCH_DEG = 89.0  # polar angle up to which limit_angle follows each path
SINGULAR_GAP = 1e-6  # sin φ − cos 2ψ below which a path counts as at the characteristic direction


class NoRadialField(ValueError):
    """No radial stress field for these angles (the hopper is beyond Jenike's limit or
    φ_w ≥ φ)."""


@dataclass(frozen=True)
class RadialField:
    phi: float          # deg
    phi_w: float        # deg
    alpha: float        # deg, hopper half-angle from the vertical
    q0: float           # q at the axis
    theta: np.ndarray   # rad, 0 … α
    q: np.ndarray
    psi: np.ndarray     # rad

    def stresses(self):
        """(s_rr, s_θθ, τ_rθ, s_χχ) over θ, in units of ρ g r."""
        S = math.sin(math.radians(self.phi))
        c, s = np.cos(2 * self.psi), np.sin(2 * self.psi)
        return self.q * (1 + S * c), self.q * (1 - S * c), self.q * S * s, self.q * (1 + S)

    @property
    def s_w(self) -> float:
        """σ_w/(ρ g r) at the wall (r = slant distance from the apex)."""
        return float(self.stresses()[1][-1])

    @property
    def t_w(self) -> float:
        """Wall friction τ_w/(ρ g r) (towards the outlet on the wall, positive)."""
        return float(-self.stresses()[2][-1])

    @property
    def s_v(self) -> float:
        """S_v = p̄_v/(ρ g x): the mean of σ_zz = σ_rr cos²θ − 2τ_rθ sinθ cosθ + σ_θθ sin²θ over
        the horizontal disc at height x above the apex (point at θ: radius x tan θ, r = x/cos θ),
        p̄_v = (2/tan²α) ρ g x ∫ s_zz tan θ sec³θ dθ."""
        srr, stt, trt, _ = self.stresses()
        ct, st = np.cos(self.theta), np.sin(self.theta)
        szz = srr * ct ** 2 - 2 * trt * st * ct + stt * st ** 2
        a = math.radians(self.alpha)
        from scipy.integrate import trapezoid
        return float(2.0 / math.tan(a) ** 2 * trapezoid(szz * st / ct ** 4, self.theta))

    @property
    def wall_ratio(self) -> float:
        """F = p_n / p̄_v at one level: σ_w at r = x/cos α over the section mean S_v ρ g x."""
        return self.s_w / (self.s_v * math.cos(math.radians(self.alpha)))


def wall_angle_eps(phi_deg: float, phi_w_deg: float) -> float:
    """ε_w = (ω + φ_w)/2, sin ω = sin φ_w/sin φ: angle between the major principal stress and the
    wall normal in the passive state (Enstad 1975's β; Nedderman 1992 ch. 8), radians."""
    phi, phw = math.radians(phi_deg), math.radians(phi_w_deg)
    if not 0.0 <= phw < phi:
        raise NoRadialField(f"wall friction angle {phi_w_deg:g} deg must be in [0, phi = "
                            f"{phi_deg:g}) deg: the solid would shear inside, not on the wall")
    return 0.5 * (math.asin(math.sin(phw) / math.sin(phi)) + phw)


def _rhs(S: float):
    def f(t, y):
        q, psi = y
        c, s = math.cos(2 * psi), math.sin(2 * psi)
        cot = 1.0 / math.tan(t)
        A = -math.cos(t) - q * (1 - S + 4 * S * c) - S * s * q * cot
        B = math.sin(t) - 4 * S * s * q + S * (1 + c) * q * cot
        det = S - c                       # the system's determinant over 2 S q
        return [(A * s - B * c) / det, (S * s * B - (1 - S * c) * A) / (2 * S * q * det)]
    return f


def _axis_series(q0: float, S: float, t: float):
    """q, ψ a small angle t off the axis: ψ = π/2 + a t, q = q0 + b t² with
    a = (q0 (1 − 5S) + 1)/(4 S q0), b = (1 + 6 S q0 a² + 8 S q0 a)/(2 (1 + S)) (leading orders
    of the two equations at θ → 0)."""
    a = (q0 * (1 - 5 * S) + 1) / (4 * S * q0)
    b = (1 + 6 * S * q0 * a * a + 8 * S * q0 * a) / (2 * (1 + S))
    return [q0 + b * t * t, 0.5 * math.pi + a * t]


def _integrate(q0: float, S: float, alpha: float, dense: bool = False, events=()):
    """Integrate from the axis towards θ = α. The path ends early where ψ turns back below π/2
    or q vanishes (``status`` −1: short of the wall value) or where it reaches the
    characteristic direction cos 2ψ = sin φ, at which the system is singular (``status`` +1:
    beyond it). Returns (theta, q, psi, status), status 0 when the wall was reached; with
    extra ``events``, the angles at which the first of them fired instead."""
    def turned(t, y):
        return y[1] - 0.5 * math.pi + 1e-9
    turned.terminal, turned.direction = True, -1

    def vanished(t, y):
        return y[0] - 1e-9 * q0
    vanished.terminal = True

    def singular(t, y):
        return S - math.cos(2 * y[1]) - SINGULAR_GAP
    singular.terminal = True
    from scipy.integrate import solve_ivp
    sol = solve_ivp(_rhs(S), (AXIS_START, alpha), _axis_series(q0, S, AXIS_START),
                    method="LSODA", rtol=RTOL, atol=ATOL,
                    events=(turned, vanished, singular, *events),
                    t_eval=np.linspace(AXIS_START, alpha, 401) if dense else None)
    if events:
        return sol.t_events[3]
    status = 0 if sol.status == 0 else (1 if sol.t_events[2].size else -1)
    return sol.t, sol.y[0], sol.y[1], status


def axis_free_field(phi_deg: float) -> tuple[float, float]:
    """(D_c in degrees, A) of the field with no stress on the axis, the limit q(0) → 0: the major
    stress at a fixed inclination D_c below the horizontal (ψ = π/2 + D_c − θ) and the mean
    stress proportional to the distance from the axis, q = A sin θ (p = A ρ g ρ_h). In
    cylindrical (ρ_h, z) components it depends on ρ_h only, so radial equilibrium needs
    σ_χχ = 2 σ_ρρ, i.e. (1 + sin φ) = 2 (1 + sin φ cos 2D_c), and vertical equilibrium
    d(ρ_h τ)/dρ_h = ρ g ρ_h needs τ = ρ g ρ_h/2 = p sin φ sin 2D_c:

        cos 2D_c = −(1 − sin φ)/(2 sin φ),   A = 1/(2 sin φ sin 2D_c)   [derived here].

    The wall condition ψ_w = π/2 + ε_w is then met at α = D_c − ε_w: Arnold & McLean's closed
    form of Jenike's boundary (:mod:`.flow_pattern`). Needs sin φ ≥ 1/3."""
    S = math.sin(math.radians(phi_deg))
    if S < 1.0 / 3.0:
        raise NoRadialField(f"phi = {phi_deg:g} deg: the field with a stress-free axis needs "
                            "sin(phi) >= 1/3 (phi >= 19.5 deg)")
    two_d = math.acos(-(1 - S) / (2 * S))
    return math.degrees(0.5 * two_d), 1.0 / (2 * S * math.sin(two_d))


def q0_max(phi_deg: float) -> float:
    """Largest axis value with ψ rising off the axis (a ≥ 0 in :func:`_axis_series`):
    q(0) < 1/(5 sin φ − 1) for sin φ > 1/5."""
    S = math.sin(math.radians(phi_deg))
    return 1.0 / (5 * S - 1) if S > 0.2 else math.inf


@lru_cache(maxsize=256)
def solve(phi_deg: float, phi_w_deg: float, alpha_deg: float) -> RadialField:
    """The radial stress field for internal friction φ, wall friction φ_w and hopper
    half-angle α (degrees). Raises :class:`NoRadialField` where none exists."""
    if not 0.0 < alpha_deg < 90.0:
        raise NoRadialField(f"hopper half-angle {alpha_deg:g} deg must be in (0, 90)")
    if not 11.6 < phi_deg < 90.0:
        raise NoRadialField(f"phi = {phi_deg:g} deg: the passive radial field needs "
                            "sin(phi) > 1/5 (phi > 11.6 deg) and phi < 90 deg")
    S = math.sin(math.radians(phi_deg))
    alpha = math.radians(alpha_deg)
    target = 0.5 * math.pi + wall_angle_eps(phi_deg, phi_w_deg)

    def miss(q0):
        t, q, psi, status = _integrate(q0, S, alpha)
        return psi[-1] - target if status == 0 else float(status)

    top = q0_max(phi_deg)
    grid = np.geomspace(Q0_LOW, 1.0, N_SCAN)[::-1] * min(top, 1e3) * (1 - 1e-9)
    upper = grid[0]                 # at q0_max the path turns back at once: short of ψ_w
    for q in grid[1:]:              # down to the first q(0) that overshoots ψ_w
        if miss(q) > 0:
            break
        upper = q
    else:
        raise NoRadialField(f"no radial stress field for phi = {phi_deg:g}, phi_w = "
                            f"{phi_w_deg:g}, half-angle {alpha_deg:g} deg: beyond Jenike's "
                            "mass-flow limit")
    from scipy.optimize import brentq
    q0 = brentq(miss, q, upper, xtol=1e-14, rtol=1e-15)
    t, q, psi, status = _integrate(q0, S, alpha, dense=True)
    if status != 0 or abs(psi[-1] - target) > WALL_TOLERANCE:
        raise NoRadialField(f"no radial stress field for phi = {phi_deg:g}, phi_w = "
                            f"{phi_w_deg:g}, half-angle {alpha_deg:g} deg: the wall condition "
                            f"is missed by {math.degrees(psi[-1] - target):.2g} deg (at the limit)")
    return RadialField(phi=phi_deg, phi_w=phi_w_deg, alpha=alpha_deg, q0=q0, theta=t, q=q,
                       psi=psi)


def _last_crossing(q0: float, S: float, target: float) -> float:
    """Largest polar angle (rad) at which the path from the axis with q(0) = ``q0`` has
    ψ = ``target``; 0 when it has none. A wall placed there satisfies the wall condition."""
    def hit(t, y):
        return y[1] - target
    ends = _integrate(q0, S, math.radians(LIMIT_SEARCH_DEG), events=(hit,))
    return float(ends.max()) if ends.size else 0.0


def limit_angle(phi_deg: float, phi_w_deg: float) -> float:
    """Largest hopper half-angle (deg) with a radial stress field: the supremum over q(0) of the
    polar angle at which a path from the axis meets the wall condition (coarse scan of q(0),
    then a bounded maximisation in log q(0)). For sin φ ≥ 1/2 only: below, the paths from small
    q(0) end at the characteristic direction and the supremum is not resolved by this search."""
    S = math.sin(math.radians(phi_deg))
    if S < 0.5 - 1e-12:
        raise NoRadialField(f"phi = {phi_deg:g} deg: the existence limit of the radial field is "
                            "resolved for phi >= 30 deg only")
    target = 0.5 * math.pi + wall_angle_eps(phi_deg, phi_w_deg)
    top = q0_max(phi_deg)
    logs = np.linspace(math.log(Q0_LOW * top), math.log(top * (1 - 1e-9)), LIMIT_SCAN)
    vals = np.array([_last_crossing(math.exp(v), S, target) for v in logs])
    i = int(np.argmax(vals))
    if vals[i] <= 0.0:
        raise NoRadialField(f"no radial stress field for phi = {phi_deg:g}, phi_w = "
                            f"{phi_w_deg:g} deg at any half-angle")
    lo, hi = logs[max(i - 1, 0)], logs[min(i + 1, logs.size - 1)]
    from scipy.optimize import minimize_scalar
    best = minimize_scalar(lambda v: -_last_crossing(math.exp(v), S, target),
                           bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
    return math.degrees(max(vals[i], -best.fun))
