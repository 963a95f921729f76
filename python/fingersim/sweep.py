"""Sweeps: many independent FMU runs on dask.distributed, written per task, resumable.

A sweep is a task function and a list of tasks, each a flat dict of
parameters. :func:`run_sweep` runs the tasks

- serially in this process (``scheduler="serial"``),
- on a ``dask.distributed.LocalCluster`` of worker processes started for
  the sweep (the default), or
- on an existing dask cluster (``scheduler="tcp://HOST:PORT"``),

and writes each task's result into the sweep's folder the moment it arrives:

- ``sweep.json``: what the sweep is (the task function and its options, the
  FMUs' SHA-256, every task's id and parameters);
- ``results.csv``: one row per finished task (its id, parameters, scalar
  results and the task's CPU and wall time), appended and flushed per task;
  floats are written round-trip exact;
- ``columns.json``: the type of each result column;
- ``series/<id>.csv``: the time series a task returned, if any (written
  whole, then renamed into place, before its row is appended).

Run again into the same folder, a sweep reads the finished rows back and
computes only the missing tasks, so a killed or interrupted sweep resumes
where it stopped; a folder that holds another sweep is refused
(:class:`SweepMismatchError`), unless ``restart=True``.

The FMUs are sent to the workers once as bytes (a worker may run on another
machine) and extracted once per worker process; tasks run them through
:func:`fingersim.cosim.simulate_cs` (direct FMI calls, inputs on the
communication grid). A task function has the signature
``fn(params, fmus) -> dict``, ``fmus`` mapping each FMU's name to a local
path, and returns scalars by name plus, optionally, ``"series"``: a dict of
equal-length 1-D arrays.

Examples
--------
>>> from fingersim import sweep                               # doctest: +SKIP
>>> from functools import partial                             # doctest: +SKIP
>>> task = partial(sweep.fmu_grid_task, stop_time=2.4, step=1e-3, outputs=["V3"])  # doctest: +SKIP
>>> res = sweep.run_sweep(task, sweep.grid(L2=[0.045, 0.05], alpha0=[1.6, 1.658]), "out",
...                       fmus={"fmu": "fmu/fmi3/UnderactuatedFinger.fmu"})         # doctest: +SKIP
>>> res.rows[0]["V3_final"]                                   # doctest: +SKIP
"""

from __future__ import annotations

import atexit
import contextlib
import csv
import functools
import hashlib
import io
import itertools
import json
import logging
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .progress import bar as progress_bar
from .cosim.single import simulate_cs
from .errors import ComputationError, UserError

__all__ = ["grid", "run_sweep", "session", "fmu_grid_task", "SweepResult", "SweepMismatchError", "SchedulerError",
           "task_id", "parse_values"]

#: columns every results row carries besides the parameters and results
META_COLUMNS = ("task_cpu_s", "task_wall_s", "worker")
_TYPES = {"float": float, "int": int, "str": str, "bool": lambda s: s == "True"}


class SweepMismatchError(UserError):
    """The results folder holds another sweep (other tasks, function or FMUs)."""


class SchedulerError(UserError):
    """The dask scheduler given cannot be reached."""


# ============================================================================ tasks
def grid(**axes):
    """Every combination of the given values (the last axis varies fastest).

    Parameters
    ----------
    **axes : sequence
        ``name=[values]`` per parameter.

    Returns
    -------
    list of dict
    """
    names = list(axes)
    for n, v in axes.items():
        if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
            raise UserError(f"grid axis {n!r} must be a sequence of values, got {v!r}")
    values = [list(axes[n]) for n in names]
    for n, v in zip(names, values):
        if not v:
            raise UserError(f"grid axis {n!r} has no values")
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def parse_values(text):
    """Values of one grid axis from the command line: ``a,b,c`` or ``start:stop:count`` (inclusive).

    Parameters
    ----------
    text : str

    Returns
    -------
    list of float
    """
    try:
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or not (math.isfinite(a) and math.isfinite(b)):
                raise ValueError
            return [float(x) for x in np.linspace(a, b, n)] if n > 1 else [a]
        vals = [float(x) for x in text.split(",") if x.strip()]
        if not vals or not all(math.isfinite(v) for v in vals):
            raise ValueError
        return vals
    except ValueError:
        raise UserError(f"cannot read the values {text!r}: give a,b,c or start:stop:count "
                        "(finite numbers, count >= 1)") from None


def _scalar(v, what):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v)
    if isinstance(v, str):
        return v
    raise UserError(f"{what} must be a number, a bool or a string, got {type(v).__name__}")


def task_id(params):
    """The id of a task: ``params["id"]`` if given, else ``name=value`` pairs joined by ``_``
    (a digest of the parameters when that would be long).

    Parameters
    ----------
    params : dict

    Returns
    -------
    str
    """
    if "id" in params:
        return str(params["id"])
    readable = "_".join(f"{k}={_fmt(v)}" for k, v in params.items())
    if len(readable) <= 80 and all(c.isalnum() or c in "-_.=+" for c in readable):
        return readable
    text = json.dumps(params, sort_keys=True, separators=(",", ":"))
    return "t" + hashlib.sha1(text.encode()).hexdigest()[:16]


def _describe_fn(fn):
    """The task function as JSON-able data (module-level function, possibly partial)."""
    if isinstance(fn, functools.partial):
        inner = _describe_fn(fn.func)
        inner["args"] = [repr(a) for a in fn.args]
        inner["keywords"] = {k: repr(v) for k, v in sorted(fn.keywords.items())}
        return inner
    return {"function": f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"}


def fmu_grid_task(params, fmus, *, stop_time, step, outputs=None, start_values=None, fmu="fmu", series=True):
    """One point of a parameter grid: the FMU run with the point's parameters as start values.

    Parameters
    ----------
    params : dict
        Start values of this task (parameters, inputs, initial states); an
        ``id`` key is not passed to the FMU.
    fmus : dict
        Local paths of the sweep's FMUs (given by :func:`run_sweep`).
    stop_time, step : float
        Experiment (from 0, fixed communication step).
    outputs : sequence of str, optional
        Variables to record (default every output).
    start_values : dict, optional
        Start values common to every task (the task's own take precedence).
    fmu : str
        Which of ``fmus`` to run.
    series : bool
        Return the recorded time series too (written to ``series/<id>.csv``).

    Returns
    -------
    dict
        ``<output>_final``, ``<output>_min``, ``<output>_max`` for every
        recorded variable, and ``series`` if asked.
    """
    sv = dict(start_values or {})
    sv.update({k: v for k, v in params.items() if k != "id"})
    res = simulate_cs(fmus[fmu], stop_time, step, start_values=sv, outputs=outputs)
    out = {}
    for n in res.dtype.names[1:]:
        col = res[n]
        out[f"{n}_final"], out[f"{n}_min"], out[f"{n}_max"] = float(col[-1]), float(col.min()), float(col.max())
    if series:
        out["series"] = {n: res[n] for n in res.dtype.names}
    return out


# ============================================================================ workers
_LOCAL = {}          # FMU digest -> path of its local copy, per process
_LOCAL_DIR = []


def _local_copy(digest, data):
    p = _LOCAL.get(digest)
    if p is None:
        if not _LOCAL_DIR:
            d = tempfile.mkdtemp(prefix="fingersim_sweep_")
            _LOCAL_DIR.append(d)
            atexit.register(shutil.rmtree, d, True)
        p = os.path.join(_LOCAL_DIR[0], digest + ".fmu")
        tmp = p + f".{os.getpid()}.part"
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, p)
        _LOCAL[digest] = p
    return p


def _execute(fn, params, names, digests, *blobs):
    """Run one task where it lands: ``(result, cpu s, wall s, worker)``."""
    paths = {n: _local_copy(d, b) for n, d, b in zip(names, digests, blobs)}
    t0, c0 = time.perf_counter(), time.thread_time()
    res = fn(dict(params), paths)
    cpu, wall = time.thread_time() - c0, time.perf_counter() - t0
    try:
        # deferred: distributed is imported only where tasks run
        from distributed import get_worker
        worker = get_worker().address
    except (ImportError, ValueError):
        worker = "local"
    return res, cpu, wall, worker


def _execute_batch(fn, batch, names, digests, *blobs):
    """Run several tasks in one dask task: ``(finished, failure)``.

    ``finished`` lists ``(id, (result, cpu s, wall s, worker))`` of the tasks
    that completed, in order; ``failure`` is None or ``(id, text)`` of the
    first that raised (the rest of the batch is not run).
    """
    done = []
    for tid, params in batch:
        try:
            done.append((tid, _execute(fn, params, names, digests, *blobs)))
        except Exception as e:
            return done, (tid, f"{type(e).__name__}: {e}")
    return done, None


#: a cluster sweep sends about this many batches of tasks to each worker (see ``batch`` of run_sweep)
BATCHES_PER_WORKER = 8


# ============================================================================ the folder
def _fmt(v):
    if isinstance(v, bool):
        return "True" if v else "False"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _type_name(v):
    return "bool" if isinstance(v, bool) else "int" if isinstance(v, int) else \
        "float" if isinstance(v, float) else "str"


class _Store:
    """The sweep's folder: manifest, results rows, series files."""

    def __init__(self, out, manifest, restart):
        self.out = Path(out)
        self.series_dir = self.out / "series"
        self.results = self.out / "results.csv"
        self.columns_file = self.out / "columns.json"
        self.out.mkdir(parents=True, exist_ok=True)
        mf = self.out / "sweep.json"
        if restart:
            for p in (self.results, self.columns_file, mf):
                if p.exists():
                    p.unlink()
            shutil.rmtree(self.series_dir, ignore_errors=True)
        if mf.exists():
            try:
                old = json.loads(mf.read_text())
            except ValueError:
                old = None
            if old != manifest:
                raise SweepMismatchError(
                    f"{self.out} holds another sweep (its sweep.json differs: other tasks, task function "
                    "or FMUs); give another output folder, or restart to discard it")
        else:
            tmp = mf.with_suffix(".json.part")
            tmp.write_text(json.dumps(manifest, indent=1))
            os.replace(tmp, mf)
        self.params = {t["id"]: t["params"] for t in manifest["tasks"]}
        self.param_names = list(dict.fromkeys(k for t in manifest["tasks"] for k in t["params"] if k != "id"))
        self.columns = None          # [(name, type)] of the result columns
        self.done = {}
        self._read()

    def _read(self):
        if not (self.results.exists() and self.columns_file.exists()):
            if self.results.exists():
                self.results.unlink()
            return
        self.columns = [tuple(c) for c in json.loads(self.columns_file.read_text())]
        raw = self.results.read_bytes()
        good = raw.rfind(b"\n") + 1        # a row cut by a kill has no line end: dropped
        text = raw[:good].decode()
        lines = list(csv.reader(io.StringIO(text)))
        header = self._header()
        if not lines or lines[0] != header:
            raise SweepMismatchError(f"{self.results} does not have the header of this sweep; "
                                     "restart to discard it")
        for row in lines[1:]:
            if len(row) != len(header) or row[0] not in self.params:
                raise SweepMismatchError(f"{self.results} has a row that is not of this sweep: {row[:3]}...")
            self.done[row[0]] = self._parse(row)
        if good != len(raw):
            with open(self.results, "r+b") as fh:
                fh.truncate(good)

    def _header(self):
        return ["task"] + self.param_names + [n for n, _ in self.columns] + list(META_COLUMNS)

    def _parse(self, row):
        tid = row[0]
        d = {"task": tid}
        d.update(self.params[tid])
        k = 1 + len(self.param_names)
        for (n, typ), s in zip(self.columns, row[k:]):
            d[n] = _TYPES[typ](s)
        cpu, wall, worker = row[k + len(self.columns):]
        d.update(task_cpu_s=float(cpu), task_wall_s=float(wall), worker=worker)
        return d

    def series_path(self, tid):
        safe = "".join(c if c.isalnum() or c in "-_.=+" else "_" for c in tid)
        if safe != tid or len(safe) > 100:
            safe = "t" + hashlib.sha1(tid.encode()).hexdigest()[:16]
        return self.series_dir / f"{safe}.csv"

    def add(self, tid, result, cpu, wall, worker):
        if not isinstance(result, dict):
            raise ComputationError(f"task {tid}: the task function returned {type(result).__name__}, not a dict")
        result = dict(result)
        series = result.pop("series", None)
        scalars = {k: _scalar(v, f"result {k!r} of task {tid}") for k, v in result.items()}
        if self.columns is None:
            clash = set(scalars) & (set(self.param_names) | set(META_COLUMNS) | {"task"})
            if clash:
                raise ComputationError(f"result names {sorted(clash)} clash with parameter or meta columns")
            self.columns = [(k, _type_name(v)) for k, v in scalars.items()]
            tmp = self.columns_file.with_suffix(".json.part")
            tmp.write_text(json.dumps(self.columns))
            os.replace(tmp, self.columns_file)
            with open(self.results, "w", newline="") as fh:
                csv.writer(fh).writerow(self._header())
        names = [n for n, _ in self.columns]
        if list(scalars) != names:
            raise ComputationError(f"task {tid} returned the results {list(scalars)}, the sweep's first "
                                   f"task {names}: every task must return the same names")
        if series is not None:
            self._write_series(tid, series)
        row = [tid] + [_fmt(_scalar(self.params[tid].get(p, ""), p)) for p in self.param_names] \
            + [_fmt(scalars[n]) for n in names] + [repr(float(cpu)), repr(float(wall)), str(worker)]
        buf = io.StringIO()
        csv.writer(buf).writerow(row)
        with open(self.results, "a", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())
        self.done[tid] = self._parse(next(csv.reader(io.StringIO(buf.getvalue()))))

    def _write_series(self, tid, series):
        names = list(series)
        cols = [np.asarray(series[n], dtype=np.float64) for n in names]
        if not cols or any(c.ndim != 1 or len(c) != len(cols[0]) for c in cols):
            raise ComputationError(f"task {tid}: 'series' must map names to 1-D arrays of one length")
        self.series_dir.mkdir(exist_ok=True)
        p = self.series_path(tid)
        tmp = p.with_suffix(".csv.part")
        with open(tmp, "w") as fh:
            fh.write(",".join(names) + "\n")
            np.savetxt(fh, np.column_stack(cols), fmt="%.17g", delimiter=",")
        os.replace(tmp, p)


# ============================================================================ result
class SweepResult:
    """What :func:`run_sweep` returns: the rows (task order) and where they are."""

    def __init__(self, store, ids, computed, wall_s, scheduler, workers):
        self.out_dir = store.out
        self.ids = list(ids)
        #: one dict per task in task order: ``task``, the parameters, the results,
        #: ``task_cpu_s``, ``task_wall_s``, ``worker``
        self.rows = [store.done[i] for i in ids]
        #: tasks computed by this call, and reused from the folder
        self.computed = computed
        self.reused = len(ids) - computed
        #: wall time of this call (s), the scheduler and number of workers used
        self.wall_s = wall_s
        self.scheduler = scheduler
        self.workers = workers
        self._store = store

    def series(self, task):
        """The time series of a task (by id or index) as a structured array.

        Parameters
        ----------
        task : str or int

        Returns
        -------
        numpy.ndarray
        """
        tid = self.ids[task] if isinstance(task, int) else task
        p = self._store.series_path(tid)
        if not p.exists():
            raise UserError(f"task {tid} has no series in {self.out_dir}")
        with open(p) as fh:
            names = fh.readline().strip().split(",")
        data = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
        out = np.zeros(len(data), dtype=[(n, np.float64) for n in names])
        for j, n in enumerate(names):
            out[n] = data[:, j]
        return out

    def column(self, name):
        """One column over the tasks (task order).

        Parameters
        ----------
        name : str
            A parameter, result or meta column.

        Returns
        -------
        numpy.ndarray
        """
        return np.array([r[name] for r in self.rows])


# ============================================================================ running
def _client(scheduler, workers):
    """``(client, cluster or None, workers, owned)`` for ``scheduler`` (None: a new LocalCluster)."""
    # deferred: importing distributed takes a while; a serial sweep and the CLI do not need it
    from distributed import Client, LocalCluster
    if isinstance(scheduler, Client):
        return scheduler, None, len(scheduler.scheduler_info().get("workers", {})), False
    if scheduler is None or scheduler == "local":
        n = int(workers or os.cpu_count() or 1)
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        return Client(cluster), cluster, n, True
    if not isinstance(scheduler, str) or not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://")):
        raise SchedulerError(f"scheduler {scheduler!r}: give 'serial', 'local' or a dask scheduler address "
                             "such as tcp://127.0.0.1:8786")
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise SchedulerError(f"cannot reach the dask scheduler at {scheduler}: {e}") from None
    n = len(client.scheduler_info().get("workers", {}))
    return client, None, n, True


@contextlib.contextmanager
def session(scheduler=None, workers=None):
    """One dask client (and LocalCluster) for several :func:`run_sweep` calls.

    Parameters
    ----------
    scheduler : str, optional
        As :func:`run_sweep`; ``"serial"`` is passed through unchanged.
    workers : int, optional

    Yields
    ------
    str or distributed.Client
        What to give :func:`run_sweep` as ``scheduler``.
    """
    if scheduler == "serial":
        yield "serial"
        return
    client, cluster, _, owned = _client(scheduler, workers)
    try:
        yield client
    finally:
        if owned:
            client.close()
            if cluster is not None:
                cluster.close()


def run_sweep(fn, tasks, out_dir, *, fmus=None, scheduler=None, workers=None, progress=None,
              restart=False, batch=None):
    """Run the tasks, writing each result as it finishes; reuse what the folder holds.

    Parameters
    ----------
    fn : callable
        ``fn(params, fmus) -> dict`` (module-level, or a ``functools.partial``
        of one, so that workers can import it).
    tasks : sequence of dict
        Flat parameters (numbers, bools, strings) of each task; ids from
        :func:`task_id` (unique).
    out_dir : str or path-like
        The sweep's folder (created).
    fmus : dict, optional
        ``{name: path of an .fmu}`` the tasks run; sent to the workers.
    scheduler : str or distributed.Client, optional
        ``"serial"`` (this process), None or ``"local"`` (a new LocalCluster,
        one single-threaded worker process per CPU or ``workers``), the
        address of a running dask scheduler (``tcp://HOST:PORT``), or a client
        (see :func:`session`).
    workers : int, optional
        Worker processes of the LocalCluster.
    progress : bool, optional
        Show a progress bar (default: only when stderr is a terminal).
    restart : bool
        Discard what the folder holds instead of resuming.
    batch : int, optional
        Tasks per dask task on a cluster (each one's result is still written
        as its batch returns). Default: the pending tasks over
        ``BATCHES_PER_WORKER`` times the workers, at least 1; short tasks then
        do not pay the scheduler's cost per task (about 15 ms of CPU per dask
        task on a LocalCluster of this machine).

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepMismatchError, SchedulerError, ComputationError
    """
    t_start = time.perf_counter()
    if batch is not None and (not isinstance(batch, int) or isinstance(batch, bool) or batch < 1):
        raise UserError(f"batch must be a whole number of tasks >= 1, not {batch!r}")
    tasks = [{k: _scalar(v, f"parameter {k!r}") for k, v in dict(t).items()} for t in tasks]
    if not tasks:
        raise UserError("the sweep has no tasks")
    ids = [task_id(t) for t in tasks]
    dup = next((i for i, n in enumerate(ids) if n in ids[:i]), None)
    if dup is not None:
        raise UserError(f"task {ids[dup]!r} appears twice in the sweep")
    blobs, digests = {}, {}
    for name, path in (fmus or {}).items():
        try:
            blobs[name] = Path(path).read_bytes()
        except OSError as e:
            raise UserError(f"cannot read the FMU {name!r} at {path}: {e.strerror}") from None
        digests[name] = hashlib.sha256(blobs[name]).hexdigest()
    manifest = {"task_function": _describe_fn(fn), "fmus": digests,
                "tasks": [{"id": i, "params": t} for i, t in zip(ids, tasks)]}
    store = _Store(out_dir, manifest, restart)
    pending = [(i, t) for i, t in zip(ids, tasks) if i not in store.done]
    names = list(blobs)
    dig = [digests[n] for n in names]
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        bar = progress_bar(total=len(ids), initial=len(ids) - len(pending), desc="sweep", unit="task")
    used = "serial" if scheduler == "serial" else scheduler if isinstance(scheduler, str) else \
        "local" if scheduler is None else "client"
    nworkers = 1
    try:
        if scheduler == "serial":
            for tid, params in pending:
                try:
                    out = _execute(fn, params, names, dig, *[blobs[n] for n in names])
                except Exception as e:
                    raise ComputationError(f"task {tid} failed: {type(e).__name__}: {e}") from e
                store.add(tid, *out)
                if bar is not None:
                    bar.update(1)
        elif pending:
            nworkers = _run_distributed(fn, pending, names, dig, blobs, store, scheduler, workers, bar, batch)
    finally:
        if bar is not None:
            bar.close()
    return SweepResult(store, ids, len(pending), time.perf_counter() - t_start, used, nworkers)


def _run_distributed(fn, pending, names, dig, blobs, store, scheduler, workers, bar, batch):
    # deferred: see _client
    from distributed import as_completed
    client, cluster, n, owned = _client(scheduler, workers)
    try:
        size = batch or max(1, len(pending) // (BATCHES_PER_WORKER * max(n, 1)))
        shipped = [client.scatter(blobs[nm], broadcast=True) for nm in names]
        futures = {}
        for k in range(0, len(pending), size):
            part = pending[k:k + size]
            futures[client.submit(_execute_batch, fn, part, names, dig, *shipped, pure=False)] = part
        for fut in as_completed(list(futures)):
            try:
                done, failure = fut.result()
            except Exception as e:
                for other in futures:
                    other.cancel()
                raise ComputationError(f"task {futures[fut][0][0]} failed: {type(e).__name__}: {e}") from e
            for tid, out in done:
                store.add(tid, *out)
                if bar is not None:
                    bar.update(1)
            if failure is not None:
                for other in futures:
                    other.cancel()
                raise ComputationError(f"task {failure[0]} failed: {failure[1]}")
    finally:
        if owned:
            client.close()
            if cluster is not None:
                cluster.close()
    return n
