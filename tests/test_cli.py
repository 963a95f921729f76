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
    assert "does not exist: run `fingersim build` first" in lines[-1]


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


def test_unknown_platform():
    r = run("build", "--platforms", "linux64,amiga", "--out", "/tmp/fingersim_unused")
    assert r.returncode == 2
    assert "unknown platform 'amiga'" in r.stderr and "win64" in r.stderr and "Traceback" not in r.stderr


def _without_win64_compiler(monkeypatch):
    import dataclasses
    from fingersim.export.fmu import builder
    monkeypatch.setitem(builder.PLATFORMS, "win64",
                        dataclasses.replace(builder.PLATFORMS["win64"], compiler="fingersim-no-such-cc"))


def test_missing_cross_compiler_requested_is_a_user_error(monkeypatch, tmp_path, capsys):
    from fingersim.cli import main
    _without_win64_compiler(monkeypatch)
    rc = main(["build", "--platforms", "linux64,win64", "--model", "DCMotor", "--fmi", "2",
               "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert "fingersim-no-such-cc not found" in err and "gcc-mingw-w64-x86-64" in err
    assert not list(tmp_path.rglob("*.fmu"))


def test_missing_cross_compiler_by_default_builds_linux64(monkeypatch, tmp_path, capsys):
    """By default every platform whose compiler is installed: a missing one is named, not fatal."""
    import zipfile
    from fingersim.cli import main
    _without_win64_compiler(monkeypatch)
    rc = main(["build", "--model", "DCMotor", "--fmi", "2", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "no win64 binaries" in err and "gcc-mingw-w64-x86-64" in err
    names = zipfile.ZipFile(tmp_path / "fmi2" / "DCMotor.fmu").namelist()
    assert "binaries/linux64/DCMotor.so" in names
    assert not [n for n in names if n.startswith("binaries/win64/")]


def test_unwritable_output_is_one_line(tmp_path):
    (tmp_path / "file").write_text("")
    r = run("modelica", "--out", str(tmp_path / "file" / "sub"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "cannot write to" in r.stderr


@pytest.mark.parametrize("exc,status", [("DesignError", 1), ("PlantMismatchError", 2)])
def test_every_fingersim_error_is_one_line(monkeypatch, capsys, exc, status):
    """Library errors (here of fingersim.control) reach the user as one line with the exit
    status of their branch (2: a user mistake, 1: a failure)."""
    from fingersim import cli, control
    err = getattr(control, exc)

    def fail(args):
        raise err("first line of the message\nsecond line")
    monkeypatch.setattr(cli, "cmd_validate", fail)
    assert cli.main(["validate"]) == status
    out = capsys.readouterr().err
    assert out == "fingersim: error: first line of the message\n"


def _one_line_error(r, status=2):
    assert r.returncode == status and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    return lines[0]


def test_version():
    from fingersim import __version__
    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"fingersim {__version__}"


def test_help_explains_the_tool_and_lists_models_and_studies():
    from fingersim.catalog import MODELS
    from fingersim.runner import STUDIES
    r = run("--help")
    assert r.returncode == 0
    assert r.stdout.splitlines()[2].startswith("fingersim: Modelica/FMU components")
    assert "Start with `fingersim all`" in r.stdout and "exit status:" in r.stdout
    for name in list(MODELS) + list(STUDIES):
        assert name in r.stdout, name
    for cmd in ("build", "modelica", "validate", "study", "all", "compare", "crosscheck", "references"):
        assert f"    {cmd} " in r.stdout, cmd


def test_every_option_of_every_command_is_described():
    import argparse
    from fingersim.cli import parser
    p = parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    undescribed = [f"{name} {'/'.join(a.option_strings) or a.dest}"
                   for name, sp in [("fingersim", p)] + list(sub.choices.items())
                   for a in sp._actions if not isinstance(a, argparse._SubParsersAction) and not a.help]
    assert not undescribed, undescribed
    assert set(sub.choices) == {"build", "modelica", "validate", "study", "all", "compare", "crosscheck",
                                "references", "sweep"}


@pytest.mark.parametrize("args,expected", [
    (["buidl"], "invalid choice: 'buidl'"),
    (["study", "linkage_kinematic"], "unknown study 'linkage_kinematic' (did you mean 'linkage_kinematics'?)"),
    (["build", "--model", "DCMotr", "--out", "/tmp/fingersim_unused"], "(did you mean 'DCMotor'?)"),
    (["build", "--platforms", "win46", "--out", "/tmp/fingersim_unused"], "(did you mean 'win64'?)"),
    (["compare", "x.csv", "underactuatedfinger"], "(did you mean 'UnderactuatedFinger'?)"),
])
def test_misspelt_names_get_a_suggestion(args, expected):
    line = _one_line_error(run(*args))
    assert expected in line, line
    if args == ["buidl"]:
        assert "(did you mean 'build'?)" in line


def test_missing_option_value_is_one_line():
    line = _one_line_error(run("build", "--fmi"))
    assert "argument --fmi" in line and "expected one argument" in line
    line = _one_line_error(run("build", "--fmi", "4"))
    assert "invalid choice: 4" in line


def test_unwritable_out_is_a_user_mistake(tmp_path):
    (tmp_path / "file").write_text("")
    for args in (["build", "--model", "DCMotor", "--out", str(tmp_path / "file")],
                 ["study", "linkage_kinematics", "--out", str(tmp_path / "file" / "r")],
                 ["crosscheck", "--out", str(tmp_path / "file")]):
        line = _one_line_error(run(*args))
        assert "cannot write to" in line and str(tmp_path / "file") in line, line


def test_wrong_fmu_dir_hints(fmu_dir, tmp_path):
    line = _one_line_error(run("crosscheck", "--fmu-dir", str(fmu_dir / "fmi3"), "--model", "DCMotor",
                               "--out", str(tmp_path / "a")))
    assert "holds the FMUs themselves" in line and str(fmu_dir) in line
    (tmp_path / "empty").mkdir()
    line = _one_line_error(run("crosscheck", "--fmu-dir", str(tmp_path / "empty"), "--model", "DCMotor",
                               "--out", str(tmp_path / "b")))
    assert "has no fmi2/ or fmi3/ folder" in line
    only2 = tmp_path / "only2"
    (only2 / "fmi2").mkdir(parents=True)
    (only2 / "fmi2" / "DCMotor.fmu").write_bytes((fmu_dir / "fmi2" / "DCMotor.fmu").read_bytes())
    line = _one_line_error(run("crosscheck", "--fmu-dir", str(only2), "--model", "DCMotor",
                               "--out", str(tmp_path / "c")))
    assert "DCMotor is built for FMI 2 only: run `fingersim build --fmi 3 --model DCMotor`" in line


def test_quiet_and_verbose(tmp_path):
    r = run("modelica", "--out", str(tmp_path / "a"))
    assert r.returncode == 0 and r.stderr.startswith("wrote ")
    for args in (["-q", "modelica"], ["modelica", "-q"]):
        r = run(*args, "--out", str(tmp_path / "b"))
        assert r.returncode == 0 and r.stderr == "" and r.stdout == ""
    from fingersim.references import reference_files
    ref = reference_files("DCMotor")
    r = run("-v", "compare", str(ref.result), "DCMotor")
    assert r.returncode == 0 and len(r.stdout.strip().splitlines()) == 2 + 4   # every signal
    r = run("compare", str(ref.result), "DCMotor", "--quiet")
    assert r.returncode == 0 and r.stdout.strip().startswith("PASS") and len(r.stdout.strip().splitlines()) == 1
    r = run("-q", "-v", "modelica")
    assert r.returncode == 2 and "not allowed with argument" in r.stderr


def test_progress_bars_only_on_a_terminal():
    import io
    import os
    import pty
    from fingersim import progress
    assert progress.bar(total=3, file=io.StringIO()).disable      # not a terminal
    master, slave = pty.openpty()
    with os.fdopen(slave, "w") as tty:
        b = progress.bar(total=3, file=tty)
        assert not b.disable
        b.close()
        progress.set_quiet(True)
        try:
            assert progress.bar(total=3, file=tty).disable       # -q: never
        finally:
            progress.set_quiet(False)
    os.close(master)


def test_readme_describes_the_set_built(tmp_path):
    r = run("build", "--model", "DCMotor", "--fmi", "2", "--platforms", "linux64", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "README.md").read_text()
    assert "## DCMotor" in text and "## UnderactuatedFinger" not in text
    r = run("build", "--model", "ProstheticCoupling", "--fmi", "3", "--platforms", "linux64", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "README.md").read_text()
    assert "## DCMotor" in text and "## ProstheticCoupling" in text and "## GraspObject" not in text
