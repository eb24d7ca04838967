"""Convergence of the discharge on a fixed rezoning schedule.

With the mesh monitor choosing the rezoning times, each step size and integrator rezones at its
own times, so their differences mix the time-integration error with different rezoning
histories. Here every run of the reference discharge (``scenes/reference_discharge.toml``, to
``--end-time``) rezones at the same fixed times (``analysis.rezone_times`` every ``--every``
seconds) and at no other (``analysis.max_rezonings = 0``: a run whose monitor fires between
two scheduled rezonings stops there, and is compared up to that time). Runs: HHT-α with the
scene's Δt, Δt/2, Δt/4 and on to Δt/``--refine`` (consistent mass), HHT-α with Δt/2 and the
lumped mass, explicit central differences (lumped mass, stable step; with ``--explicit-at k``
also with its step at most Δt/k, against HHT-α with Δt/k and the lumped mass); ``--set
key=value`` overrides the scene for every run. Errors at every shared output time: HHT-α against HHT-α
with half its step (the step error, at each step but the finest), explicit against each HHT-α
with Δt/2 (the integrator with and without the mass matrix's difference):

- C = p_n/p_n,static: max |C − C_ref| over the wall above the first hopper element row next to
  the outlet (its second wall point; next to the outlet edge the support vanishes);
- p_n: ‖p_n − p_n,ref‖ / ‖p_n,ref‖ in L2 over the wall (:func:`accuracy.relative_l2`).

Targets (of the rezoning work): C within 0.02, p_n within 1 %. The report also gives max |ΔC|
above s = ``EDGE_ZONE`` (0.3 m, :mod:`bench.benchmarks.fem_rezoning`): a fixed distance from
the outlet edge, where the first element row's top moves with the mesh. It adds HHT-α's step
error in C at each time, with where it lies and its observed order (log2 of the ratio of the
Δt and Δt/2 pairs' differences). ``--sample`` adds output times every so many seconds (the
explicit run's steps are clipped to them); ``--every 0`` runs without any rezoning (each run
stops where its mesh monitor fires). Outputs ``results/benchmarks/fem_fixed_schedule.{nc,md}``
(suffixed ``_to_<t>s`` for another end time than 0.14 s, ``_every_<Δ>s`` for another interval
than 0.01 s, ``_sampled_<δ>s`` with ``--sample``, ``_mesh_x<f>`` with ``--mesh-factor``, which
scales every element count of the scene's mesh, ``_refined_<k>`` with ``--refine`` other than
4, ``_explicit_at_<k>`` with ``--explicit-at``, ``_<key>_<value>`` for each ``--set``); the
archive records the study's scene (``scene_toml``, at the scene's Δt), the hash of the scene
file as loaded (``scene_file_sha256``) and the ``--set`` overrides (``scene_overrides``).

``--meshes 0.5,1,2,4`` adds the mesh study: HHT-α with the scene's Δt on the same schedule, with
every element count of the scene's mesh scaled by each factor. Reported at each output time:
the near-outlet hopper peak, the largest C and p_n on the hopper wall within
``NEAR_OUTLET_FRACTION`` of its slant length from the outlet edge, with the observed order of
convergence of successive levels, log(|Q_h − Q_h/2| / |Q_h/2 − Q_h/4|) / log 2 (Roache,
*Verification and Validation in Computational Science and Engineering*, 1998, §5.4); and the
L2 difference of p_n over the wall against the finest mesh. Outputs
``results/benchmarks/fem_fixed_schedule_meshes.{nc,md}`` (``…_every_<Δ>s`` for another
interval than 0.01 s).

    python -m bench.benchmarks.fem_fixed_schedule [--every 0.01] [--end-time 0.14]
                                                  [--sample 0] [--mesh-factor 1]
                                                  [--refine 4] [--explicit-at 0]
                                                  [--set KEY=VALUE ...]
                                                  [--meshes 0.5,1,2,4]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr

from bench import scene as scenes
from bench.benchmarks._common import (RESULTS, archive, end_time_overrides,
                                      fixed_rezoning_overrides, rezoning_schedule)
from bench.benchmarks.accuracy import _on_reference, relative_l2
from bench.benchmarks.fem_discharge import SCENE, run_once
from bench.benchmarks.fem_rezoning import EDGE_ZONE
from bench.schema import write_text_atomic

TARGET_C, TARGET_P = 0.02, 0.01
NEAR_OUTLET_FRACTION = 0.2   # the near-outlet hopper peak: lowest fifth of the hopper's slant
#                              length (a named choice: it holds the peak on every mesh level)


def step_runs(refine: int = 4) -> list[str]:
    """The HHT-α runs of the step study: the scene's Δt and Δt/2, Δt/4, … Δt/``refine``."""
    return ["hht"] + [f"hht_dt/{2 ** k}" for k in range(1, int(round(math.log2(refine))) + 1)]


def comparisons(refine: int = 4, explicit_at: int = 0) -> list[tuple[str, str]]:
    """Each HHT-α run against the one with half its step, then explicit against HHT-α with
    Δt/2 and the consistent and the lumped mass; with ``explicit_at`` k, explicit with its step
    at most Δt/k against HHT-α with Δt/k and the lumped mass."""
    chain = step_runs(refine)
    return list(zip(chain, chain[1:])) + [("explicit", "hht_dt/2"),
                                          ("explicit", "hht_lumped_dt/2")] + (
        [(f"explicit_dt/{explicit_at}", f"hht_lumped_dt/{explicit_at}")] if explicit_at else [])


schedule = rezoning_schedule


def errors(ds: xr.Dataset, ref: xr.Dataset, where: bool = False,
           lower: float | None = None) -> dict[float, tuple]:
    """{time: (max |C − C_ref| above the first hopper row, relative L2 of p_n)} at every output
    time the two share (t > 0), on the reference's wall points; with ``where`` each tuple also
    holds the arc length s of the largest |ΔC|; with ``lower`` the C metric is taken above
    s = ``lower`` instead of the first hopper row."""
    s = ref.s.values
    hopper = np.flatnonzero(ref.part.values == "hopper")
    if lower is None:
        lower = s[hopper[1]] if hopper.size > 1 else s.min()
    above = s > lower
    out = {}
    for j, t in enumerate(ref.time.values):
        match = np.flatnonzero(np.isclose(ds.time.values, t, rtol=1e-9, atol=1e-12))
        if t <= 0 or not match.size:
            continue
        i = int(match[0])
        c = _on_reference(ds, ref, ds.overpressure.values[i])
        cr = ref.overpressure.values[j]
        ok = above & np.isfinite(c) & np.isfinite(cr)
        p = _on_reference(ds, ref, ds.p_n.values[i])
        dc = np.where(ok, np.abs(c - cr), -np.inf)
        row = (float(dc.max()) if ok.any() else np.nan,
               relative_l2(p, ref.p_n.values[j], s, np.ones_like(s, bool)))
        out[float(t)] = row + ((float(s[np.argmax(dc)]) if ok.any() else np.nan,) if where
                               else ())
    return out


def sampled_times(sc, every: float) -> list[str]:
    """Overrides that add output times every ``every`` s up to the end time (0: none)."""
    if every <= 0:
        return []
    end = sc.analysis.end_time
    extra = [round(every * k, 10) for k in range(1, int(math.floor(end / every + 1e-9)) + 1)]
    times = sorted({float(t) for t in sc.analysis.output_times} | {t for t in extra if t <= end})
    return ["analysis.output_times=[" + ", ".join(repr(t) for t in times) + "]"]


def schedule_overrides(every: float, end_time: float) -> list[str]:
    """The fixed schedule every ``every`` s; ``every`` = 0: no rezoning at all (the runs stop
    where the mesh monitor fires and are compared up to there)."""
    return (fixed_rezoning_overrides(every, end_time) if every > 0
            else ["analysis.max_rezonings=0"])


def schedule_title(every: float, what: str = "Discharge") -> str:
    return (f"{what} on a fixed rezoning schedule (every {every:g} s)" if every > 0
            else f"{what} without rezoning")


def study(every: float, end_time: float, outdir: Path, sample: float = 0.0,
          mesh_factor: float = 1.0, refine: int = 4, overrides: list[str] = (),
          explicit_at: int = 0):
    base = scenes.load(SCENE, list(overrides))
    base = base.with_overrides(end_time_overrides(base, end_time) + ["fem.output_fields=false"]
                               + schedule_overrides(every, end_time)
                               + (scaled_mesh(base, mesh_factor) if mesh_factor != 1 else []))
    base = base.with_overrides(sampled_times(base, sample))
    dt = base.analysis.dt
    runs = {name: base.with_overrides([f"analysis.dt={dt / 2 ** k!r}"] if k else [])
            for k, name in enumerate(step_runs(refine))}
    runs["hht_lumped_dt/2"] = runs["hht_dt/2"].with_overrides(["analysis.mass=lumped"])
    runs["explicit"] = base.with_overrides(["analysis.integrator=explicit"])
    if explicit_at:
        small = base.with_overrides([f"analysis.dt={dt / explicit_at!r}"])
        runs[f"hht_lumped_dt/{explicit_at}"] = small.with_overrides(["analysis.mass=lumped"])
        runs[f"explicit_dt/{explicit_at}"] = small.with_overrides(["analysis.integrator=explicit"])
    data, stats = {}, {}
    for name, sc in runs.items():
        data[name], stats[name] = run_once(sc, outdir)
    rows = []
    for name, ref in comparisons(refine, explicit_at):
        away = errors(data[name], data[ref], lower=EDGE_ZONE)
        for t, (ec, ep, where) in errors(data[name], data[ref], where=True).items():
            rows.append(dict(run=name, reference=ref, time=t, error_C=ec, error_p_n=ep,
                             s_error_C=where, error_C_above_edge_zone=away[t][0]))
    return base, rows, stats


def scaled_mesh(sc, factor: float) -> list[str]:
    """Overrides that scale every element count of the scene's mesh by ``factor``."""
    m = sc.mesh
    return [f"mesh.{k}={max(1, round(getattr(m, k) * factor))}"
            for k in ("n_radial", "n_cylinder", "n_hopper")]


def near_outlet_peak(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(max C, max p_n) over the hopper wall within NEAR_OUTLET_FRACTION of its slant length
    from the outlet edge, at every output time."""
    s = ds.s.values
    hopper = ds.part.values == "hopper"
    s0, s1 = s[hopper].min(), s[hopper].max()
    near = hopper & (s <= s0 + NEAR_OUTLET_FRACTION * (s1 - s0))
    c = ds.overpressure.values[:, near]
    return (np.nanmax(np.where(np.isfinite(c), c, -np.inf), axis=1),
            np.nanmax(ds.p_n.values[:, near], axis=1))


def observed_order(q: list[float]) -> float:
    """Observed order of three successive levels refined by 2 (Roache 1998, §5.4)."""
    a, b = abs(q[0] - q[1]), abs(q[1] - q[2])
    return float(np.log(a / b) / np.log(2.0)) if a > 0 and b > 0 else float("nan")


def mesh_study(every: float, end_time: float, outdir: Path, factors: list[float],
               overrides: list[str] = ()):
    """HHT-α on each mesh level with the same fixed schedule: rows per (level, time)."""
    base = scenes.load(SCENE, list(overrides))
    base = base.with_overrides(end_time_overrides(base, end_time) + ["fem.output_fields=false"]
                               + schedule_overrides(every, end_time))
    data, stats = {}, {}
    for f in factors:
        data[f], stats[f] = run_once(base.with_overrides(scaled_mesh(base, f)), outdir)
    finest = data[max(factors)]
    rows = []
    for f in factors:
        ds = data[f]
        peak_c, peak_p = near_outlet_peak(ds)
        for i, t in enumerate(ds.time.values):
            j = np.flatnonzero(np.isclose(finest.time.values, t, rtol=1e-9, atol=1e-12))
            if t <= 0 or not j.size:
                continue
            p = _on_reference(ds, finest, ds.p_n.values[i])
            pr = finest.p_n.values[int(j[0])]
            rows.append(dict(factor=f, elements=int(stats[f]["discharge_elements_final"]),
                             time=float(t), peak_C=float(peak_c[i]), peak_p_n=float(peak_p[i]),
                             error_p_n=relative_l2(p, pr, finest.s.values,
                                                   np.ones_like(pr, bool))))
    return base, rows, stats


def mesh_report(base, rows, stats, every: float, factors: list[float]) -> str:
    lines = [f"# {schedule_title(every, 'Discharge mesh study')}", "",
             f"HHT-α Δt = {base.analysis.dt:g} s to {base.analysis.end_time:g} s; mesh "
             f"{base.mesh.n_radial} × {base.mesh.n_cylinder} + {base.mesh.n_hopper} scaled by "
             + ", ".join(f"{f:g}" for f in factors) + ". Near-outlet hopper peak: the largest C "
             f"and p_n on the lowest {NEAR_OUTLET_FRACTION:g} of the hopper's slant length.", "",
             "| mesh factor | last time (s) | stop | rezonings | discharge wall time (s) |",
             "|---|---|---|---|---|"]
    for f, st in stats.items():
        lines.append(f"| {f:g} | {st['discharge_last_time_s']:.4g} | "
                     f"{st['discharge_stop_reason']} | {st['discharge_rezonings']} | "
                     f"{st['discharge_wall_time_s']:.1f} |")
    lines += ["", "| t (s) | " + " | ".join(f"C peak ×{f:g}" for f in factors)
              + " | observed order (C) | " + " | ".join(f"p_n peak ×{f:g} (kPa)"
                                                       for f in factors)
              + " | observed order (p_n) | " + " | ".join(f"‖Δp_n‖ ×{f:g}" for f in factors)
              + " |", "|---" * (3 * len(factors) + 3) + "|"]
    for t in sorted({r["time"] for r in rows}):
        at = {r["factor"]: r for r in rows if r["time"] == t}
        if len(at) < len(factors):
            continue
        c = [at[f]["peak_C"] for f in factors]
        p = [at[f]["peak_p_n"] for f in factors]
        order_c = observed_order(c[-3:]) if len(c) >= 3 else float("nan")
        order_p = observed_order(p[-3:]) if len(p) >= 3 else float("nan")
        lines.append(f"| {t:g} | " + " | ".join(f"{x:.3f}" for x in c) + f" | {order_c:.2f} | "
                     + " | ".join(f"{x / 1e3:.2f}" for x in p) + f" | {order_p:.2f} | "
                     + " | ".join(f"{at[f]['error_p_n']:.4f}" for f in factors) + " |")
    lines += ["", "Observed order from the three finest levels; ‖Δp_n‖ is the L2 difference "
              "over the wall against the finest mesh."]
    return "\n".join(lines) + "\n"


def step_orders(rows, chain=("hht", "hht_dt/2", "hht_dt/4")) -> list[tuple]:
    """(t, ΔC of each successive step pair of ``chain`` and its s, …, the observed orders log2
    of the ratios of successive pairs' ΔC) at every time all the pairs share (Roache 1998,
    §5.4, with the differences of successive levels); for the default chain
    (t, ΔC(Δt, Δt/2), its s, ΔC(Δt/2, Δt/4), its s, order)."""
    pair = {(r["run"], r["reference"], r["time"]): r for r in rows}
    out = []
    for t in sorted({r["time"] for r in rows}):
        got = [pair.get((a, b, t)) for a, b in zip(chain, chain[1:])]
        if any(g is None for g in got):
            continue
        e = [g["error_C"] for g in got]
        orders = [float(np.log2(a / b)) if a > 0 and b > 0 else float("nan")
                  for a, b in zip(e, e[1:])]
        out.append((t, *(x for g in got for x in (g["error_C"], g["s_error_C"])), *orders))
    return out


def report(base, rows, stats, every: float, refine: int = 4) -> str:
    how = (f"rezoned at {len(base.analysis.rezone_times)} fixed times (every {every:g} s) and no "
           "others" if every > 0 else "without rezoning (each run stops where its mesh monitor "
           "fires)")
    lines = [f"# {schedule_title(every)}", "",
             f"Reference discharge to {base.analysis.end_time:g} s, {how}; mesh "
             f"{base.mesh.n_radial} × {base.mesh.n_cylinder} + {base.mesh.n_hopper}. Targets: C "
             "within 0.02 above the first hopper row, p_n within 1 % (L2 over the wall).", "",
             "| run | last time (s) | stop | rezonings | steps | stick–slip switches "
             "(one-step reversals) | open–closed switches | discharge wall time (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, st in stats.items():
        lines.append(f"| {name} | {st['discharge_last_time_s']:.4g} | "
                     f"{st['discharge_stop_reason']} | {st['discharge_rezonings']} | "
                     f"{st['discharge_steps']} | {st['discharge_contact_switches_stick_slip']} "
                     f"({st['discharge_contact_reversals_stick_slip']}) | "
                     f"{st['discharge_contact_switches_open_closed']} | "
                     f"{st['discharge_wall_time_s']:.1f} |")
    lines += ["", "Switches: changes of a wall node's contact status between accepted steps "
              "(fem.contact_chatter).", "",
              f"| run | against | t (s) | max ΔC | ‖Δp_n‖/‖p_n‖ | within targets "
              f"| max ΔC above s = {EDGE_ZONE:g} m |",
              "|---|---|---|---|---|---|---|"]
    for r in rows:
        ok = r["error_C"] <= TARGET_C and r["error_p_n"] <= TARGET_P
        lines.append(f"| {r['run']} | {r['reference']} | {r['time']:g} | {r['error_C']:.4f} | "
                     f"{r['error_p_n']:.4f} | {'yes' if ok else 'no'} | "
                     f"{r['error_C_above_edge_zone']:.4f} |")
    chain = step_runs(refine)
    steps = ["Δt"] + [f"Δt/{name.split('/')[1]}" for name in chain[1:]]
    pairs = [f"{a} vs {b}" for a, b in zip(steps, steps[1:])]
    lines += ["", "Step error of HHT-α in C: the largest difference of each step pair, where it "
              "lies (arc length s from the outlet edge) and the observed order of the step "
              "error, log2 of the ratio of successive pairs' differences (2 for HHT-α on a "
              "smooth solution).", "",
              "| t (s) | " + " | ".join(f"ΔC {p} | at s (m)" for p in pairs) + " | "
              + " | ".join(f"observed order ({a}, {c})" for a, c in zip(steps, steps[2:]))
              + " |", "|---" * (3 * len(pairs)) + "|"]
    for row in step_orders(rows, chain):
        t, rest = row[0], row[1:]
        diffs, orders = rest[:2 * len(pairs)], rest[2 * len(pairs):]
        lines.append(f"| {t:g} | " + " | ".join(
            f"{diffs[2 * i]:.4f} | {diffs[2 * i + 1]:.3f}" for i in range(len(pairs)))
            + " | " + " | ".join(f"{o:.2f}" for o in orders) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.benchmarks.fem_fixed_schedule")
    ap.add_argument("--every", type=float, default=0.01, help="rezoning interval, s")
    ap.add_argument("--end-time", type=float, default=0.14, help="discharge end time, s")
    ap.add_argument("--sample", type=float, default=0.0,
                    help="add output times every SAMPLE s (0: the scene's output times)")
    ap.add_argument("--mesh-factor", type=float, default=1.0,
                    help="scale every element count of the scene's mesh (step study)")
    ap.add_argument("--refine", type=int, default=4,
                    help="finest HHT-α step of the step study, Δt/REFINE (a power of 2, ≥ 4)")
    ap.add_argument("--explicit-at", type=int, default=0,
                    help="add explicit with its step at most Δt/K against HHT-α with Δt/K and "
                         "the lumped mass (a power of 2; 0: none)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene override for every run (repeatable), e.g. "
                         "fem.contact_penalty=300")
    ap.add_argument("--meshes", default="",
                    help="mesh factors of the mesh study, comma-separated (e.g. 0.5,1,2,4); "
                         "empty: the step and integrator study")
    args = ap.parse_args(argv)
    for key in ("every", "sample"):
        if getattr(args, key) < 0:
            ap.error(f"--{key} {getattr(args, key):g}: allowed ≥ 0 s")
    if args.end_time <= 0:
        ap.error(f"--end-time {args.end_time:g}: allowed > 0 s")
    if args.mesh_factor <= 0:
        ap.error(f"--mesh-factor {args.mesh_factor:g}: allowed > 0")
    if args.refine < 4 or args.refine & (args.refine - 1):
        ap.error(f"--refine {args.refine}: allowed a power of 2, ≥ 4")
    if args.explicit_at < 0 or args.explicit_at & (args.explicit_at - 1) or \
            args.explicit_at == 1:
        ap.error(f"--explicit-at {args.explicit_at}: allowed 0 or a power of 2, ≥ 2")
    try:
        scenes.load(SCENE, args.set)
    except scenes.SceneError as exc:
        ap.error(f"--set: {exc}")
    suffix = "".join(f"_{o.replace('=', '_')}" for o in args.set)
    if args.meshes:
        try:
            factors = sorted(float(f) for f in args.meshes.split(","))
        except ValueError:
            ap.error(f"--meshes {args.meshes!r}: comma-separated positive numbers")
        if len(factors) < 2 or min(factors) <= 0:
            ap.error(f"--meshes {args.meshes!r}: at least two positive factors")
        with tempfile.TemporaryDirectory() as tmp:
            base, rows, stats = mesh_study(args.every, args.end_time, Path(tmp), factors,
                                           args.set)
        text = mesh_report(base, rows, stats, args.every, factors)
        print(text)
        ds = xr.Dataset({k: ("row", [r[k] for r in rows]) for k in rows[0]} if rows else {})
        name = "fem_fixed_schedule_meshes" + ("" if args.every == 0.01 else
                                              f"_every_{args.every:g}s") + suffix
        archive(ds, name, "FE discharge mesh study on a fixed schedule")
        write_text_atomic(RESULTS / f"{name}.md", text)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        base, rows, stats = study(args.every, args.end_time, Path(tmp), args.sample,
                                  args.mesh_factor, args.refine, args.set, args.explicit_at)
    text = report(base, rows, stats, args.every, args.refine)
    print(text)
    ds = xr.Dataset({k: ("row", [r[k] for r in rows])
                     for k in ("run", "reference", "time", "error_C", "error_p_n", "s_error_C",
                               "error_C_above_edge_zone")},
                    attrs={"scene_toml": base.to_toml(),
                           "scene_file_sha256": scenes.load(SCENE).sha256,
                           "scene_overrides": json.dumps(list(args.set))})
    name = ("fem_fixed_schedule" + ("" if args.end_time == 0.14 else f"_to_{args.end_time:g}s")
            + ("" if args.every == 0.01 else f"_every_{args.every:g}s")
            + (f"_sampled_{args.sample:g}s" if args.sample > 0 else "")
            + ("" if args.mesh_factor == 1 else f"_mesh_x{args.mesh_factor:g}")
            + ("" if args.refine == 4 else f"_refined_{args.refine}")
            + (f"_explicit_at_{args.explicit_at}" if args.explicit_at else "") + suffix)
    archive(ds, name, "FE discharge on a fixed rezoning schedule")
    write_text_atomic(RESULTS / f"{name}.md", text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
