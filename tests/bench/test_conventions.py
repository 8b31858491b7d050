"""The pdf-convention benchmark (pathtracer.bench, from benchmarks/bench/) runs end to end (quick
sizes) and reports what it measured; its float64 references agree with the lobes."""
import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

import pathtracer
from pathtracer.bench.references import LOBES, lane_params, reference_weight
from pathtracer.bench.scenes import BUNDLED, bundled_scene
from pathtracer.core.errors import SceneError
from pathtracer.cli import main
from pathtracer.materials.base import sample_in
from pathtracer.core.measures import Convention
from tests.conftest import ROOT


def test_bench_conventions_quick(tmp_path):
    result = CliRunner().invoke(main, ["bench", "conventions", "--out", str(tmp_path), "--quick"])
    assert result.exit_code == 0, result.output
    report = (tmp_path / "report.md").read_text()
    assert "## Sampling kernels" in report and "## Whole renders" in report
    data = json.loads((tmp_path / "results.json").read_text())
    assert {r["lobe"] for r in data["kernels"]} == {name for name, _, _ in LOBES}
    lambert = [r for r in data["kernels"] if r["lobe"] == "lambertian" and r["convention"] == "projected"]
    assert all(r["exact_rate"] == 1.0 for r in lambert)  # weight == albedo, hard cases included
    for render_rows in data["renders"].values():
        assert all(r["non_finite"] == 0 and r["negative"] == 0 for r in render_rows)


def test_references_agree_with_the_lobes():
    """The float64 closed forms of the benchmark match the lobes to float32 precision (typical case)."""
    rng = np.random.default_rng(0)
    m = 2000
    for name, lobe, values in LOBES:
        P = lane_params(lobe, values, m)
        theta = rng.uniform(0, 80, m)
        wo = np.stack([np.sin(np.radians(theta)), 0 * theta, np.cos(np.radians(theta))]).astype(np.float32)
        u = rng.random((3, m), dtype=np.float32)
        wi, weight, _, _ = sample_in(lobe, P, wo, u, Convention.PROJECTED, np.ones(m, bool))
        ref = reference_weight(name, values, wo, wi, np.ones(m, bool))
        keep = (ref.max(axis=0) > 0) & (weight.max(axis=0) > 0)
        np.testing.assert_allclose(weight[:, keep], ref[:, keep], rtol=1e-4, err_msg=name)


def test_bundled_scenes_are_shipped_in_the_package():
    """pyproject.toml ships every subpackage of pathtracer/ (the benchmark's pathtracer/bench/ among
    them) and exactly the scene files the benchmark loads from the top-level scenes/ (their only
    copies); a non-editable install is exercised by .ci/run."""
    tomllib = pytest.importorskip("tomllib")
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as handle:
        setuptools = tomllib.load(handle)["tool"]["setuptools"]
    subpackages = sorted(os.path.relpath(d, ROOT).replace(os.sep, ".") for d, _, files in
                         os.walk(os.path.join(ROOT, "pathtracer")) if "__init__.py" in files)
    assert sorted(setuptools["packages"]) == sorted(subpackages + ["pathtracer.scenes"])
    assert os.path.exists(os.path.join(ROOT, "pathtracer", "bench", "__init__.py"))
    assert not os.path.exists(os.path.join(ROOT, "benchmarks", "bench"))  # one copy, inside the package
    assert setuptools["package-dir"]["pathtracer.scenes"] == "scenes"
    assert sorted(setuptools["package-data"]["pathtracer.scenes"]) == sorted(f"cornell-box/{f}" for f in BUNDLED)
    for name in BUNDLED:
        assert os.path.isfile(os.path.join(ROOT, "scenes", "cornell-box", name))
    assert bundled_scene("cornell-box.obj") == os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")


def test_missing_bundled_scenes_are_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(pathtracer, "__file__", str(tmp_path / "site-packages" / "pathtracer" / "__init__.py"))
    with pytest.raises(SceneError, match="installation is incomplete"):
        bundled_scene("cornell-box.obj")
