"""Co-simulation master: FMUs and Python blocks connected by variable name.

A :class:`System` holds Co-Simulation FMUs (FMI 2.0 or 3.0, driven through
fmpy's low-level ``FMU2Slave`` / ``FMU3Slave`` classes) and Python blocks,
connected output to input by name (``"Instance.variable"``). :meth:`System.run`
advances them with a fixed communication step ``h``:

1. at each communication point ``t_k = start + k h`` the outputs are
   propagated to the connected inputs in an order that respects direct
   feedthrough (taken from each FMU's ``<ModelStructure><Outputs>``
   dependencies and from each block's ``feedthrough`` flag), so a chain
   ``A.y -> B.u`` (B feedthrough) ``B.y -> C.u`` hands C the value B computes
   from ``A.y(t_k)`` at the same point: there is no spurious delay;
2. every connected signal (both ends) and every requested extra variable is
   recorded at ``t_k``;
3. all FMUs step from ``t_k`` to ``t_k + h`` and every block's ``step`` is
   called (Jacobi: all inputs are set before any component steps). Inputs are
   held constant over the step.

A cycle of feedthrough connections (an algebraic loop) is an error naming the
cycle, unless one of its connections is marked ``delay=True``: that input then
receives the source value of the previous communication point (at the start
time, the input's start value).

:meth:`System.to_ssp` writes the same FMU-only system as an SSP 1.0 archive
that ``fmpy.ssp.simulation.simulate_ssp`` runs; :func:`run_ssp` runs it with
the archive's start values and experiment. fmpy's SSP simulator (0.3.x) uses
a simpler scheme than this master; the differences are listed in
:func:`run_ssp` together with the exact correspondence of the two results.

Examples
--------
>>> sys = System()                                            # doctest: +SKIP
>>> sys.add_fmu("finger", "fmu/fmi2/UnderactuatedFinger.fmu")  # doctest: +SKIP
>>> sys.add_block("rate", lambda t, u: {"w": -0.4}, outputs=["w"])  # doctest: +SKIP
>>> sys.connect("rate.w", "finger.omega")                     # doctest: +SKIP
>>> res = sys.run(2.4, 1e-3, record=["finger.X3"])            # doctest: +SKIP
>>> res["finger.X3"][-1]                                      # doctest: +SKIP
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
import weakref
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np
from fmpy import extract, read_model_description

from ..fmi import Instance
from ..progress import bar as progress_bar
from ..results import write_csv as _write_csv
from .base import (AlgebraicLoopError, BlockError, CosimError, ExperimentError, InvalidConnectionError,
                   NonFiniteError, UnknownComponentError, UnknownVariableError, _finite, _listing, _split)
from .ssp import write_ssp

__all__ = ["System", "write_csv"]

_PROGRESS_MIN_STEPS = 1000


# ============================================================================ components
class _FMU:
    """One Co-Simulation FMU of a system (description only; instances live in a run)."""

    kind = "FMU"

    def __init__(self, name, path, start_values):
        self.name = name
        self.path = os.fspath(path)
        if not (os.path.isfile(self.path) or os.path.isfile(os.path.join(self.path, "modelDescription.xml"))):
            raise CosimError(f"{name}: no FMU at {self.path}")
        try:
            md = read_model_description(self.path, validate=False)
        except Exception as e:  # fmpy raises plain Exception / lxml / zipfile errors
            raise CosimError(f"{name}: cannot read the modelDescription of {self.path}: {e}") from None
        if md.coSimulation is None:
            raise CosimError(f"{name}: {self.path} has no Co-Simulation interface "
                             "(this master drives Co-Simulation FMUs only)")
        self.md = md
        self.version = int(md.fmiVersion.split(".")[0])
        if self.version not in (2, 3):
            raise CosimError(f"{name}: FMI {md.fmiVersion} is not supported (FMI 2.0 and 3.0 are)")
        self.model = md.modelName
        self.real_type = "Real" if self.version == 2 else "Float64"
        self.vars = {v.name: v for v in md.modelVariables}
        self.inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        # direct feedthrough: output -> the inputs it depends on
        all_inputs = set(self.inputs)
        self.feedthrough = {o: set(all_inputs) for o in self.outputs}   # default: depends on all
        for u in md.outputs:
            if u.dependencies is not None:
                self.feedthrough[u.variable.name] = {d.name for d in u.dependencies
                                                     if d.causality == "input"}
        self.start_values = self._checked_start_values(start_values)
        # loaded FMU libraries without an instance, reused by the next run (fmpy's loading
        # inspects every FMI function: it costs more than a short run); unloaded with the FMU
        self._pool = []
        self._unload = weakref.finalize(self, _unload_libraries, self._pool)
        if os.path.isdir(self.path):       # an extracted FMU is used in place
            self.unzipdir = self.path
        else:
            self.tmp = tempfile.mkdtemp(prefix=f"fingersim_cosim_{name}_")
            self._cleanup = weakref.finalize(self, shutil.rmtree, self.tmp, True)
            self.unzipdir = extract(self.path, self.tmp)

    def _checked_start_values(self, start_values):
        out = {}
        for k, v in (start_values or {}).items():
            var = self.variable(k)
            if (var.causality not in ("parameter", "input") and var.initial != "exact") \
                    or var.variability == "constant":
                raise UnknownVariableError(
                    f"{self.name}: cannot set a start value for {k!r} (causality {var.causality}, "
                    f"variability {var.variability}, initial {var.initial}); start values go to "
                    "parameters, inputs and variables with initial=\"exact\" (the states)")
            out[k] = _finite(v, f"start value of {self.name}.{k}")
        return out

    def with_start_values(self, start_values):
        """The same FMU (description and extracted files shared) with other start values."""
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other._origin = self             # keeps the extracted files alive
        other.start_values = other._checked_start_values(start_values)
        return other

    # ---------------------------------------------------------------- names
    def describe(self):
        return f"{self.name} ({self.model})" if self.model != self.name else self.name


    def variable(self, var):
        v = self.vars.get(var)
        if v is None:
            raise UnknownVariableError(f"no variable {var!r} in {self.describe()}; "
                                       f"outputs: {_listing(self.outputs)}; "
                                       f"inputs: {_listing(self.inputs)}")
        if v.type != self.real_type:
            raise UnknownVariableError(f"{self.name}.{var} is of type {v.type}; this master "
                                       f"connects and records {self.real_type} variables only")
        return v

    def check_port(self, var, role):
        """``role`` is 'output' or 'input'; raise a clear error if ``var`` is not one."""
        v = self.vars.get(var)
        ports = self.outputs if role == "output" else self.inputs
        if v is None:
            raise UnknownVariableError(f"no {role} {var!r} in {self.describe()}; "
                                       f"its {role}s: {_listing(ports)}")
        if v.causality != role:
            hint = ("a connection starts at an output" if role == "output"
                    else "a connection ends at an input")
            raise InvalidConnectionError(
                f"{self.name}.{var} is {'an' if v.causality[0] in 'aeiou' else 'a'} {v.causality}: "
                f"{hint} ({role}s of {self.name}: {_listing(ports)})")
        self.variable(var)  # type check

    def start_of(self, var):
        if var in self.start_values:
            return self.start_values[var]
        s = self.vars[var].start
        try:
            return float(s) if s is not None else 0.0
        except (TypeError, ValueError):
            return 0.0


def _unload_libraries(pool):
    while pool:
        try:
            pool.pop().freeLibrary()
        except OSError:
            pass


class _Block:
    """A Python block: ``fn(t, inputs) -> outputs`` (``fn(t)`` without feedthrough)."""

    kind = "block"

    def __init__(self, name, fn, inputs, outputs, feedthrough, step, start_values):
        if not callable(fn):
            raise BlockError(f"block {name}: fn must be callable")
        if step is not None and not callable(step):
            raise BlockError(f"block {name}: step must be callable or None")
        self.name = name
        self.fn = fn
        self.step = step
        self.inputs = [str(n) for n in (inputs or [])]
        self.outputs = [str(n) for n in (outputs or [])]
        for group in (self.inputs, self.outputs):
            if len(set(group)) != len(group):
                raise BlockError(f"block {name}: duplicate port names in {group}")
        both = set(self.inputs) & set(self.outputs)
        if both:
            raise BlockError(f"block {name}: {sorted(both)} named both input and output")
        self.feedthrough_flag = bool(feedthrough)
        self.feedthrough = {o: (set(self.inputs) if feedthrough else set()) for o in self.outputs}
        self.start_values = {}
        for k, v in (start_values or {}).items():
            if k not in self.inputs:
                raise UnknownVariableError(f"block {name} has no input {k!r} "
                                           f"(inputs: {_listing(self.inputs)})")
            self.start_values[k] = _finite(v, f"start value of {name}.{k}")

    def describe(self):
        return f"block {self.name}"

    def check_port(self, var, role):
        ports = self.outputs if role == "output" else self.inputs
        if var in ports:
            return
        other = "input" if role == "output" else "output"
        if var in (self.inputs if role == "output" else self.outputs):
            hint = ("a connection starts at an output" if role == "output"
                    else "a connection ends at an input")
            raise InvalidConnectionError(f"{self.name}.{var} is an {other}: {hint} "
                                         f"({role}s of block {self.name}: {_listing(ports)})")
        raise UnknownVariableError(f"no {role} {var!r} in block {self.name} "
                                   f"({role}s: {_listing(ports)})")

    def variable(self, var):
        if var not in self.inputs and var not in self.outputs:
            raise UnknownVariableError(f"no port {var!r} in block {self.name} "
                                       f"(inputs: {_listing(self.inputs)}; "
                                       f"outputs: {_listing(self.outputs)})")
        return var

    def convert(self, y, t):
        """Turn what ``fn`` returned into a list of floats in ``self.outputs`` order."""
        n = len(self.outputs)
        if isinstance(y, dict):
            try:
                vals = [y[o] for o in self.outputs]
            except KeyError as e:
                raise BlockError(f"block {self.name} returned no value for output {e.args[0]!r} "
                                 f"at t = {t:g} (outputs: {_listing(self.outputs)})") from None
        elif n == 1 and np.ndim(y) == 0:
            vals = [y]
        else:
            try:
                vals = list(y)
            except TypeError:
                raise BlockError(f"block {self.name} returned {type(y).__name__} at t = {t:g}; "
                                 "expected a dict by output name, a sequence, or a number for "
                                 "a single output") from None
            if len(vals) != n:
                raise BlockError(f"block {self.name} returned {len(vals)} values at t = {t:g}, "
                                 f"expected {n} ({_listing(self.outputs)})")
        try:
            return [float(v) for v in vals]
        except (TypeError, ValueError):
            raise BlockError(f"block {self.name} returned a non-numeric output at t = {t:g}: "
                             f"{vals!r}") from None


# ============================================================================ the system
class System:
    """A co-simulation of FMUs and Python blocks connected by variable name.

    Examples
    --------
    See the module docstring.
    """

    def __init__(self) -> None:
        self._comps = {}
        self._conns = []          # (src "I.v", dst "I.v", delay)
        self._dst = {}            # dst -> src

    # ------------------------------------------------------------ building
    def _new_name(self, name):
        if not isinstance(name, str) or not name or "." in name or name == "time" \
                or not name.isprintable() or name != name.strip():
            raise CosimError(f"instance name {name!r} must be a non-empty string without dots "
                             "or surrounding spaces, and not 'time'")
        if name in self._comps:
            raise CosimError(f"there is already an instance named {name!r}")

    def add_fmu(self, name: str, path: str | os.PathLike, start_values: dict | None = None,
                fmi_type: str = "CoSimulation") -> System:
        """Add a Co-Simulation FMU (FMI 2.0 or 3.0, detected from its modelDescription).

        Parameters
        ----------
        name : str
            Instance name (no dots); variables are then addressed as ``"name.var"``.
        path : str or path-like
            The ``.fmu`` file.
        start_values : dict, optional
            ``{variable: value}`` for parameters, inputs and ``initial="exact"``
            variables (the initial states), set before initialization.
        fmi_type : {'CoSimulation'}
            Only Co-Simulation is supported; the FMU integrates its own states.

        Returns
        -------
        System
            ``self``, so calls can be chained.
        """
        if fmi_type != "CoSimulation":
            raise CosimError(f"fmi_type {fmi_type!r} is not supported: this master drives "
                             "Co-Simulation FMUs only ('CoSimulation')")
        self._new_name(name)
        self._comps[name] = _FMU(name, path, start_values)
        return self

    def add_block(self, name: str, fn: Callable, inputs: Sequence[str] = (), outputs: Sequence[str] = (),
                  feedthrough: bool = True, step: Callable | None = None, start_values: dict | None = None) -> System:
        """Add a Python block, evaluated once per communication point.

        Parameters
        ----------
        name : str
            Instance name (no dots).
        fn : callable
            With ``feedthrough=True``: ``fn(t, inputs) -> outputs`` where ``inputs``
            is a dict ``{input name: float}`` at ``t``. With ``feedthrough=False``:
            ``fn(t) -> outputs`` (outputs from time and the block's own state
            only; this is what lets a block close a loop around a feedthrough
            FMU output). ``outputs`` is a dict by output name, a sequence in
            ``outputs`` order, or a number when there is one output.
        inputs, outputs : sequence of str
            Port names.
        feedthrough : bool
            Whether the outputs depend on the inputs at the same instant.
        step : callable, optional
            ``step(t, h, inputs)``, called after the communication point ``t``
            has been recorded, when the FMUs step from ``t`` to ``t + h``;
            ``inputs`` are the values the block received at ``t``. Use it to
            advance a discrete state (e.g. a controller's integrator).
        start_values : dict, optional
            Values of unconnected inputs, and of delayed inputs at the start
            time (otherwise 0).

        Returns
        -------
        System
        """
        self._new_name(name)
        self._comps[name] = _Block(name, fn, inputs, outputs, feedthrough, step, start_values)
        return self

    def add_hold(self, name: str, period: float, start_time: float = 0.0, value: float = 0.0) -> System:
        """Add a zero-order hold: a block with input ``u`` and output ``y``.

        At the sample instants ``start_time + k period`` the output takes the
        input's value and holds it until the next instant (``value`` before the
        first one): the digital-to-analogue converter of a sampled controller
        when the communication step is a fraction of its sample period (the
        controller FMU's own output changes right after its sample instant,
        one communication step later). With a step equal to the period it is
        a pass-through.

        Parameters
        ----------
        name : str
            Instance name.
        period : float
            Sample period in s (> 0).
        start_time : float
            The first sample instant.
        value : float
            Output before the first sample instant.

        Returns
        -------
        System
        """
        period = _finite(period, "period")
        if period <= 0:
            raise ExperimentError(f"the sample period of {name} must be > 0, got {period:g}")
        t0 = _finite(start_time, "start_time")
        held = {"y": float(value)}

        def hold(t, u):
            k = round((t - t0) / period)
            if k >= 0 and abs(t - t0 - k * period) <= 1e-9 * period * max(1, k):
                held["y"] = u["u"]
            return {"y": held["y"]}
        return self.add_block(name, hold, inputs=["u"], outputs=["y"])

    def _comp(self, inst, full):
        c = self._comps.get(inst)
        if c is None:
            raise UnknownComponentError(f"no instance {inst!r} (in {full!r}); instances: "
                                        f"{_listing(self._comps)}")
        return c

    def connect(self, src: str, dst: str, delay: bool = False) -> System:
        """Connect an output to an input: ``connect('finger.V3', 'ctrl.measurement')``.

        Parameters
        ----------
        src : str
            ``"Instance.output"``.
        dst : str
            ``"Instance.input"``; an input takes at most one connection.
        delay : bool
            Feed ``dst`` with the value ``src`` had at the previous
            communication point (one step of delay; at the start time the
            input's start value). Use it to break an algebraic loop.

        Returns
        -------
        System
        """
        si, sv = _split(src)
        di, dv = _split(dst)
        self._comp(si, src).check_port(sv, "output")
        self._comp(di, dst).check_port(dv, "input")
        if dst in self._dst:
            raise InvalidConnectionError(f"{dst} is already connected (from {self._dst[dst]}); "
                                         "an input takes one connection")
        self._dst[dst] = src
        self._conns.append((src, dst, bool(delay)))
        return self

    @property
    def connections(self) -> list[tuple[str, str, bool]]:
        """The connections as ``(src, dst, delay)`` tuples, in the order they were made."""
        return list(self._conns)

    # ------------------------------------------------------------ ordering
    def _graph(self):
        """Nodes (ports in the propagation) and feedthrough/connection edges."""
        nodes, edges = set(), {}

        def add(n):
            nodes.add(n)
            edges.setdefault(n, set())

        for name, c in self._comps.items():
            if c.kind == "block":
                for p in c.inputs + c.outputs:
                    add(f"{name}.{p}")
        for src, dst, delay in self._conns:
            add(src)
            add(dst)
            if not delay:
                edges[src].add(dst)
        # feedthrough edges inside each component, between ports in the graph
        for name, c in self._comps.items():
            for o, deps in c.feedthrough.items():
                on = f"{name}.{o}"
                if on not in nodes:
                    continue
                for i in deps:
                    inn = f"{name}.{i}"
                    if inn in nodes:
                        edges[inn].add(on)
        return nodes, edges

    def _levels(self):
        """Longest-path level of every port; raise AlgebraicLoopError on a cycle."""
        nodes, edges = self._graph()
        indeg = {n: 0 for n in nodes}
        for n in nodes:
            for m in edges[n]:
                indeg[m] += 1
        level = {n: 0 for n in nodes}
        ready = deque(sorted(n for n in nodes if indeg[n] == 0))
        done = 0
        while ready:
            n = ready.popleft()
            done += 1
            for m in sorted(edges[n]):
                level[m] = max(level[m], level[n] + 1)
                indeg[m] -= 1
                if indeg[m] == 0:
                    ready.append(m)
        if done < len(nodes):
            cycle = self._find_cycle({n for n in nodes if indeg[n] > 0}, edges)
            raise AlgebraicLoopError(
                "algebraic loop (a cycle of direct feedthrough): " + " -> ".join(cycle)
                + "; break it with connect(..., delay=True) on one of its connections, or make a "
                  "block non-feedthrough")
        return level

    @staticmethod
    def _find_cycle(rest, edges):
        start = min(rest)
        path, index = [], {}
        n = start
        while n not in index:           # every node left has a successor that is left
            index[n] = len(path)
            path.append(n)
            n = min(m for m in edges[n] if m in rest)
        cyc = path[index[n]:] + [n]
        return cyc

    def evaluation_order(self) -> list[list[str]]:
        """The propagation order at each communication point, as a list of levels.

        Returns
        -------
        list of list of str
            Level ``L`` holds the ports whose values are final once levels
            ``< L`` are done (outputs are read, inputs are set).
        """
        level = self._levels()
        out = [[] for _ in range(max(level.values(), default=-1) + 1)]
        for n, L in level.items():
            out[L].append(n)
        return [sorted(x) for x in out]

    # ------------------------------------------------------------ running
    def _check_record(self, record):
        names = []
        for r in record or ():
            i, v = _split(r)
            self._comp(i, r).variable(v)
            if r not in names:
                names.append(r)
        return names

    def run(self, stop_time: float, step: float, start_time: float = 0.0, record: Sequence[str] | None = None,
            progress: bool = True) -> np.ndarray:
        """Run the co-simulation with a fixed communication step.

        Parameters
        ----------
        stop_time : float
        step : float
            Communication step ``h`` > 0; ``stop_time - start_time`` must be a
            whole number of steps (to 1e-9 relative).
        start_time : float
        record : sequence of str, optional
            Extra ``"Instance.variable"`` names to record (any Real/Float64
            variable of an FMU, any port of a block); every connected signal
            (both ends of each connection) and every block port is recorded anyway.
        progress : bool
            Show a progress bar for runs of more than 1000 steps (only when stderr is a terminal).

        Returns
        -------
        numpy.ndarray
            Structured array with ``time`` and one float field per recorded
            ``"Instance.variable"``, one row per communication point
            (``start_time`` to ``stop_time`` inclusive).

        Raises
        ------
        ExperimentError, AlgebraicLoopError, BlockError, NonFiniteError, FMUError
        """
        start = _finite(start_time, "start_time")
        stop = _finite(stop_time, "stop_time")
        h = _finite(step, "step")
        if h <= 0:
            raise ExperimentError(f"the communication step must be > 0, got {h:g}")
        if stop <= start:
            raise ExperimentError(f"stop_time ({stop:g}) must be greater than start_time ({start:g})")
        nsteps = int(round((stop - start) / h))
        if nsteps < 1 or abs(nsteps * h - (stop - start)) > 1e-9 * max(1.0, abs(stop - start)):
            raise ExperimentError(f"stop_time - start_time = {stop - start:g} is not a whole number "
                                  f"of communication steps h = {h:g}")
        if not self._comps:
            raise CosimError("the system is empty: add FMUs or blocks first")
        extra = self._check_record(record)
        level = self._levels()
        for name, c in self._comps.items():
            if c.kind == "block":
                for i in c.inputs:
                    if f"{name}.{i}" not in self._dst and i not in c.start_values:
                        raise BlockError(f"block {name}: input {i!r} is neither connected nor "
                                         "given a start value")
        plan = _Plan(self, level, extra)
        try:
            plan.open(start, stop)
            return plan.loop(start, h, nsteps, progress)
        finally:
            plan.close()

    # ------------------------------------------------------------ SSP export
    def to_ssp(self, path: str | os.PathLike, stop_time: float | None = None, step: float | None = None,
               start_time: float = 0.0, record: Sequence[str] | None = None, name: str = "System"):
        """Write the system as an SSP 1.0 archive: see :func:`fingersim.cosim.ssp.write_ssp`."""
        return write_ssp(self, path, stop_time, step, start_time, record, name)

# ============================================================================ execution plan
class _Plan:
    """The compiled propagation of one run: direct FMI calls on preallocated buffers.

    Every port of the graph (and every extra record) owns one slot of a float64
    array ``sig``; the slots of one FMU get (or set) are contiguous, so the FMU
    writes its outputs straight into ``sig`` (reads its inputs from it) through
    its own C function, called with prebuilt arguments. A communication point is
    then a short list of calls (gets, copies into the input slots, sets, block
    evaluations), a finiteness check, one copy of the recorded slots into the
    preallocated result, and the doSteps: the same FMI calls in the same order
    with the same values as a hand-written ctypes loop over the same FMUs.
    """

    def __init__(self, system, level, extra):
        self.sys = system
        self.level = level
        self.extra = extra
        self.insts = {}

    def open(self, start, stop):
        sysm = self.sys
        comps = sysm._comps
        for name, c in comps.items():
            if c.kind == "FMU":
                self.insts[name] = Instance(c.path, "CS", c.name, unzipdir=c.unzipdir, model_description=c.md,
                                           pool=c._pool)
        for name, inst in self.insts.items():
            inst.initialize(start, stop, start_values=comps[name].start_values)

        ports = sorted(self.level, key=lambda n: (self.level[n], n))
        extra_new = [r for r in self.extra if r not in self.level]
        src_of = {d: s for s, d, dl in sysm._conns if not dl}     # input port -> source port
        delayed = [(s, d) for s, d, dl in sysm._conns if dl]

        # the actions of a communication point, in propagation order, each a list of
        # ports; slots are assigned in this order so that each FMU call is contiguous
        groups = []                        # (kind, component, [ports])
        nlev = max(self.level.values(), default=-1) + 1
        for L in range(nlev):
            by_comp = {}
            for n in ports:
                if self.level[n] == L:
                    by_comp.setdefault(_split(n)[0], []).append(n)
            for cname, ns in by_comp.items():
                c = comps[cname]
                outs = [n for n in ns if _split(n)[1] in c.outputs]
                ins = [n for n in ns if _split(n)[1] in c.inputs and n in sysm._dst]
                if c.kind == "FMU":
                    if outs:
                        groups.append(("get", cname, outs))
                    if ins:
                        groups.append(("set", cname, ins))
                else:
                    if ins:
                        groups.append(("copy", cname, ins))
                    if outs:
                        groups.append(("eval", cname, outs))
        for name, c in comps.items():   # a block whose outputs are all unconnected still runs
            if c.kind == "block" and not c.outputs:
                groups.append(("eval", name, []))
        by_comp = {}                    # extra records of FMUs (values after the propagation)
        for r in extra_new:
            by_comp.setdefault(_split(r)[0], []).append(r)
        for cname, ns in by_comp.items():
            groups.append(("get", cname, ns))

        slot = {}
        for _, _, ns in groups:
            for n in ns:
                slot.setdefault(n, len(slot))
        for n in ports + extra_new:     # unconnected block inputs, block outputs of no group
            slot.setdefault(n, len(slot))
        nrec = len(slot)
        hold_of = {}                    # delayed input port -> its hold slot
        holds = []                      # (hold slot, source slot)
        for k, (s, d) in enumerate(delayed):
            hold_of[d] = nrec + k
            holds.append((nrec + k, slot[s]))
        self.slot, self.nrec = slot, nrec
        sig = np.zeros(nrec + len(holds))
        self.sig = sig
        cv = (ctypes.c_double * len(sig)).from_address(sig.ctypes.data) if len(sig) else None
        self.cv = cv
        for s_, d in delayed:
            di, dv = _split(d)
            c = comps[di]
            sig[hold_of[d]] = c.start_of(dv) if c.kind == "FMU" else c.start_values.get(dv, 0.0)
        for name, c in comps.items():   # unconnected block inputs keep their start value
            if c.kind == "block":
                for i, v in c.start_values.items():
                    sig[slot[f"{name}.{i}"]] = v

        def source(n):
            return hold_of[n] if n in hold_of else slot[src_of[n]]

        actions = []
        for kind, cname, ns in groups:
            c = comps[cname]
            if kind in ("get", "set"):
                inst = self.insts[cname]
                vrs = [c.vars[_split(n)[1]].valueReference for n in ns]
                k0 = slot[ns[0]]
                call = inst.values_call("Get" if kind == "get" else "Set", vrs, sig[k0:k0 + len(ns)])
                if kind == "get":
                    actions.append(call)
                else:
                    actions.append(self._copy_then(call, [(slot[n], source(n)) for n in ns]))
            elif kind == "copy":
                actions.append(self._copy_then(None, [(slot[n], source(n)) for n in ns]))
            else:
                actions.append(self._block_eval(c))
        self.actions = actions
        self.holds = holds
        self.blocks = [c for c in comps.values() if c.kind == "block"]
        self.block_in = {c.name: [(i, slot[f"{c.name}.{i}"]) for i in c.inputs] for c in self.blocks}
        self.record_names = list(dict.fromkeys(
            [n for s, d, _ in sysm._conns for n in (s, d)]
            + [f"{c.name}.{p}" for c in self.blocks for p in c.inputs + c.outputs]
            + self.extra))

    # ---------------------------------------------------------------- actions
    def _copy_then(self, call, pairs):
        """Copy each (dst, src) slot pair, then ``call(t)`` (a set) if given."""
        cv = self.cv
        if call is None:
            def act(t):
                for d, s in pairs:
                    cv[d] = cv[s]
        elif len(pairs) == 1:
            (d, s), = pairs

            def act(t):
                cv[d] = cv[s]
                call(t)
        else:
            def act(t):
                for d, s in pairs:
                    cv[d] = cv[s]
                call(t)
        act.keep = call
        return act

    def _block_eval(self, c):
        cv = self.cv
        ins = [(i, self.slot[f"{c.name}.{i}"]) for i in c.inputs]
        out_idx = [self.slot[f"{c.name}.{o}"] for o in c.outputs]
        fn, ft, conv = c.fn, c.feedthrough_flag, c.convert

        def act(t):
            try:
                y = fn(t, {i: cv[k] for i, k in ins}) if ft else fn(t)
            except CosimError:
                raise
            except Exception as e:  # a user's block: report which block failed, keep the cause
                raise BlockError(f"block {c.name} raised {type(e).__name__} at t = {t:.9g}: {e}") from e
            if out_idx:
                for k, v in zip(out_idx, conv(y, t)):
                    cv[k] = v
        return act

    # ---------------------------------------------------------------- loop
    def _check_finite(self, t):
        sig = self.sig
        if np.isfinite(sig).all():
            return                       # the quick sum overflowed: all values are finite
        bad = int(np.flatnonzero(~np.isfinite(sig))[0])
        name = next((n for n, k in self.slot.items() if k == bad), None)
        if name is None:    # a delay hold; report its source
            src = next(s for h, s in self.holds if h == bad)
            name = next(n for n, k in self.slot.items() if k == src)
        raise NonFiniteError(f"{name} = {sig[bad]} at t = {t:.9g}")

    def loop(self, start, h, nsteps, progress):
        cv, sig, actions = self.cv, self.sig, self.actions
        nrec = self.nrec
        rec = np.empty((nsteps + 1, len(sig)))
        row = sig.nbytes
        rec_at, sig_at = rec.ctypes.data, sig.ctypes.data
        memmove, isfinite = ctypes.memmove, math.isfinite
        whole = memoryview(sig)
        holds = self.holds
        steppers = [inst.step_call() for inst in self.insts.values()]
        block_steps = [(c.step, self.block_in[c.name]) for c in self.blocks if c.step is not None]

        bar = None
        if progress and nsteps > _PROGRESS_MIN_STEPS:
            bar = progress_bar(total=nsteps, desc="co-simulation", unit="step", leave=False)
        chunk = max(1, nsteps // 200)
        try:
            for k in range(nsteps + 1):
                t = start + k * h
                for a in actions:
                    a(t)
                if not isfinite(sum(whole)):    # NaN and inf propagate through the sum
                    self._check_finite(t)
                memmove(rec_at + k * row, sig_at, row)
                for d, s in holds:
                    cv[d] = cv[s]
                if k == nsteps:
                    break
                for do in steppers:
                    do(t, h)
                for stepf, ins in block_steps:
                    try:
                        stepf(t, h, {i: cv[s] for i, s in ins})
                    except CosimError:
                        raise
                    except Exception as e:  # a user's block
                        raise BlockError(f"block step raised {type(e).__name__} at t = {t:.9g}: "
                                         f"{e}") from e
                if bar is not None and (k + 1) % chunk == 0:
                    bar.update(chunk)
        finally:
            if bar is not None:
                bar.close()
        dtype = [("time", np.float64)] + [(n, np.float64) for n in self.record_names]
        out = np.zeros(nsteps + 1, dtype=dtype)
        out["time"] = start + np.arange(nsteps + 1) * h
        for n in self.record_names:
            out[n] = rec[:, self.slot[n]]
        return out

    def close(self):
        for inst in self.insts.values():
            inst.free()
        self.insts = {}


def write_csv(result, path, fmt="%.17g"):
    """Write a structured result (``time`` first) as CSV with a header line.

    Parameters
    ----------
    result : numpy.ndarray
        Structured array as returned by :meth:`System.run` or :func:`run_ssp`.
    path : str or path-like
    fmt : str
        Number format (default: round-trip exact).
    """
    if not result.dtype.names:
        raise CosimError("write_csv expects a structured array with named fields")
    _write_csv(path, result, fmt=fmt)
    return path

