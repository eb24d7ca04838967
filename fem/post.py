"""Post-processing of a static FE state: the wall-profile dataset (DESIGN §4) and fields.

- Wall pressures from the nodal contact forces: p_n = N/A and p_t = T/A of each node–segment
  pair, A the node's tributary wall area ∫ N_i 2πr ds on that segment in the deformed
  configuration; p_t > 0 when the grain drags the wall towards the outlet (DESIGN §3). A node
  at a corner of the wall gives one point per segment, from the recovered stress
  (:func:`corner_tractions`), so that no value mixes two walls.
- s is the arc length of the wall point from the outlet edge upward; r, y that point (current
  configuration). ``depth`` is the material depth below the equivalent surface of the filled,
  undeformed grain; ``depth_current`` the depth below the current equivalent surface.
- p_v: the mean Cauchy σ_zz (compression positive) over the horizontal cross-section of the
  deformed grain at the height of each wall point, ∫σ_zz 2πr dr / (π r_w²), evaluated from the
  nodal (L2-projected) stress with ``SECTION_POINTS`` Gauss–Legendre points in r.
- Janssen fit (seed §3, best-fit Janssen curve; research note fem.md §3.1): p_n(z) =
  (γR/2μ)(1 − e^{−2μKz/R}) over the cylinder points from one radius below the surface, on the
  material depth, least squares in K, stored with its RMS residual, the friction assumed and a
  meaningfulness flag as attributes and the fitted curve as ``p_n_janssen``.
"""

from __future__ import annotations

import numpy as np
import skfem
import xarray as xr
from scipy.optimize import minimize_scalar

from bench import schema
from fem import axisym
from fem.mesh import quad_mesh

PROFILE_PARTS = ("hopper", "bottom", "cylinder")
SECTION_POINTS = 32
REFERENCES = ("Martinez, Alfaro, Doblare, Eng. Struct. 24 (2002) 1561-1574 (seed, sections 2-3); "
              "Janssen, Z. Ver. Dtsch. Ing. 39 (1895) 1045-1049")


def cauchy(result) -> np.ndarray:
    """Cauchy stress (3, 3, nel, nqp), tension positive, of the final state."""
    F = result.model.deformation_gradient(result.u)
    return axisym.cauchy_stress(F, result.history[-1].trial["stress"])


def nodal_field(model, u, values: np.ndarray, passed: np.ndarray | None = None) -> np.ndarray:
    """L2 projection of quadrature values (nel, nqp) onto nodal bilinears, deformed mesh; over
    the elements not ``passed`` only (NaN at the nodes of passed elements alone)."""
    cells = model.mesh.t if passed is None else model.mesh.t[:, ~passed]
    vals = values if passed is None else values[~passed]
    used = np.unique(cells)
    index = np.full(model.mesh.p.shape[1], -1)
    index[used] = np.arange(used.size)
    mesh = quad_mesh(model.positions(u)[:, used], index[cells])
    basis = skfem.Basis(mesh, skfem.ElementQuad1(), intorder=2)
    mass = skfem.BilinearForm(lambda a, b, w: a * b).assemble(basis)
    rhs = skfem.LinearForm(lambda v, w: w["f"] * v).assemble(basis, f=vals)
    out = np.full(model.mesh.p.shape[1], np.nan)
    out[used] = skfem.solve(mass, rhs)
    return out


def interpolate(x: np.ndarray, cells: np.ndarray, nodal: np.ndarray,
                pts: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of ``nodal`` at points (2, n) of the quad mesh (x, cells); NaN
    outside. Candidates by bounding box, then a vectorised Newton inversion of the map."""
    xc = x[:, cells]                                             # (2, 4, nel)
    lo, hi = xc.min(axis=1), xc.max(axis=1)
    tol = 1e-9 * (1 + np.abs(x).max())
    cand = np.all((pts[:, :, None] >= lo[:, None, :] - tol) &
                  (pts[:, :, None] <= hi[:, None, :] + tol), axis=0)   # (n, nel)
    ip, ie = np.nonzero(cand)
    c = xc[:, :, ie]                                             # (2, 4, m)
    target = pts[:, ip]
    xi = np.zeros((2, ip.size))
    sr, sz = np.array([-1, 1, 1, -1]), np.array([-1, -1, 1, 1])
    for _ in range(8):
        n = 0.25 * (1 + sr[:, None] * xi[0]) * (1 + sz[:, None] * xi[1])      # (4, m)
        dn0 = 0.25 * sr[:, None] * (1 + sz[:, None] * xi[1])
        dn1 = 0.25 * sz[:, None] * (1 + sr[:, None] * xi[0])
        res = np.einsum("kam,am->km", c, n) - target
        j = np.stack([np.einsum("kam,am->km", c, dn0), np.einsum("kam,am->km", c, dn1)], 1)
        det = j[0, 0] * j[1, 1] - j[0, 1] * j[1, 0]
        xi = xi - np.stack([j[1, 1] * res[0] - j[0, 1] * res[1],
                            -j[1, 0] * res[0] + j[0, 0] * res[1]]) / det
    inside = np.all(np.abs(xi) <= 1 + 1e-8, axis=0)
    n = 0.25 * (1 + sr[:, None] * xi[0]) * (1 + sz[:, None] * xi[1])
    vals = np.einsum("am,am->m", nodal[cells[:, ie]], n)
    out = np.full(pts.shape[1], np.nan)
    out[ip[inside]] = vals[inside]
    return out


def section_means(x: np.ndarray, cells: np.ndarray, nodal: np.ndarray, heights: np.ndarray,
                  radii: np.ndarray) -> np.ndarray:
    """∫ f 2πr dr / (π r_w²) over r ∈ [0, r_w] at each height on the deformed mesh; NaN where
    the line leaves the grain."""
    xg, wg = np.polynomial.legendre.leggauss(SECTION_POINTS)
    frac = 0.5 * (xg + 1)
    r = radii[:, None] * frac[None, :]
    pts = np.vstack([r.ravel(), np.repeat(heights, SECTION_POINTS)])
    vals = interpolate(x, cells, nodal, pts).reshape(r.shape)
    return (vals * frac[None, :] * wg[None, :]).sum(axis=1)  # = 2/r_w² ∫ f r dr


def janssen_fit(depth: np.ndarray, p_n: np.ndarray, *, unit_weight: float, radius: float,
                friction: float) -> tuple[float, np.ndarray, float]:
    """Least-squares K of the Janssen wall pressure γR/(2μ)(1 − exp(−2μKz/R)) (p = Kγz for
    μ = 0); returns (K, fitted curve, RMS residual in Pa)."""
    depth = np.asarray(depth, float)

    def curve(k):
        if friction <= 0:
            return k * unit_weight * depth
        return unit_weight * radius / (2 * friction) * (1 - np.exp(-2 * friction * k * depth
                                                                    / radius))

    if friction <= 0:
        k = float(np.dot(unit_weight * depth, p_n) / np.dot(unit_weight * depth,
                                                              unit_weight * depth))
    else:
        k = float(minimize_scalar(lambda k: np.sum((curve(k) - p_n) ** 2), bounds=(1e-4, 20.0),
                                  method="bounded", options={"xatol": 1e-10}).x)
    fit = curve(k)
    return k, fit, float(np.sqrt(np.mean((fit - p_n) ** 2)))


def cylinder_janssen_fit(scene, part, depth, p_n):
    """The Janssen fit of the FE wall pressure (seed §3): least squares in K over the cylinder
    points from one radius below the equivalent surface down (the free-surface layer, where the
    grain is not in the Janssen state, left out), on the material depth, with the scene's wall
    friction μ. Returns the points used, K, the fitted curve, its RMS residual and attributes
    that record the friction assumed and whether the fit means anything: where μ exceeds the
    grain's tan φ the wall cannot mobilise μ (the grain shears along it instead) and K of a
    fit with μ is not a lateral pressure ratio (``janssen_fit_meaningful`` = 0)."""
    import math
    use = (np.asarray(part) == "cylinder") & (np.asarray(depth) >= scene.silo.radius)
    mu = scene.wall.friction
    k, fit, rms = janssen_fit(np.asarray(depth)[use], np.asarray(p_n)[use],
                              unit_weight=scene.unit_weight, radius=scene.silo.radius,
                              friction=mu)
    shears = scene.solid.model == "drucker-prager" and \
        mu > math.tan(math.radians(scene.solid.friction_angle))
    attrs = {"janssen_friction": float(mu), "janssen_min_depth_m": float(scene.silo.radius),
             "janssen_points": int(use.sum()), "janssen_depth": "material",
             "janssen_fit_meaningful": int(not shears)}
    return use, k, fit, rms, attrs


def _nearest_segment(wall, pts: np.ndarray) -> np.ndarray:
    """Index of the wall segment closest to each point (n, 2)."""
    rel = pts[:, None, :] - wall.vertices[None, :-1, :]
    along = np.clip(np.einsum("nsk,sk->ns", rel, wall.direction), 0.0, wall.length)
    foot = wall.vertices[None, :-1, :] + along[..., None] * wall.direction[None]
    return np.argmin(np.hypot(*(pts[:, None, :] - foot).transpose(2, 0, 1)), axis=1)


def segment_areas(model, x: np.ndarray) -> np.ndarray:
    """Tributary wall area ∫ N_i 2πr ds of each slave node on each wall segment (ns, nseg),
    current configuration: each wall edge of the mesh belongs to the segment nearest to its
    midpoint, so a node at a corner of the wall has an area on both segments; each edge's
    part in the area of either node is ``model.wall_share``, as in the contact's areas
    (:func:`fem.rezone.contact_share`)."""
    fa, fb = model._wall_facets
    seg = _nearest_segment(model.wall, (0.5 * (x[:, fa] + x[:, fb])).T)
    length = np.hypot(*(x[:, fb] - x[:, fa]))
    share = model.wall_share
    where = np.full(x.shape[1], -1)
    where[model.slave_nodes] = np.arange(model.slave_nodes.size)
    out = np.zeros((model.slave_nodes.size, len(model.wall.parts)))
    np.add.at(out, (where[fa], seg),
              share[0] * 2 * np.pi * length * (2 * x[0, fa] + x[0, fb]) / 6)
    np.add.at(out, (where[fb], seg),
              share[1] * 2 * np.pi * length * (2 * x[0, fb] + x[0, fa]) / 6)
    return out


def equivalent_surface(silo, volume: float) -> float:
    """Height of the level surface that holds ``volume`` of grain in the silo (cone frustum
    π h (R² + R r_o + r_o²)/3 of the hopper, then the cylinder)."""
    r, ro, hh = silo.radius, silo.outlet_radius, silo.hopper_height
    v_hopper = np.pi * hh * (r * r + r * ro + ro * ro) / 3.0
    if volume >= v_hopper or hh == 0.0:
        return hh + (volume - v_hopper) / (np.pi * r * r)
    from scipy.optimize import brentq
    t = (r - ro) / hh
    return float(brentq(lambda z: np.pi * z * (ro * ro + ro * (ro + z * t) + (ro + z * t) ** 2)
                        / 3.0 - volume, 0.0, hh))


def current_grain_volume(model, u: np.ndarray, passed: np.ndarray | None = None) -> float:
    """Volume of the grain above the outlet plane in the current configuration (elements that
    have passed the outlet left out; an element cut by the plane counted by its part above)."""
    from fem.rezone_mesh import clipped_volumes
    cells = model.mesh.t if passed is None else model.mesh.t[:, ~passed]
    return float(np.sum(clipped_volumes(model.positions(u), cells)[1]))


def wall_profile_arrays(scene, result, passed: np.ndarray | None = None) -> dict:
    """The wall-profile quantities of a state as arrays, ordered by s.

    One wall point per slave node and wall segment on which the node has a tributary area
    (:func:`segment_areas`), p_n and p_t its contact forces over its area; a node at a corner
    (the transition, a flat bottom's edge) gives one point on each side (the upper at least
    ``schema.CORNER_JUMP`` further along s) with the traction of the recovered stress on that
    side (:func:`corner_tractions`), so that no value mixes two walls; the outlet plate gives
    none. ``depth`` is the material depth below the equivalent surface of the filled,
    undeformed grain (``model.material_height``: the reference height of the grain at that
    node, carried through rezonings), ``depth_current`` the depth below the current
    equivalent surface (:func:`equivalent_surface` of :func:`current_grain_volume`). Nodes of
    ``passed`` elements only (they have left the silo) give no point, and passed elements
    enter no field."""
    model, cf = result.model, result.forces
    wall = model.wall
    x = model.positions(result.u)
    area = segment_areas(model, x)
    profile = np.array([p != "outlet" for p in wall.parts])
    keep = np.ones(model.slave_nodes.size, bool)
    if passed is not None and np.any(passed):
        inside = np.zeros(x.shape[1], bool)
        inside[model.mesh.t[:, ~passed].ravel()] = True
        keep = inside[model.slave_nodes]
    i, k = np.nonzero((area > 0) & profile[None, :] & keep[:, None])
    xs = x[:, model.slave_nodes[i]].T
    xi = np.clip(np.einsum("nk,nk->n", xs - wall.vertices[k], wall.direction[k]), 0.0,
                 wall.length[k])
    point = wall.vertices[k] + xi[:, None] * wall.direction[k]
    first = next(p for p in wall.parts if p != "outlet")
    s = wall.s_vertex[k] + xi - wall.part_start(first)
    order = np.lexsort((k, s))
    i, k, s, point = i[order], k[order], s[order], point[order]
    s = s + schema.CORNER_JUMP * (np.concatenate([[False], np.diff(s) <= 0]))
    a = area[i, k]
    node = model.slave_nodes[i]
    surface_now = equivalent_surface(scene.silo, current_grain_volume(model, result.u, passed))
    sig = cauchy(result)
    nodal = nodal_field(model, result.u, -sig[1, 1], passed)
    p_v = section_means(x, model.mesh.t if passed is None else model.mesh.t[:, ~passed], nodal,
                        point[:, 1], point[:, 0])
    p_n, p_t = cf.pair_normal_force[i, k] / a, cf.pair_tangential_force[i, k] / a
    corner = np.count_nonzero(area > 0, axis=1)[i] > 1
    if np.any(corner):
        p_n[corner], p_t[corner] = corner_tractions(model, result.u, sig, node[corner],
                                                    k[corner], nodal, passed)
    return dict(s=s, r=point[:, 0], y=point[:, 1], part=np.asarray(wall.parts)[k],
                depth=scene.surface_height - model.material_height[node],
                depth_current=surface_now - point[:, 1], p_n=p_n, p_t=p_t,
                p_v=p_v, slipping=cf.pair_slipping[i, k], gap=cf.pair_gap[i, k], node=node)


def corner_tractions(model, u, sigma, nodes, segments, sigma_zz, passed=None):
    """Normal pressure and friction on each wall segment at the corner ``nodes`` (the
    transition, a flat bottom's edge, the outlet edge) from the recovered nodal stress:
    p_n = n·σ̂·n, p_t = t·σ̂·n with σ̂ the L2-projected Cauchy stress, compression positive,
    n the segment's normal into the grain and t its direction (the force on the grain along
    t per area, the contact's own sign). A corner node touches both walls with one
    displacement, so the split of its contact force between the two segments follows its
    penetrations, not the tractions (at the reference transition 45.7 / 15.1 kPa against
    38.5 / 24.1 kPa at the neighbouring nodes); the stress has one value at the node and a
    traction for each normal."""
    srr = nodal_field(model, u, -sigma[0, 0], passed)[nodes]
    srz = nodal_field(model, u, -sigma[0, 1], passed)[nodes]
    szz = sigma_zz[nodes]
    n, t = model.wall.normal[segments], model.wall.direction[segments]
    sn = np.stack([srr * n[:, 0] + srz * n[:, 1], srz * n[:, 0] + szz * n[:, 1]], axis=1)
    return np.einsum("ni,ni->n", n, sn), np.einsum("ni,ni->n", t, sn)


def _var(dims, values, units, long_name):
    return xr.Variable(dims, np.asarray(values), {"units": units, "long_name": long_name})


def field_variables(result) -> dict:
    """Nodal and cell fields for figures: mesh, displacement, Cauchy stresses, eqps."""
    model = result.model
    sig = cauchy(result)
    w = model.weight
    mean = (sig * w).sum(axis=-1) / w.sum(axis=-1)           # (3, 3, nel)
    eqps = result.state["material"]["eqps"]
    nodes = model.x0
    u = result.u[model.basis.nodal_dofs]
    return {
        "mesh_r": _var(("node",), nodes[0], "m", "reference radius of the mesh node"),
        "mesh_z": _var(("node",), nodes[1], "m", "reference height of the mesh node"),
        "mesh_cells": _var(("cell", "corner"), model.mesh.t.T.astype(np.int32), "1",
                           "node indices of each quadrilateral, counter-clockwise"),
        "u_r": _var(("time", "node"), u[0][None], "m", "radial displacement"),
        "u_z": _var(("time", "node"), u[1][None], "m", "vertical displacement"),
        "sigma_rr": _var(("time", "cell"), -mean[0, 0][None], "Pa",
                         "radial Cauchy stress, compression positive (cell mean)"),
        "sigma_zz": _var(("time", "cell"), -mean[1, 1][None], "Pa",
                         "vertical Cauchy stress, compression positive (cell mean)"),
        "sigma_tt": _var(("time", "cell"), -mean[2, 2][None], "Pa",
                         "hoop Cauchy stress, compression positive (cell mean)"),
        "sigma_rz": _var(("time", "cell"), -mean[0, 1][None], "Pa",
                         "shear Cauchy stress, sign of compression positive (cell mean)"),
        "eqps": _var(("time", "cell"), ((eqps * w).sum(-1) / w.sum(-1))[None], "1",
                     "equivalent plastic strain (cell mean)"),
    }


def wall_profile_dataset(scene, result, *, run_time_s: float = 0.0) -> xr.Dataset:
    """The static wall-profile dataset of ``result`` (a :class:`fem.static.StaticResult`)."""
    a = wall_profile_arrays(scene, result)
    fit_points, k, fit, rms, fit_attrs = cylinder_janssen_fit(scene, a["part"], a["depth"],
                                                               a["p_n"])
    janssen = np.full(a["s"].shape, np.nan)
    janssen[fit_points] = fit
    extra = {
        "p_n_janssen": xr.DataArray(janssen[None], dims=("time", "s"), attrs={
            "units": "Pa", "long_name": "least-squares Janssen fit of p_n over the cylinder"}),
        "slipping": xr.DataArray(a["slipping"].astype(np.int8)[None], dims=("time", "s"),
                                 attrs={"units": "1", "long_name":
                                        "wall node on the Coulomb limit (1) or sticking (0)"}),
        "gap": xr.DataArray(a["gap"][None], dims=("time", "s"), attrs={
            "units": "m", "long_name": "normal contact gap (negative = penetration)"}),
    }
    extra.update({name: xr.DataArray(v.data, dims=v.dims, attrs=v.attrs)
                  for name, v in field_variables(result).items()})
    stats = dict(result.stats)
    stats.update(janssen_K=k, janssen_rms_Pa=rms)

    attrs = schema.provenance(scene, source_kind="fem", phase="filling",
                              title=f"FE static filling, {scene.title}", references=REFERENCES,
                              run_time_s=run_time_s or stats.get("wall_time_s", 0.0),
                              solver_stats=stats)
    attrs.update(fit_attrs)
    attrs.update(janssen_K=k, janssen_rms_residual_Pa=rms,
                 janssen_relative_residual=rms / max(float(np.max(np.abs(fit), initial=0.0)),
                                                     1e-300),
                 max_penetration_m=float(stats["max_penetration_m"]),
                 max_penetration_ratio=float(stats["max_penetration_ratio"]))
    return schema.wall_profile(s=a["s"], r=a["r"], y=a["y"], part=a["part"], depth=a["depth"],
                               p_n=a["p_n"], p_t=a["p_t"], p_v=a["p_v"], attrs=attrs,
                               extra=extra, depth_current=a["depth_current"])


def write_fields(path, result) -> None:
    """Displacement, Cauchy stresses and eqps of the final state as a .vtu (reference mesh;
    warp by ``displacement`` in ParaView)."""
    from fem.vtu import write_vtu
    f = field_variables(result)
    model = result.model
    write_vtu(path, model.x0, model.mesh.t,
              point_data={"displacement": result.u[model.basis.nodal_dofs]},
              cell_data={k: f[k].values[0] for k in ("sigma_rr", "sigma_zz", "sigma_tt",
                                                      "sigma_rz", "eqps")})
