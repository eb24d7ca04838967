"""Outputs of the discharge (:mod:`fem.dynamic`): the wall-profile dataset of its recorded
states and the ``.vtu`` series of their fields.

:func:`discharge_dataset`: the wall-profile dataset with ``time`` = 0 (the static state) and the
output times reached, profiles by :func:`fem.post.wall_profile_arrays` of each state on its own
mesh, interpolated onto the static wall points' s grid (one fixed grid for the whole history
across rezonings); the record of every rezoning on a ``rezoning`` dimension
(:data:`REZONING_VARIABLES`, the wall pressure just before and after, the meshes); the
overpressure factor C(time, s) = p_n / p_n,static where p_n,static ≥ ``OVERPRESSURE_FLOOR`` ×
its maximum (and p_n − p_n,static in Pa everywhere); the developed friction ``mu_mob``; the
energy series; the mass account and the yielding volume (:func:`grain_measures`); the mesh and
the fields of every recorded state (:func:`snapshot_fields`). :func:`field_writer` writes those
fields as a ``.vtu`` series while the run records them.
"""

from __future__ import annotations

import json
from types import SimpleNamespace
from typing import Callable

import numpy as np
import xarray as xr

from bench import schema
from fem import axisym, post
from fem.dynamic import DischargeResult, Snapshot
from fem.rezone_mesh import clipped_volumes

OVERPRESSURE_FLOOR = 0.05  # C(time, s) is reported where p_n_static ≥ this × max p_n_static
#: A wall node further from the wall than this many mean wall-element lengths has fallen through
#: the outlet (its projection is clipped onto a wall vertex) and is left out of the profiles.
OFF_WALL_GAP = 0.5


def state_view(model, snap: Snapshot):
    """A recorded state seen as a static result (model, u, forces, last trial), so that the
    static post-processing (:mod:`fem.post`) serves every snapshot alike (on its own mesh)."""
    model = snap.model if snap.model is not None else model
    return SimpleNamespace(model=model, u=snap.u, forces=snap.trial["forces"],
                           history=[SimpleNamespace(trial=snap.trial)],
                           state=model.commit(snap.trial))


def element_vertical_stress(model, snap: Snapshot) -> np.ndarray:
    """Element mean of the vertical Cauchy stress, compression positive, (nel,)."""
    view = state_view(model, snap)
    sigma_zz = post.cauchy(view)[1, 1]
    w = axisym.volume_weight(view.model.basis)   # model.weight is zero on passed elements
    return -np.sum(sigma_zz * w, axis=1) / np.sum(w, axis=1)


def _profiles_on_grid(scene, model, snaps: list[Snapshot], grid: np.ndarray | None = None):
    """Wall-profile arrays of ``snaps`` on the s grid ``grid`` (default: the first's)."""
    arrays = []
    for snap in snaps:
        view = state_view(model, snap)
        arrays.append(dict(post.wall_profile_arrays(scene, view, passed=snap.passed),
                           wall_element_size=view.model.wall_element_size))
    grid = arrays[0]["s"] if grid is None else grid
    rows = {k: [] for k in ("p_n", "p_t", "p_v", "slipping", "depth", "depth_current")}
    edge = {"p_n": 0.0, "p_t": 0.0, "slipping": 0.0, "p_v": np.nan}
    for a in arrays:
        on_wall = (a["s"] >= -1e-9) & ((a["s"] > 1e-9) | (a["gap"] <= 0.0)) & \
            (a["gap"] <= OFF_WALL_GAP * a["wall_element_size"])
        order = np.argsort(a["s"][on_wall], kind="stable")
        s_now = a["s"][on_wall][order]
        for k in rows:
            values = np.asarray(a[k], float)[on_wall][order]
            rows[k].append(np.interp(grid, s_now, values, left=edge.get(k), right=values[-1])
                           if s_now.size else np.full_like(grid, edge.get(k, np.nan)))
    return arrays[0], {k: np.array(v) for k, v in rows.items()}


def discharge_profiles(scene, model, result: DischargeResult) -> dict[str, np.ndarray]:
    """Wall profiles of every snapshot on the static wall points (the s grid of the static
    state, :func:`fem.post.wall_profile_arrays`), whatever mesh the snapshot is on.

    A dynamic profile is interpolated linearly in the current arc length onto that grid, from
    the wall nodes still on the wall (s ≥ 0 and in contact, or above the outlet edge); a grid
    point below the lowest of them (the grain has slid away from the outlet edge) gets p = 0,
    one above the highest (the free surface has sunk by millimetres) that node's value.
    ``depth`` (time, s) is the material depth of the grain at each grid point at that time
    (it changes as the grain slides down the wall), ``depth_current`` the depth below the
    current equivalent surface; passed elements give no wall point and no p_v.
    """
    base, out = _profiles_on_grid(scene, model, result.snapshots)
    out.update(s=base["s"], r=base["r"], y=base["y"], part=base["part"],
               time=np.array([snap.t for snap in result.snapshots]))
    return out


def overpressure(p_n: np.ndarray, p_n_static: np.ndarray, floor: float = OVERPRESSURE_FLOOR
                 ) -> np.ndarray:
    """C(time, s) = p_n / p_n_static where p_n_static ≥ floor · max p_n_static, else NaN
    (DESIGN §4: near the free surface and the outlet report differences in Pa instead)."""
    ok = p_n_static >= floor * np.max(p_n_static)
    return np.where(ok[None, :], p_n / np.where(ok, p_n_static, 1.0)[None, :], np.nan)


#: Rezoning record entries written as variables on the ``rezoning`` dimension: (units, label).
REZONING_VARIABLES = {
    "time_s": ("s", "time of the rezoning since the outlet opened"),
    "scheduled": ("1", "rezoning at a scheduled time, analysis.rezone_times (1), or by the "
                       "mesh monitor (0)"),
    "elements_before": ("1", "elements of the old mesh"),
    "active_elements_before": ("1", "elements of the old mesh still carrying load"),
    "elements_after": ("1", "elements of the new mesh"),
    "triangles_after": ("1", "degenerate quads (triangles) of the new mesh"),
    "nodes_before": ("1", "nodes of the old active mesh"),
    "nodes_after": ("1", "nodes of the new mesh"),
    "volume_change": ("1", "relative change of the grain volume above the outlet plane"),
    "mass_change": ("1", "relative change of the grain mass above the outlet plane"),
    "mass_before_kg": ("kg", "grain mass of the old mesh above the outlet plane"),
    "mass_after_kg": ("kg", "grain mass of the new mesh"),
    "mass_dropped_kg": ("kg", "grain mass below the outlet plane dropped by the rezoning (the "
                              "passed elements included)"),
    "mass_dropped_passed_kg": ("kg", "of which elements that had passed the outlet before"),
    "density_correction": ("1", "factor on the interpolated densities that keeps the mass"),
    "momentum_before_z": ("kg m/s", "vertical momentum of the old grain above the outlet plane"),
    "momentum_after_z": ("kg m/s", "vertical momentum of the new mesh after the correction"),
    "velocity_correction_z": ("m/s", "mean vertical velocity correction for the momentum "
                                     "(proportional to the local speed)"),
    "zz_stress_error": ("1", "Zienkiewicz-Zhu indicator |sigma* - sigma_h| / |sigma_h| of the "
                             "old stress"),
    "pressure_integral_change": ("1", "relative change of the volume integral of the mean "
                                      "pressure through the transfer"),
    "points_outside_old_mesh": ("1", "new nodes and quadrature points in no old element "
                                     "(values extrapolated)"),
    "yield_returns": ("1", "quadrature points returned onto the yield surface"),
    "max_return_ratio": ("1", "largest stress change by that return over the stress norm"),
    "acceleration_correction_z": ("m/s2", "mean vertical acceleration correction for the "
                                          "momentum balance of the grain kept (proportional "
                                          "to the local acceleration)"),
    "equilibrium_residual_before": ("1", "residual of R + M a relative to the weight, as "
                                         "transferred (a interpolated)"),
    "equilibrium_residual_projected": ("1", "the same with a balanced and after the "
                                            "stress projection (nodes fixed, "
                                            "fem.rezone.project_equilibrium)"),
    "equilibrium_residual_after": ("1", "the same after the equilibrium iterations: the "
                                        "restart's acceleration solves M a = -R - C v, so this "
                                        "imbalance is its change from the balanced one, "
                                        "|M (a - a_balanced)| relative to the weight"),
    "kinetic_energy_before_J": ("J", "kinetic energy of the old mesh"),
    "kinetic_energy_after_J": ("J", "kinetic energy of the new mesh"),
    "kinetic_energy_old_field_J": ("J", "kinetic energy of the old grain above the outlet plane"),
    "stored_energy_before_J": ("J", "stored elastic energy of the old grain above the outlet "
                                    "plane"),
    "stored_energy_transferred_J": ("J", "stored elastic energy on the new mesh after the "
                                         "transfer"),
    "stored_energy_after_J": ("J", "stored elastic energy on the new mesh after the "
                                   "equilibrium iterations"),
    "min_angle_after_deg": ("degree", "smallest corner angle of the new mesh"),
    "min_jacobian_after": ("1", "smallest Jacobian ratio of the new mesh"),
}


def _padded(rows_per_field: list[list[np.ndarray]], n: int) -> np.ndarray:
    """Rows of different lengths (each field a list of 1-D arrays) as one float array
    (fields, rows, n), NaN-padded."""
    out = np.full((len(rows_per_field), len(rows_per_field[0]), n), np.nan)
    for f, rows in enumerate(rows_per_field):
        for i, r in enumerate(rows):
            out[f, i, :r.shape[0]] = r
    return out


def _padded_meshes(meshes: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray,
                                                                          np.ndarray]:
    """Meshes (x (2, nnodes), t (4, nel)) of different sizes as node positions (2, meshes,
    max nnodes), NaN-padded, and cells (meshes, max nel, 4), −1-padded."""
    pos = _padded([[x[0] for x, _ in meshes], [x[1] for x, _ in meshes]],
                  max(x.shape[1] for x, _ in meshes))
    cells = np.full((len(meshes), max(t.shape[1] for _, t in meshes), 4), -1, np.int32)
    for i, (_, t) in enumerate(meshes):
        cells[i, :t.shape[1]] = t.T
    return pos, cells


def rezoning_variables(scene, model, result: DischargeResult, grid: np.ndarray) -> dict:
    """The record of every rezoning as variables on the ``rezoning`` dimension, with the wall
    pressure just before and just after it on the static s grid, and the meshes (Fig. 6)."""
    if not result.rezonings:
        return {}
    dim = "rezoning"
    out = {}
    for key, (units, label) in REZONING_VARIABLES.items():
        out[f"rezoning_{key}"] = xr.DataArray(
            np.array([float(e["record"][key]) for e in result.rezonings]), dims=(dim,),
            attrs={"units": units, "long_name": label})
    _, before = _profiles_on_grid(scene, model, [e["before"] for e in result.rezonings], grid)
    _, after = _profiles_on_grid(scene, model, [e["after"] for e in result.rezonings], grid)
    what = {"p_n": "normal wall pressure", "p_t": "wall friction"}
    for k in ("p_n", "p_t"):
        for tag, rows in (("before", before), ("after", after)):
            out[f"rezoning_{k}_{tag}"] = xr.DataArray(rows[k], dims=(dim, "s"), attrs={
                "units": "Pa", "long_name": f"{what[k]} just {tag} the rezoning"})
    meshes = [e["mesh_before"] for e in result.rezonings] + \
        [e["mesh_after"] for e in result.rezonings]
    pos, cells = _padded_meshes(meshes)
    nr = len(result.rezonings)
    which = ["before"] * nr + ["after"] * nr
    mdim = ("rezoning_mesh", "rezoning_node")
    out.update({
        "rezoning_mesh_node_r": xr.DataArray(pos[0], dims=mdim, attrs={
            "units": "m", "long_name": "node radius of the meshes before and after each "
                                       "rezoning (NaN padding)"}),
        "rezoning_mesh_node_z": xr.DataArray(pos[1], dims=mdim, attrs={
            "units": "m", "long_name": "node height of the meshes before and after each "
                                       "rezoning (NaN padding)"}),
        "rezoning_mesh_cells": xr.DataArray(cells, dims=("rezoning_mesh", "rezoning_cell",
                                                         "corner"), attrs={
            "units": "1", "long_name": "quad corners of those meshes (−1 padding; a repeated "
                                       "corner is a triangle)"}),
        "rezoning_mesh_kind": xr.DataArray(np.array(which), dims=("rezoning_mesh",), attrs={
            "units": "1", "long_name": "mesh just before or just after the rezoning"}),
        "rezoning_mesh_index": xr.DataArray(np.array(list(range(nr)) * 2), dims=(
            "rezoning_mesh",), attrs={"units": "1", "long_name": "rezoning of that mesh"}),
    })
    return out


def baseline_profile(scene, static_result, grid: np.ndarray) -> np.ndarray:
    """p_n of another static solve ``static_result`` (:func:`fem.static.solve_static`) at the
    wall points ``grid`` (s) of the discharge dataset."""
    u = static_result.u
    snap = Snapshot(0.0, u, np.zeros_like(u), static_result.history[-1].trial,
                    np.zeros(static_result.model.mesh.t.shape[1], bool), model=static_result.model)
    return _profiles_on_grid(scene, static_result.model, [snap], grid)[1]["p_n"][0]


def discharge_dataset(scene, model, result: DischargeResult, *, run_time_s: float,
                      static_stats: dict | None = None, baseline=None):
    """The wall-profile dataset of the discharge (``time`` = snapshot times, 0 = static) with
    the overpressure factor, the pressure change, slip flags, the energy series and the record
    of every rezoning (dimension ``rezoning``). ``baseline``: another static solve whose p_n C
    divides by instead of the static step's (``analysis.overpressure_baseline``)."""

    prof = discharge_profiles(scene, model, result)
    p_static = prof["p_n"][0] if baseline is None else baseline_profile(scene, baseline,
                                                                         prof["s"])
    kind = scene.analysis.overpressure_baseline
    energy = result.energy
    e_dim = "energy_time"
    extra = {
        "p_n_static": xr.DataArray(p_static, dims=("s",), attrs={
            "units": "Pa", "baseline": kind, "long_name": "normal wall pressure of the static "
            "filling step" if kind == "static" else "normal wall pressure of an elastic static "
            "solve of the same silo (analysis.overpressure_baseline)"}),
        "overpressure": xr.DataArray(overpressure(prof["p_n"], p_static), dims=("time", "s"),
                                     attrs={"units": "1", "long_name":
                                            "overpressure factor p_n / p_n_static (NaN where "
                                            f"p_n_static < {OVERPRESSURE_FLOOR:g} max)"}),
        "p_n_change": xr.DataArray(prof["p_n"] - p_static[None, :], dims=("time", "s"), attrs={
            "units": "Pa", "long_name": "normal wall pressure minus the static one"}),
        "slipping": xr.DataArray(prof["slipping"], dims=("time", "s"), attrs={
            "units": "1", "long_name": "grain slips on the wall (1) or sticks (0), interpolated"}),
        e_dim: xr.DataArray(energy["time"], dims=(e_dim,), attrs={
            "units": "s", "long_name": "time of the energy record since the outlet opened"}),
    }
    labels = {"kinetic": "kinetic energy change", "elastic": "stored elastic energy change",
              "plastic_dissipation": "plastic dissipation (from the law's states)",
              "work_gravity": "work of gravity", "work_contact": "work of the wall contact forces",
              "damping_dissipation": "dissipation by mass-proportional damping",
              "passed": "kinetic and stored energy taken out by the elements that passed",
              "internal_work": "work of the internal forces (trapezoidal, nodal forces)",
              "numerical_dissipation": "numerical dissipation of the integrator (balance rest "
                                       "with every other term computed on its own)"}
    for k, label in labels.items():
        extra[f"energy_{k}"] = xr.DataArray(energy[k], dims=(e_dim,), attrs={
            "units": "J", "long_name": f"{label} since the outlet opened"})
    extra.update(snapshot_fields(scene, model, result))
    inside, below, dropped, plastic = (np.array(v) for v in zip(
        *(grain_measures(model, snap) for snap in result.snapshots)))
    extra["mass_inside_kg"] = xr.DataArray(inside, dims=("time",), attrs={
        "units": "kg", "long_name": "grain mass above the outlet plane (elements not passed; "
                                    "an element cut by the plane by its volume above it)"})
    extra["mass_below_outlet_kg"] = xr.DataArray(below, dims=("time",), attrs={
        "units": "kg", "long_name": "grain mass of the mesh below the outlet plane (passed "
                                    "elements and the parts of the others below it)"})
    extra["mass_dropped_kg"] = xr.DataArray(dropped, dims=("time",), attrs={
        "units": "kg", "long_name": "grain mass dropped below the outlet by the rezonings so far"})
    extra["mass_discharged_kg"] = xr.DataArray(below + dropped, dims=("time",), attrs={
        "units": "kg", "long_name": "grain mass that has passed the outlet plane"})
    extra["plastic_volume_m3"] = xr.DataArray(np.array(plastic), dims=("time",), attrs={
        "units": "m3", "long_name": "current volume of the grain yielding at that time"})
    extra.update(rezoning_variables(scene, model, result, prof["s"]))
    an = scene.analysis
    stats = {**(static_stats or {}), **{f"discharge_{k}": v for k, v in result.stats.items()}}
    attrs = schema.provenance(
        scene, source_kind="fem", phase="discharge", run_time_s=run_time_s, solver_stats=stats,
        title=f"FE discharge of {scene.name}: {an.integrator} (alpha = {an.alpha:g}), "
              f"{len(result.rezonings)} rezonings, stopped by {result.stop_reason} at "
              f"t = {result.last_time:.4g} s",
        references="Martinez, Alfaro, Doblare, Eng. Struct. 24 (2002) 1561-1574, sections 2.2 "
                   "and 4; Hilber, Hughes, Taylor, Earthq. Eng. Struct. Dyn. 5 (1977) 283-292; "
                   "Zienkiewicz, Zhu, Int. J. Numer. Meth. Eng. 33 (1992) 1331-1364")
    attrs.update(stop_reason=result.stop_reason, last_time_s=float(result.last_time),
                 overpressure_floor=OVERPRESSURE_FLOOR, rezonings=len(result.rezonings))
    if result.rezonings:
        attrs["rezoning_element_codes"] = json.dumps(
            [e["record"]["element_codes"] for e in result.rezonings])
    return schema.wall_profile(s=prof["s"], r=prof["r"], y=prof["y"], part=prof["part"],
                               depth=prof["depth"], p_n=prof["p_n"], p_t=prof["p_t"],
                               p_v=prof["p_v"], time=prof["time"], attrs=attrs, extra=extra,
                               depth_current=prof["depth_current"])


def grain_measures(model, snap: Snapshot) -> tuple[float, float, float, float]:
    """The mass account and the yielding volume of a snapshot: (mass above the outlet plane,
    mass of the mesh below it, mass dropped by the rezonings so far, current volume of the
    yielding grain). Element masses are ρ_ref V_ref; an element not passed counts above the
    plane by its current volume fraction above z = 0 (:func:`fem.rezone_mesh.clipped_volumes`),
    a passed one below; the three masses add up to the mass filled. The yielding elements are
    those not passed with a quadrature point on the cone or the apex."""
    mdl = snap.model if snap.model is not None else model
    keep = ~snap.passed
    vol, above = clipped_volumes(mdl.positions(snap.u), mdl.mesh.t)
    mass = axisym.volume_weight(mdl.basis).sum(axis=1) * np.broadcast_to(
        np.asarray(mdl.density, float), keep.shape)
    frac = np.where(keep & (vol > 0), above / np.where(vol > 0, vol, 1.0), 0.0)
    inside = float(np.sum(mass * frac))
    mode = snap.trial["material"].get("mode")
    yielding = keep & (np.zeros(keep.shape, bool) if mode is None else np.any(mode != 0, axis=1))
    return inside, float(np.sum(mass)) - inside, float(mdl.mass_dropped_kg), \
        float(np.sum(vol[yielding]))


def snapshot_fields(scene, model, result: DischargeResult) -> dict:
    """The mesh and the fields of every snapshot as dataset variables (dims time, node / cell),
    so that contour figures need the dataset only: current node positions, vertical
    displacement since the outlet opened, equivalent plastic strain, vertical Cauchy stress
    (compression positive) and the passed-element flag. After a rezoning the snapshots lie on
    other meshes: node and cell arrays are padded with NaN to the largest mesh,
    ``cell_nodes`` is the first mesh's connectivity (−1 padding) and ``time_cell_nodes``
    every snapshot's own."""
    u_static = result.snapshots[0].u
    pos, uz, eqps, szz, passed, conn = [], [], [], [], [], []
    for snap in result.snapshots:
        mdl = snap.model if snap.model is not None else model
        u_open = snap.u - u_static if snap.u_open is None else snap.u_open
        pos.append(mdl.positions(snap.u))
        uz.append(u_open[mdl.basis.nodal_dofs[1]])
        gone = np.where(snap.passed, np.nan, 1.0)   # passed elements: no field values
        eqps.append(snap.trial["material"]["eqps"].mean(axis=1) * gone)
        szz.append(element_vertical_stress(model, snap) * gone)
        passed.append(snap.passed.astype(float))
        conn.append(mdl.mesh.t)
    (r_nodes, z_nodes), cells = _padded_meshes(list(zip(pos, conn)))
    n_nodes, n_cells = r_nodes.shape[1], cells.shape[1]
    uz, eqps, szz, passed = _padded([uz], n_nodes)[0], *_padded([eqps, szz, passed], n_cells)
    tn, tc = ("time", "node"), ("time", "cell")
    out = {
        "node_r": xr.DataArray(r_nodes, dims=tn, attrs={"units": "m", "long_name":
                                                        "current radius of the mesh node"}),
        "node_z": xr.DataArray(z_nodes, dims=tn, attrs={"units": "m", "long_name":
                                                        "current height of the mesh node"}),
        "cell_nodes": xr.DataArray(cells[0], dims=("cell", "corner"),
                                   attrs={"units": "1", "long_name":
                                          "node indices of each quad, counter-clockwise"}),
        "u_z_discharge": xr.DataArray(uz, dims=tn, attrs={
            "units": "m", "long_name": "vertical displacement since the outlet opened"}),
        "eqps": xr.DataArray(eqps, dims=tc, attrs={
            "units": "1", "long_name": "equivalent plastic strain (element mean; NaN on "
                                       "passed elements)"}),
        "vertical_stress": xr.DataArray(szz, dims=tc, attrs={
            "units": "Pa", "long_name": "vertical Cauchy stress, compression positive "
                                        "(element mean; NaN on passed elements)"}),
        "passed": xr.DataArray(passed, dims=tc, attrs={
            "units": "1", "long_name": "element has passed the outlet (1) and carries no load"}),
    }
    if result.rezonings:
        out["time_cell_nodes"] = xr.DataArray(cells, dims=("time", "cell", "corner"), attrs={
            "units": "1", "long_name": "node indices of each quad of the snapshot's mesh "
                                       "(−1 padding; a repeated corner is a triangle)"})
    return out


def field_writer(model, scene, writer, u_static: np.ndarray) -> Callable[[Snapshot], None]:
    """A snapshot callback writing the .vtu series: displacement since the outlet opened
    (its vertical component shows the Kvapil ellipses, seed Fig. 10a), total displacement,
    velocity, equivalent plastic strain, vertical Cauchy stress (compression positive) and
    the passed-element flag (each snapshot on its own mesh)."""

    def write(snap: Snapshot) -> None:
        mdl = snap.model if snap.model is not None else model
        gone = np.where(snap.passed, np.nan, 1.0)   # passed elements: no field values
        eqps = snap.trial["material"]["eqps"].mean(axis=1) * gone
        u_open = snap.u - u_static if snap.u_open is None else snap.u_open
        du = u_open[mdl.basis.nodal_dofs]
        writer.write(snap.t, mdl.positions(snap.u), mdl.mesh.t,
                     point_data={"displacement_discharge": du,
                                 "vertical_displacement_discharge": du[1],
                                 "displacement": snap.u[mdl.basis.nodal_dofs],
                                 "velocity": snap.v[mdl.basis.nodal_dofs]},
                     cell_data={"equivalent_plastic_strain": eqps,
                                "vertical_stress": element_vertical_stress(model, snap) * gone,
                                "passed": snap.passed.astype(float)})
    return write

