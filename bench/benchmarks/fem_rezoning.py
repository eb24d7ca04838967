"""FE discharge with rezoning: the full reference discharge to 0.5 s (seed §2.2 and §4).

On ``scenes/reference_discharge.toml`` (HHT-α at the scene's step, and central differences),
through the FE source plugin: the median wall time of the discharge step (and of the whole
source), steps, Newton iterations, rezonings and their times, and for every rezoning of the last run
the mass and volume change, the momentum correction, the equilibrium residual and the wall
pressure jump (max |p_n after − p_n before| over the wall and above ``EDGE_ZONE`` m from the
outlet edge, as fractions of the static maximum). Targets, so that the full discharge is an
everyday run on the 2-core machine: under 3 min with HHT-α, under 30 s with central
differences. Archived as ``results/benchmarks/fem_rezoning.nc``.

Sensitivity study (``--study sensitivity``): does the answer depend on when the mesh is
rezoned? The discharge of the same silo on a coarse 6 × 26 mesh with central differences to
0.3 s, rezoned when the smallest corner angle falls below 10°, 20° or 30° (so at different
times and different numbers of times), with 0 and with ``analysis.rezone_equilibrium_iterations``
= 3 equilibrium iterations: the difference of p_n at 0.3 s from the 10° run, as fractions of
the static maximum (max, above ``EDGE_ZONE``, mean). Archived as
``results/benchmarks/fem_rezoning_sensitivity.nc``.

    python -m bench.benchmarks.fem_rezoning [--repeats 3] [--study timing|sensitivity|all]
                                            [section.key=value ...]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

from bench import scene as scenes
from bench.benchmarks import fem_discharge
from bench.benchmarks._common import archive

SCENE = Path("scenes") / "reference_discharge.toml"
DISCHARGE = "fem_discharge"
INTEGRATORS = ("hht", "explicit")
TARGET_S = {"hht": 180.0, "explicit": 30.0}
EDGE_ZONE = 0.3  # m above the outlet edge: the distorted outlet elements (tests/test_rezone_*)
RECORD = ("time_s", "elements_after", "triangles_after", "mass_change", "volume_change",
          "mass_dropped_kg", "velocity_correction_z", "zz_stress_error",
          "equilibrium_residual_before", "equilibrium_residual_after")


def run_once(sc):
    """(discharge dataset, solver stats, wall time of the whole source) of one run."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        ds, stats = fem_discharge.run_once(sc, Path(tmp))
        ds = ds.load()
    return ds, stats, time.perf_counter() - t0


def jumps(ds) -> tuple[np.ndarray, np.ndarray]:
    """Wall-pressure jump of each rezoning over the wall and above the edge zone, as fractions
    of the static maximum."""
    if "rezoning" not in ds.dims:
        return np.zeros(0), np.zeros(0)
    d = np.abs(ds.rezoning_p_n_after.values - ds.rezoning_p_n_before.values)
    top = float(np.max(ds.p_n_static.values))
    above = ds.s.values > EDGE_ZONE
    return d.max(axis=1) / top, d[:, above].max(axis=1) / top


def measure(base, repeats: int) -> xr.Dataset:
    rows, records = [], []
    for integrator in INTEGRATORS:
        sc = base.with_overrides([f"analysis.integrator={integrator}",
                                  "fem.output_fields=false"])
        walls, totals, ds, stats = [], [], None, {}
        for _ in range(repeats):
            ds, stats, total = run_once(sc)
            walls.append(stats["discharge_wall_time_s"])
            totals.append(total)
        jump_all, jump_above = jumps(ds)
        row = dict(integrator=integrator, wall=statistics.median(walls), walls=walls,
                   total=statistics.median(totals), steps=stats["discharge_steps"],
                   newton=stats["discharge_newton_iterations"],
                   rezonings=stats.get("discharge_rezonings", 0),
                   last_time=stats["discharge_last_time_s"],
                   stop=stats["discharge_stop_reason"])
        rows.append(row)
        rec = {k: (ds[f"rezoning_{k}"].values if f"rezoning_{k}" in ds else np.zeros(0))
               for k in RECORD}
        rec.update(jump_all=jump_all, jump_above_edge_zone=jump_above)
        records.append(rec)
        print(f"{integrator:9s} discharge {row['wall']:7.1f} s (median of {repeats}; target "
              f"< {TARGET_S[integrator]:g} s), source {row['total']:.1f} s, {row['steps']} "
              f"steps, {row['newton']} iterations, {row['rezonings']} rezonings at "
              f"{', '.join(f'{t:.3g}' for t in rec['time_s'])} s, stop {row['stop']} at "
              f"{row['last_time']:.3g} s")
        for i in range(len(rec["time_s"])):
            print(f"   rezoning {i + 1}: mass {rec['mass_change'][i]:+.2e}, volume "
                  f"{rec['volume_change'][i]:+.2e}, dropped {rec['mass_dropped_kg'][i]:.2f} kg,"
                  f" residual {rec['equilibrium_residual_before'][i]:.3f} → "
                  f"{rec['equilibrium_residual_after'][i]:.3f}, p_n jump "
                  f"{rec['jump_all'][i]:.1%} (above {EDGE_ZONE} m: "
                  f"{rec['jump_above_edge_zone'][i]:.1%})")
    n = max(1, max(len(r["time_s"]) for r in records))

    def pad(key):
        out = np.full((len(records), n), np.nan)
        for i, r in enumerate(records):
            out[i, :len(r[key])] = r[key]
        return out

    dims = ("integrator", "rezoning")
    data = {
        "wall_time_s": (("integrator",), [r["wall"] for r in rows],
                        {"units": "s", "long_name": "median wall time of the discharge step"}),
        "source_time_s": (("integrator",), [r["total"] for r in rows],
                          {"units": "s", "long_name": "median wall time of the whole FE "
                                                      "source (filling and discharge)"}),
        "wall_time_runs_s": (("integrator", "run"), [r["walls"] for r in rows],
                             {"units": "s", "long_name": "discharge wall time of every run"}),
        "target_s": (("integrator",), [TARGET_S[r["integrator"]] for r in rows],
                     {"units": "s", "long_name": "target wall time of the discharge step"}),
        "steps": (("integrator",), [r["steps"] for r in rows],
                  {"units": "1", "long_name": "time steps"}),
        "newton_iterations": (("integrator",), [r["newton"] for r in rows],
                              {"units": "1", "long_name": "Newton iterations (explicit: steps)"}),
        "rezonings": (("integrator",), [r["rezonings"] for r in rows],
                      {"units": "1", "long_name": "rezonings"}),
        "last_time": (("integrator",), [r["last_time"] for r in rows],
                      {"units": "s", "long_name": "last time reached"}),
        "jump_all": (dims, pad("jump_all"), {"units": "1", "long_name":
                     "max |p_n after - before| of the rezoning over the wall / static max"}),
        "jump_above_edge_zone": (dims, pad("jump_above_edge_zone"), {"units": "1", "long_name":
                                 f"the same above s = {EDGE_ZONE} m"}),
    }
    units = {"time_s": "s", "mass_dropped_kg": "kg", "velocity_correction_z": "m/s",
             "min_angle_after_deg": "degree"}
    for k in RECORD:
        data[f"rezoning_{k}"] = (dims, pad(k), {"units": units.get(k, "1"),
                                                "long_name": f"rezoning record: {k}"})
    return xr.Dataset(data, coords={"integrator": ("integrator", list(INTEGRATORS),
                                                   {"units": "1", "long_name": "integrator"})},
                      attrs={"stop_reasons": json.dumps([r["stop"] for r in rows]),
                             "repeats": repeats, "scene": str(SCENE)})


SENSITIVITY = ["mesh.n_radial=6", "mesh.n_cylinder=16", "mesh.n_hopper=10",
               "analysis.integrator=explicit", "analysis.end_time=0.3",
               "analysis.output_times=[0.1, 0.2, 0.3]", "analysis.max_rezonings=8",
               "fem.output_fields=false"]
ANGLES = (10.0, 20.0, 30.0)      # rezoning trigger: smallest corner angle, degrees
ITERATIONS = (0, 3)              # equilibrium iterations after each rezoning


def sensitivity(base) -> xr.Dataset:
    """p_n at 0.3 s against the rezoning trigger and the equilibrium iterations."""
    p, times = {}, {}
    for it in ITERATIONS:
        for ang in ANGLES:
            sc = base.with_overrides(SENSITIVITY + [
                f"mesh.min_angle={ang!r}", f"analysis.rezone_equilibrium_iterations={it}"])
            ds, _, _ = run_once(sc)
            p[it, ang] = ds.p_n.isel(time=-1).values
            times[it, ang] = list(ds["rezoning_time_s"].values) if "rezoning" in ds.dims else []
            top, s = float(ds.p_n_static.max()), ds.s.values
    diff = {k: np.abs(v - p[k[0], ANGLES[0]]) / top for k, v in p.items()}
    shape = (len(ITERATIONS), len(ANGLES))
    out = {name: np.zeros(shape) for name in ("max", "above", "mean")}
    for i, it in enumerate(ITERATIONS):
        for j, ang in enumerate(ANGLES):
            d = diff[it, ang]
            out["max"][i, j], out["above"][i, j], out["mean"][i, j] = \
                d.max(), d[s > EDGE_ZONE].max(), d.mean()
            print(f"iterations {it}, trigger {ang:4.0f}°: rezoned at "
                  f"{', '.join(f'{t:.3g}' for t in times[it, ang])} s; p_n at 0.3 s differs "
                  f"from the 10° run by max {d.max():.1%}, above {EDGE_ZONE} m "
                  f"{d[s > EDGE_ZONE].max():.1%}, mean {d.mean():.1%} of the static maximum")
    dims = ("iterations", "min_angle")
    label = "|p_n(0.3 s) - p_n(0.3 s, 10 deg trigger)| / static max"
    return xr.Dataset(
        {"difference_max": (dims, out["max"], {"units": "1", "long_name": f"max {label}"}),
         "difference_above_edge_zone": (dims, out["above"], {
             "units": "1", "long_name": f"max above s = {EDGE_ZONE} m of {label}"}),
         "difference_mean": (dims, out["mean"], {"units": "1", "long_name": f"mean {label}"}),
         "rezonings": (dims, [[len(times[it, a]) for a in ANGLES] for it in ITERATIONS],
                       {"units": "1", "long_name": "rezonings by 0.3 s"})},
        coords={"iterations": ("iterations", list(ITERATIONS), {
                    "units": "1", "long_name": "equilibrium iterations after each rezoning"}),
                "min_angle": ("min_angle", list(ANGLES), {
                    "units": "degree", "long_name": "rezoning trigger (smallest angle)"})},
        attrs={"overrides": json.dumps(SENSITIVITY),
               "rezoning_times": json.dumps({f"{k[0]}it_{k[1]:g}deg": [float(t) for t in v]
                                             for k, v in times.items()})})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--study", choices=("timing", "sensitivity", "all"), default="all")
    ap.add_argument("overrides", nargs="*", help="section.key=value scene overrides")
    args = ap.parse_args(argv)
    base = scenes.load(SCENE, args.overrides)
    if args.study in ("timing", "all"):
        ds = measure(base, args.repeats)
        print(f"archived {archive(ds, 'fem_rezoning', 'FE discharge with rezoning to 0.5 s')}")
    if args.study in ("sensitivity", "all"):
        ds = sensitivity(base)
        path = archive(ds, "fem_rezoning_sensitivity",
                       "FE discharge: wall pressure against the rezoning trigger")
        print(f"archived {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
