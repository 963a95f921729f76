"""fingersim as a user installs it: `pip install .` (not editable) into a fresh virtual
environment, then `fingersim all --out DIR` run from another directory."""

import json
import os
import re
import shutil
import site
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from fingersim.runner import STUDIES

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_installed():
    """pyproject.toml lists the packages one by one (the studies are mapped from studies/):
    the list must match the tree, or a new package would be missing from an install."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    assert cfg["package-dir"]["fingersim.studies"] == "studies"
    found = {".".join(p.parent.relative_to(ROOT / "python").parts)
             for p in (ROOT / "python" / "fingersim").rglob("__init__.py") if "__pycache__" not in p.parts}
    found.add("fingersim.studies")
    assert (ROOT / "studies" / "__init__.py").is_file()
    assert listed == found


def _copy_source(dst):
    """The files `pip install .` needs (so that the build leaves nothing in the source tree)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, dst / name)
    shutil.copytree(ROOT / "python", dst / "python", ignore=ignore)
    shutil.copytree(ROOT / "studies", dst / "studies", ignore=ignore)


@pytest.mark.slow
def test_non_editable_install_runs_everything_from_elsewhere(tmp_path):
    src, venv, work, out = (tmp_path / d for d in ("src", "venv", "work", "out"))
    src.mkdir()
    work.mkdir()
    _copy_source(src)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", str(src)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    # the dependencies come from this test environment (no second download of casadi & co.):
    # a path line in a .pth file adds the folder, without running the .pth files inside it
    fresh_site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                     capture_output=True, text=True, check=True).stdout.strip())
    (fresh_site / "zz_test_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    where = subprocess.run([str(py), "-c", "import fingersim, fingersim.studies as s; "
                                           "print(fingersim.__file__); print(s.__file__)"],
                           capture_output=True, text=True, cwd=work)
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert Path(line).is_relative_to(fresh_site), line   # the installed copy, not the source tree

    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([str(venv / "bin" / "fingersim"), "all", "--out", str(out)], capture_output=True,
                       text=True, cwd=work, env=env)
    assert r.returncode == 0, r.stderr[-4000:]
    assert "Traceback" not in r.stderr
    assert list(work.iterdir()) == []                   # nothing written to the current directory
    assert not (fresh_site.parent / "modelica").exists() and not (fresh_site / "modelica").exists()
    assert len(list((out / "fmu" / "fmi2").glob("*.fmu"))) == len(list((out / "fmu" / "fmi3").glob("*.fmu"))) >= 6
    assert (out / "modelica" / "FingerSim" / "package.mo").is_file()
    for name in STUDIES:
        folder = out / "results" / name
        assert (folder / "report.md").read_text().startswith("#"), name
        assert isinstance(json.loads((folder / "metrics.json").read_text()), dict), name
    leftovers = [p.name for p in (out / "results").iterdir() if re.match(r"^\.", p.name)]
    assert not leftovers                                 # no staging folders left behind
