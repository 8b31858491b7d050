"""The test suite's own rules (docs/testing.md): shared third-party scenes that are missing make a
test skip, or fail where the CI environment variable is set; every name in conftest.SLOW is a test
of the suite, and each slow-marked function keeps a case in the everyday loop unless listed with 0."""
from __future__ import annotations

import pytest

from tests import conftest


def test_a_missing_shared_scene_skips_or_fails_under_ci(monkeypatch, tmp_path):
    monkeypatch.setattr(conftest, "SHARED_SCENES", str(tmp_path))
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception):
        conftest.shared_scene("Box/Box.glb")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI is set"):
        conftest.shared_scene("Box/Box.glb")
    (tmp_path / "Box").mkdir()
    (tmp_path / "Box" / "Box.glb").write_bytes(b"")
    assert conftest.shared_scene("Box/Box.glb") == str(tmp_path / "Box" / "Box.glb")


def test_slow_marks_name_tests_of_the_suite(request):
    items = request.session.items
    names = {getattr(item, "originalname", item.name) for item in items}
    if len({item.module.__name__ for item in items}) < 10:
        pytest.skip("only part of the suite was collected")
    listed = {name for name, keep in conftest.SLOW.items() if keep > 0 or not request.config.getoption("markexpr")}
    assert listed <= names, f"not tests of the suite: {sorted(listed - names)}"
    kept = {getattr(i, "originalname", i.name) for i in items if getattr(i, "originalname", i.name) in conftest.SLOW
            and i.get_closest_marker("slow") is None}
    assert kept == {name for name, keep in conftest.SLOW.items() if keep > 0}
