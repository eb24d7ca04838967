"""Scenes: one TOML file that fully defines one silo case (DESIGN §5).

A scene is parsed with :mod:`tomllib` into frozen dataclasses, one per TOML section. Every key,
its default, unit and allowed range is declared once, next to its dataclass field (``_key``);
this module is the only place they are documented. Validation happens before any work: an
unknown key (with the nearest valid one suggested), a missing key, a wrong type or a value out
of its physical range raises :class:`SceneError` with one line naming the key, the value and
what is allowed.

Conventions (DESIGN §3): SI units, angles in degrees, heights above the outlet plane.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import tomllib
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

GRAVITY = 9.81  # m/s², used by every source for the unit weight γ = ρ g


class SceneError(ValueError):
    """Bad scene input. The message is one line: key, value, what is allowed."""


def _key(default: Any = MISSING, doc: str = "", *, unit: str = "", lo: float | None = None,
         hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
         choices: tuple | None = None, kind: type | None = None):
    """A scene key: default (MISSING = required), documentation, unit and allowed range."""
    meta = dict(doc=doc, unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                choices=choices, kind=kind)
    if isinstance(default, list):
        return field(default_factory=lambda d=tuple(default): d, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True, kw_only=True)
class Silo:
    radius: float = _key(doc="inner radius of the cylinder", unit="m", lo=0, lo_open=True)
    cylinder_height: float = _key(doc="height of the cylinder wall above the transition",
                                  unit="m", lo=0, lo_open=True)
    hopper_half_angle: float = _key(90.0, "hopper half-angle from the vertical; 90 = flat bottom",
                                    unit="deg", lo=0, hi=90, lo_open=True)
    outlet_radius: float = _key(0.0, "radius of the central outlet", unit="m", lo=0)

    @property
    def flat_bottom(self) -> bool:
        return self.hopper_half_angle >= 90.0

    @property
    def hopper_height(self) -> float:
        """Height of the transition above the outlet plane (0 for a flat bottom)."""
        if self.flat_bottom:
            return 0.0
        return (self.radius - self.outlet_radius) / math.tan(math.radians(self.hopper_half_angle))


@dataclass(frozen=True, kw_only=True)
class Fill:
    height: float = _key(doc="height of the (equivalent) level grain surface above the transition",
                         unit="m", lo=0, lo_open=True)
    top: str = _key("level", "top surface: 'level' (flat) or 'pile' (full cone at the repose "
                    "angle, with the same volume as the level surface)", choices=("level", "pile"))
    repose_angle: float = _key(34.0, "angle of repose of the top pile", unit="deg",
                               lo=0, hi=90, lo_open=True, hi_open=True)


@dataclass(frozen=True, kw_only=True)
class Solid:
    name: str = _key("solid", "name of the stored solid (label only)")
    density: float = _key(doc="bulk density", unit="kg/m3", lo=0, lo_open=True)
    young: float = _key(doc="Young's modulus of the bulk solid", unit="Pa", lo=0, lo_open=True)
    poisson: float = _key(doc="Poisson's ratio of the bulk solid", lo=-1, hi=0.5,
                          lo_open=True, hi_open=True)
    model: str = _key("drucker-prager", "constitutive model",
                      choices=("elastic", "drucker-prager"))
    friction_angle: float = _key(doc="angle of internal friction φ", unit="deg", lo=0, hi=90,
                                 lo_open=True, hi_open=True)
    dilation_angle: float = _key(0.0, "dilatancy angle ψ (0 = non-dilatant flow, the seed's)",
                                 unit="deg", lo=0, hi=90, hi_open=True)
    yield_stress: float = _key(10.0, "uniaxial compression yield stress σ_c of the Drucker–Prager "
                               "cone (a numerical regularisation, seed Table 2)", unit="Pa",
                               lo=0, lo_open=True)
    dp_match: str = _key("plane_strain", "Mohr–Coulomb meridian the Drucker–Prager cone is "
                         "matched at: plane strain (seed eq. 4, tan β = √3 sin φ), triaxial "
                         "compression (tan β = 6 sin φ/(3 − sin φ)) or extension "
                         "(6 sin φ/(3 + sin φ)); the same map gives tan ψ from the dilatancy",
                         choices=("plane_strain", "compression", "extension"))


@dataclass(frozen=True, kw_only=True)
class Wall:
    friction: float = _key(doc="grain–wall Coulomb friction coefficient μ", lo=0)
    model: str = _key("rigid", "wall model: rigid surfaces or a flexible axisymmetric shell",
                      choices=("rigid", "shell"))
    thickness: float = _key(0.004, "shell thickness (wall.model = 'shell')", unit="m",
                            lo=0, lo_open=True)
    young: float = _key(2.0e11, "Young's modulus of the wall (steel)", unit="Pa",
                        lo=0, lo_open=True)
    poisson: float = _key(0.3, "Poisson's ratio of the wall", lo=-1, hi=0.5,
                          lo_open=True, hi_open=True)
    support: str = _key("transition", "where the shell is supported: a ring support at the "
                        "cylinder–hopper transition, or at the base (outlet edge / bottom)",
                        choices=("transition", "base"))
    ring_area: float = _key(0.0, "cross-section area of a ring girder at the cylinder–hopper "
                            "transition, of the wall's steel (0 = no ring, the seed's wall)",
                            unit="m2", lo=0)


@dataclass(frozen=True, kw_only=True)
class Mesh:
    n_radial: int = _key(12, "elements across the radius", lo=1)
    n_cylinder: int = _key(50, "elements along the height of the cylinder fill", lo=1)
    n_hopper: int = _key(20, "elements along the hopper (or bottom layer) height", lo=1)
    grading: float = _key(4.0, "ratio of the largest to the smallest element height, the "
                          "smallest at the outlet", lo=1)
    min_jacobian: float = _key(0.05, "mesh-quality monitor: smallest allowed ratio of the "
                               "Jacobian to its element mean", lo=0, hi=1)
    min_angle: float = _key(10.0, "mesh-quality monitor: smallest allowed corner angle",
                            unit="deg", lo=0, hi=90)


@dataclass(frozen=True, kw_only=True)
class Fem:
    load_steps: int = _key(10, "gravity increments of the static step", lo=1)
    tolerance: float = _key(1e-8, "Newton tolerance on the residual norm relative to the "
                            "external load (the energy norm is checked against its square)",
                            lo=0, lo_open=True)
    max_iterations: int = _key(30, "Newton iterations per increment before a cut-back", lo=1)
    max_cutbacks: int = _key(6, "halvings of an increment before the solver gives up", lo=0)
    contact_penalty: float = _key(100.0, "normal contact penalty as a multiple of the grain's "
                                  "P-wave modulus over the wall-element size", lo=0, lo_open=True)
    output_fields: bool = _key(True, "write displacement, stress and plastic strain as .vtu")
    strain_measure: str = _key("hencky", "strain the grain law is driven by: the logarithmic "
                               "(Hencky) strain, its stress then being the rotated Kirchhoff "
                               "stress, or Green–Lagrange with the 2nd Piola–Kirchhoff stress",
                               choices=("hencky", "green-lagrange"))
    element: str = _key("fbar", "grain element: the F-bar quad (one volume change per element, "
                        "its mean dilatation; locking-free under isochoric plastic flow; de "
                        "Souza Neto et al. 1996) or the standard fully integrated bilinear quad",
                        choices=("fbar", "full"))
    stick_slip_length: float = _key(0.0, "elastic slip γ of the wall's stick law: each "
                                    "sticking node's spring is μN/γ, so it slips after γ "
                                    "whatever its pressure (ABAQUS's penalty friction; "
                                    "fem/contact.py); 0 = a spring from the grain's shear "
                                    "modulus", unit="m", lo=0)
    contact_damping: float = _key(0.0, "normal viscous contact damping of a discharge as a "
                                  "fraction B of critical: each wall node in contact gets a "
                                  "dashpot 2B√(m k_N) on the wall normal (ABAQUS's *CONTACT "
                                  "DAMPING, critical damping fraction; fem/contact_damping.py); "
                                  "0 = none", lo=0, hi=1, hi_open=True)


@dataclass(frozen=True, kw_only=True)
class Analysis:
    type: str = _key("static", "static filling only, or filling then discharge",
                     choices=("static", "discharge"))
    end_time: float = _key(0.14, "discharge time to simulate after the outlet opens", unit="s",
                           lo=0, lo_open=True)
    dt: float = _key(3e-4, "time step (initial step when adaptive)", unit="s", lo=0, lo_open=True)
    integrator: str = _key("hht", "time integrator: implicit HHT-α or explicit central "
                           "differences", choices=("hht", "explicit"))
    alpha: float = _key(-0.2, "HHT-α parameter (β = (1−α)²/4, γ = 1/2 − α)", lo=-1 / 3, hi=0)
    mass: str = _key("consistent", "mass matrix of the implicit integrator",
                     choices=("consistent", "lumped"))
    adaptive: bool = _key(False, "adapt the implicit step from a local error estimate")
    opening_time: float = _key(0.0, "time over which the outlet support is released "
                               "(0 = at once)", unit="s", lo=0)
    output_times: list = _key([0.02, 0.14], "times at which wall profiles and fields are written",
                              unit="s", kind=float)
    error_tolerance: float = _key(1e-3, "adaptive HHT-α: relative local error per step "
                                  "(Zienkiewicz–Xie estimate)", lo=0, lo_open=True, hi=1)
    damping: float = _key(0.0, "mass-proportional damping coefficient c in C = c M "
                          "(0 = none, the seed's)", unit="1/s", lo=0)
    max_rezonings: int = _key(0, "discharge: rezonings onto the pattern mesh when the mesh "
                              "monitor ([mesh] min_jacobian, min_angle) fires (0 = stop there)",
                              lo=0)
    rezone_times: list = _key([], "discharge: rezone at these times as well (the seed's 0.14, "
                              "0.27, 0.40 s), whatever the mesh monitor says; the monitor still "
                              "guards the mesh between them", unit="s", kind=float)
    stop_on_monitor: bool = _key(False, "discharge: a stop by the mesh monitor with no "
                                 "rezoning left is what the scene asks for (complete run, exit "
                                 "0); otherwise a discharge that ends before end_time exits 1 "
                                 "with its partial result marked complete = 0")
    rezone_equilibrium_iterations: int = _key(3, "Newton equilibrium iterations after each "
                                              "rezoning, before the time stepping resumes",
                                              lo=0)
    # modelling hypotheses of the discharge (defaults = the model; sweeps/seed_hypotheses.toml)
    friction_reset: bool = _key(False, "discharge: when the outlet opens, every wall node's "
                                "stick point is reset to where it is (no elastic slip, zero "
                                "friction traction to rebuild)")
    initial_acceleration: str = _key("equilibrium", "discharge: the acceleration at the "
                                     "opening, from M a = −R (equilibrium) or zero",
                                     choices=("equilibrium", "zero"))
    dynamic_wall_friction: float = _key(-1.0, "discharge: the wall friction coefficient once "
                                        "the outlet opens (−1 = [wall] friction)", lo=-1)
    start: str = _key("static_state", "discharge: start from the deformed static state, or "
                      "from the undeformed mesh carrying the static stresses as initial "
                      "stresses", choices=("static_state", "undeformed_with_stress"))
    dynamic_gravity_factor: float = _key(1.0, "discharge: gravity during discharge as a "
                                         "multiple of the static step's (2 = applied again on "
                                         "top of the static state)", lo=0)
    overpressure_baseline: str = _key("static", "discharge: the static state that C = p_n / "
                                      "p_n,static divides by: the static step of this scene, "
                                      "or an elastic static solve of the same silo",
                                      choices=("static", "elastic_static"))


@dataclass(frozen=True, kw_only=True)
class Standards:
    wall_type: str = _key("D2", "EN 1991-4 wall surface category (its Table 4.1)",
                          choices=("D1", "D2", "D3", "D4"))
    hopper_wall_friction: float = _key(0.0, "grain–hopper-wall friction coefficient μ_h of the "
                                       "code calculations' hopper rules when the hopper's wall "
                                       "differs from the cylinder's (0 = [wall] friction); the "
                                       "FE and DEM sources use [wall] friction everywhere",
                                       lo=0)
    en_edition: str = _key("2006", "EN 1991-4 edition ('ENV 1995' = the pre-standard the seed "
                           "used)", choices=("2006", "ENV 1995"))
    din_edition: int = _key(2005, "DIN 1055-6 edition", choices=(1987, 2005))
    en_aac: int = _key(0, "EN 1991-4 Action Assessment Class whose rules apply (0 = the class of "
                       "EN Table 2.1 from the silo; 2 = AAC2 rules for an AAC1 silo)",
                       choices=(0, 1, 2, 3))
    phase: str = _key("both", "load cases to compute", choices=("filling", "discharge", "both"))
    janssen_k: float = _key(0.0, "lateral pressure ratio K of the plain Janssen curve "
                            "(0 = 1 − sin φ)", lo=0, hi=1, hi_open=True)


@dataclass(frozen=True, kw_only=True)
class Dem:
    diameters: list = _key([0.004, 0.005, 0.006], "sphere diameters of the discrete size "
                           "distribution", unit="m", kind=float, lo=0, lo_open=True)
    mass_fractions: list = _key([0.25, 0.5, 0.25], "mass fraction of each diameter (normalised)",
                                kind=float, lo=0, lo_open=True)
    particle_density: float = _key(1400.0, "density of the particle material (not the bulk)",
                                   unit="kg/m3", lo=0, lo_open=True)
    young: float = _key(5.0e6, "Young's modulus of the particles and walls, reduced from the "
                        "grain's for a practical time step", unit="Pa", lo=0, lo_open=True)
    poisson: float = _key(0.3, "Poisson's ratio of the particles and walls", lo=0, hi=0.5,
                          hi_open=True)
    wall_young: float = _key(0.0, "Young's modulus of the walls when it differs from the "
                             "particles' (0 = [dem] young)", unit="Pa", lo=0)
    wall_poisson: float = _key(0.0, "Poisson's ratio of the walls when it differs from the "
                               "particles' (0 = [dem] poisson)", lo=0, hi=0.5, hi_open=True)
    restitution: float = _key(0.5, "coefficient of restitution (particle-particle and "
                              "particle-wall)", lo=0, hi=1, lo_open=True)
    friction: float = _key(0.5, "particle-particle Coulomb friction (particle-wall: [wall] "
                           "friction)", lo=0)
    rolling_friction: float = _key(0.0, "coefficient of rolling friction, particle-particle "
                                   "and particle-wall (0 = none)", lo=0)
    rolling_model: str = _key("epsd2", "rolling resistance model of LIGGGHTS",
                              choices=("epsd2", "cdt"))
    timestep_fraction: float = _key(0.15, "time step as a fraction of the Rayleigh time of "
                                    "the smallest sphere", lo=0, hi=0.5, lo_open=True)
    fill_time: float = _key(0.6, "time over which the particles are rained in", unit="s",
                            lo=0, lo_open=True)
    insert_velocity: float = _key(1.0, "downward speed of the particles at insertion",
                                  unit="m/s", lo=0)
    settle_time: float = _key(0.6, "fall-out and settling time after the last insertion",
                              unit="s", lo=0, lo_open=True)
    mobilisation: str = _key("settlement", "how wall friction is mobilised after filling: "
                             "'settlement' lowers the bottom (and plug) by [dem] settlement, "
                             "'none' keeps the poured state", choices=("settlement", "none"))
    settlement: float = _key(0.001, "downward displacement of the bottom that mobilises wall "
                             "friction", unit="m", lo=0, lo_open=True)
    settlement_time: float = _key(0.1, "time over which the bottom is lowered", unit="s",
                                  lo=0, lo_open=True)
    hold_time: float = _key(0.1, "settled time after the settlement, before the outlet opens",
                            unit="s", lo=0, lo_open=True)
    static_window: float = _key(0.04, "averaging window of the static states (end of the "
                                "settle and of the hold)", unit="s", lo=0, lo_open=True)
    discharge_time: float = _key(1.0, "discharge time simulated after the outlet opens "
                                 "([analysis] type = 'discharge')", unit="s", lo=0, lo_open=True)
    dump_interval: float = _key(0.01, "time between particle and mesh dumps", unit="s",
                                lo=0, lo_open=True)
    discharge_window: float = _key(0.1, "averaging window of the discharge profiles",
                                   unit="s", lo=0, lo_open=True)
    rate_start: float = _key(0.25, "start of the steady window of the discharge-rate fit, "
                             "after the outlet opens", unit="s", lo=0)
    band_height: float = _key(0.01, "height of the wall bands of the pressure profile",
                              unit="m", lo=0, lo_open=True)
    segments: int = _key(48, "facets around the circumference of the STL meshes", lo=12)
    vtk_every: int = _key(5, "write a ParaView .vtk particle dump every this many dumps", lo=1)
    seeds: list = _key([1], "random seeds of repeated runs", kind=int, lo=0)
    ranks: int = _key(1, "MPI ranks (1 = serial)", lo=1)
    timeout: float = _key(3600.0, "wall-clock limit of one LIGGGHTS run", unit="s",
                          lo=0, lo_open=True)


@dataclass(frozen=True, kw_only=True)
class Sources:
    run: list = _key(["fem"], "sources to run: fem, dem, janssen, en1991_4, din1055_6, "
                     "afnor_p22_630, aci313 (or any installed plugin)", kind=str)


SECTIONS: dict[str, type] = {
    "silo": Silo, "fill": Fill, "solid": Solid, "wall": Wall, "mesh": Mesh, "fem": Fem,
    "analysis": Analysis, "standards": Standards, "dem": Dem, "sources": Sources,
}
TOP_KEYS = {"name": "scene name (default: file stem)", "title": "one-line description",
            "description": "free text (e.g. what is a stand-in)"}


@dataclass(frozen=True, kw_only=True)
class Scene:
    name: str
    title: str
    description: str
    silo: Silo
    fill: Fill
    solid: Solid
    wall: Wall
    mesh: Mesh
    fem: Fem
    analysis: Analysis
    standards: Standards
    dem: Dem
    sources: Sources

    @property
    def unit_weight(self) -> float:
        """γ = ρ g in N/m³."""
        return self.solid.density * GRAVITY

    @property
    def surface_height(self) -> float:
        """Height of the equivalent level surface above the outlet plane."""
        return self.silo.hopper_height + self.fill.height

    def to_toml(self) -> str:
        """The resolved scene as TOML text (every key, defaults included)."""
        out = [f"name = {_toml_value(self.name)}", f"title = {_toml_value(self.title)}",
               f"description = {_toml_value(self.description)}"]
        for sec in SECTIONS:
            out.append(f"\n[{sec}]")
            obj = getattr(self, sec)
            out += [f"{f.name} = {_toml_value(getattr(obj, f.name))}" for f in fields(obj)]
        return "\n".join(out) + "\n"

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.to_toml().encode()).hexdigest()

    def with_overrides(self, overrides: list[str] | tuple[str, ...]) -> "Scene":
        """A copy with ``section.key=value`` overrides applied and validated."""
        raw = _scene_to_raw(self)
        _apply_overrides(raw, overrides)
        return from_dict(raw, self.name)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _scene_to_raw(sc: Scene) -> dict:
    raw: dict[str, Any] = {"name": sc.name, "title": sc.title, "description": sc.description}
    for sec in SECTIONS:
        obj = getattr(sc, sec)
        raw[sec] = {f.name: (list(v) if isinstance(v := getattr(obj, f.name), tuple) else v)
                    for f in fields(obj)}
    return raw


def _allowed(meta: dict) -> str:
    if meta["choices"]:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["lo"], meta["hi"]
    if lo is not None and hi is not None:
        return f"{'(' if meta['lo_open'] else '['}{lo:g}, {hi:g}{')' if meta['hi_open'] else ']'}"
    if lo is not None:
        return f"{'>' if meta['lo_open'] else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if meta['hi_open'] else '<='} {hi:g}"
    return "any"


def _type_name(t: type) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false",
            list: "a list"}.get(t, t.__name__)


def _check_scalar(where: str, value: Any, ftype: type, meta: dict) -> Any:
    """Type and range check of one value; returns it converted (int → float where wanted)."""
    ok = {float: lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          int: lambda v: isinstance(v, int) and not isinstance(v, bool),
          str: lambda v: isinstance(v, str), bool: lambda v: isinstance(v, bool)}[ftype]
    if not ok(value):
        raise SceneError(f"{where} = {_toml_value(value) if not isinstance(value, dict) else '{…}'}"
                         f" has the wrong type: expected {_type_name(ftype)}")
    if ftype is float:
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{where} = {value} is not finite")
    if meta["choices"] and value not in meta["choices"]:
        raise SceneError(f"{where} = {_toml_value(value)} is not allowed: {_allowed(meta)}")
    if ftype in (float, int):
        lo, hi = meta["lo"], meta["hi"]
        bad = (lo is not None and (value < lo or (meta["lo_open"] and value == lo))) or \
              (hi is not None and (value > hi or (meta["hi_open"] and value == hi)))
        if bad:
            unit = f" {meta['unit']}" if meta["unit"] else ""
            raise SceneError(f"{where} = {value:g}{unit} is outside the allowed range "
                             f"{_allowed(meta)}")
    return value


_TYPES = {"float": float, "int": int, "str": str, "bool": bool, "list": list}


def _build_section(name: str, cls: type, raw: Any):
    if not isinstance(raw, dict):
        raise SceneError(f"[{name}] must be a table (section), got {_toml_value(raw)}")
    known = {f.name: f for f in fields(cls)}
    for key in raw:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else \
                f"; valid keys: {', '.join(known)}"
            raise SceneError(f"unknown key [{name}] {key}{hint}")
    values = {}
    for key, f in known.items():
        where = f"[{name}] {key}"
        meta = f.metadata
        if key not in raw:
            if f.default is MISSING and f.default_factory is MISSING:
                raise SceneError(f"missing key {where} ({meta['doc']}"
                                 f"{', ' + meta['unit'] if meta['unit'] else ''}; "
                                 f"allowed {_allowed(meta)})")
            continue
        ftype = _TYPES[f.type] if isinstance(f.type, str) else f.type
        value = raw[key]
        if ftype is list:
            if not isinstance(value, list):
                raise SceneError(f"{where} = {_toml_value(value)} has the wrong type: "
                                 f"expected a list of {_type_name(meta['kind'])}s")
            value = tuple(_check_scalar(f"{where}[{i}]", v, meta["kind"], meta)
                          for i, v in enumerate(value))
        else:
            value = _check_scalar(where, value, ftype, meta)
        values[key] = value
    return cls(**values)


def _cross_checks(sc: Scene) -> None:
    """Checks that involve more than one key (physical consistency)."""
    s = sc.silo
    if s.outlet_radius >= s.radius:
        raise SceneError(f"[silo] outlet_radius = {s.outlet_radius:g} m must be smaller than "
                         f"[silo] radius = {s.radius:g} m")
    if not s.flat_bottom and s.outlet_radius <= 0:
        raise SceneError("[silo] outlet_radius = 0 with a hopper: a conical hopper needs an "
                         "outlet radius > 0 (use hopper_half_angle = 90 for a closed flat bottom)")
    f = sc.fill
    top = f.height
    if f.top == "pile":
        top += 2.0 / 3.0 * s.radius * math.tan(math.radians(f.repose_angle))
    if top > s.cylinder_height * (1 + 1e-12):
        what = "the pile apex" if f.top == "pile" else "[fill] height"
        raise SceneError(f"{what} at {top:g} m above the transition is above the wall: "
                         f"[silo] cylinder_height = {s.cylinder_height:g} m")
    if sc.solid.dilation_angle > sc.solid.friction_angle:
        raise SceneError(f"[solid] dilation_angle = {sc.solid.dilation_angle:g} deg must not "
                         f"exceed [solid] friction_angle = {sc.solid.friction_angle:g} deg")
    a = sc.analysis
    if a.type == "discharge":
        if s.outlet_radius <= 0:
            raise SceneError("[analysis] type = \"discharge\" needs [silo] outlet_radius > 0")
        for t in a.output_times:
            if t <= 0 or t > a.end_time:
                raise SceneError(f"[analysis] output_times contains {t:g} s, allowed "
                                 f"(0, end_time = {a.end_time:g}]")
        for t in a.rezone_times:
            if t <= 0 or t >= a.end_time:
                raise SceneError(f"[analysis] rezone_times contains {t:g} s, allowed "
                                 f"(0, end_time = {a.end_time:g})")
        if -1.0 < a.dynamic_wall_friction < 0.0:
            raise SceneError(f"[analysis] dynamic_wall_friction = {a.dynamic_wall_friction:g} "
                             "is not allowed: −1 (= [wall] friction) or ≥ 0")
        if a.dt > a.end_time:
            raise SceneError(f"[analysis] dt = {a.dt:g} s is larger than end_time = "
                             f"{a.end_time:g} s")
    if not sc.sources.run:
        raise SceneError("[sources] run is empty: name at least one source")


def from_dict(raw: dict, default_name: str = "scene") -> Scene:
    """Build and validate a scene from parsed TOML (a dict)."""
    for key in raw:
        if key not in SECTIONS and key not in TOP_KEYS:
            near = difflib.get_close_matches(key, list(SECTIONS) + list(TOP_KEYS), n=1,
                                             cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else \
                f"; valid sections: {', '.join(SECTIONS)}"
            raise SceneError(f"unknown key {key}{hint}")
    top = {}
    for key in TOP_KEYS:
        v = raw.get(key, default_name if key == "name" else "")
        if not isinstance(v, str):
            raise SceneError(f"{key} = {_toml_value(v)} has the wrong type: expected a string")
        top[key] = v
    if not top["name"] or any(c in top["name"] for c in "/\\ ") or top["name"].startswith("."):
        raise SceneError(f"name = {_toml_value(top['name'])} must be a non-empty file-name-safe "
                         "word (no spaces or slashes)")
    secs = {}
    for name, cls in SECTIONS.items():
        secs[name] = _build_section(name, cls, raw.get(name, {}))
    sc = Scene(**top, **secs)
    _cross_checks(sc)
    return sc


def _parse_override_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is taken as a string


def _apply_overrides(raw: dict, overrides) -> None:
    for ov in overrides or ():
        if "=" not in ov or "." not in ov.split("=", 1)[0]:
            raise SceneError(f"override {ov!r} is not of the form section.key=value")
        path, text = ov.split("=", 1)
        sec, key = path.strip().split(".", 1)
        if sec not in SECTIONS:
            near = difflib.get_close_matches(sec, list(SECTIONS), n=1, cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise SceneError(f"override {ov!r}: unknown section [{sec}]{hint}")
        raw.setdefault(sec, {})[key] = _parse_override_value(text.strip())


def fragment_overrides(path: str | Path) -> list[str]:
    """The keys of a TOML fragment (``[section] key = value``, e.g. the ``calibration.toml``
    of ``silobench calibrate``) as ``section.key=value`` overrides, in file order."""
    raw = read_toml(path, "scene fragment")
    out = []
    for sec, keys in raw.items():
        if not isinstance(keys, dict):
            raise SceneError(f"scene fragment {path}: '{sec}' is not a [section] table; a "
                             "fragment holds only [section] tables of scene keys")
        out += [f"{sec}.{k}={json.dumps(v)}" for k, v in keys.items()]
    return out


def read_toml(path: str | Path, what: str = "scene") -> dict:
    """The parsed TOML file ``path``; SceneError with one line naming ``what`` it is."""
    p = Path(path)
    if not p.exists():
        raise SceneError(f"{what} file {str(p)!r} does not exist")
    if p.is_dir():
        raise SceneError(f"{what} {str(p)!r} is a directory, expected a .toml file")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{what} {str(p)!r} is not valid TOML: "
                         f"{str(exc).splitlines()[0]}") from None
    except OSError as exc:
        raise SceneError(f"{what} {str(p)!r} cannot be read: {exc.strerror}") from None


def load(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scene:
    """Read, override and validate a scene file. Raises SceneError with one line."""
    raw = read_toml(path)
    _apply_overrides(raw, overrides)
    return from_dict(raw, Path(path).stem)


def key_docs() -> list[tuple[str, str, Any, str, str]]:
    """(key, unit, default, allowed, doc) for every scene key: the documentation table."""
    rows = []
    for sec, cls in SECTIONS.items():
        for f in fields(cls):
            default = "required" if f.default is MISSING and f.default_factory is MISSING else \
                (f.default if f.default is not MISSING else list(f.default_factory()))
            rows.append((f"{sec}.{f.name}", f.metadata["unit"], default,
                         _allowed(f.metadata), f.metadata["doc"]))
    return rows


__all__ = ["Scene", "SceneError", "load", "from_dict", "key_docs", "GRAVITY", "replace",
           *[c.__name__ for c in SECTIONS.values()]]
