"""The real CLI in a subprocess: bad input → exit 2, one line naming the key, nothing written."""

import csv
import json
import math
import subprocess
import sys

import pytest

from bench.scene import SceneError, load

REF = (__import__("pathlib").Path(__file__).resolve().parent.parent / "scenes" / "reference.toml")


def ref_text():
    return REF.read_text()


def edit(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


BAD_SCENES = {  # name: (edit, words the message must contain)
    "unknown_key": (lambda t: edit(t, "poisson = 0.4", "poison = 0.4"), ["poison", "poisson"]),
    "unknown_section": (lambda t: edit(t, "[wall]", "[walls]"), ["walls", "wall"]),
    "missing_key": (lambda t: edit(t, "density = 835.0\n", ""), ["density", "missing"]),
    "wrong_type": (lambda t: edit(t, "n_radial = 12", 'n_radial = "twelve"'), ["n_radial"]),
    "float_for_int": (lambda t: edit(t, "n_radial = 12", "n_radial = 12.5"), ["n_radial"]),
    "poisson_range": (lambda t: edit(t, "poisson = 0.4", "poisson = 0.5"), ["poisson", "0.5"]),
    "angle_range": (lambda t: edit(t, "friction_angle = 23.8", "friction_angle = 95.0"),
                    ["friction_angle", "95"]),
    "hopper_angle_range": (lambda t: edit(t, "hopper_half_angle = 45.0",
                                          "hopper_half_angle = 0.0"), ["hopper_half_angle"]),
    "negative_size": (lambda t: edit(t, "radius = 2.0", "radius = -2.0"), ["radius", "-2"]),
    "zero_dt": (lambda t: edit(t, 'type = "static"', 'type = "static"\ndt = 0.0'), ["dt"]),
    "outlet_too_wide": (lambda t: edit(t, "outlet_radius = 0.25", "outlet_radius = 2.0"),
                        ["outlet_radius", "radius"]),
    "fill_above_wall": (lambda t: edit(t, "[fill]\nheight = 10.0", "[fill]\nheight = 10.5"), ["height", "wall"]),
    "bad_choice": (lambda t: edit(t, 'model = "rigid"', 'model = "elastic"'), ["model", "rigid"]),
    "not_toml": (lambda t: t + "\nthis is = = not toml\n", ["TOML"]),
    "unknown_source": (lambda t: edit(t, 'run = ["fem"', 'run = ["abaqus", "fem"'),
                       ["abaqus"]),
}


def run_cli(cmd, *args, cwd):
    return subprocess.run([*cmd, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=120)


@pytest.mark.parametrize("case", sorted(BAD_SCENES))
def test_bad_scene_is_refused_by_the_cli(case, tmp_path, silobench_cmd):
    fn, words = BAD_SCENES[case]
    scene = tmp_path / "bad.toml"
    scene.write_text(fn(ref_text()))
    out = tmp_path / "out"
    res = run_cli(silobench_cmd, "run", scene, "--out", out, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize("target", ["missing", "directory"])
def test_missing_file_and_directory_are_refused(target, tmp_path, silobench_cmd):
    path = tmp_path / "nothing.toml"
    if target == "directory":
        path.mkdir()
    res = run_cli(silobench_cmd, "run", path, "--out", tmp_path / "out", cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert str(path) in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()


def test_bad_override_is_refused(tmp_path, silobench_cmd):
    res = run_cli(silobench_cmd, "validate", REF, "--set", "solid.poisson=0.7", cwd=tmp_path)
    assert res.returncode == 2 and "poisson" in res.stderr
    res = run_cli(silobench_cmd, "validate", REF, "--set", "solid.young=2e7", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "reference" in res.stdout


def test_show_refuses_non_netcdf(tmp_path, silobench_cmd):
    bad = tmp_path / "x.nc"
    bad.write_text("not netcdf")
    res = run_cli(silobench_cmd, "show", bad, cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_overrides_are_typed_and_validated():
    sc = load(REF, ["solid.model=elastic", "mesh.n_radial=6", "analysis.output_times=[0.01]"])
    assert sc.solid.model == "elastic" and sc.mesh.n_radial == 6
    with pytest.raises(SceneError, match="output_times"):
        load(REF, ["analysis.type=discharge", "analysis.output_times=[0.5]"])
    with pytest.raises(SceneError, match="section.key=value"):
        load(REF, ["nonsense"])


def test_resolved_scene_round_trips(tmp_path):
    sc = load(REF)
    p = tmp_path / "resolved.toml"
    p.write_text(sc.to_toml())
    again = load(p)
    assert again == sc and again.sha256 == sc.sha256


@pytest.mark.parametrize("args, words", [
    (["--vary", "solid.poisson=0.3,0.7"], ["poisson", "0.7"]),
    (["--vary", "solid.poison=0.3"], ["poison"]),
    ([], ["--vary"]),
    (["--vary", "fill.height=6,8", "--workers", "0"], ["--workers"]),
    (["--vary", "fill.height=6,8", "--only", "abaqus"], ["abaqus"]),
])
def test_bad_sweep_is_refused_before_any_run(args, words, tmp_path, silobench_cmd):
    out = tmp_path / "out"
    res = run_cli(silobench_cmd, "sweep", REF, *args, "--out", out, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "Traceback" not in res.stderr
    for w in words:
        assert w in res.stderr, (w, res.stderr)
    assert not out.exists()


def test_vary_sweep_runs_and_indexes_its_cases(tmp_path, silobench_cmd):
    out = tmp_path / "out"
    res = run_cli(silobench_cmd, "sweep", REF, "--vary", "wall.friction=0.2,0.4", "--only",
                  "janssen", "--out", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    index = json.loads((out / "sweep.json").read_text())
    assert sorted(index["cases"]) == ["reference__friction-0.2", "reference__friction-0.4"]
    assert index["axes"] == {"wall.friction": [0.2, 0.4]}
    fig = index["cases"]["reference__friction-0.2"]["sources"]["janssen"]["archives"]["janssen"]
    assert fig["figures"]["janssen_K"] == pytest.approx(
        1 - math.sin(math.radians(23.8)), rel=1e-6)  # Janssen's own K = 1 - sin(phi)
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [(r["case"], r["wall.friction"], r["archive"]) for r in rows] == [
        ("reference__friction-0.2", "0.2", "janssen"), ("reference__friction-0.4", "0.4",
                                                       "janssen")]
    assert float(rows[0]["janssen_K"]) == pytest.approx(fig["figures"]["janssen_K"])


def test_compare_two_archives_saves_their_difference(tmp_path, silobench_cmd, root):
    ref = root / "results" / "reference"
    out = tmp_path / "diff.nc"
    res = run_cli(silobench_cmd, "compare", ref / "janssen.nc", ref / "afnor_p22_630_filling.nc",
                  "--save", out, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    import xarray as xr
    with xr.open_dataset(out) as d:  # AFNOR's cylinder is Janssen's (seed §3.1)
        cyl = d.where(d.y > 1.8, drop=True)
        assert cyl.sizes["s"] > 100 and float(abs(cyl["diff"]).max()) < 1e-6 * float(d.b.max())
    res = run_cli(silobench_cmd, "compare", ref / "janssen.nc", ref / "fem.nc",
                  ref / "aci313_filling.nc", "--save", tmp_path / "x.nc", cwd=tmp_path)
    assert res.returncode == 2 and not (tmp_path / "x.nc").exists()
    assert len(res.stderr.strip().splitlines()) == 1


def test_set_from_applies_a_fragment(root, tmp_path):
    """--set-from: the keys of a TOML fragment (here the archived calibration.toml) override
    the scene's, --set after them; a fragment that is not [section] tables exits 2."""
    from bench.scene import fragment_overrides
    frag = root / "results" / "dem_bench_calibration" / "calibration.toml"
    scene = load(root / "scenes" / "dem_fe.toml", fragment_overrides(frag) + ["wall.friction=0.2"])
    import tomllib
    values = tomllib.loads(frag.read_text())
    assert scene.solid.young == values["solid"]["young"]
    assert scene.solid.friction_angle == values["solid"]["friction_angle"]
    assert scene.wall.friction == 0.2
    bad = tmp_path / "bad.toml"
    bad.write_text("x = 1\n")
    p = subprocess.run([sys.executable, "-m", "bench.cli", "validate",
                        str(root / "scenes" / "dem_fe.toml"), "--set-from", str(bad)],
                       capture_output=True, text=True, cwd=root)
    assert p.returncode == 2 and "not a [section] table" in p.stderr


HEAVY = ("matplotlib", "numba", "scipy", "xarray", "skfem", "dask", "netCDF4")


@pytest.mark.parametrize("command", [["validate", "scenes/reference_discharge.toml"], ["keys"],
                                     ["list"]])
def test_the_quick_commands_import_no_solver_or_plotting(command):
    """validate, keys and list run in a fresh process without importing a solver's, the
    archives' or the plots' libraries (what made `validate` take 0.4 s: the hopper-flow
    theory's scipy solvers loaded with the sources)."""
    code = ("import sys; from bench.cli import main; rc = main(%r); "
            "print(rc, sorted(m for m in %r if m in sys.modules))" % (command, HEAVY))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REF.parent.parent, check=True).stdout.splitlines()[-1]
    assert out == "0 []", out
