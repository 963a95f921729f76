"""fingersim crosscheck: the FMI cross-check layout (checked with fmpy's cross-check validator) and
importers run on it (fmpy's command line as the importer)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import platform as native, platform_tuple as native3
from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
from fmpy.util import read_csv, write_csv

from fingersim import __version__
from fingersim.crosscheck import MAX_FILE_SIZE, bundle_cases, run_importer, write_bundle
from fingersim.errors import UserError
from fingersim.references import reference_files

FINGERSIM = str(Path(sys.executable).with_name("fingersim"))
FMPY = (f"{sys.executable} -m fmpy simulate {{fmu}} --interface-type {{fmi_type}} --input-file {{inputs}} "
        "--output-file {output} --start-time {start} --stop-time {stop} --output-interval {step} "
        "--relative-tolerance {rtol}")
MODELS = ["UnderactuatedFinger", "HandKinematics", "FingerDynamics", "VelocityController"]


@pytest.fixture(scope="module")
def bundle(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("crosscheck")
    return out, write_bundle(out, fmu_dir, models=MODELS)


def test_layout_is_valid_for_fmpys_cross_check_validator(bundle):
    out, cases = bundle
    assert bundle_cases(out) == sorted(cases, key=lambda c: str(c.fmu))
    # CS and ME of three models, CS only for the controller, per FMI version, per platform binary
    labels = {(c.model, c.fmi_version, c.interface) for c in cases}
    assert len(labels) == 2 * (3 * 2 + 1)
    assert {c.platform for c in cases if c.fmi_version == "2.0"} >= {native}
    assert {c.platform for c in cases if c.fmi_version == "3.0"} >= {native3}
    for c in cases:
        assert c.folder == (out / "fmus" / c.fmi_version / c.interface / c.platform / "fingersim" / __version__
                            / c.model)
        assert sorted(p.name for p in c.folder.iterdir()) == sorted(
            [f"{c.model}.fmu", f"{c.model}_in.csv", f"{c.model}_ref.csv", f"{c.model}_ref.opt", "ReadMe.md"])
        assert validate_test_fmu(str(c.folder)) == []


def test_references_fit_the_size_limit_and_are_the_shipped_ones(bundle):
    out, cases = bundle
    for c in cases:
        assert c.file("_ref.csv").stat().st_size <= MAX_FILE_SIZE
        shipped = read_csv(str(reference_files(c.model).result))
        ref = read_csv(str(c.file("_ref.csv")))
        k = round((len(shipped) - 1) / (len(ref) - 1))
        assert ref.dtype.names == shipped.dtype.names
        rows = np.unique(np.r_[np.arange(0, len(shipped), k), len(shipped) - 1])   # the last row kept
        for n in ref.dtype.names:
            assert (ref[n] == shipped[n][rows]).all()   # the shipped rows, exactly
        assert (k > 1) == (reference_files(c.model).result.stat().st_size > MAX_FILE_SIZE)
        assert (k > 1) == (c.model in ("FingerDynamics", "UnderactuatedFinger"))   # 2.5 MB and 1.4 MB
        assert (f"k = {k}" in (c.folder / "ReadMe.md").read_text()) == (k > 1)


def test_fmpy_command_line_as_importer(bundle, tmp_path):
    """fmpy passes every case except the Co-Simulation of HandKinematics, whose outputs it records
    one step late (before it sets the inputs of the communication point)."""
    out, cases = bundle
    run = [c for c in cases if c.platform in (native, native3)]
    results = run_importer(FMPY, run, tmp_path)
    status = {(r.case.model, r.case.fmi_version, r.case.interface): r.status for r in results}
    expected = {k: "fail" if k[0] == "HandKinematics" and k[2] == "cs" else "pass" for k in status}
    assert status == expected, [(r.case.label, r.detail) for r in results if r.status != "pass"]
    lag = next(r for r in results if r.status == "fail")
    assert "HandKinematics" in (lag.case.folder / "ReadMe.md").read_text() and \
        "one step late" in (lag.case.folder / "ReadMe.md").read_text()
    assert all(r.comparison.signals for r in results)


def test_a_wrong_importer_fails_and_a_broken_one_is_an_error(bundle, tmp_path):
    out, cases = bundle
    case = next(c for c in cases if c.model == "UnderactuatedFinger" and c.interface == "me"
                and c.platform == native3)
    script = tmp_path / "scaled.py"
    script.write_text(
        "import sys\nfrom fmpy.util import read_csv, write_csv\n"
        "r = read_csv(sys.argv[1])\nr['X3'] *= 1.001\nwrite_csv(sys.argv[2], r)\n")
    wrong = run_importer(f"{sys.executable} {script} {{fmu}}_ref.csv {{output}}".replace(
        "{fmu}_ref.csv", str(case.file("_ref.csv"))), [case], tmp_path / "a")
    assert wrong[0].status == "fail" and "X3" in wrong[0].detail
    broken = run_importer(f"{sys.executable} -c \"raise SystemExit('no luck')\"", [case], tmp_path / "b")
    assert broken[0].status == "error" and "no luck" in broken[0].detail
    silent = run_importer(f"{sys.executable} -c pass", [case], tmp_path / "c")
    assert silent[0].status == "error" and "wrote no" in silent[0].detail
    with pytest.raises(UserError, match="placeholders"):
        run_importer("importer {nonsense}", [case], tmp_path / "d")
    with pytest.raises(UserError, match="not found"):
        run_importer("fingersim-no-such-importer {fmu}", [case], tmp_path / "e")


def _run(*args):
    return subprocess.run([FINGERSIM, *args], capture_output=True, text=True)


def test_cli_crosscheck_with_fmpy(fmu_dir, tmp_path):
    r = _run("-v", "crosscheck", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir), "--model", "DCMotor",
             "--model", "GraspController", "--importer", FMPY)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stderr.count(" -m fmpy simulate ") == 6   # -v: every case's command line
    assert r.stdout.strip().splitlines()[-1].startswith("crosscheck: 6 passed, 0 failed, 0 errors of 6 cases")
    assert (tmp_path / "results" / "3.0" / "me" / native3 / "DCMotor" / "DCMotor_out.csv").is_file()
    r = _run("crosscheck", "--out", str(tmp_path / "b"), "--fmu-dir", str(fmu_dir), "--model", "HandKinematics",
             "--fmi", "3", "--importer", FMPY)
    assert r.returncode == 1 and "FAIL  3.0/cs/" in r.stdout and "1 failed" in r.stdout


@pytest.mark.parametrize("args,message", [
    (["--model", "Nope"], "unknown model 'Nope'"),
    (["--fmu-dir", "{tmp}/nothing"], "does not exist: run `fingersim build` first"),
    (["--model", "DCMotor", "--platform", "amiga", "--importer", "x {fmu}"], "no case for platform 'amiga'"),
    (["--model", "DCMotor", "--importer", "x {fmu"], "bad importer command"),
])
def test_cli_crosscheck_usage_errors(fmu_dir, tmp_path, args, message):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if "--fmu-dir" not in args:
        args += ["--fmu-dir", str(fmu_dir)]
    r = _run("crosscheck", "--out", str(tmp_path / "out"), *args)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and message in r.stderr, r.stderr
