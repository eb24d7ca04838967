"""The archived sweep of the seed's modelling hypotheses (results/seed_hypotheses/, written by
``silobench sweep sweeps/seed_hypotheses.toml --workers 2 --out results/seed_hypotheses``):
every case of the sweep file is there and ran to its end, and the findings the README states
hold on the archives (bench.seed_diagnosis measures them)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from bench import archive_index, cli, scene, schema, seed_diagnosis as sd, sweep

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "sweeps" / "seed_hypotheses.toml"
OUT = ROOT / "results" / "seed_hypotheses"


@pytest.fixture(scope="module")
def runs():
    """{(sweep label, E): FE discharge archive} of every case of the sweep file, whose scene
    (read by today's loader, so that a key added since at its default is the same scene) is
    the case's."""
    import argparse
    _, base, axes, _, _ = cli._sweep_cases(argparse.Namespace(scene=str(SWEEP), vary=[],
                                                              only=None, out=None, set=[]))
    cases = sweep.expand_axes(base, axes)
    labels = sweep.case_settings(axes, labels=True)
    index = archive_index.read(OUT)
    out = {}
    for case, setting in zip(cases, labels):
        entry = index["cases"][case.name]
        assert entry["status"] in ("ok", "cached"), (case.name, entry.get("message"))
        ds = schema.read(OUT / case.name / "fem_discharge.nc")
        archived = scene.from_dict(tomllib.loads(ds.attrs["scene_toml"]))
        assert archived.sha256 == case.sha256, f"{case.name}: archive of another scene"
        out[(setting["hypothesis"], case.solid.young)] = ds
    return out


def test_every_case_ran_to_its_end(runs):
    assert len(runs) == 36
    for key, ds in runs.items():
        assert ds.attrs["complete"] == 1 and ds.attrs["stop_reason"] == "end_time", key
        assert float(ds.time.values[-1]) == pytest.approx(sd.scene_of(ds)["analysis"]["end_time"])
        assert all(np.isfinite(ds.p_n.values).ravel()), key


def test_each_hypothesis_is_the_one_its_label_names(runs):
    for (lab, _), ds in runs.items():
        hyp = sd.hypothesis(ds)
        assert (lab == "model") == (hyp == {}), (lab, hyp)


def _value(runs, lab, e, statement):
    return sd.verdicts(runs[(lab, e)])[statement]


SOFT, STIFF = 2.0e5, 5.0e7


def test_at_the_seeds_stiffness_no_hypothesis_raises_the_lower_silo(runs):
    """README: at E = 0.2 MPa (seed Table 1) no hypothesis gives the increase below 6 m or
    the hopper's +60 % at 0.02 s; the largest C there is below 1.1."""
    for (lab, e), ds in runs.items():
        if e != SOFT:
            continue
        v = sd.verdicts(ds)
        assert v["increase_below_6m"][1] is False and v["hopper_60"][1] is False, lab
        assert v["increase_below_6m"][0] < 1.10 and v["hopper_60"][0] < 1.11, lab


def test_neither_the_reset_nor_the_elastic_slip_alone_raises_the_lower_cylinder(runs):
    for lab in ("friction_reset", "slip_1mm", "model", "zero_acceleration"):
        for e in (2.0e5, 2.0e6, 2.0e7, 5.0e7):
            assert _value(runs, lab, e, "increase_below_6m")[0] < 1.05, (lab, e)


def test_reset_with_elastic_slip_on_stiff_grain_gives_the_seeds_early_picture_only(runs):
    """README: the reset with a 1 mm elastic slip on E = 50 MPa grain reproduces the increase
    below 6 m, the hopper's +60 %, the zero at the outlet and the friction pattern at 0.02 s,
    but lowers the upper silo and does not reach the +85 % at 0.5 s."""
    v = sd.verdicts(runs[("reset_slip_1mm", STIFF)])
    for ok in ("increase_below_6m", "hopper_60", "outlet_zero", "friction_pattern"):
        assert v[ok][1] is True, ok
    for bad in ("upper_unchanged", "transition_085", "friction_05"):
        assert v[bad][1] is False, bad


def test_the_mechanism_the_wall_lets_go_and_stiff_grain_hands_it_to_the_hopper(runs):
    """At 0.02 s after the reset with elastic slip the cylinder's friction has dropped on soft
    and on stiff grain; the soft column takes the released weight as acceleration (the hopper's
    support does not rise), the stiff one hands it to the hopper (support up by a quarter)."""
    for e, hopper_rises in ((SOFT, False), (STIFF, True)):
        m = sd.mechanism(runs[("reset_slip_1mm", e)])
        assert m["friction_cylinder_N"][1] < 0.8 * m["friction_cylinder_N"][0], e
        rise = m["support_hopper_N"][1] / m["support_hopper_N"][0]
        assert (rise > 1.25) == hopper_rises and (rise < 1.0) != hopper_rises, (e, rise)
