"""Reproducing the seed's overpressure: verdicts of each modelling hypothesis against what the
seed says, measured from the FE discharge archives (sweeps/seed_hypotheses.toml).

The seed's statements are data (``bench/data/seed_overpressure.toml``: each with its sentence,
the time, the quantity measured here and the range the seed gives). For an FE discharge archive
:func:`measure` computes each statement's quantity from the archive's own variables
(``overpressure``, ``p_n``, ``p_n_static``, ``mu_mob`` on the wall points ``s``, ``y``,
``part``), and :func:`verdicts` compares it with the seed's range widened by the statement's
reading tolerance: ``True`` (reproduced), ``False`` (not), ``None`` (the archive does not reach
that time). :func:`mechanism` gives the forces that carry the grain (the cylinder's friction,
the hopper's vertical support, the mean vertical stress at the transition, the weight).
:func:`hypothesis` reads the hypothesis keys back from the archive's resolved scene.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.report_data import scene_of
from bench.scene import GRAVITY

STATEMENTS_FILE = Path(__file__).parent / "data" / "seed_overpressure.toml"
TIME_MATCH = 1e-6   # s: an output time within this of a statement's time is that time

#: The scene keys of the hypotheses (bench/scene.py) and the model's value of each.
HYPOTHESIS_KEYS = {
    ("analysis", "friction_reset"): False,
    ("fem", "stick_slip_length"): 0.0,
    ("analysis", "initial_acceleration"): "equilibrium",
    ("analysis", "dynamic_wall_friction"): -1.0,
    ("analysis", "overpressure_baseline"): "static",
    ("analysis", "start"): "static_state",
    ("analysis", "dynamic_gravity_factor"): 1.0,
}


#: What makes FE discharge archives runs of one silo for the comparison of the hypotheses.
CASE_SECTIONS = ("silo", "fill", "wall", "mesh")
#: The hypotheses in the order of sweeps/seed_hypotheses.toml (labels of :func:`label`).
ORDER = ("model", "friction_reset", "stick_slip_length", "friction_reset + stick_slip_length",
         "initial_acceleration", "dynamic_wall_friction", "overpressure_baseline", "start",
         "dynamic_gravity_factor")


def label(hyp: dict) -> str:
    """A short name of a :func:`hypothesis`: "model", or its keys (with values that are not
    flags), joined by " + "."""
    if not hyp:
        return "model"
    parts = []
    for key, value in hyp.items():
        name = key.split(".")[1]
        parts.append(name if isinstance(value, bool) else
                     f"{name} = {value}")
    return " + ".join(parts)


def order(lab: str) -> int:
    """Position of a :func:`label` among the sweep's hypotheses (others last)."""
    head = " + ".join(p.split(" = ")[0] for p in lab.split(" + "))
    return ORDER.index(head) if head in ORDER else len(ORDER)


@dataclass(frozen=True)
class Statement:
    id: str
    feature: str
    time: float
    quantity: str
    low: float
    high: float
    tolerance: float
    source: str

    def holds(self, value: float) -> bool:
        return bool(self.low - self.tolerance <= value <= self.high + self.tolerance)


@dataclass(frozen=True)
class Statements:
    items: tuple[Statement, ...]
    upper_height_m: float
    band_m: float


def load_statements(path: str | Path = STATEMENTS_FILE) -> Statements:
    raw = tomllib.loads(Path(path).read_text())
    tol = float(raw["tolerance"])
    items = tuple(Statement(id=s["id"], feature=s["feature"], time=float(s["time"]),
                            quantity=s["quantity"], low=float(s["low"]), high=float(s["high"]),
                            tolerance=float(s.get("tolerance", tol)), source=s["source"])
                  for s in raw["statement"])
    return Statements(items, float(raw["upper_height_m"]), float(raw["band_m"]))


def hypothesis(ds) -> dict:
    """{"section.key": value} of the hypothesis keys that differ from the model's."""
    raw = scene_of(ds)
    out = {}
    for (section, key), default in HYPOTHESIS_KEYS.items():
        value = raw.get(section, {}).get(key, default)
        if value != default:
            out[f"{section}.{key}"] = value
    return out


def time_index(ds, t: float) -> int | None:
    """Index of output time ``t`` in ``ds.time`` (None: not an output time of ``ds``)."""
    times = np.asarray(ds.time.values, float)
    hit = np.flatnonzero(np.abs(times - t) <= TIME_MATCH)
    return int(hit[0]) if hit.size else None


def _bands(ds, band: float) -> dict[str, np.ndarray]:
    """Masks on ``s``: the top band of the cylinder (below the last point with a defined C),
    the transition band (``band`` of wall on either side of the corner) and the outlet band
    (the hopper's lowest ``band``)."""
    s = np.asarray(ds.s.values, float)
    part = np.asarray(ds.part.values).astype(str)
    cyl, hop = part == "cylinder", part == "hopper"
    corner = float(s[cyl].min()) if cyl.any() else float(s[hop].max())
    defined = np.isfinite(np.asarray(ds.overpressure.isel(time=0).values, float))
    top = float(s[cyl & defined].max()) if (cyl & defined).any() else corner
    return {"top": cyl & (s >= top - band) & (s <= top),
            "transition": (np.abs(s - corner) <= band),
            "outlet": hop & (s <= float(s[hop].min()) + band) if hop.any() else np.zeros_like(cyl),
            "cylinder": cyl, "hopper": hop}


def _mean_mu(ds, i: int, mask: np.ndarray) -> float:
    mu = np.asarray(ds.mu_mob.isel(time=i).values, float)[mask]
    return float(np.nanmean(mu)) if np.isfinite(mu).any() else np.nan


def _max(values: np.ndarray) -> float:
    return float(np.nanmax(values)) if np.isfinite(values).any() else np.nan


def measure(ds, statements: Statements | None = None) -> dict[str, float]:
    """{statement id: the measured quantity} (NaN where the archive lacks the time)."""
    st = statements or load_statements()
    y = np.asarray(ds.y.values, float)
    b = _bands(ds, st.band_m)
    below, above = b["cylinder"] & (y <= st.upper_height_m), b["cylinder"] & (y > st.upper_height_m)

    def c_at(t):
        i = time_index(ds, t)
        return (None, None) if i is None else (i, np.asarray(ds.overpressure.isel(time=i).values,
                                                              float))

    out = {}
    for s in st.items:
        i, c = c_at(s.time)
        if i is None:
            out[s.id] = np.nan
            continue
        if s.id == "increase_below_6m":
            out[s.id] = _max(c[below])
        elif s.id == "upper_unchanged":
            out[s.id] = _max(np.abs(c[above] - 1.0))
        elif s.id == "hopper_60":
            out[s.id] = _max(c[b["hopper"]])
        elif s.id == "outlet_zero":
            p = np.asarray(ds.p_n.isel(time=i).values, float)[b["outlet"]]
            p0 = np.asarray(ds.p_n_static.values, float)[b["outlet"]]
            ratio = np.where(p0 > 0, p / np.where(p0 > 0, p0, 1.0), np.nan)
            out[s.id] = float(np.nanmin(ratio)) if np.isfinite(ratio).any() else np.nan
        elif s.id == "friction_pattern":
            mid = _mean_mu(ds, i, b["transition"])
            out[s.id] = min(_mean_mu(ds, i, b["top"]), _mean_mu(ds, i, b["outlet"])) - mid
        elif s.id == "transition_085":
            out[s.id] = _max(c[b["transition"]])
        elif s.id == "steady_to_05":
            j, c0 = c_at(0.02)
            out[s.id] = np.nan if j is None else _max(c[b["transition"]]) - \
                _max(c0[b["transition"]])
        elif s.id == "friction_05":
            out[s.id] = _mean_mu(ds, i, below)
        else:
            raise ValueError(f"statement {s.id!r} has no measure in bench/seed_diagnosis.py")
    return out


def verdicts(ds, statements: Statements | None = None) -> dict[str, tuple[float, bool | None]]:
    """{statement id: (measured, reproduced)}; reproduced is None where not measured."""
    st = statements or load_statements()
    values = measure(ds, st)
    return {s.id: (values[s.id], None if not np.isfinite(values[s.id]) else s.holds(values[s.id]))
            for s in st.items}


def mechanism(ds) -> dict[str, np.ndarray]:
    """Per output time (N and Pa): the cylinder wall's friction on the grain (upward),
    the hopper wall's vertical support ∫ (p_n dr/ds + p_t dy/ds) 2πr ds, their sum, the weight
    of the grain inside (mass_inside_kg · g, times ``analysis.dynamic_gravity_factor`` after
    the opening) and the mean vertical stress p_v at the transition (cylinder side). Static
    equilibrium: support = weight, to the quadrature of the profile (0.5 % on the reference
    silo); the corner points carry the recovered stress's traction (fem.post)."""
    s = np.asarray(ds.s.values, float)
    r, y = np.asarray(ds.r.values, float), np.asarray(ds.y.values, float)
    part = np.asarray(ds.part.values).astype(str)
    p_n, p_t = np.asarray(ds.p_n.values, float), np.asarray(ds.p_t.values, float)
    out = {k: [] for k in ("friction_cylinder_N", "support_hopper_N", "support_N", "weight_N",
                           "p_v_transition_Pa")}
    cyl = part == "cylinder"
    factor = float(scene_of(ds).get("analysis", {}).get("dynamic_gravity_factor", 1.0))
    i_tr = int(np.flatnonzero(cyl)[np.argmin(s[cyl])]) if cyl.any() else None
    for i in range(ds.sizes["time"]):
        forces = {}
        for name, mask in (("cylinder", cyl), ("hopper", part == "hopper")):
            if mask.sum() < 2:
                forces[name] = 0.0
                continue
            ss, rr, yy = s[mask], r[mask], y[mask]
            vertical = p_n[i, mask] * np.gradient(rr, ss) + p_t[i, mask] * np.gradient(yy, ss)
            forces[name] = float(np.trapezoid(vertical * 2 * np.pi * rr, ss))
        out["friction_cylinder_N"].append(forces["cylinder"])
        out["support_hopper_N"].append(forces["hopper"])
        out["support_N"].append(forces["cylinder"] + forces["hopper"])
        mass = ds["mass_inside_kg"].values[i] if "mass_inside_kg" in ds else np.nan
        out["weight_N"].append(float(mass) * GRAVITY * (factor if ds.time.values[i] > 0 else 1.0))
        pv = ds.p_v.values[i, i_tr] if i_tr is not None and "p_v" in ds else np.nan
        out["p_v_transition_Pa"].append(float(pv))
    return {k: np.asarray(v) for k, v in out.items()}
