"""Figures of "Reproducing the seed's overpressure": C(y) and μ_mob(y) of every modelling
hypothesis (:mod:`bench.seed_diagnosis`), one column per grain stiffness, beside the seed's
statements (``bench/data/seed_overpressure.toml``) drawn as the ranges they give."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bench.figures._common import _save, _transition_line  # noqa: E402
from bench.seed_diagnosis import time_index  # noqa: E402

DPI = 80
Y_LABEL = "height above the outlet plane $y$ (m)"


def _profile(ax, ds, var: str, t: float, label: str, **style):
    i = time_index(ds, t)
    if i is None:
        return
    v = np.asarray(ds[var].isel(time=i).values, float)
    part = np.asarray(ds.part.values).astype(str)
    y = np.asarray(ds.y.values, float)
    for k, p in enumerate(("hopper", "cylinder")):
        m = part == p
        ax.plot(v[m], y[m], label=label if k == 0 else None, **style)


def _seed_ranges(ax, statements, t: float, kind: str, transition: float, top: float):
    """The seed's statements at time t as shaded ranges over the heights they concern."""
    by_id = {s.id: s for s in statements.items if abs(s.time - t) <= 1e-6}
    h = statements.upper_height_m
    boxes = []
    if kind == "C":
        if "increase_below_6m" in by_id:
            boxes.append((1.15, by_id["increase_below_6m"].high, transition, h))
        if "upper_unchanged" in by_id:
            s = by_id["upper_unchanged"]
            boxes.append((1 - s.high, 1 + s.high, h, top))
        if "hopper_60" in by_id:
            s = by_id["hopper_60"]
            boxes.append((s.low, s.high, 0.0, transition))
        if "transition_085" in by_id:
            s = by_id["transition_085"]
            boxes.append((s.low, s.high, transition - 0.5, transition + 0.5))
    elif "friction_05" in by_id:
        s = by_id["friction_05"]
        boxes.append((s.low, s.high, transition, h))
    for k, (lo, hi, y0, y1) in enumerate(boxes):
        ax.fill_betweenx([y0, y1], lo, hi, color="gold", alpha=0.35, lw=0,
                         label="the seed (its text)" if k == 0 else None)


def fig_seed_hypotheses(cases: dict, statements, times, var: str, path: Path,
                        stand_in: str = "") -> Path:
    """``cases``: {(hypothesis label, young): dataset}; one row per time, one column per
    stiffness, one line per hypothesis; ``var`` "overpressure" or "mu_mob"."""
    youngs = sorted({e for _, e in cases})
    labels = list(dict.fromkeys(lab for lab, _ in cases))
    fig, axes = plt.subplots(len(times), len(youngs), figsize=(3.0 * len(youngs),
                                                               3.6 * len(times)),
                             sharey=True, squeeze=False, layout="constrained")
    colors = plt.get_cmap("tab10")
    kind = "C" if var == "overpressure" else "mu"
    for j, e in enumerate(youngs):
        for i, t in enumerate(times):
            ax = axes[i, j]
            first = None
            for k, lab in enumerate(labels):
                ds = cases.get((lab, e))
                if ds is None:
                    continue
                first = first if first is not None else ds
                model = lab == "model"
                _profile(ax, ds, var, t, lab, color="k" if model else colors(k % 10),
                         lw=1.8 if model else 1.0, alpha=1.0 if model else 0.8)
            if first is not None:
                part = np.asarray(first.part.values).astype(str)
                y = np.asarray(first.y.values, float)
                tr = float(y[part == "cylinder"].min()) if (part == "cylinder").any() else 0.0
                _seed_ranges(ax, statements, t, kind, tr, float(y.max()))
                _transition_line(ax, first)
            ax.set_title(f"E = {e / 1e6:g} MPa, t = {t:g} s", fontsize=8)
            ax.set_xlabel("C = p_n / p_n,static" if kind == "C" else "developed friction μ_mob",
                          fontsize=7)
            if kind == "C":
                ax.set_xlim(0.0, 2.2)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
    for i in range(len(times)):
        axes[i, 0].set_ylabel(Y_LABEL, fontsize=7)
    handles, names = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=3, fontsize=7)
    what = "overpressure factor" if kind == "C" else "developed wall friction"
    fig.suptitle(f"The seed's discharge: {what} of each modelling hypothesis"
                 + (f"\n{stand_in}" if stand_in else ""), fontsize=9)
    return _save(fig, path, dpi=DPI)
