"""Speed benchmark: the static reference and the reference discharge, medians of several runs.

Times, through the ``fem`` source plugin, (1) the static filling of ``scenes/reference.toml``
(Drucker–Prager grain, rigid wall, 840 quads) and (2) the discharge of
``scenes/reference_discharge.toml`` with HHT-α and with explicit central differences, both
in the case the targets were set for (``DISCHARGE_CASE``: Δt = 1e-3 s, no contact damping),
each to ``--end-time`` or to the mesh-monitor stop, whichever comes first (the discharge's
own wall time; the filling solved before it is reported apart). Every timing is the
median of ``--repeats`` runs. Each repeat also times one plain scikit-fem assembly of linear
elasticity plus a sparse LU on a mesh of the same size and connectivity
(:func:`plain_assembly_lu`), so that the static time is also given as a ratio measured in the
same run.

Before the timed runs, the static case is run once untimed with each backend: the first run
in a process loads the compiled kernels (0.5–1 s) and fills the linear solver's ordering cache,
so that the timings are those of a sweep worker's later cases, not of a process start (the
CLI's start is measured apart).

``--kernels numpy,numba`` runs the element-kernel backends of the FE source (its environment
variable ``SILOBENCH_FEM_KERNELS``) alternately within every repeat, so both medians see the
same machine load; each backend is archived as the label ``<label>-<backend>``. ``--label``
names the code state measured: ``results/benchmarks/speed_<label>.nc``, and ``speed.md``
(``speed_<end time>s.md`` for another end time) with a column per label found at that end
time. ``--append`` adds the runs to the label's archived ones (for two code states that cannot
run in one process: run them alternately).

    python -m bench.benchmarks.speed [--repeats 3] [--end-time 0.14] [--label after]
                                     [--kernels numba] [--append] [--report]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import xarray as xr

from bench import scene as scenes
from bench import schema
from bench.benchmarks._common import (FIRST_REZONING, RESULTS, archive, end_time_overrides,
                                      fem_source)

STATIC = Path("scenes") / "reference.toml"
DISCHARGE = Path("scenes") / "reference_discharge.toml"
DISCHARGE_CASE = ["analysis.dt=1e-3", "fem.contact_damping=0"]
"""The discharge case timed: the reference scene at the step and damping it had when the
targets were set (the scene now runs at 2.5e-4 s with B = 0.2, four times the steps), so that
the timings of code states compare the same work."""
# Wall-time goals on the 2-core machine, the target column of speed.md: the static reference
# (a sweep's unit of work) within about 20 plain assembly + LU equivalents, the discharge to
# 0.5 s with its rezonings under 8 s implicit and 2 s explicit.
TARGETS_S = {"static": 0.3, "hht": 8.0, "explicit": 2.0}
KERNEL_ENVIRONMENT = "SILOBENCH_FEM_KERNELS"   # the FE source's backend switch (fem.kernels)
KERNELS = ("numba", "numpy")


def run(sc) -> dict:
    """One run through the plugin: its solver stats (discharge stats when it has a discharge)."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            out = fem_source()(sc, outdir=Path(tmp), progress=None)
        except schema.SourceError as exc:
            out = exc.partial
            if not out:
                raise
        ds = out.get("fem_discharge", out["fem"])
        return json.loads(ds.attrs["solver_stats"])


def plain_assembly_lu(sc) -> float:
    """Wall time of one plain scikit-fem assembly (``skfem.models.elasticity``, bilinear quads,
    2×2 Gauss points) and one sparse LU (``scipy.sparse.linalg.splu``) of the interior
    system, on a tensor mesh with the scene's element counts (the same size and connectivity
    as the silo mesh): the unit the static time is measured in."""
    import numpy as np
    import scipy.sparse.linalg as spla
    import skfem
    from skfem.models.elasticity import lame_parameters, linear_elasticity
    m, silo = sc.mesh, sc.silo
    mesh = skfem.MeshQuad.init_tensor(
        np.linspace(0.0, silo.radius, m.n_radial + 1),
        np.linspace(0.0, silo.hopper_height + silo.cylinder_height,
                    m.n_cylinder + m.n_hopper + 1))
    t0 = time.perf_counter()
    basis = skfem.Basis(mesh, skfem.ElementVector(skfem.ElementQuad1()), intorder=2)
    K = skfem.asm(linear_elasticity(*lame_parameters(sc.solid.young, sc.solid.poisson)), basis)
    free = basis.complement_dofs(basis.get_dofs(lambda x: x[1] < 1e-9))
    spla.splu(K[free][:, free].tocsc())
    return time.perf_counter() - t0


def _one_backend(kernel: str, base, dis) -> dict:
    """One run of the three cases with the FE kernels ``kernel``."""
    os.environ[KERNEL_ENVIRONMENT] = kernel
    out = {"static": run(base)}
    for integrator in ("hht", "explicit"):
        out[integrator] = run(dis.with_overrides(
            [f"analysis.integrator={integrator}"]
            + (["analysis.mass=lumped"] if integrator == "explicit" else [])))
    return out


def measure(repeats: int, end_time: float, kernels=("numba",)) -> dict:
    """{kernel: rows}: the cases run for each kernel backend in turn within every repeat."""
    base = scenes.load(STATIC, ["fem.output_fields=false"])
    dis = scenes.load(DISCHARGE, ["fem.output_fields=false", *DISCHARGE_CASE])
    dis = dis.with_overrides(end_time_overrides(dis, end_time))
    before = os.environ.get(KERNEL_ENVIRONMENT)
    runs = {k: [] for k in kernels}
    plain = []
    try:
        for k in kernels:               # untimed: loads the compiled kernels (module docstring)
            os.environ[KERNEL_ENVIRONMENT] = k
            run(base)
        for _ in range(repeats):
            plain.append(plain_assembly_lu(base))
            for k in kernels:
                runs[k].append(_one_backend(k, base, dis))
    finally:
        if before is None:
            os.environ.pop(KERNEL_ENVIRONMENT, None)
        else:
            os.environ[KERNEL_ENVIRONMENT] = before
    out = {}
    for k, stats in runs.items():
        last = stats[-1]
        rows = {"static": {"times_s": [s["static"]["wall_time_s"] for s in stats],
                           "newton_iterations": last["static"]["newton_iterations"],
                           "increments": last["static"]["increments"]},
                "plain": {"times_s": plain}}
        for integrator in ("hht", "explicit"):
            st = last[integrator]
            rows[integrator] = {
                "times_s": [s[integrator]["discharge_wall_time_s"] for s in stats],
                "static_times_s": [s[integrator]["wall_time_s"] for s in stats],
                "steps": st["discharge_steps"],
                "newton_iterations": st["discharge_newton_iterations"],
                "last_time_s": st["discharge_last_time_s"],
                "stop_reason": st["discharge_stop_reason"]}
        for r in rows.values():
            r["median_s"] = statistics.median(r["times_s"])
        out[k] = rows
    return out


def markdown(results: dict[str, dict]) -> str:
    """Table: one row per case, one column per label (median wall time)."""
    labels = sorted(results, key=lambda k: (k != "before", k))
    head = "| case | " + " | ".join(f"{lb} (s)" for lb in labels) + " | target (s) |"
    lines = [head, "|" + "---|" * (len(labels) + 2)]
    names = {"static": "static reference (DP, 840 quads)",
             "hht": "discharge HHT-α Δt = 1e-3 s", "explicit": "discharge explicit"}
    for case, title in names.items():
        cells = []
        for lb in labels:
            r = results[lb].get(case)
            if r is None:
                cells.append("–")
                continue
            extra = f" (to {r['last_time_s']:.3f} s, {r['stop_reason']})" if "last_time_s" in r \
                else ""
            plain = results[lb].get("plain")
            if case == "static" and plain:
                extra = f" (×{r['median_s'] / plain['median_s']:.0f} plain)"
            cells.append(f"{r['median_s']:.2f}{extra}")
        lines.append(f"| {title} | " + " | ".join(cells) + f" | {TARGETS_S[case]:g} |")
    cells = [f"{results[lb]['plain']['median_s'] * 1e3:.1f} ms" if "plain" in results[lb]
             else "–" for lb in labels]
    lines.append("| plain scikit-fem assembly + sparse LU, same mesh size | "
                 + " | ".join(cells) + " | |")
    return "\n".join(lines) + "\n"


def _archive_label(label: str, rows: dict, args) -> None:
    """Print and archive the runs of one label (added to its archived ones with --append)."""
    previous = RESULTS / f"speed_{label}.nc"
    if args.append and previous.exists():
        with xr.open_dataset(previous) as d:
            old = json.loads(d.attrs["results"])
        for case, r in rows.items():
            for key in ("times_s", "static_times_s"):
                if key in r and case in old:
                    r[key] = old[case].get(key, []) + r[key]
            r["median_s"] = statistics.median(r["times_s"])
    for case, r in rows.items():
        if case == "plain":
            continue
        print(f"{label:8s} {case:9s} median {r['median_s']:7.2f} s of "
              + " ".join(f"{t:.2f}" for t in r["times_s"])
              + (f"; to t = {r['last_time_s']:.4f} s ({r['stop_reason']}), {r['steps']} steps, "
                 f"{r['newton_iterations']} Newton iterations" if "steps" in r else
                 f"; {r['increments']} increments, {r['newton_iterations']} Newton iterations"))
    ds = xr.Dataset(attrs={"label": label, "end_time_s": args.end_time,
                           "runs": len(rows["static"]["times_s"]), "results": json.dumps(rows)})
    archive(ds, f"speed_{label}", f"Speed of the static reference and the discharge ({label})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.benchmarks.speed")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--end-time", type=float, default=FIRST_REZONING,
                    help="discharge end time in s (the mesh monitor may stop it earlier)")
    ap.add_argument("--label", default="after", help="name of the code state measured")
    ap.add_argument("--append", action="store_true",
                    help="add these runs to the label's archived ones (interleave the runs of "
                         "two code states on a shared machine, so that both see its load)")
    ap.add_argument("--report", action="store_true",
                    help="measure nothing: rewrite the markdown from the archived labels (e.g. "
                         "after copying in one measured from another clone)")
    ap.add_argument("--kernels", default="numba",
                    help="FE element-kernel backends, comma-separated (numba, numpy), run "
                         "alternately within each repeat")
    args = ap.parse_args(argv)
    kernels = [k.strip() for k in args.kernels.split(",") if k.strip()]
    bad = [k for k in kernels if k not in KERNELS]
    if bad or not kernels:
        ap.error(f"--kernels {args.kernels!r}: allowed are {', '.join(KERNELS)}, "
                 "comma-separated")
    if not args.report:
        measured = measure(args.repeats, args.end_time, kernels)
        for kernel, rows in measured.items():
            label = args.label if len(kernels) == 1 else f"{args.label}-{kernel}"
            _archive_label(label, rows, args)
    found = {}
    for path in sorted(RESULTS.glob("speed_*.nc")):
        with xr.open_dataset(path) as d:
            if float(d.attrs.get("end_time_s", -1)) == args.end_time:
                found[d.attrs["label"]] = json.loads(d.attrs["results"])
    name = "speed.md" if args.end_time == FIRST_REZONING else f"speed_{args.end_time:g}s.md"
    schema.write_text_atomic(RESULTS / name, markdown(found))
    print(markdown(found))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
