"""Verdicts of the modelling hypotheses against the seed's statements (bench.seed_diagnosis):
each verdict follows its data, the hypothesis is read back from the archive's scene, and the
mechanism's forces balance the weight of a static column.

A synthetic wall profile on the reference silo's wall (hopper 45° from r = 0.25 m to 2 m,
cylinder to y = 11.75 m) is built to the seed's picture; moving one quantity out of its
statement's range flips that verdict and no other."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from bench import scene, seed_diagnosis as sd

HOPPER_TOP = 1.75


def seed_like(times=(0.0, 0.02, 0.5), c_lower=1.5, c_hopper=1.6, c_upper=1.0, mu_top=0.3):
    """A discharge archive shaped as the seed describes it (section 4, Figs 13–15)."""
    sh = np.linspace(0, HOPPER_TOP * np.sqrt(2), 12)
    sc = sh[-1] + 1e-6 + np.linspace(0, 10.0, 41)
    s = np.concatenate([sh, sc])
    part = np.array(["hopper"] * sh.size + ["cylinder"] * sc.size)
    r = np.where(part == "hopper", 0.25 + s / np.sqrt(2), 2.0)
    y = np.where(part == "hopper", s / np.sqrt(2), HOPPER_TOP + (s - sh[-1]))
    static = 20e3 * (1 - np.exp(-(11.75 - y) / 4.0)) + 1.0
    c = np.ones((len(times), s.size))
    mu = np.full((len(times), s.size), 0.308)
    for i, t in enumerate(times):
        if t == 0:
            continue
        hop, cyl = part == "hopper", part == "cylinder"
        c[i, hop] = c_hopper
        c[i, hop & (s < 0.5)] = 0.0                          # zero at the outlet
        c[i, cyl & (y <= 6.0)] = np.linspace(c_lower, 1.15, (cyl & (y <= 6.0)).sum())
        c[i, cyl & (y > 6.0)] = c_upper
        if t >= 0.5:
            c[i, cyl & (y <= HOPPER_TOP + 1.0)] = 1.85
            c[i, hop & (s > sh[-1] - 1.0)] = 1.85
            mu[i, cyl] = 0.10
        else:
            mu[i, np.abs(s - sh[-1]) <= 1.0] = 0.15           # fixed at the transition
            mu[i, cyl & (y > 10.5)] = mu_top
    p_n = c * static[None, :]
    data = {"p_n": (("time", "s"), p_n), "p_t": (("time", "s"), mu * p_n),
            "p_v": (("time", "s"), np.ones_like(p_n)), "mu_mob": (("time", "s"), mu),
            "overpressure": (("time", "s"), c), "p_n_static": (("s",), static),
            "mass_inside_kg": (("time",), np.full(len(times), 1e5))}
    return xr.Dataset(data, coords={"time": list(times), "s": s, "r": ("s", r), "y": ("s", y),
                                    "part": ("s", part)})


def test_the_seed_like_profile_reproduces_every_statement():
    v = sd.verdicts(seed_like())
    assert all(ok for _, ok in v.values()), v


@pytest.mark.parametrize("change, flips", [
    (dict(c_lower=1.0), "increase_below_6m"),
    (dict(c_upper=1.3), "upper_unchanged"),
    (dict(c_hopper=1.1), "hopper_60"),
    (dict(mu_top=0.15), "friction_pattern"),
])
def test_a_verdict_changes_when_its_data_change(change, flips):
    v = sd.verdicts(seed_like(**change))
    assert [k for k, (_, ok) in v.items() if not ok] == [flips]


def test_a_run_that_ends_early_has_no_verdict_at_the_later_times():
    v = sd.verdicts(seed_like(times=(0.0, 0.02)))
    assert v["transition_085"] == (pytest.approx(np.nan, nan_ok=True), None)
    assert v["steady_to_05"][1] is None and v["increase_below_6m"][1] is True


def test_tolerances_come_from_the_statements_file(tmp_path):
    text = sd.STATEMENTS_FILE.read_text().replace("tolerance = 0.1\n", "tolerance = 0.0\n", 1)
    path = tmp_path / "seed.toml"
    path.write_text(text)
    st = sd.load_statements(path)
    v = sd.verdicts(seed_like(c_hopper=1.45), st)
    assert v["hopper_60"][1] is False
    assert sd.verdicts(seed_like(c_hopper=1.45))["hopper_60"][1] is True


def test_hypothesis_is_read_from_the_archived_scene():
    base = scene.load("scenes/reference_discharge.toml")
    ds = seed_like()
    ds.attrs["scene_toml"] = base.to_toml()
    assert sd.hypothesis(ds) == {} and sd.label({}) == "model"
    sc = base.with_overrides(["analysis.friction_reset=true", "fem.stick_slip_length=0.001"])
    ds.attrs["scene_toml"] = sc.to_toml()
    hyp = sd.hypothesis(ds)
    assert hyp == {"analysis.friction_reset": True, "fem.stick_slip_length": 0.001}
    assert sd.label(hyp) == "friction_reset + stick_slip_length = 0.001"
    assert sd.order(sd.label(hyp)) == 3


def test_mechanism_integrates_the_vertical_wall_forces():
    """F_c = ∫ p_t 2πr ds on the cylinder, F_h = ∫ (p_n dr/ds + p_t dy/ds) 2πr ds on the
    hopper, W = m g."""
    ds = seed_like(times=(0.0,))
    m = sd.mechanism(ds)
    part = ds.part.values
    s, r = ds.s.values, ds.r.values
    cyl = part == "cylinder"
    expected_fc = np.trapezoid(ds.p_t.values[0, cyl] * 2 * np.pi * r[cyl], s[cyl])
    assert m["friction_cylinder_N"][0] == pytest.approx(expected_fc)
    hop = part == "hopper"   # 45°: dr/ds = dy/ds = 1/√2
    expected_fh = np.trapezoid((ds.p_n.values[0, hop] + ds.p_t.values[0, hop]) / np.sqrt(2)
                               * 2 * np.pi * r[hop], s[hop])
    assert m["support_hopper_N"][0] == pytest.approx(expected_fh, rel=1e-9)
    assert m["weight_N"][0] == pytest.approx(1e5 * 9.81)


def test_the_static_fe_state_carries_its_weight():
    """Global vertical equilibrium of the filled silo (DESIGN §6): wall friction plus hopper
    support equal the weight, to the quadrature of the 72-point wall profile (1 %)."""
    from bench import schema
    ds = schema.read("results/reference_discharge/fem_discharge.nc")
    m = sd.mechanism(ds)
    assert m["support_N"][0] == pytest.approx(m["weight_N"][0], rel=0.01)
