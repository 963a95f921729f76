"""Sweeps on dask.distributed (issue 13, goal 5): fingersim.sweep, fingersim.population, `fingersim sweep`.

- the fast runner (fingersim.cosim.simulate_cs) gives the master's numbers
  bit for bit, and the population tasks give fmpy simulate_fmu's numbers;
- a sweep writes each task as it finishes and a killed (SIGKILL, serial) or
  interrupted (SIGINT, LocalCluster) sweep resumes without recomputing the
  finished tasks, to the same numbers as an uninterrupted sweep;
- a sweep on an existing cluster: a `dask scheduler` and two `dask worker`
  processes started here on the loopback address;
- the progress bar appears only on a terminal;
- bad input is one clear error (exit status 2 on the command line).
"""

import csv
import fcntl
import functools
import os
import pty
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from fingersim import noload, population, sweep
from fingersim.cosim import NonFiniteError, System, simulate_cs
from fingersim.cosim.base import ExperimentError, UnknownVariableError
from fingersim.errors import UserError

BIN = Path(sys.executable).parent


def _fmu(fmu_dir, model, version=2):
    return Path(fmu_dir) / f"fmi{version}" / f"{model}.fmu"


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "fingersim", *map(str, args)], capture_output=True, text=True,
                          timeout=kw.pop("timeout", 300), **kw)


def _rows(path):
    """The finished rows of a results.csv (a row cut by a kill is not one), without the meta columns."""
    if not path.exists():
        return {}
    text = path.read_text()
    text = text[:text.rfind("\n") + 1]
    lines = list(csv.reader(text.splitlines()))
    if len(lines) < 2:
        return {}
    head = lines[0]
    keep = [i for i, h in enumerate(head) if h not in sweep.META_COLUMNS]
    return {r[0]: [r[i] for i in keep] for r in lines[1:]}


# ----------------------------------------------------------------------------- fast runner
@pytest.mark.parametrize("version", [2, 3])
def test_fast_runner_equals_the_master_bit_for_bit(fmu_dir, version):
    path = _fmu(fmu_dir, "UnderactuatedFinger", version)
    h, n = 1e-3, 400
    t = np.arange(n + 1) * h
    w = -0.4 - 0.2 * np.sin(7 * t)
    res = simulate_cs(path, n * h, h, inputs={"omega": w}, outputs=["alpha", "X3", "V3"],
                      start_values={"L2": 0.0501})
    s = System()
    s.add_fmu("f", path, start_values={"L2": 0.0501})
    s.add_block("w", lambda tt: float(w[int(round(tt / h))]), outputs=["omega"], feedthrough=False)
    s.connect("w.omega", "f.omega")
    ref = s.run(n * h, h, record=["f.alpha", "f.X3", "f.V3"], progress=False)
    np.testing.assert_array_equal(res["time"], ref["time"])
    for v in ("alpha", "X3", "V3"):
        np.testing.assert_array_equal(res[v], ref[f"f.{v}"], err_msg=v)
    assert np.ptp(res["V3"]) > 1e-3
    again = simulate_cs(path, n * h, h, inputs={"omega": w}, outputs=["V3"], start_values={"L2": 0.0501})
    np.testing.assert_array_equal(again["V3"], res["V3"])      # a reused library: the same numbers


def test_fast_runner_refuses_bad_input(fmu_dir):
    path = _fmu(fmu_dir, "UnderactuatedFinger")
    with pytest.raises(ExperimentError, match="one value per communication point"):
        simulate_cs(path, 0.01, 1e-3, inputs={"omega": np.zeros(5)})
    with pytest.raises(UnknownVariableError, match="no variable 'omga'"):
        simulate_cs(path, 0.01, 1e-3, inputs={"omga": np.zeros(11)})
    with pytest.raises(NonFiniteError, match="input omega = nan at point 3"):
        simulate_cs(path, 0.01, 1e-3, inputs={"omega": np.r_[np.zeros(3), np.nan, np.zeros(7)]})
    with pytest.raises(ExperimentError, match="whole number"):
        simulate_cs(path, 0.0105, 1e-3)


def test_population_task_fast_equals_fmpy_and_casadi(fmu_dir):
    """The no-load task through the fast runner gives fmpy simulate_fmu's numbers (the inputs at
    the grid points, no interpolation between), and CasADi's along the same law."""
    fmus = {"inverse": str(_fmu(fmu_dir, "FingerInverseDynamics", 3))}
    task = next(t for t in population.noload_tasks((95,), 1) if t["subject"] != "mean")
    fast = population.noload_task(task, fmus, "fast", samples=1000)
    slow = population.noload_task(task, fmus, "fmpy", samples=1000)
    assert fast.keys() == slow.keys()
    worst = max(abs(fast[k] - slow[k]) / abs(slow[k]) for k in fast)
    assert worst <= 1e-12, worst
    prm = population.hand_parameters(task)
    for rd in population.READINGS:
        cas = population.noload_numbers(noload.inverse_dynamics_along_law(task["cycles"], rd, prm, 1000))
        dev = max(abs(fast[f"{k}_{rd}"] - v) / abs(v) for k, v in cas.items())
        assert dev <= 1e-9, (rd, dev)


# ----------------------------------------------------------------------------- the API
def test_grid_and_values():
    assert sweep.grid(a=[1, 2], b=["x", "y", "z"])[:4] == [{"a": 1, "b": "x"}, {"a": 1, "b": "y"},
                                                            {"a": 1, "b": "z"}, {"a": 2, "b": "x"}]
    assert sweep.parse_values("0:1:5") == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert sweep.parse_values("1.5,2") == [1.5, 2.0]
    for bad in ("", "a,b", "0:1", "0:1:0", "nan"):
        with pytest.raises(UserError):
            sweep.parse_values(bad)
    with pytest.raises(UserError, match="sequence"):
        sweep.grid(a=3)


def _task(fmu_dir, tmp_path, **kw):
    fn = functools.partial(sweep.fmu_grid_task, stop_time=0.5, step=1e-3, outputs=["V3", "alpha"])
    tasks = sweep.grid(omega=[-0.5, -0.4, -0.3], L2=[0.050, 0.0505])
    return fn, tasks, {"fmu": _fmu(fmu_dir, "UnderactuatedFinger")}


def test_serial_sweep_writes_each_task_and_resumes(fmu_dir, tmp_path):
    fn, tasks, fmus = _task(fmu_dir, tmp_path)
    out = tmp_path / "s"
    r = sweep.run_sweep(fn, tasks, out, fmus=fmus, scheduler="serial")
    assert r.computed == 6 and r.reused == 0
    assert len(_rows(out / "results.csv")) == 6 and len(list((out / "series").glob("*.csv"))) == 6
    # each row is its task's own run
    for i, t in enumerate(tasks):
        ref = simulate_cs(fmus["fmu"], 0.5, 1e-3, start_values=t, outputs=["V3", "alpha"])
        assert r.rows[i]["V3_final"] == ref["V3"][-1] and r.rows[i]["alpha_min"] == ref["alpha"].min()
        np.testing.assert_array_equal(r.series(i)["V3"], ref["V3"])
    again = sweep.run_sweep(fn, tasks, out, fmus=fmus, scheduler="serial")
    assert again.computed == 0 and again.rows == r.rows
    with pytest.raises(sweep.SweepMismatchError, match="holds another sweep"):
        sweep.run_sweep(fn, tasks[:4], out, fmus=fmus, scheduler="serial")
    fresh = sweep.run_sweep(fn, tasks[:4], out, fmus=fmus, scheduler="serial", restart=True)
    assert fresh.computed == 4 and [x["V3_final"] for x in fresh.rows] == [x["V3_final"] for x in r.rows[:4]]


def test_local_cluster_gives_the_serial_numbers(fmu_dir, tmp_path):
    fn, tasks, fmus = _task(fmu_dir, tmp_path)
    a = sweep.run_sweep(fn, tasks, tmp_path / "a", fmus=fmus, scheduler="serial")
    b = sweep.run_sweep(fn, tasks, tmp_path / "b", fmus=fmus, workers=2)
    assert b.scheduler == "local" and b.workers == 2 and b.computed == 6
    assert _rows(tmp_path / "a" / "results.csv") == _rows(tmp_path / "b" / "results.csv")
    assert len({x["worker"] for x in b.rows}) >= 1


def test_a_failing_task_keeps_the_finished_ones(fmu_dir, tmp_path):
    """L2 = 0.07 cannot assemble: that task fails with the FMU's message, the others are kept."""
    fn = functools.partial(sweep.fmu_grid_task, stop_time=0.1, step=1e-3, outputs=["V3"], series=False)
    tasks = [{"L2": 0.05}, {"L2": 0.0505}, {"L2": 0.07}, {"L2": 0.051}]
    with pytest.raises(sweep.ComputationError, match="failed: FMUError: .*EnterInitializationMode returned Error"):
        sweep.run_sweep(fn, tasks, tmp_path / "f", fmus={"fmu": _fmu(fmu_dir, "UnderactuatedFinger")},
                        scheduler="serial")
    assert len(_rows(tmp_path / "f" / "results.csv")) == 2


def test_batches_on_a_cluster_give_the_serial_rows_and_keep_finished_tasks(fmu_dir, tmp_path):
    """Several tasks per dask task: the same rows as serially; a failing task in a batch keeps the
    tasks before it in its batch and the other batches' tasks, and names the task that failed."""
    fn, tasks, fmus = _task(fmu_dir, tmp_path)
    a = sweep.run_sweep(fn, tasks, tmp_path / "a", fmus=fmus, scheduler="serial")
    bad = [{"L2": 0.05}, {"L2": 0.0505}, {"L2": 0.07}, {"L2": 0.051}, {"L2": 0.0515}]
    fbad = functools.partial(sweep.fmu_grid_task, stop_time=0.1, step=1e-3, outputs=["V3"], series=False)
    with sweep.session(None, 2) as client:
        b = sweep.run_sweep(fn, tasks, tmp_path / "b", fmus=fmus, scheduler=client, batch=4)
        with pytest.raises(sweep.ComputationError, match=r"task L2=0\.07 failed: FMUError: .*EnterInitialization"):
            sweep.run_sweep(fbad, bad, tmp_path / "f", fmus={"fmu": _fmu(fmu_dir, "UnderactuatedFinger")},
                            scheduler=client, batch=3)
    assert b.computed == 6
    assert _rows(tmp_path / "a" / "results.csv") == _rows(tmp_path / "b" / "results.csv")
    kept = {r["task"] for r in _rows_dicts(tmp_path / "f" / "results.csv")}
    # batch 1 = the first three (two finished before L2 = 0.07), batch 2 = the last two
    assert {"L2=0.05", "L2=0.0505"} <= kept and "L2=0.07" not in kept


@pytest.mark.parametrize("batch", [0, -1, 2.5, True])
def test_a_bad_batch_size_is_refused(fmu_dir, tmp_path, batch):
    fn, tasks, fmus = _task(fmu_dir, tmp_path)
    with pytest.raises(UserError, match="batch must be a whole number"):
        sweep.run_sweep(fn, tasks, tmp_path / "x", fmus=fmus, scheduler="serial", batch=batch)


def _rows_dicts(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- kill and resume
#: N tasks of about 0.1 million steps each: long enough that a sweep can be cut short after its
#: first rows (with faster FMUs, 24000 steps let the cluster finish before the interrupt)
N = 12
GRID = ["--param", f"omega=-0.40:-0.36:{N}", "--stop", "2.4", "--step", "2.5e-5", "--output", "V3",
        "--output", "alpha"]


def _default_sigint():
    # a test run started in the background by a non-interactive shell inherits SIGINT ignored,
    # and Python then installs no KeyboardInterrupt handler: the sweep must see a plain Ctrl-C
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(fmu_dir, out, scheduler, extra=()):
    return subprocess.Popen([sys.executable, "-m", "fingersim", "sweep", "grid",
                             str(_fmu(fmu_dir, "UnderactuatedFinger")), *GRID, "--out", str(out),
                             "--scheduler", scheduler, *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)


def _wait_rows(proc, path, n, timeout=240):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if len(_rows(path)) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"the sweep ended before {n} tasks were written: {proc.stderr.read()}")
        time.sleep(0.01)
    raise AssertionError(f"no {n} rows after {timeout} s")


def _summary(text):
    m = re.search(r"(\d+) tasks, (\d+) computed, (\d+) reused", text)
    assert m, text
    return tuple(int(x) for x in m.groups())


@pytest.fixture(scope="module")
def reference_grid(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "ref"
    p = _cli("sweep", "grid", _fmu(fmu_dir, "UnderactuatedFinger"), *GRID, "--out", out, "--scheduler", "serial")
    assert p.returncode == 0, p.stderr
    assert _summary(p.stderr) == (N, N, 0)
    return out


def test_killed_sweep_resumes_without_recomputing(fmu_dir, tmp_path, reference_grid):
    out = tmp_path / "killed"
    proc = _start(fmu_dir, out, "serial")
    try:
        _wait_rows(proc, out / "results.csv", 3)
        proc.kill()
    finally:
        proc.kill()
        proc.wait(30)
    done = len(_rows(out / "results.csv"))
    assert 3 <= done < N, f"{done} tasks were written before the kill: the test needs a sweep cut short"
    p = _cli("sweep", "grid", _fmu(fmu_dir, "UnderactuatedFinger"), *GRID, "--out", out, "--scheduler", "serial")
    assert p.returncode == 0, p.stderr
    assert _summary(p.stderr) == (N, N - done, done)
    assert _rows(out / "results.csv") == _rows(reference_grid / "results.csv")
    for f in (reference_grid / "series").glob("*.csv"):
        assert (out / "series" / f.name).read_bytes() == f.read_bytes(), f.name
    assert not list((out / "series").glob("*.part"))


def test_interrupted_cluster_sweep_stops_its_workers_and_resumes(fmu_dir, tmp_path, reference_grid):
    out = tmp_path / "interrupted"
    proc = _start(fmu_dir, out, "local", ["--workers", "2"])
    children = []
    try:
        _wait_rows(proc, out / "results.csv", 2)
        children = psutil.Process(proc.pid).children(recursive=True)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(30)
        gone, alive = psutil.wait_procs(children, timeout=30)
        for c in alive:
            c.kill()
    assert rc == 130, proc.stderr.read()
    assert not alive, f"worker processes left running: {alive}"
    assert len(children) >= 2           # the two workers were running when interrupted
    done = len(_rows(out / "results.csv"))
    assert 2 <= done < N
    p = _cli("sweep", "grid", _fmu(fmu_dir, "UnderactuatedFinger"), *GRID, "--out", out, "--scheduler", "serial")
    assert p.returncode == 0, p.stderr
    assert _summary(p.stderr) == (N, N - done, done)
    assert _rows(out / "results.csv") == _rows(reference_grid / "results.csv")


# ----------------------------------------------------------------------------- an existing cluster
def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_sweep_on_an_existing_cluster(fmu_dir, tmp_path, reference_grid):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1; `--scheduler tcp://...`."""
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    dask = str(BIN / "dask")
    procs = []
    try:
        procs.append(subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard", "--no-show"], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, cwd=tmp_path))
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", addr, "--host", "127.0.0.1", "--nthreads", "1",
                                           "--no-nanny", "--no-dashboard", "--death-timeout", "60"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path))
        from distributed import Client
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
        out = tmp_path / "remote"
        p = _cli("sweep", "grid", _fmu(fmu_dir, "UnderactuatedFinger"), *GRID, "--out", out, "--scheduler", addr)
        assert p.returncode == 0, p.stderr
        assert _summary(p.stderr) == (N, N, 0) and "2 worker(s)" in p.stderr
        assert _rows(out / "results.csv") == _rows(reference_grid / "results.csv")
        with open(out / "results.csv") as fh:
            workers = {r["worker"] for r in csv.DictReader(fh)}
        assert len(workers) == 2 and all(w.startswith("tcp://127.0.0.1:") for w in workers), workers
    finally:
        for pr in reversed(procs):
            pr.terminate()
        for pr in procs:
            try:
                pr.wait(30)
            except subprocess.TimeoutExpired:
                pr.kill()
                pr.wait(10)


# ----------------------------------------------------------------------------- the command line
def test_progress_only_on_a_terminal(fmu_dir, tmp_path):
    args = [sys.executable, "-m", "fingersim", "sweep", "grid", str(_fmu(fmu_dir, "UnderactuatedFinger")),
            "--param", "omega=-0.4,-0.3", "--stop", "0.1", "--step", "1e-3", "--scheduler", "serial"]
    p = subprocess.run(args + ["--out", str(tmp_path / "pipe")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "task/s" not in p.stderr and "it/s" not in p.stderr, p.stderr
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))   # a terminal's size
    try:
        proc = subprocess.Popen(args + ["--out", str(tmp_path / "tty")], stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        seen = b""
        while True:
            r, _, _ = select.select([master], [], [], 120)
            if not r:
                break
            try:
                chunk = os.read(master, 4096)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
        assert proc.wait(60) == 0
    finally:
        os.close(master)
    assert b"sweep: 100%" in seen and b"2/2" in seen, seen


@pytest.mark.parametrize("args, match", [
    (["--param", "omga=1,2"], "no variable 'omga'"),
    (["--param", "omega"], "write NAME=VALUE"),
    (["--param", "omega=a,b"], "cannot read the values"),
    (["--param", "omega=-0.4", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach the dask scheduler"),
    (["--param", "omega=-0.4", "--scheduler", "nowhere"], "give 'serial', 'local' or a dask scheduler"),
])
def test_command_line_mistakes_exit_2(fmu_dir, tmp_path, args, match):
    p = _cli("sweep", "grid", _fmu(fmu_dir, "UnderactuatedFinger"), "--stop", "0.1", "--step", "1e-3",
             "--out", tmp_path / "x", *args, timeout=120)
    assert p.returncode == 2, p.stderr
    assert match in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_population_sweep_command(fmu_dir, tmp_path):
    """A reduced population sweep: the rows are the library's tasks, the P50 man's numbers are
    CasADi's along the same law."""
    p = _cli("sweep", "population", "--fmu-dir", fmu_dir, "--percentiles", "5,50", "--subjects-per-sex", "1",
             "--out", tmp_path / "pop", "--scheduler", "serial")
    assert p.returncode == 0, p.stderr
    assert _summary(p.stderr.splitlines()[0]) == (5, 5, 0)
    assert _summary(p.stderr.splitlines()[1]) == (9, 9, 0)
    with open(tmp_path / "pop" / "noload" / "results.csv") as fh:
        rows = {r["task"]: r for r in csv.DictReader(fh)}
    assert set(rows) == {t["id"] for t in population.noload_tasks((5, 50), 1)}
    r = rows["M_P50_mean"]
    prm = population.hand_parameters({"hand": "din", "sex": "M", "percentile": 50})
    cas = population.noload_numbers(noload.inverse_dynamics_along_law(noload.CYCLES_MEN, "A", prm, 4000))
    assert abs(float(r["mean_power_W_A"]) - cas["mean_power_W"]) <= 1e-9 * cas["mean_power_W"]
