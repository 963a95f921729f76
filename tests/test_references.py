"""The shipped regression references: one per catalog model, every FMU within them, and
tolerances that catch a 0.7 % change of a link length (fmpy's validate_result does not)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv, validate_result, write_csv

from fingersim.catalog import MODELS
from fingersim.export.fmu.builder import build_fmu
from fingersim.references import (REFERENCE_DIR, ReferenceFiles, compare_with_reference, reference_files,
                                  reference_inputs)
from fingersim.regression import compare, default_tolerances, nominal_values, read_tolerances, run_fmu_like

FINGERSIM = str(Path(sys.executable).with_name("fingersim"))
#: models with discrete-time states are Co-Simulation only
CASES = [(m, v, iface) for m in MODELS for v in (2, 3) for iface in ("CoSimulation", "ModelExchange")
         if iface == "CoSimulation" or m not in ("VelocityController", "GraspController")]


def test_every_model_has_a_reference_and_no_orphan_exists():
    assert sorted(d.name for d in REFERENCE_DIR.iterdir()) == sorted(MODELS)
    for m in MODELS:
        ref = reference_files(m)
        assert sorted(p.name for p in (REFERENCE_DIR / m).iterdir()) == sorted(p.name for p in ref.files())


def test_references_are_package_data():
    """pyproject.toml ships every reference file with the package (not only the source tree)."""
    import fnmatch
    import tomllib
    root = Path(__file__).resolve().parents[1]
    globs = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["fingersim.data"]
    data = root / "python" / "fingersim" / "data"
    assert REFERENCE_DIR == data / "references"
    files = [p.relative_to(data).as_posix() for p in REFERENCE_DIR.rglob("*") if p.is_file()]
    assert len(files) == 3 * len(MODELS)
    assert all(any(fnmatch.fnmatch(f, g) for g in globs) for f in files)


def test_cs_only_cases_are_the_models_without_model_exchange(fmu_dir):
    for m in MODELS:
        md = read_model_description(str(fmu_dir / "fmi3" / f"{m}.fmu"))
        assert (md.modelExchange is None) == (m in ("VelocityController", "GraspController"))


@pytest.mark.parametrize("model", list(MODELS))
def test_reference_is_the_default_experiment_at_full_resolution(fmu_dir, model):
    fmu = fmu_dir / "fmi3" / f"{model}.fmu"
    de = read_model_description(str(fmu)).defaultExperiment
    ref = reference_files(model)
    res = read_csv(str(ref.result))
    n = round((float(de.stopTime) - float(de.startTime)) / float(de.stepSize))
    assert len(res) == n + 1 and res["time"][-1] == pytest.approx(float(de.stopTime), abs=1e-12)
    inputs = read_csv(str(ref.inputs))
    expected = reference_inputs(fmu)
    assert inputs.dtype.names == expected.dtype.names
    for name in expected.dtype.names:
        np.testing.assert_allclose(inputs[name], expected[name], rtol=1e-15, atol=0)
    tol = read_tolerances(ref.tolerances)
    defaults = default_tolerances(res, nominal_values(fmu))
    assert tol.keys() == defaults.keys()
    for name, t in tol.items():
        assert t.atol == pytest.approx(defaults[name].atol, rel=5e-3) and t.rtol == defaults[name].rtol


def test_inputs_move_within_their_bounds(fmu_dir):
    fmu = fmu_dir / "fmi3" / "HandKinematics.fmu"
    inp = reference_inputs(fmu)
    md = read_model_description(str(fmu))
    for v in (v for v in md.modelVariables if v.causality == "input"):
        lo, hi = float(v.min), float(v.max)
        assert lo <= inp[v.name].min() and inp[v.name].max() <= hi
        assert inp[v.name][len(inp) // 2] == pytest.approx(0.5 * (lo + hi))   # the middle at half time
    ctl = reference_inputs(fmu_dir / "fmi3" / "VelocityController.fmu")
    assert ctl["reference"].max() == pytest.approx(0.04)


#: direct-feedthrough models whose reference inputs move: under fmpy their Co-Simulation outputs lag
LAGGING = ("FingerInverseDynamics", "HandKinematics")
_LAG = pytest.mark.xfail(strict=True, reason="fmpy records Co-Simulation outputs before it sets the inputs "
                                             "of the communication point: one step of lag")


@pytest.mark.parametrize("model,version,interface", [
    pytest.param(*c, marks=_LAG) if c[0] in LAGGING and c[2] == "CoSimulation" else c for c in CASES])
def test_every_fmu_matches_the_reference(fmu_dir, model, version, interface):
    """FMI 2 and FMI 3, Co-Simulation and Model Exchange: all within the one reference."""
    c = compare_with_reference(fmu_dir / f"fmi{version}" / f"{model}.fmu", interface)
    assert c.passed, c.report()
    assert not c.extra and c.signals


def test_the_lagging_cases_are_the_models_with_moving_inputs_and_direct_feedthrough(fmu_dir):
    moving = {m for m in MODELS if len(read_csv(str(reference_files(m).inputs))) > 2}
    me = {m for m in MODELS if read_model_description(str(fmu_dir / "fmi3" / f"{m}.fmu")).modelExchange}
    assert set(LAGGING) == moving & me


@pytest.mark.parametrize("model", LAGGING)
@pytest.mark.parametrize("version", [2, 3])
def test_lagging_cases_match_the_reference_one_step_later(fmu_dir, model, version):
    """The Co-Simulation output recorded at t_k+1 is the reference at t_k: the FMU is right, the
    recording lags."""
    fmu = fmu_dir / f"fmi{version}" / f"{model}.fmu"
    ref = reference_files(model)
    reference = read_csv(str(ref.result))
    res = run_fmu_like(fmu, reference, inputs=ref.inputs, interface="CoSimulation")
    shifted = res[1:].copy()
    shifted["time"] = res["time"][:-1]
    c = compare(shifted, reference[:-1], tolerances=ref.tolerances)
    assert c.passed, c.report()


def test_a_rebuild_matches_the_reference(tmp_path):
    fmu = build_fmu(MODELS["UnderactuatedFinger"](), 3, tmp_path / "UnderactuatedFinger.fmu",
                    platforms=["linux64"])
    c = compare_with_reference(fmu)
    assert c.passed, c.report()
    assert c.signals[0].ratio < 1e-6


def _longer_crank(fmu_dir, version, interface):
    fmu = fmu_dir / f"fmi{version}" / "UnderactuatedFinger.fmu"
    start = float(next(v.start for v in read_model_description(str(fmu)).modelVariables if v.name == "L1"))
    return fmu, {"L1": 0.0485}, start


@pytest.mark.parametrize("version,interface", [(2, "CoSimulation"), (3, "ModelExchange")])
def test_a_longer_crank_fails_by_default_but_passes_fmpy_validate_result(fmu_dir, version, interface):
    """L1 = 0.0485 m (+0.7 %) moves the fingertip X3 by about 1.2 mm: our default tolerances
    fail it by far; fmpy's validate_result (bands over the signal's range) lets it pass."""
    fmu, sv, l1 = _longer_crank(fmu_dir, version, interface)
    assert 0.0485 / l1 - 1 == pytest.approx(0.007, abs=0.0005)
    c = compare_with_reference(fmu, interface, start_values=sv)
    assert not c.passed
    x3 = next(s for s in c.signals if s.name == "X3")
    assert 1.0e-3 < x3.deviation < 1.4e-3 and x3.ratio > 10
    ref = read_csv(str(reference_files("UnderactuatedFinger").result))
    res = run_fmu_like(fmu, ref, inputs=reference_files("UnderactuatedFinger").inputs, interface=interface,
                       start_values=sv)
    assert validate_result(res, ref, stop_time=float(ref["time"][-1])) == 0


def _run(*args):
    return subprocess.run([FINGERSIM, *args], capture_output=True, text=True)


def test_cli_compare_exit_status_report_and_plot(fmu_dir, tmp_path):
    fmu = fmu_dir / "fmi2" / "UnderactuatedFinger.fmu"
    r = _run("compare", str(fmu), "UnderactuatedFinger", "--interface", "me")
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.startswith("PASS: 28 signals within tolerance at 2401 time points")
    fmu_, sv, _ = _longer_crank(fmu_dir, 2, "CoSimulation")
    ref = reference_files("UnderactuatedFinger")
    write_csv(str(tmp_path / "longer.csv"), run_fmu_like(fmu_, read_csv(str(ref.result)), inputs=ref.inputs,
                                                         start_values=sv))
    r = _run("compare", str(tmp_path / "longer.csv"), str(ref.result), "--tolerances", str(ref.tolerances),
             "--plot", str(tmp_path / "worst.png"), "--worst", "3")
    assert r.returncode == 1 and r.stdout.startswith("FAIL:")
    assert len(r.stdout.splitlines()) == 2 + 3 + 1 and (tmp_path / "worst.png").stat().st_size > 10000
    r = _run("compare", str(tmp_path / "longer.csv"), "UnderactuatedFinger", "--atol", "0.01")   # 1 cm
    assert r.returncode == 0, r.stdout


@pytest.mark.parametrize("args,message", [
    (["nothing.csv", "UnderactuatedFinger"], "nothing.csv: no such file"),
    (["x.fmu", "UnderactuatedFinger"], "x.fmu: no such FMU"),
    (["{ref}", "NoSuchModel"], "no reference for 'NoSuchModel'"),
    (["{ref}", "{ref}", "--rtol", "1e-3", "--tolerances", "{tol}"], "either --tolerances FILE or --rtol/--atol"),
    (["{ref}", "{ref}", "--tolerances", "missing_tol.csv"], "no such tolerance file"),
])
def test_cli_compare_usage_errors_are_one_line_and_exit_2(args, message):
    ref = reference_files("DCMotor")
    r = _run("compare", *[a.format(ref=ref.result, tol=ref.tolerances) for a in args])
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr


def test_cli_references_regenerates_the_same_files(fmu_dir, tmp_path):
    r = _run("references", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    for m in MODELS:
        new, shipped = ReferenceFiles.under(tmp_path, m), reference_files(m)
        assert new.inputs.read_text() == shipped.inputs.read_text()
        assert new.tolerances.read_text() == shipped.tolerances.read_text()
        iface = "CoSimulation" if m in ("VelocityController", "GraspController") else "ModelExchange"
        assert compare_with_reference(fmu_dir / "fmi3" / f"{m}.fmu", iface, folder=tmp_path).passed
