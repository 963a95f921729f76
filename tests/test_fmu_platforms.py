"""Binaries for other platforms than the build machine's: win64 and aarch64-linux.

Every FMU carries ``binaries/win64/<id>.dll`` (FMI 2) or
``binaries/x86_64-windows/<id>.dll`` (FMI 3), cross-compiled with MinGW-w64,
and every FMI 3 FMU ``binaries/aarch64-linux/<id>.so`` (FMI 2 defines no
64-bit ARM platform). Here each such binary

- exports exactly the functions its FMI header declares and needs only
  system libraries (objdump / nm / readelf);
- runs the FMU's default experiment in its own environment (wine for
  Windows, qemu-user for aarch64), driven by the C harness
  ``tests/harness/fmu_harness.c`` cross-compiled the same way: Co-Simulation,
  and Model Exchange with the harness's own fixed-step integrator (ROS2 with
  the FMU's directional derivatives as Jacobian);
- gives the results of the linux64 binary run by the same harness compiled
  natively, within 1e-12 of each signal's range.

The native harness itself is checked against fmpy (an independent loader)
on the Co-Simulation runs, and its Model Exchange loop against the
Co-Simulation results, so the comparison is between real simulations.

The tools come from Debian packages (gcc-mingw-w64-x86-64 and wine64;
gcc-aarch64-linux-gnu, libc6-dev-arm64-cross and qemu-user; `make test`
installs them when missing). Without them these tests are skipped, except
under CI (CI=true), where they fail.
"""

import functools
import os
import re
import shutil
import subprocess
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from fingersim.export.fmu.builder import PLATFORMS, WARNING_FLAGS, fmi_header_dir
from fingersim.catalog import MODELS

HERE = Path(__file__).resolve().parent
HARNESS = HERE / "harness" / "fmu_harness.c"
LINUX = PLATFORMS["linux64"]
#: the bound of the issue: |other platform - linux64| <= 1e-12 * range of the signal
BOUND = 1e-12
REQUIRED = os.environ.get("CI", "").lower() == "true"
#: integrator steps per output interval of the harness's Model Exchange loop
ME_SUBSTEPS = 10
#: the FMU's own accuracy (cs_rtol): no case may deviate more, known exceedances of BOUND included
SAME_SIMULATION = 1e-10
#: cases where BOUND is not met, with the measured value and the reason (strict xfail: a pass fails)
KNOWN_EXCEEDANCES = {
    # none at present: win64 FingerDynamics Co-Simulation measured 3.8e-12 with Dormand-Prince
    # (its stiff initial transient amplified MinGW's last-bit libm differences); with the stiff
    # default cs_method 2 it agreed within 1.0e-13, and with cs_method 3 (the default since) it
    # stays within BOUND
}


def _need(ok, why):
    if not ok:
        (pytest.fail if REQUIRED else pytest.skip)(why)


def _tool(*names):
    """First of ``names`` on PATH, else in Debian's wine folder."""
    for n in names:
        found = shutil.which(n) or (f"/usr/lib/wine/{n}" if os.access(f"/usr/lib/wine/{n}", os.X_OK) else None)
        if found:
            return found
    return None


def _win_path(p):
    """The path wine's Z: drive gives a Unix path."""
    return "Z:" + str(Path(p).resolve()).replace("/", "\\")


@dataclass(frozen=True)
class Target:
    """How a platform's binaries are run and inspected here."""
    platform: str
    runner: tuple          #: command prefix that runs one of its executables
    runner_package: str
    harness_flags: tuple   #: link flags of the harness
    windows: bool          #: paths in the plans are Windows paths (wine's Z: drive)
    symbols: tuple         #: command listing the binary's exports / dynamic symbols
    imports: tuple         #: command listing the libraries it needs
    system_libraries: frozenset


WINE = _tool("wine64", "wine")
TARGETS = {
    "win64": Target("win64", (WINE,) if WINE else (), "wine64", ("-static",), True,
                    ("x86_64-w64-mingw32-objdump", "-p"), ("x86_64-w64-mingw32-objdump", "-p"),
                    frozenset({"kernel32.dll", "msvcrt.dll"})),
    "aarch64-linux": Target("aarch64-linux", ("qemu-aarch64", "-L", "/usr/aarch64-linux-gnu"), "qemu-user",
                            ("-ldl", "-lm"), False,
                            ("aarch64-linux-gnu-nm", "-D", "--defined-only"),
                            ("aarch64-linux-gnu-readelf", "-d"),
                            frozenset({"libm.so.6", "libc.so.6"})),
    "linux64": Target("linux64", (), "", ("-ldl", "-lm"), False, ("nm", "-D", "--defined-only"),
                      ("readelf", "-d"), frozenset({"libm.so.6", "libc.so.6"})),
}
FOREIGN = [n for n in TARGETS if n != "linux64"]
ROOT_FMU_DIR = HERE.parent / "fmu"
#: (fmi folder, model, interface): every model, both FMI versions, ME unless Co-Simulation only
CASES = [(f"fmi{v}", m, i) for m, build in MODELS.items() for v in (2, 3) for i in ("cs", "me")
         if i == "cs" or not build().discretes]


def _supported(platform, case):
    return PLATFORMS[platform].supports(int(case[0][-1]))


def _experiment(md):
    """(start, stop, step, tolerance or None) of the default experiment, as floats."""
    de = md.defaultExperiment
    return (float(de.startTime or 0.0), float(de.stopTime), float(de.stepSize),
            None if de.tolerance is None else float(de.tolerance))


def _plan(md, unzipped, platform, iface, out_csv, windows):
    """The harness's plan of one run, from the modelDescription."""
    version = int(md.fmiVersion[0])
    ident = (md.coSimulation if iface == "cs" else md.modelExchange).modelIdentifier
    lib = unzipped / "binaries" / platform.folders[version] / f"{ident}{platform.suffix}"
    start, stop, step, tol = _experiment(md)
    path = _win_path if windows else str
    res = unzipped / "resources"
    if version == 2:
        resources = "file:///" + (_win_path(res).replace("\\", "/") if windows else str(res).lstrip("/"))
    else:
        resources = path(res) + ("\\" if windows else "/")
    lines = [f"fmi {version}", f"interface {iface}", f"library {path(lib)}", f"identifier {ident}",
             f"token {md.guid if version == 2 else md.instantiationToken}", f"resources {resources}",
             f"start {start!r}", f"stop {stop!r}", f"step {step!r}", f"substeps {ME_SUBSTEPS}",
             f"output {path(out_csv)}"]
    lines += [f"state {d.variable.derivative.valueReference} {d.variable.valueReference}" for d in md.derivatives]
    if tol is not None:
        lines.append(f"tolerance {tol!r}")
    lines += [f"var {v.valueReference} {v.name}" for v in md.modelVariables if v.type in ("Real", "Float64")]
    return "\n".join(lines) + "\n"


class Runs:
    """Every case run once per platform with the harness (lazily, once per test session)."""

    def __init__(self, fmu_dir, tmp):
        self.fmu_dir, self.tmp = Path(fmu_dir), tmp
        self.results = {}

    def _unzipped(self, fmi, model):
        d = self.tmp / "fmus" / fmi / model
        if not d.exists():
            zipfile.ZipFile(self.fmu_dir / fmi / f"{model}.fmu").extractall(d)
        return d

    def __call__(self, name):
        """{case: csv} of platform ``name`` (skipped, or failed under CI, without its tools)."""
        if name in self.results:
            return self.results[name]
        target, platform = TARGETS[name], PLATFORMS[name]
        _need(platform.available(), f"{name}: {', '.join(platform.missing())} not installed "
                                    f"(Debian package(s) {platform.package})")
        _need(name == "linux64" or (target.runner and shutil.which(target.runner[0])),
              f"{name}: runner not installed (Debian package {target.runner_package})")
        work = self.tmp / name
        work.mkdir()
        exe = work / ("fmu_harness.exe" if target.windows else "fmu_harness")
        cmd = [platform.compiler, *WARNING_FLAGS, f"-I{fmi_header_dir()}", str(HARNESS), "-o", str(exe),
               *target.harness_flags]
        r = subprocess.run(cmd, capture_output=True, text=True)
        assert r.returncode == 0, " ".join(cmd) + "\n" + r.stderr
        jobs, out = [], {}
        for case in CASES:
            if not _supported(name, case):
                continue
            fmi, model, iface = case
            unzipped = self._unzipped(fmi, model)
            md = read_model_description(str(unzipped / "modelDescription.xml"))
            stem = work / f"{fmi}_{model}_{iface}"
            plan = stem.with_suffix(".plan")
            plan.write_text(_plan(md, unzipped, platform, iface, stem.with_suffix(".csv"), target.windows))
            jobs.append(_win_path(plan) if target.windows else str(plan))
            out[case] = stem.with_suffix(".csv")
        (work / "jobs.txt").write_text("\n".join(jobs) + "\n")
        env = dict(os.environ)
        if target.windows:
            env.update(WINEPREFIX=str(self.tmp / "wineprefix"), WINEDEBUG="-all",
                       WINEDLLOVERRIDES="mscoree,mshtml=")   # no Mono / Gecko installer dialogs
            env.pop("DISPLAY", None)
        jobs_arg = _win_path(work / "jobs.txt") if target.windows else str(work / "jobs.txt")
        t0 = time.time()
        try:
            r = subprocess.run([*target.runner, str(exe), jobs_arg], capture_output=True, text=True,
                               timeout=1200, env=env, stdin=subprocess.DEVNULL)
        finally:
            wineserver = _tool("wineserver") if target.windows else None
            if wineserver:   # the wineserver of this session's own prefix
                subprocess.run([wineserver, "-k"], env=env, capture_output=True, timeout=60)
        print(f"\nharness on {name}: {len(jobs)} runs in {time.time() - t0:.1f} s"
              + (" (wine prefix created in this run)" if target.windows else ""))
        assert r.returncode == 0, r.stdout + r.stderr[-4000:]
        self.results[name] = out
        return out


@pytest.fixture(scope="session")
def runs(fmu_dir, tmp_path_factory):
    return Runs(fmu_dir, tmp_path_factory.mktemp("platforms"))


@functools.lru_cache(maxsize=None)
def _load(csv):
    with open(csv) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)


def _scale(col):
    """The range of a signal; a constant signal is compared relative to its size."""
    rng = float(np.max(col) - np.min(col))
    if rng > 0:
        return rng
    size = float(np.max(np.abs(col)))
    return size if size > 0 else 1.0


def deviation(reference_csv, other_csv):
    """(max over signals of |other - reference| / range, the worst signal's name, rows)."""
    hl, dl = _load(reference_csv)
    hw, dw = _load(other_csv)
    assert hl == hw
    assert dl.shape == dw.shape, (dl.shape, dw.shape)
    assert np.all(np.isfinite(dl)) and np.all(np.isfinite(dw))
    worst, name = 0.0, None
    for j, n in enumerate(hl):
        d = float(np.max(np.abs(dw[:, j] - dl[:, j]))) / _scale(dl[:, j])
        if d >= worst:
            worst, name = d, n
    return worst, name, dl.shape[0]


FOREIGN_CASES = [(p, *c) for p in FOREIGN for c in CASES if _supported(p, c)]


def _marked(pc):
    why = KNOWN_EXCEEDANCES.get((pc[0], pc[2], pc[3]))
    return pytest.param(pc, id="-".join(pc), marks=[pytest.mark.xfail(strict=True, reason=why)] if why else [])


@pytest.mark.parametrize("pc", [_marked(pc) for pc in FOREIGN_CASES])
def test_binary_equals_linux64(runs, pc):
    platform, case = pc[0], pc[1:]
    theirs = runs(platform)[case]
    worst, name, rows = deviation(runs("linux64")[case], theirs)
    fmi, model, iface = case
    start, stop, step, _ = _experiment(read_model_description(str(ROOT_FMU_DIR / fmi / f"{model}.fmu")))
    assert rows == round((stop - start) / step) + 1
    print(f"{platform} {fmi} {model} {iface}: max |{platform} - linux64| = {worst:.3g} of the range "
          f"({name}, {rows} rows)")
    assert worst <= BOUND, f"{name}: {worst:.3g} of its range"


@pytest.mark.parametrize("pc", FOREIGN_CASES, ids=["-".join(pc) for pc in FOREIGN_CASES])
def test_binary_same_simulation_as_linux64(runs, pc):
    """Every case, known exceedances of the 1e-12 bound included, within the FMU's own tolerance."""
    worst, name, _ = deviation(runs("linux64")[pc[1:]], runs(pc[0])[pc[1:]])
    assert worst <= SAME_SIMULATION, f"{name}: {worst:.3g} of its range"


@pytest.mark.parametrize("platform", TARGETS)
def test_harness_runs_every_fmu_and_interface(runs, platform):
    """The harness ran exactly the cases parametrized above: every FMU, every interface it
    declares, for every FMI version that defines the platform."""
    assert sorted(runs(platform)) == sorted(c for c in CASES if _supported(platform, c))


CS_CASES = [c for c in CASES if c[2] == "cs"]
ME_CASES = [c for c in CASES if c[2] == "me"]


@pytest.mark.parametrize("case", CS_CASES, ids=["-".join(c) for c in CS_CASES])
def test_native_harness_agrees_with_fmpy(runs, case):
    """The harness is a faithful driver: fmpy, running the same linux64 binary with the same
    communication steps and tolerance, records the same values."""
    fmi, model, _ = case
    path = ROOT_FMU_DIR / fmi / f"{model}.fmu"
    start, stop, step, tol = _experiment(read_model_description(str(path)))
    header, data = _load(runs("linux64")[case])
    names = header[1:]
    res = simulate_fmu(str(path), fmi_type="CoSimulation", start_time=start, stop_time=stop,
                       step_size=step, output_interval=step, relative_tolerance=tol, output=names)
    assert len(res) == data.shape[0]
    assert np.max(np.abs(res["time"] - data[:, 0])) <= 1e-12 * stop
    moving = 0
    for j, n in enumerate(names, start=1):
        d = float(np.max(np.abs(res[n] - data[:, j]))) / _scale(data[:, j])
        assert d <= BOUND, f"{n}: {d:.3g} of its range"
        moving += bool(np.ptp(data[:, j]) > 0)
    assert moving > 0, "no recorded signal changes over the default experiment"


@pytest.mark.parametrize("case", ME_CASES, ids=["-".join(c) for c in ME_CASES])
def test_harness_model_exchange_loop_integrates_the_model(runs, case):
    """Plausibility of the harness's own fixed-step loop: its Model Exchange run follows the
    Co-Simulation run (adaptive, rtol 1e-10) within 1e-2 of each signal's range
    (measured at most 5.5e-3: ROS2 with ten steps per output interval)."""
    linux = runs("linux64")
    worst, name, _ = deviation(linux[(case[0], case[1], "cs")], linux[case])
    assert worst <= 1e-2, f"{name}: {worst:.3g} of its range"


def _run_tool(cmd, binary):
    _need(shutil.which(cmd[0]), f"{cmd[0]} not installed")
    r = subprocess.run([*cmd, str(binary)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r.stdout


def _exports(target, binary):
    out = _run_tool(target.symbols, binary)
    if target.windows:
        m = re.search(r"\[Ordinal/Name Pointer\] Table\n(.*?)(?:\n\s*\n|\Z)", out, re.S)
        return set(re.findall(r"\]\s+(\S+)", m.group(1))) if m else set()
    return {line.split()[-1] for line in out.splitlines() if " T " in line}


def _imports(target, binary):
    out = _run_tool(target.imports, binary)
    if target.windows:
        assert "file format pei-x86-64" in out
        return {d.lower() for d in re.findall(r"DLL Name: (\S+)", out)}
    return set(re.findall(r"\(NEEDED\)\s+Shared library: \[(\S+)\]", out))


EXPORT_CASES = [(p, v) for p in TARGETS for v in (2, 3) if PLATFORMS[p].supports(v)]


@pytest.mark.parametrize("platform,version", EXPORT_CASES, ids=[f"{p}-fmi{v}" for p, v in EXPORT_CASES])
def test_binary_exports_exactly_the_fmi_functions(fmu_dir, platform, version, tmp_path):
    """No accidental exports (CasADi's kernels, the runtime's helpers), every declared FMI
    function exported, and only system libraries needed (libgcc, winpthread linked statically)."""
    p, target = PLATFORMS[platform], TARGETS[platform]
    _need(p.available(), f"{platform}: {', '.join(p.missing())} not installed (Debian package(s) {p.package})")
    header = (fmi_header_dir() / f"fmi{version}Functions.h").read_text()
    declared = set(re.findall(rf"FMI{version}_Export\s+(fmi{version}\w+)TYPE", header))
    assert len(declared) > 40
    fmus = sorted(Path(fmu_dir).glob(f"fmi{version}/*.fmu"))
    assert fmus
    for fmu in fmus:
        ident = read_model_description(str(fmu)).coSimulation.modelIdentifier
        member = f"binaries/{p.folders[version]}/{ident}{p.suffix}"
        assert member in zipfile.ZipFile(fmu).namelist(), f"{fmu}: no {member}"
        binary = Path(zipfile.ZipFile(fmu).extract(member, tmp_path / fmu.stem))
        exported = _exports(target, binary)
        assert exported == declared, (f"{fmu.name} {platform}: missing {sorted(declared - exported)}, "
                                      f"extra {sorted(exported - declared)}")
        needed = _imports(target, binary)
        assert needed and needed <= target.system_libraries, \
            f"{fmu.name} {platform} needs {sorted(needed - target.system_libraries)}"
