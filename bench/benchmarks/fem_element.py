"""The grain element on the reference silo: F-bar against the standard fully integrated quad.

For each element (``fem.element`` = "fbar" and "full") on ``scenes/reference_discharge.toml``
(seed's wheat, E = 0.2 MPa, Drucker–Prager, HHT-α at the scene's step, rezoning): the static
Janssen K (material depth, from one radius below the surface), the static p_n at the
transition on the hopper and on the cylinder side under mesh refinement (×½, ×1, ×2 in each
direction), the
discharge overpressure C at the output times at the transition (both sides) and its maximum in
the cylinder and in the hopper (above the first hopper element row next to the outlet), the
grain mass that has passed the outlet plane, the volume of the yielding grain, the rezonings
and the wall times (one run each: a wall time here is indicative, the speed benchmarks give
medians). With ``--stiffness`` the seed's parameter study (E = 0.2, 2, 20 MPa) on the F-bar
element. Archived as ``results/benchmarks/fem_element.{nc,md}``.

    python -m bench.benchmarks.fem_element [--end-time 0.5] [--stiffness]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import xarray as xr

from bench import scene as scenes
from bench import schema
from bench.benchmarks._common import RESULTS, archive, end_time_overrides, fem_source

SCENE = Path("scenes") / "reference_discharge.toml"
ELEMENTS = ("fbar", "full")
REFINE = {"x0.5": 0.5, "x1": 1.0, "x2": 2.0}


def transition_sides(ds, time_index=0, var="p_n"):
    """(hopper side, cylinder side) of ``var`` at the transition."""
    part = np.asarray(ds.part.values).astype(str)
    i = int(np.flatnonzero(part == "cylinder")[0])
    row = ds[var].isel(time=time_index).values
    return float(row[i - 1]), float(row[i])


def static_case(sc, factor):
    m = sc.mesh
    over = [f"mesh.n_radial={max(2, round(m.n_radial * factor))}",
            f"mesh.n_cylinder={max(2, round(m.n_cylinder * factor))}",
            f"mesh.n_hopper={max(2, round(m.n_hopper * factor))}",
            "analysis.type=static", "fem.output_fields=false"]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        ds = fem_source()(sc.with_overrides(over), outdir=Path(tmp))["fem"].load()
    return ds, time.perf_counter() - t0


def discharge_case(sc):
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        try:
            out = fem_source()(sc, outdir=Path(tmp))
            ds, complete = out["fem_discharge"].load(), True
        except schema.SourceError as exc:
            ds, complete = exc.partial["fem_discharge"].load(), False
    return ds, complete, time.perf_counter() - t0


def discharge_rows(ds) -> dict:
    part = np.asarray(ds.part.values).astype(str)
    y = ds.y.values
    first_row = y > float(y[1])                   # above the first hopper element row
    rows = {}
    for k, t in enumerate(ds.time.values[1:], start=1):
        c = ds.overpressure.isel(time=k).values
        h, cy = transition_sides(ds, k, "overpressure")
        rows[float(t)] = {
            "C_transition_hopper": h, "C_transition_cylinder": cy,
            "C_max_cylinder": float(np.nanmax(np.where(part == "cylinder", c, np.nan))),
            "C_max_hopper": float(np.nanmax(np.where((part == "hopper") & first_row, c,
                                                     np.nan))),
            "mass_passed_kg": float(ds.mass_discharged_kg.values[k]),
            "plastic_volume_m3": float(ds.plastic_volume_m3.values[k])}
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--end-time", type=float, default=0.5)
    ap.add_argument("--stiffness", action="store_true")
    args = ap.parse_args(argv)
    base = scenes.load(SCENE)
    base = base.with_overrides(end_time_overrides(base, args.end_time)
                               + ["fem.output_fields=false", "sources.run=[\"fem\"]"])
    report, lines = {}, ["# Grain element on the reference silo (F-bar against the standard quad)",
                         ""]
    cases = [(el, base.with_overrides([f"fem.element={el}"])) for el in ELEMENTS]
    if args.stiffness:
        cases += [(f"fbar_E{e:g}", base.with_overrides([f"solid.young={e!r}"]))
                  for e in (2e6, 2e7)]
    for name, sc in cases:
        entry = {"static": {}, "discharge": {}}
        for label, factor in REFINE.items():
            if label != "x1" and name not in ELEMENTS:
                continue
            ds, wall = static_case(sc, factor)
            h, cy = transition_sides(ds)
            entry["static"][label] = {"janssen_K": float(ds.attrs["janssen_K"]),
                                      "p_n_transition_hopper_Pa": h,
                                      "p_n_transition_cylinder_Pa": cy, "wall_time_s": wall,
                                      "elements": int(json.loads(ds.attrs["solver_stats"])
                                                      ["elements"])}
        ds, complete, wall = discharge_case(sc)
        stats = json.loads(ds.attrs["solver_stats"])
        entry["discharge"] = {"complete": complete, "wall_time_s": wall,
                              "last_time_s": float(ds.attrs["last_time_s"]),
                              "rezonings": int(ds.attrs["rezonings"]),
                              "rezoning_times_s": [float(v) for v in
                                                   ds.get("rezoning_time_s", xr.DataArray([])).values],
                              "steps": stats.get("discharge_steps"),
                              "times": discharge_rows(ds)}
        report[name] = entry
        lines += [f"## {name}", "", "| mesh | elements | Janssen K | p_n transition hopper / "
                  "cylinder (kPa) | static wall time (s) |", "|---|---|---|---|---|"]
        for label, row in entry["static"].items():
            lines.append(f"| {label} | {row['elements']} | {row['janssen_K']:.3f} | "
                         f"{row['p_n_transition_hopper_Pa'] / 1e3:.2f} / "
                         f"{row['p_n_transition_cylinder_Pa'] / 1e3:.2f} | "
                         f"{row['wall_time_s']:.1f} |")
        d = entry["discharge"]
        lines += ["", f"Discharge: {'complete' if d['complete'] else 'stopped'} at "
                  f"t = {d['last_time_s']:.3g} s, {d['rezonings']} rezonings, "
                  f"{d['wall_time_s']:.0f} s wall time.", "",
                  "| t (s) | C transition hopper / cylinder | C max cylinder | C max hopper | "
                  "mass passed (kg) | yielding volume (m³) |", "|---|---|---|---|---|---|"]
        for t, r in d["times"].items():
            lines.append(f"| {t:g} | {r['C_transition_hopper']:.3f} / "
                         f"{r['C_transition_cylinder']:.3f} | {r['C_max_cylinder']:.3f} | "
                         f"{r['C_max_hopper']:.3f} | {r['mass_passed_kg']:.1f} | "
                         f"{r['plastic_volume_m3']:.3f} |")
        lines.append("")
        print("\n".join(lines[-12:]), flush=True)
    out = xr.Dataset(attrs={"report": json.dumps(report), "scene": str(SCENE),
                            "end_time_s": args.end_time})
    path = archive(out, "fem_element", "grain element: F-bar against the standard quad")
    (RESULTS / "fem_element.md").write_text("\n".join(lines) + "\n")
    print(f"written: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
