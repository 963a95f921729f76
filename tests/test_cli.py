"""The command line: user mistakes give one clear line and a non-zero status."""

import subprocess
import sys
from pathlib import Path

import pytest

FINGERSIM = str(Path(sys.executable).with_name("fingersim"))


def run(*args, cwd=None):
    return subprocess.run([FINGERSIM, *args], capture_output=True, text=True, cwd=cwd)


def test_unknown_study():
    r = run("study", "no_such_study")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown study 'no_such_study'" in lines[0]
    assert "linkage_kinematics" in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_fmu(tmp_path):
    r = run("study", "linkage_kinematics", "--fmu-dir", str(tmp_path / "nothing"),
            "--results", str(tmp_path / "results"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr
    assert "not found: run `fingersim build` first" in lines[-1]


def test_validate_without_fmus(tmp_path):
    r = run("validate", "--dir", str(tmp_path))
    assert r.returncode == 2 and "fingersim build" in r.stderr


def test_unknown_model():
    r = run("build", "--model", "Nope", "--out", "/tmp/fingersim_unused")
    assert r.returncode == 2 and "unknown model 'Nope'" in r.stderr


def test_validate_built(fmu_dir):
    r = run("validate", "--dir", str(fmu_dir))
    assert r.returncode == 0, r.stdout
    assert r.stdout.count(": OK") >= 6


def test_bad_arguments_are_argparse_errors():
    r = run("frobnicate")
    assert r.returncode == 2 and "invalid choice" in r.stderr
