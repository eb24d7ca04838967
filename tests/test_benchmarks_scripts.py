"""The benchmark scripts run end to end on coarse cases and measure what they say.

References: an exact relative L2 norm (a profile 1 % above its reference has error 0.01), an
exact power law (error ∝ h² has rate 2), and a run compared with itself (error 0).
"""

import json

import numpy as np
import pytest
import xarray as xr

import bench.benchmarks.accuracy as accuracy
import bench.benchmarks.speed as speed
from bench import scene as scenes
from bench.benchmarks import _common


def test_end_time_overrides_keep_output_times_inside(root):
    sc = scenes.load(root / "scenes" / "reference_discharge.toml")
    short = sc.with_overrides(_common.end_time_overrides(sc, 0.05))
    assert short.analysis.end_time == 0.05
    assert list(short.analysis.output_times) == [0.02, 0.05]
    longer = sc.with_overrides(_common.end_time_overrides(sc, 0.5))
    assert max(longer.analysis.output_times) == 0.5


def test_relative_l2_and_rates_are_exact():
    s = np.linspace(0, 10, 101)
    pr = 1 + s
    keep = np.ones_like(s, bool)
    assert accuracy.relative_l2(1.01 * pr, pr, s, keep) == pytest.approx(0.01, rel=1e-12)
    rows = [dict(method="m", parameter="dt", value=h, error_p_n=3 * h ** 2)
            for h in (0.4, 0.2, 0.1)]
    assert accuracy.rates(rows)["m"] == pytest.approx([2.0, 2.0], rel=1e-12)


@pytest.fixture
def results_dir(tmp_path, monkeypatch, root):
    monkeypatch.chdir(root)
    for mod in (_common, accuracy, speed):
        monkeypatch.setattr(mod, "RESULTS", tmp_path)
    return tmp_path


def test_accuracy_script_on_coarse_cases(results_dir, monkeypatch):
    monkeypatch.setattr(accuracy, "MESH_LEVELS", (2,))
    monkeypatch.setattr(accuracy, "MESH_REFERENCE", 4)
    monkeypatch.setattr(accuracy, "PENALTIES", (30.0,))
    monkeypatch.setattr(accuracy, "STATIC_SCENES", {"elastic": accuracy.STATIC_SCENES["elastic"]})
    monkeypatch.setattr(accuracy, "HHT_STEPS", (2e-3,))
    monkeypatch.setattr(accuracy, "EXPLICIT_STEPS", (1e-3,))
    monkeypatch.setattr(accuracy, "NEWTON_TOLERANCES", (1e-6,))
    monkeypatch.setattr(accuracy, "DISCHARGE_REFERENCE_STEP", 1e-3)
    assert accuracy.main(["--repeats", "1", "--end-time", "0.004"]) == 0
    ds = xr.open_dataset(results_dir / "accuracy.nc")
    err = dict(zip(ds.method.values, ds.error_p_n.values))
    # the coarse mesh is measurably wrong, a step twice the reference's nearly right
    assert 1e-3 < err["static elastic: mesh level"] < 0.5
    assert err["discharge HHT-α: time step"] < 0.05
    assert err["discharge HHT-α: Newton tolerance"] < 0.05
    assert np.all(ds.wall_time_median_s.values > 0)
    assert (results_dir / "accuracy.png").stat().st_size > 0
    assert "fastest configuration" in (results_dir / "accuracy.md").read_text()


def test_discharge_errors_of_a_run_against_itself_vanish(results_dir):
    sc = scenes.load("scenes/reference_discharge.toml", ["fem.output_fields=false"])
    sc = sc.with_overrides(_common.end_time_overrides(sc, 0.003))
    case = accuracy.run_case(sc.with_overrides(["analysis.dt=0.001"]), 1)
    e = accuracy.discharge_errors(case["ds"], case["ds"], 0.25)
    assert e["error_p_n"] == 0.0 and e["error_overpressure"] == 0.0
    assert e["compared_times"] == "0.003"


def test_speed_table_puts_labels_side_by_side():
    row = {"median_s": 1.0, "times_s": [1.0], "steps": 3, "newton_iterations": 4,
           "last_time_s": 0.1, "stop_reason": "end_time"}
    res = {"before": {"static": {"median_s": 2.0}, "hht": row, "explicit": row},
           "after": {"static": {"median_s": 1.0}, "hht": row, "explicit": row}}
    text = speed.markdown(res)
    assert "| before (s) | after (s) |" in text
    assert "| static reference (DP, 840 quads) | 2.00 | 1.00 | 0.3 |" in text
    json.dumps(res)


def test_fixed_schedule_times_and_a_run_against_itself(root):
    """The schedule lies strictly inside (0, end); a discharge compared with itself has zero
    error in C and in p_n at every output time."""
    from bench import schema
    from bench.benchmarks import fem_fixed_schedule as fixed
    assert fixed.schedule(0.01, 0.05) == [0.01, 0.02, 0.03, 0.04]
    assert fixed.schedule(0.03, 0.1) == [0.03, 0.06, 0.09]
    assert _common.fixed_rezoning_overrides(0.03, 0.1) == [
        "analysis.max_rezonings=0", "analysis.rezone_times=[0.03, 0.06, 0.09]"]
    ds = schema.read(root / "results" / "reference_discharge" / "fem_discharge.nc")
    err = fixed.errors(ds, ds)
    assert sorted(err) == [float(t) for t in ds.time.values[1:]]
    assert all(ec == 0.0 and ep == 0.0 for ec, ep in err.values())
    shifted = ds.assign(overpressure=ds.overpressure + 0.03)
    assert all(ec == pytest.approx(0.03) for ec, _ in fixed.errors(shifted, ds).values())
    where = fixed.errors(shifted, ds, where=True)
    assert all(len(row) == 3 and np.isfinite(row[2]) for row in where.values())
    near_edge = ds.assign(overpressure=ds.overpressure + 0.03 * (ds.s <= 0.3))
    assert all(ec == pytest.approx(0.03) for ec, _ in fixed.errors(near_edge, ds).values())
    assert all(ec == 0.0 for ec, _ in fixed.errors(near_edge, ds, lower=0.3).values())


def test_fixed_schedule_variants_and_the_observed_order_of_the_step_error():
    """``--every 0`` runs without rezoning, ``--sample`` adds output times, and the observed
    order of the step error is log2 of the ratio of the successive step pairs' differences
    (second order: each halving divides the difference by 4)."""
    from bench.benchmarks import fem_fixed_schedule as fixed
    assert fixed.schedule_overrides(0.0, 0.1) == ["analysis.max_rezonings=0"]
    assert fixed.schedule_overrides(0.05, 0.1) == _common.fixed_rezoning_overrides(0.05, 0.1)
    sc = scenes.load(fixed.SCENE, ["analysis.end_time=0.05", "analysis.output_times=[0.05]"])
    assert fixed.sampled_times(sc, 0.0) == []
    assert fixed.sampled_times(sc, 0.02) == ["analysis.output_times=[0.02, 0.04, 0.05]"]
    rows = [dict(run="hht", reference="hht_dt/2", time=0.1, error_C=0.04, s_error_C=0.3),
            dict(run="hht_dt/2", reference="hht_dt/4", time=0.1, error_C=0.01, s_error_C=0.2),
            dict(run="explicit", reference="hht_dt/2", time=0.1, error_C=0.5, s_error_C=0.1)]
    assert fixed.step_orders(rows) == [(0.1, 0.04, 0.3, 0.01, 0.2, pytest.approx(2.0))]


def test_fixed_schedule_refinement_chain_and_its_refusals(capsys):
    """``--refine 16`` adds the step pairs down to Δt/16, whose successive observed orders
    the report's table gives; ``--refine`` other than a power of 2 ≥ 4 and a ``--set`` the
    scene refuses stop with exit status 2 before any run, naming what is allowed."""
    from bench.benchmarks import fem_fixed_schedule as fixed
    assert fixed.step_runs(4) == ["hht", "hht_dt/2", "hht_dt/4"]
    assert fixed.comparisons(16)[:4] == [("hht", "hht_dt/2"), ("hht_dt/2", "hht_dt/4"),
                                         ("hht_dt/4", "hht_dt/8"), ("hht_dt/8", "hht_dt/16")]
    assert fixed.comparisons(4)[2:] == [("explicit", "hht_dt/2"),
                                        ("explicit", "hht_lumped_dt/2")]
    assert fixed.comparisons(4, 8)[-1] == ("explicit_dt/8", "hht_lumped_dt/8")
    chain = fixed.step_runs(16)
    rows = [dict(run=a, reference=b, time=0.1, error_C=0.08 / 4 ** k, s_error_C=float(k))
            for k, (a, b) in enumerate(zip(chain, chain[1:]))]
    (row,) = fixed.step_orders(rows, chain)
    assert row[:9] == (0.1, 0.08, 0.0, 0.02, 1.0, 0.005, 2.0, 0.00125, 3.0)
    assert row[9:] == pytest.approx((2.0, 2.0, 2.0))
    assert fixed.step_orders(rows[:1], chain) == []
    for argv, word in ((["--refine", "6"], "power of 2"), (["--refine", "2"], "power of 2"),
                       (["--explicit-at", "1"], "power of 2"),
                       (["--explicit-at", "3"], "power of 2"),
                       (["--set", "fem.contact_penalty=-1"], "contact_penalty"),
                       (["--set", "fem.no_such_key=1"], "no_such_key")):
        with pytest.raises(SystemExit) as exc:
            fixed.main(argv)
        assert exc.value.code == 2
        assert word in capsys.readouterr().err
