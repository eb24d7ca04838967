"""The archived reference discharges to 0.5 s (``scenes/reference_discharge.toml``, 5
rezonings) and to 2 s (``scenes/reference_discharge_long.toml``, 25 rezonings), the rezoning
issue's targets: each reaches its end time, its mass account and energy balance close at every
output time, each rezoning keeps the stored energy within the 0.5 % target and meets the other
transfer targets, the outflow of the 2 s run approaches a steady rate, and the scene's
fixed-schedule step study meets the convergence targets. References: the mass
of grain is conserved (inside + below the outlet + dropped = initial, to the 1e-6 target); the
energy balance with every term computed on its own (fem.dynamic._EnergyAccount) closes to 1 %
of the work of gravity; a steady discharge rate is the premise of Beverloo's correlation
(Beverloo, Leniger & van de Velde 1961), so the rates over 1–1.5 s and 1.5–2 s agree within
10 % (measured 6 %)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from bench import scene

ARCHIVES = {  # archive: (end time in s, fewest rezonings)
    "results/reference_discharge/fem_discharge.nc": (0.5, 3),
    "results/reference_discharge_long/fem_discharge.nc": (2.0, 20)}
LONG = "results/reference_discharge_long/fem_discharge.nc"
FIXED_SCHEDULE = "results/benchmarks/fem_fixed_schedule_to_0.5s_sampled_0.01s.nc"


def _open(path):
    try:
        ds = xr.open_dataset(path)
    except FileNotFoundError:
        pytest.skip(f"{path} is not archived in this checkout")
    with ds:
        return ds.load()


@pytest.fixture(scope="module", params=list(ARCHIVES), ids=["to_0.5s", "to_2s"])
def run(request):
    """(the archived discharge, its end time, the fewest rezonings it must have made)."""
    return (_open(request.param), *ARCHIVES[request.param])


def test_the_discharge_reaches_its_end_and_accounts_for_every_kilogram(run):
    ds, end, fewest = run
    stats = json.loads(ds.attrs["solver_stats"])
    assert ds.attrs["complete"] == 1 and stats["discharge_last_time_s"] == pytest.approx(end)
    assert ds.sizes["rezoning"] >= fewest
    total = ds.mass_inside_kg + ds.mass_below_outlet_kg + ds.mass_dropped_kg
    assert np.all(np.abs(total.values / float(ds.mass_inside_kg[0]) - 1) < 1e-6)
    e = {k[len("energy_"):]: ds[k].values for k in ds.data_vars if k.startswith("energy_")}
    assert np.max(np.abs(e["numerical_dissipation"])) < 0.01 * e["work_gravity"][-1]
    jump = ds.rezoning_stored_energy_after_J / ds.rezoning_stored_energy_before_J - 1
    assert np.all(np.abs(jump.values) < 5e-3)


def test_the_outflow_approaches_a_steady_rate():
    m = _open(LONG).mass_discharged_kg
    rate = lambda a, b: float(m.sel(time=b) - m.sel(time=a)) / (b - a)
    early, late = rate(1.0, 1.5), rate(1.5, 2.0)
    assert early > 0 and abs(late - early) < 0.1 * early


def test_every_rezoning_meets_the_transfer_targets(run):
    """Over the whole run the transfer's errors do not accumulate: at each rezoning the
    residual after the stress projection and the equilibrium iterations is below 1e-3 of the
    weight, the axial momentum is kept to round-off, the kinetic energy of the grain kept
    changes by less than 2 %, and p_n just after differs from p_n just before by less than 2 %
    of the static maximum above the first hopper element row next to the outlet (the rezoning
    targets; measured at most 5.7e-4, −1.8 % and 0.70 % over the 25 rezonings of the 2 s run,
    5.7e-4, −1.8 % and 0.33 % over the 5 of the 0.5 s run)."""
    ds = run[0]
    assert np.all(ds.rezoning_equilibrium_residual_after.values < 1e-3)
    np.testing.assert_allclose(ds.rezoning_momentum_after_z.values,
                               ds.rezoning_momentum_before_z.values, rtol=1e-9)
    kinetic = ds.rezoning_kinetic_energy_after_J / ds.rezoning_kinetic_energy_old_field_J - 1
    assert np.all(np.abs(kinetic.values) < 0.02)
    hopper = np.flatnonzero(ds.part.values == "hopper")
    above = ds.s.values > ds.s.values[hopper[1]]
    jump = np.abs(ds.rezoning_p_n_after.values - ds.rezoning_p_n_before.values)[:, above]
    assert np.all(jump.max(axis=1) < 0.02 * float(ds.p_n_static.max()))


def test_the_outlet_edge_contact_does_not_chatter(run):
    """Over each discharge the three wall nodes at the outlet edge switch contact status and
    switch back at the next step at fewer than 1 % of their steps (fem.contact_chatter; the
    rezoning issue's requirement, with the bound of tests/test_rezone_discharge.py; measured 2
    in 8025 steps and 2 in 2005), and the wall nodes open and close again at the next step at
    most once per 1000 steps (a chosen bound; measured 0 in both)."""
    stats = json.loads(run[0].attrs["solver_stats"])
    steps = stats["discharge_steps"]
    assert stats["discharge_contact_reversals_at_outlet_edge"] < 0.01 * 3 * steps
    assert stats["discharge_contact_reversals_open_closed"] <= steps / 1000
    assert stats["discharge_contact_switches_stick_slip"] > 0


def test_the_scene_converges_on_a_fixed_rezoning_schedule():
    """The fixed-schedule study of the reference discharge (bench/benchmarks/fem_fixed_schedule.py
    with --end-time 0.5 --sample 0.01: every run rezoned at the same 49 times), run on today's
    scene file without overrides: at each of the 50 sampled times C is within 0.02 (max over
    the wall above the first hopper element row) and p_n within 1 % (L2 over the wall), for
    the scene's Δt against Δt/2 and for explicit against HHT-α at Δt/2 with the same lumped
    mass (the rezoning issue's convergence targets; measured at most 0.0191 and 0.0097 in C,
    0.15 % and 0.12 % in p_n)."""
    ds = _open(FIXED_SCHEDULE)
    assert ds.attrs["scene_file_sha256"] == scene.load("scenes/reference_discharge.toml").sha256
    assert json.loads(ds.attrs["scene_overrides"]) == []
    for run_name, reference in (("hht", "hht_dt/2"), ("explicit", "hht_lumped_dt/2")):
        rows = (ds.run.values == run_name) & (ds.reference.values == reference)
        assert rows.sum() == 50, (run_name, reference)
        assert np.all(ds.error_C.values[rows] < 0.02), (run_name, reference)
        assert np.all(ds.error_p_n.values[rows] < 0.01), (run_name, reference)
