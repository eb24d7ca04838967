"""Sweep files: axes, linked axes, validation before any run (CLI: exit 2, nothing written)."""

import subprocess

import pytest

from bench import sweep, sweep_file
from bench.scene import SceneError, load

SWEEP = """
name = "demo"
base = "{base}"
set = ["sources.run=['janssen']"]
[vary]
"silo.hopper_half_angle" = [30.0, 60.0]
"solid.young" = [2.0e5, 2.0e6]
"wall.young" = [2.0e11]
[vary.mesh]
labels = ["coarse", "fine"]
"mesh.n_radial" = [6, 12]
"mesh.n_cylinder" = [25, 50]
"""


def write(tmp_path, text, root):
    p = tmp_path / "s.toml"
    p.write_text(text.replace("{base}", str(root / "scenes" / "reference.toml")))
    return p


def test_a_sweep_file_expands_to_the_product_with_linked_levels(tmp_path, root):
    spec = sweep_file.load(write(tmp_path, SWEEP, root))
    base = load(spec.base, list(spec.overrides))
    cases = sweep.expand_axes(base, list(spec.axes))
    assert len(cases) == 2 * 2 * 1 * 2 and len({c.name for c in cases}) == 8
    assert {(c.silo.hopper_half_angle, c.solid.young, c.mesh.n_radial, c.mesh.n_cylinder)
            for c in cases} == {(a, e, n, m) for a in (30.0, 60.0) for e in (2e5, 2e6)
                                for n, m in ((6, 25), (12, 50))}
    assert all(c.sources.run == ("janssen",) for c in cases)
    # two axes ending in "young": the names spell the section out
    assert "solid.young-200000.0" in cases[0].name and "mesh-coarse" in cases[0].name
    settings = sweep.case_settings(list(spec.axes))
    assert settings[0] == {"silo.hopper_half_angle": 30.0, "solid.young": 2e5,
                           "wall.young": 2e11, "mesh.n_radial": 6, "mesh.n_cylinder": 25}
    labelled = sweep.case_settings(list(spec.axes), labels=True)
    assert labelled[0] == {**settings[0], "mesh": "coarse"}
    assert labelled[-1]["mesh"] == "fine"


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace('name = "demo"', 'nmae = "demo"'), ["nmae"]),
    (lambda t: t.replace("{base}", "nothing.toml"), ["nothing.toml"]),
    (lambda t: t.replace("[30.0, 60.0]", "[]"), ["hopper_half_angle", "non-empty"]),
    (lambda t: t.replace('"mesh.n_cylinder" = [25, 50]', '"mesh.n_cylinder" = [25]'),
     ["linked", "mesh.n_cylinder"]),
    (lambda t: t.replace("[2.0e5, 2.0e6]", "[2.0e5, -1.0]"), ["young", "-1"]),
    (lambda t: t.replace('"wall.young"', '"wall.yuong"'), ["yuong"]),
    (lambda t: t.replace("[30.0, 60.0]", "[30.0, 30.0]"), ["same value"]),
    (lambda t: t + "\n= broken", ["TOML"]),
])
def test_a_bad_sweep_is_refused_by_the_cli(edit, words, tmp_path, root, silobench_cmd):
    path = write(tmp_path, edit(SWEEP), root)
    out = tmp_path / "out"
    res = subprocess.run([*silobench_cmd, "sweep", str(path), "--out", str(out)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert res.returncode == 2, res.stderr
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    for w in words:
        assert w in line, (w, line)
    assert not out.exists()


def test_committed_sweep_files_expand_and_validate(root):
    files = sorted((root / "sweeps").glob("*.toml"))
    assert files
    for f in files:
        spec = sweep_file.load(f)
        cases = sweep.expand_axes(load(spec.base, list(spec.overrides)), list(spec.axes))
        assert len(cases) >= 4 and len({c.name for c in cases}) == len(cases)


def test_vary_items_and_sweep_file_detection(root, tmp_path):
    axes = sweep.axes_from_vary(["solid.model=elastic,drucker-prager", "fill.height=6,8"])
    assert axes[0].levels == ((("solid.model", "elastic"),), (("solid.model", "drucker-prager"),))
    assert sweep_file.is_sweep_file(root / "sweeps" / "codes_matrix.toml")
    assert not sweep_file.is_sweep_file(root / "scenes" / "reference.toml")
    with pytest.raises(SceneError, match="section.key"):
        sweep_file.parse({"base": str(root / "scenes" / "reference.toml"),
                          "vary": {"young": [1.0]}}, tmp_path / "x.toml")
