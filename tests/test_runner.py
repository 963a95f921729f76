"""The study runner: results folders replaced whole, never half-written."""

import json
import types

import pytest

from fingersim import runner
from fingersim.errors import UserError


def _fake(main):
    return types.SimpleNamespace(main=main)


def _good(out, fmu_dir="fmu", value=1.0):
    (out / "data.csv").write_text("x\n1\n")
    return runner.StudyResult({"value": value, "fmu_dir": str(fmu_dir)}, "# Fake study\n")


def _bad(out, fmu_dir="fmu"):
    (out / "data.csv").write_text("half")
    raise RuntimeError("the study failed half-way")


def test_success_writes_metrics_and_report(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "load_study", lambda name: _fake(_good))
    dest = tmp_path / "results" / "fake"
    res = runner.run_study("fake", dest, fmu_dir="F", value=2.5)
    assert json.loads((dest / "metrics.json").read_text()) == {"value": 2.5, "fmu_dir": "F"}
    assert (dest / "report.md").read_text() == "# Fake study\n"
    assert (dest / "data.csv").is_file() and res.metrics["value"] == 2.5
    assert sorted(p.name for p in dest.parent.iterdir()) == ["fake"]


def test_failure_leaves_the_old_results_and_no_partial_folder(tmp_path, monkeypatch):
    dest = tmp_path / "fake"
    monkeypatch.setattr(runner, "load_study", lambda name: _fake(_good))
    runner.run_study("fake", dest)
    before = {p.name: p.read_bytes() for p in dest.iterdir()}
    monkeypatch.setattr(runner, "load_study", lambda name: _fake(_bad))
    with pytest.raises(RuntimeError, match="half-way"):
        runner.run_study("fake", dest)
    assert {p.name: p.read_bytes() for p in dest.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fake"]


def test_failure_without_old_results_leaves_nothing(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "load_study", lambda name: _fake(_bad))
    with pytest.raises(RuntimeError):
        runner.run_study("fake", tmp_path / "fake")
    assert list(tmp_path.iterdir()) == []


def test_a_study_must_return_a_result(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "load_study", lambda name: _fake(lambda out, fmu_dir: {"value": 1}))
    with pytest.raises(TypeError, match="StudyResult"):
        runner.run_study("fake", tmp_path / "fake")
    assert list(tmp_path.iterdir()) == []


def test_numpy_values_are_written_as_json(tmp_path):
    np = pytest.importorskip("numpy")
    runner.write_json(tmp_path / "m.json", {"a": np.float64(1.5), "b": np.arange(3), "c": np.bool_(True)})
    assert json.loads((tmp_path / "m.json").read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": True}


def test_unknown_study():
    with pytest.raises(UserError, match=r"unknown study 'nope'; known: linkage_kinematics"):
        runner.load_study("nope")


def test_every_study_is_importable_by_name():
    for name in runner.STUDIES:
        mod = runner.load_study(name)
        assert mod.__name__ == f"fingersim.studies.{name}" and callable(mod.main)
