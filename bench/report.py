"""A Markdown report with figures of archived results (``silobench report DIR [DIR ...]``).

Each DIR is a scene folder (it holds ``.nc`` archives) or a folder of scene folders (e.g.
``results/``). The datasets are grouped by physical case (same ``[silo]``, ``[fill]``,
``[solid]`` and ``[wall]``); for each case the report gives the key figures of every archive,
the Janssen fit of every static profile, the equivalents of the seed's Figs 8 and 13–16 where
the data exist, the codes' discharge-to-filling ratios and an overpressure table at chosen
heights (the FE's C at each output time against every code's ratio and, at the transition, the
hopper-flow theory's switch factors). Across cases it compares rigid and flexible walls (seed
Fig. 9) and FE against DEM on the DEM's wall points. Every number cites the archive it comes
from ([A1], [A2], …); the provenance table gives each archive's path, scene hash, git commit,
code hash and the command that wrote it.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path

import numpy as np

from bench import archive_index, compare, schema
from bench.figures import report as figs
from bench.report_data import (case_key, default_heights, gather, is_fe_discharge,
                               is_fe_static, scene_dirs, scene_of, stand_in_note)

REPORT_NAME = "report.md"
FIGURE_PREFIX = "report_"


def _kind(ds) -> str:
    return ds.attrs.get("standard") or ds.attrs.get("source_kind", "")


HEIGHT_MATCH_M = 0.006   # a table row within this of the transition is the transition's row
SWITCH_THEORIES = {"jenike": "Jenike", "walker": "Walker", "enstad": "Enstad"}


def _switch_factors(ds) -> dict:
    """{theory: switch factor} of a hopper-flow theory dataset (attributes
    ``switch_factor_<theory>``, standards/hopper_flow.py); empty for any other dataset."""
    return {label: float(ds.attrs[f"switch_factor_{k}"]) for k, label in SWITCH_THEORIES.items()
            if f"switch_factor_{k}" in ds.attrs}


def _transition_height(ds) -> float:
    """Height of the hopper–cylinder transition: the cylinder's lowest wall point (the hopper's
    highest when the profile has no cylinder)."""
    parts = np.asarray(ds.part.values).astype(str)
    y = np.asarray(ds.y.values, float)
    cyl = parts == "cylinder"
    return float(y[cyl].min() if cyl.any() else y[parts == "hopper"].max())


def _f(x, scale=1.0, fmt=".2f") -> str:
    return "–" if x is None or not np.isfinite(x) else format(x / scale, fmt)


class _Report:
    def __init__(self, datasets: dict, out: Path):
        self.data, self.out = datasets, out
        self.ref = {name: f"A{i + 1}" for i, name in enumerate(datasets)}
        self.lines: list[str] = []
        self.noted = False

    def cite(self, *names) -> str:
        return " ".join(f"[{self.ref[n]}]" for n in names)

    def add(self, *lines):
        self.lines += list(lines)

    def figure(self, path: Path, caption: str):
        self.add("", f"![{caption}]({os.path.relpath(path, self.out)})", "", f"*{caption}*")

    def summary(self, names):
        figs_ = archive_index.key_figures({n: self.data[n] for n in names})
        self.add("", "| archive | scene | source | phase | times | max p_n (kPa) | "
                 "p_n at transition (kPa) | Janssen K | fit residual | max C |",
                 "|---|---|---|---|---|---|---|---|---|---|")
        for n in names:
            ds, f = self.data[n], figs_[n]
            self.add(f"| {self.cite(n)} {n.split('/')[-1]} | {ds.attrs.get('scene', '')} | "
                     f"{_kind(ds)} | {ds.attrs.get('phase', '')} | {ds.sizes['time']} | "
                     f"{_f(f['max_p_n_Pa'], 1e3)} | {_f(f['p_n_transition_Pa'], 1e3)} | "
                     f"{_f(f.get('janssen_K'), 1, '.3f')} | "
                     f"{_f(f.get('janssen_rel_rms'), 0.01, '.1f')}"
                     f"{' %' if f.get('janssen_rel_rms') is not None else ''} | "
                     f"{_f(f['max_C'], 1, '.3f')} |")
        if self.noted:
            return
        self.noted = True
        self.add("", "p_n at transition: lowest cylinder point, last time; Janssen K: "
                 "least-squares fit over the cylinder (residual: RMS over the fit's maximum); "
                 "max C: FE overpressure factor above the static floor, or a code's "
                 f"discharge-to-filling ratio (floor {compare.STATIC_FLOOR:g} × max).")

    def case(self, i: int, names: list[str], heights):
        group = {n: self.data[n] for n in names}
        first = group[names[0]]
        scenes = sorted({d.attrs.get("scene", "") for d in group.values()})
        note = stand_in_note(first)
        self.add("", f"## Case {i}: {', '.join(scenes)}", "",
                 scene_of(first).get("title", ""), "", f"Silo: {note}." if note else "")
        self.summary(names)
        slug = f"{FIGURE_PREFIX}case{i}"
        static = [n for n in names if is_fe_static(group[n])]
        dis = [n for n in names if is_fe_discharge(group[n])]
        first_of: dict = {}  # one dataset per code edition and phase (the first archived)
        for n in names:
            d = group[n]
            if d.attrs.get("source_kind") == "standard":
                first_of.setdefault((d.attrs.get("standard"), d.attrs.get("phase")), n)
        codes = {n: group[n] for n in first_of.values()}
        runs = {self._short(n, dis): group[n] for n in dis}
        filling = {n: d for n, d in codes.items() if d.attrs.get("phase") == "filling"}
        if static and filling:
            self.figure(figs.fig08_static(group[static[0]], filling, self.out /
                                          f"{slug}_fig08_static.png", note),
                        f"Static FE {self.cite(static[0])} against the codes' filling pressures "
                        f"{self.cite(*filling)} (seed Fig. 8)")
        if dis:
            ds = group[dis[0]]
            mu = scene_of(ds).get("wall", {}).get("friction")
            refs = self.cite(*dis)
            self.figure(figs.fig13_14_dynamic(runs, figs.EARLY, self.out / f"{slug}_fig13.png",
                                              "13", note),
                        f"FE {refs} just after the outlet opens (seed Fig. 13)")
            self.figure(figs.fig13_14_dynamic(runs, max(float(d.time.values[-1])
                                                        for d in runs.values()),
                                              self.out / f"{slug}_fig14.png", "14", note),
                        f"FE {refs} at the last time reached (seed Fig. 14)")
            self.figure(figs.fig15_friction(runs, mu, self.out / f"{slug}_fig15.png", note),
                        f"Developed wall friction of the FE {refs} (seed Fig. 15)")
            if codes:
                self.figure(figs.fig16_codes(ds, codes, self.out / f"{slug}_fig16.png", note),
                            f"Static and dynamic FE {self.cite(dis[0])} against the codes "
                            f"{self.cite(*codes)} (seed Fig. 16)")
        if dis or compare._code_pairs(codes):
            self.overpressure_table(runs, dis, codes, heights or default_heights(group))

    def _short(self, name: str, names: list[str]) -> str:
        """``[A#]`` and the scene of ``name``, shorn of what all ``names`` share."""
        scenes = [self.data[n].attrs.get("scene", n) for n in names]
        scene = self.data[name].attrs.get("scene", name)
        common = os.path.commonprefix(scenes) if len(scenes) > 1 else ""
        common = common[:max(common.rfind("_"), common.rfind("-")) + 1]  # whole words only
        return f"[{self.ref[name]}] {scene[len(common):] or scene}".strip()

    def overpressure_table(self, runs: dict, run_names: list[str], codes: dict, heights):
        """FE C at every output time of every discharge run (archives ``run_names``), every
        code's ratio and, on the transition's row, the hopper-flow theory's switch factors."""
        theories = {n: d for n, d in codes.items() if _switch_factors(d)}
        transitions = {n: _transition_height(d) for n, d in theories.items()}
        extra = {round(y, 2) for y in transitions.values()
                 if not any(abs(y - h) <= HEIGHT_MATCH_M for h in heights)}
        heights = sorted([*heights, *extra]) if extra else list(heights)
        cols, blocks = [], []
        for label, ds in runs.items():
            tab = compare.overpressure_table(ds, {}, heights)
            blocks.append(tab.C_fe.values)
            cols += [f"{label + ', ' if len(runs) > 1 else 'FE '}C at {t:.3g} s"
                     for t in tab.time.values]
        tab = compare.overpressure_table(next(iter(runs.values()), None), codes, heights)
        if "ratio_code" in tab:
            blocks.append(tab.ratio_code.values)
            cols += [f"{c} disch./fill." for c in tab.code.values]
        for n, d in theories.items():
            hs = np.asarray(tab.height.values, float)
            on = np.abs(hs - transitions[n]) <= HEIGHT_MATCH_M
            for theory, factor in _switch_factors(d).items():
                blocks.append(np.where(on, factor, np.nan))
                cols.append(f"{self.cite(n)} switch factor, {theory}")
        static = "p_n_static_fe" in tab
        src = self.cite(*run_names, *codes)
        switch = (" Hopper-flow theory: each theory's switch stress (its passive hopper "
                  "pressure where it meets the cylinder's active state) over the cylinder's "
                  "Janssen p_h there, on the transition's row.") if theories else ""
        self.add("", f"### Overpressure at chosen heights {src}", "",
                 "FE: C = p_n(t)/p_n,static at each output time; codes: their own "
                 "discharge-to-filling ratio of p_n. '–' where the static (filling) pressure is "
                 f"below {compare.STATIC_FLOOR:g} × its maximum or the height is off the profile."
                 + switch,
                 "", "| y (m) | " + ("FE static p_n (kPa) | " if static else "")
                 + " | ".join(cols) + " |", "|---|" + "---|" * (len(cols) + static))
        values = np.vstack(blocks) if blocks else np.empty((0, len(heights)))
        for j, h in enumerate(tab.height.values):
            cells = [f"{h:g}"]
            if static:
                cells.append(_f(float(tab.p_n_static_fe.values[j]), 1e3))
            cells += [_f(float(v), 1, ".3f") for v in values[:, j]]
            self.add("| " + " | ".join(cells) + " |")

    def janssen(self):
        fits = compare.janssen_fits(self.data)
        if fits.sizes.get("profile", 0) == 0:
            return
        self.add("", "## Janssen fit of every static profile", "",
                 "Least-squares K of p_n = γR/(2μ)(1 − exp(−2μKz/R)) over the cylinder, with "
                 "γ, R and μ of the archive's scene (seed §3, EN 1991-4 §5.2.1.1).", "",
                 "| profile | K | RMS residual (kPa) | relative residual |", "|---|---|---|---|")
        for p in fits.profile.values:
            name = str(p).split(" (t = 0)")[0]
            f = fits.sel(profile=p)
            self.add(f"| {self.cite(name)} {p} | {float(f.K):.3f} | {float(f.rms) / 1e3:.3f} | "
                     f"{100 * float(f.rel_rms):.2f} % |")

    def walls(self):
        """Seed Fig. 9: FE static profiles of one silo and grain with different walls."""
        by_solid: dict = {}
        for n, ds in self.data.items():
            if is_fe_static(ds):
                by_solid.setdefault(case_key(ds, ("silo", "fill", "solid")), []).append(n)
        done = False
        for k, names in by_solid.items():
            models = {n: scene_of(self.data[n]).get("wall", {}) for n in names}
            rigid = [n for n in names if models[n].get("model") == "rigid"]
            shell = [n for n in names if models[n].get("model") == "shell"]
            if not rigid or not shell:
                continue
            if not done:
                self.add("", "## Rigid against flexible wall (seed Fig. 9)")
                done = True
            solid = scene_of(self.data[rigid[0]]).get("solid", {})
            label = f"{solid.get('model', '')} grain, E = {solid.get('young', '?'):g} Pa"
            fes = {f"{self.data[n].attrs.get('scene')} ({models[n].get('model')} wall)":
                   self.data[n] for n in rigid[:1] + shell}
            slug = self.data[rigid[0]].attrs.get("scene", "walls")
            self.figure(figs.fig09_walls(fes, self.out / f"{FIGURE_PREFIX}{slug}_fig09.png",
                                         stand_in_note(self.data[rigid[0]])),
                        f"{label}: rigid {self.cite(rigid[0])} against flexible "
                        f"{self.cite(*shell)} (seed Fig. 9)")
            self.add("", "| flexible | rigid | largest difference in p_n (kPa) | mean relative "
                     "difference in p_n, magnitude, above the floor |", "|---|---|---|---|")
            for n in shell:
                d = compare.difference(self.data[n], self.data[rigid[0]])
                self.add(f"| {self.cite(n)} {n} | {self.cite(rigid[0])} {rigid[0]} | "
                         f"{d.attrs['max_abs_diff'] / 1e3:.3f} | "
                         f"{_f(d.attrs['mean_abs_rel'], 0.01)} % |")

    def fe_dem(self):
        """FE static against DEM static on the DEM's wall points (same silo contour)."""
        def contour(ds):
            s = scene_of(ds).get("silo", {})
            return tuple(s.get(k) for k in ("radius", "hopper_half_angle", "outlet_radius"))
        dems = [n for n, d in self.data.items() if d.attrs.get("source_kind") == "dem"]
        rows = []
        for dn in dems:
            for fn, fd in self.data.items():
                if is_fe_static(fd) and contour(fd) == contour(self.data[dn]):
                    rows.append((fn, dn, compare.fe_vs_dem(fd, self.data[dn])))
        if not rows:
            return
        self.add("", "## FE against DEM at the DEM's scale", "",
                 "Static states (the DEM's before the outlet opens), on the DEM's wall bands. "
                 "This is evidence only where the FE's solid comes from tests independent of "
                 "this DEM silo: an FE given the K and μ fitted to the DEM silo's own wall "
                 "profile (as `scenes/dem_fe.toml` is) measures how far that profile is from a "
                 "Janssen-type continuum, not how well the FE predicts it.", "",
                 "| FE | DEM | points | mean relative difference (magnitude) | largest | "
                 "FE p_n mean (Pa) | DEM p_n mean (Pa) |", "|---|---|---|---|---|---|---|")
        for fn, dn, c in rows:
            self.add(f"| {self.cite(fn)} {fn} | {self.cite(dn)} {dn} | {c.sizes['s']} | "
                     f"{100 * c.attrs['mean_abs_rel']:.1f} % | "
                     f"{_f(c.attrs['max_abs_rel'], 0.01, '.1f')} % | {np.nanmean(c.a.values):.1f} | {np.nanmean(c.b.values):.1f} |")
        fn, dn, c = rows[0]
        slug = self.data[dn].attrs.get("scene", "dem")
        self.figure(figs.fig_fe_dem(c, f"FE {fn}", f"DEM {dn}",
                                    self.out / f"{FIGURE_PREFIX}{slug}_fe_dem.png"),
                    f"FE {self.cite(fn)} against DEM {self.cite(dn)} on the DEM's wall points")

    def blind(self, dirs):
        """The blind prediction sections (``bench/blind_prediction.py``) found in ``dirs``."""
        for d in dirs:
            for md in sorted({*d.glob("blind_prediction.md"), *d.glob("*/blind_prediction.md")}):
                self.add("", md.read_text().rstrip(), "",
                         f"(From `{os.path.relpath(md.with_suffix('.json'), self.out)}`.)")

    def sweeps(self, dirs):
        """One table per sweep index among ``dirs``: each case's axis values, status and, per
        archive, p_n at the transition (kPa) with max C in brackets where defined."""
        for d in dirs:
            index = archive_index.read(d)
            if not index.get("cases"):
                continue
            axes = list(index.get("axes", {}))
            archives = sorted({a for c in index["cases"].values()
                               for s in c.get("sources", {}).values()
                               for a in s.get("archives", {})})
            self.add("", f"## Sweep `{index.get('sweep', d.name)}` ({len(index['cases'])} cases)",
                     "", f"Index `{os.path.relpath(d / archive_index.INDEX_NAME, self.out)}`, "
                     f"written by `{index.get('command', '')}`. Cells: p_n at the transition "
                     "(kPa), with max C (discharge) in brackets.", "",
                     "| case | " + " | ".join(axes + ["status"] + archives) + " |",
                     "|---" * (len(axes) + len(archives) + 2) + "|")
            for case, c in sorted(index["cases"].items()):
                figs_ = {a: v.get("figures", {}) for s in c.get("sources", {}).values()
                         for a, v in s.get("archives", {}).items()}
                cells = [str(c.get("overrides", {}).get(a, "")) for a in axes] + [c["status"]]
                for a in archives:
                    f = figs_.get(a, {})
                    cell = _f(f.get("p_n_transition_Pa"), 1e3)
                    if f.get("max_C") is not None:
                        cell += f" ({f['max_C']:.2f})"
                    cells.append(cell)
                self.add(f"| {case} | " + " | ".join(cells) + " |")

    def seed_hypotheses(self):
        """"Reproducing the seed's overpressure": the verdict of every modelling hypothesis
        (:mod:`bench.seed_diagnosis`) on each grain stiffness, the mechanism in forces, and
        the C(y) and μ_mob(y) figures, from the FE discharge archives of one silo."""
        from bench import seed_diagnosis as sd
        from bench.figures.seed_hypotheses import fig_seed_hypotheses
        runs = {n: ds for n, ds in self.data.items() if is_fe_discharge(ds)}
        hyp = {n: sd.hypothesis(ds) for n, ds in runs.items()}
        if not any(hyp.values()):
            return
        silo = case_key(runs[next(n for n, h in hyp.items() if h)], sd.CASE_SECTIONS)
        cases = {}
        for n, ds in runs.items():
            key = (sd.label(hyp[n]), float(scene_of(ds).get("solid", {}).get("young", np.nan)))
            if case_key(ds, sd.CASE_SECTIONS) == silo and key not in cases:
                cases[key] = n
        st = sd.load_statements()
        self.add("", "## Reproducing the seed's overpressure", "",
                 "Each modelling hypothesis of the discharge is a scene switch "
                 "(`sweeps/seed_hypotheses.toml`; defaults = the model). Its verdicts are "
                 "measured from the archives against what the seed says "
                 "(`bench/data/seed_overpressure.toml`: each statement's sentence, range and "
                 "reading tolerance): ✓ reproduced, ✗ not, – the run does not reach that time. "
                 "The heights are the stand-in silo's.", "",
                 "| statement | t (s) | the seed | quantity measured | source |",
                 "|---|---|---|---|---|")
        for s in st.items:
            self.add(f"| {s.feature} | {s.time:g} | {s.low:g}–{s.high:g} (± {s.tolerance:g}) | "
                     f"{s.quantity} | {s.source} |")
        self.add("", "| hypothesis | E (MPa) | " + " | ".join(s.id for s in st.items)
                 + " | reproduced | archive |", "|---" * (len(st.items) + 4) + "|")
        cases = dict(sorted(cases.items(), key=lambda kv: (sd.order(kv[0][0]), kv[0][1])))
        for (lab, e), n in cases.items():
            v = sd.verdicts(runs[n], st)
            cells = [("–" if ok is None else ("✓ " if ok else "✗ ") + f"{val:.2f}")
                     for val, ok in v.values()]
            done = [ok for _, ok in v.values() if ok is not None]
            self.add(f"| {lab} | {e / 1e6:g} | " + " | ".join(cells)
                     + f" | {sum(done)} of {len(done)} | {self.cite(n)} |")
        self.add("", "The mechanism: the grain's weight W is carried by the cylinder's friction "
                 "F_c and the hopper's vertical support F_h (static: F_c + F_h = W); once the "
                 "outlet opens, W − F_c − F_h accelerates the grain. Forces in kN, the mean "
                 "vertical stress at the transition p_v in kPa, at 0 / 0.02 / 0.14 s.", "",
                 "| hypothesis | E (MPa) | F_c | F_h | W − F_c − F_h | p_v transition |",
                 "|---|---|---|---|---|---|")
        for (lab, e), n in cases.items():
            m = sd.mechanism(runs[n])
            at = [i for t in (0.0, 0.02, 0.14) if (i := sd.time_index(runs[n], t)) is not None]

            def row(v, scale):
                return " / ".join(_f(v[i], scale, ".1f") for i in at)
            self.add(f"| {lab} | {e / 1e6:g} | {row(m['friction_cylinder_N'], 1e3)} | "
                     f"{row(m['support_hopper_N'], 1e3)} | "
                     f"{row(m['weight_N'] - m['support_N'], 1e3)} | "
                     f"{row(m['p_v_transition_Pa'], 1e3)} |")
        by_label = {k: runs[n] for k, n in cases.items()}
        stand_in = stand_in_note(next(iter(by_label.values())))
        for var, name in (("overpressure", "C"), ("mu_mob", "friction")):
            path = self.out / f"{FIGURE_PREFIX}seed_hypotheses_{name}.png"
            self.figure(fig_seed_hypotheses(by_label, st, (0.02, 0.14), var, path, stand_in),
                        f"{'C' if name == 'C' else 'μ_mob'}(y) of each hypothesis at 0.02 and "
                        "0.14 s, one column per grain stiffness; shaded: the seed's ranges")

    def provenance(self):
        self.add("", "## Provenance of every number", "",
                 "| ref | archive | scene | scene sha256 | git commit | code sha256 | written by |",
                 "|---|---|---|---|---|---|---|")
        for n, ds in self.data.items():
            a = ds.attrs
            dirty = " (dirty)" if a.get("git_dirty") == "true" else ""
            self.add(f"| {self.ref[n]} | `{os.path.relpath(a['_path'], self.out)}` | "
                     f"{a.get('scene', '')} | `{str(a.get('scene_sha256', ''))[:12]}` | "
                     f"`{str(a.get('git_commit', ''))[:12]}`{dirty} | "
                     f"`{str(a.get('code_sha256', ''))[:12] or '–'}` | "
                     f"`{a.get('history', '')}` |")

    def run_figures(self, dirs):
        pngs = [p for d in scene_dirs(dirs) for p in sorted(d.glob("*.png"))
                if not p.name.startswith(FIGURE_PREFIX)]
        rezoning = [p for p in pngs if "rezoning" in p.name]
        if rezoning:
            self.add("", "## Rezonings of the discharge (seed Fig. 6)", "")
            for p in rezoning:
                self.figure(p, f"{p.parent.name}: {p.stem}")
        if pngs:
            self.add("", "## Figures of the runs", "")
            self.add(*[f"- [{p.parent.name}/{p.name}]({os.path.relpath(p, self.out)})"
                       for p in pngs])


def write_report(dirs, out: str | Path | None = None, *, heights=None,
                 command: str = "") -> Path:
    """Write ``report.md`` and its figures into ``out`` (default: the first of ``dirs``)."""
    dirs = [Path(d) for d in ([dirs] if isinstance(dirs, (str, Path)) else dirs)]
    data = gather(dirs)
    if not data:
        raise FileNotFoundError("no wall-profile archives in " + ", ".join(map(str, dirs)))
    out = Path(out) if out is not None else dirs[0]
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob(f"{FIGURE_PREFIX}*.png"):
        old.unlink()
    rep = _Report(data, out)
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    commit, dirty = schema.git_state()
    rep.add("# silobench report", "",
            f"Written {now} by `{command or 'silobench report'}` (silobench "
            f"{schema.code_version()}, git {commit[:12]}{' dirty' if dirty == 'true' else ''}) "
            f"from {len(data)} archives in " + ", ".join(f"`{d}`" for d in dirs) + ". "
            "Pressures in kPa unless stated; references [A#] are the archives listed under "
            "Provenance.")
    groups: dict = {}
    for n, ds in data.items():
        groups.setdefault(case_key(ds), []).append(n)
    for i, names in enumerate(groups.values(), 1):
        rep.case(i, names, heights)
    rep.walls()
    rep.fe_dem()
    rep.blind(dirs)
    rep.janssen()
    rep.seed_hypotheses()
    rep.sweeps(dirs)
    rep.run_figures(dirs)
    rep.provenance()
    return schema.write_text_atomic(out / REPORT_NAME, "\n".join(rep.lines) + "\n")


__all__ = ["write_report"]
