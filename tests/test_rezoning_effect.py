"""The effect of a rezoning on the solution: the reference discharge (F-bar, E = 0.2 MPa,
HHT-α Δt = 2.5e-4 s, contact damping B = 0.2) run to 0.03 s without a rezoning, and with one
scheduled at 0.02 s, when the mesh does not need it (the monitor first fires at about 0.04 s). Both runs solve the same
problem, so the difference of their wall pressures 0.01 s later is the rezoning's error, what
the transfer and the restart leave once the grain has responded to them (a comparison of p_n
just before and just after a rezoning sees only the transfer). The target is 2 % of the static
maximum above the first hopper element rows next to the outlet (s > 0.3 m, where the
distorted outlet elements and the grain leaving the wall are; measured 0.51 %; 0.32 % at
Δt = 1e-3 s without damping, 0.4 % with the projection before 220154d) and 5 % anywhere
(measured 4.3 %, at the first wall point above the outlet edge, s = 0.057 m; 3.4 % at Δt =
1e-3 s; 1.0 % at s = 0.12 m before 220154d)."""

from __future__ import annotations

import numpy as np

from bench import scene
from fem import run as fem_run

RUN = ['sources.run=["fem"]', "fem.output_fields=false", "analysis.end_time=0.03",
       "analysis.output_times=[0.02, 0.03]"]


def discharge(tmp_path, *more):
    sc = scene.load("scenes/reference_discharge.toml", RUN + list(more))
    return fem_run.source(sc, outdir=tmp_path)["fem_discharge"]


def test_a_rezoning_the_mesh_does_not_need_changes_the_wall_pressure_little(tmp_path):
    plain = discharge(tmp_path / "plain")
    rezoned = discharge(tmp_path / "rezoned", "analysis.rezone_times=[0.02]")
    assert plain.sizes.get("rezoning", 0) == 0 and rezoned.sizes["rezoning"] == 1
    top = float(plain.p_n_static.max())
    d = np.abs(rezoned.p_n.sel(time=0.03).values - plain.p_n.sel(time=0.03).values) / top
    assert np.all(np.isfinite(d))
    assert d[plain.s.values > 0.3].max() < 0.02
    assert d.max() < 0.05
