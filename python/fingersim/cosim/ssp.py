"""SSP 1.0 archives of a co-simulation system: writing (for fmpy's SSP simulator) and running."""

from __future__ import annotations

import os
import zipfile
import xml.etree.ElementTree as ET
from xml.sax.saxutils import quoteattr

import numpy as np
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

from .base import CosimError, ExperimentError, SSPExportError, _finite, _listing, _split

__all__ = ["write_ssp", "run_ssp", "bound_start_values", "align_with_master", "compare_with_master"]

_SSP_ANNOTATION = "org.fingersim.cosim"
_SSP_NS = "http://fingersim.org/cosim"


def _ssv_name(instance):
    """The parameter set of one component's start values inside the archive."""
    return f"resources/{instance}.ssv"


def write_ssp(system, path, stop_time=None, step=None, start_time=0.0, record=None, name="System"):
    """Write the system as an SSP 1.0 archive (``.ssp``) that fmpy's SSP simulator runs.

    The archive holds ``SystemStructure.ssd`` (components, connectors,
    connections, ``DefaultExperiment``), the FMUs in ``resources/`` and,
    for every component with start values, ``resources/<Instance>.ssv``
    bound to that component (a component-level ParameterBinding, names
    without the instance prefix) with one connector per bound variable
    (``kind="parameter"`` unless the variable is a connected input).
    Component-level bindings are what every importer tested here applies
    (libcosim ignores system-level bindings); fmpy reads but does not apply
    bindings, so :func:`run_ssp` passes them to it. The communication step
    goes into an annotation of the DefaultExperiment (SSP 1.0 has no element
    for it).

    Parameters
    ----------
    path : str or path-like
        The ``.ssp`` file to write.
    stop_time, step, start_time : float, optional
        The default experiment (``step`` in the annotation).
    record : sequence of str, optional
        Extra FMU outputs to expose as connectors (fmpy records every connector).
    name : str
        Name of the system in the SSD.

    Raises
    ------
    SSPExportError
        Python blocks, delayed connections, FMI 3.0 FMUs (fmpy's SSP
        simulator instantiates FMI 1/2 only), start values of states (an
        importer applies SSP bindings to parameters and inputs only: libcosim
        ignores them on a state, so the archive would not be portable; set
        the state's start in the master instead), or instance names that are
        prefixes of one another while start values exist (fmpy applies a
        parameter set by name prefix).
    """
    blocks = [n for n, c in system._comps.items() if c.kind == "block"]
    if blocks:
        raise SSPExportError(f"Python blocks cannot go into an SSP archive: {_listing(blocks)}; "
                             "export a system of FMUs only")
    if not system._comps:
        raise SSPExportError("the system is empty")
    delayed = [f"{s} -> {d}" for s, d, dl in system._conns if dl]
    if delayed:
        raise SSPExportError(f"SSP has no delayed connections: {_listing(delayed)}")
    fmi3 = [n for n, c in system._comps.items() if c.version != 2]
    if fmi3:
        raise SSPExportError(f"FMI 3.0 FMUs cannot be exported for fmpy's SSP simulator, which "
                             f"instantiates FMI 1.0/2.0 only: {_listing(fmi3)}; use the "
                             "fmi2/ build of the same model")
    names = list(system._comps)
    if any(c.start_values for c in system._comps.values()):
        for a in names:
            for b in names:
                if a != b and b.startswith(a):
                    raise SSPExportError(
                        f"instance {a!r} is a prefix of {b!r}: fmpy applies start values by "
                        "name prefix and would give b's values to a; rename one of them")
    states = [f"{n}.{v}" for n, c in system._comps.items() for v in c.start_values
              if c.vars[v].causality not in ("parameter", "input")]
    if states:
        raise SSPExportError(f"start values of states are not portable in SSP 1.0 (libcosim does not "
                             f"apply bindings to them): {_listing(states)}; bind parameters and inputs only")
    system._levels()  # an algebraic loop is as wrong in the archive
    extra = []
    for r in system._check_record(record):
        i, v = _split(r)
        if system._comps[i].vars[v].causality != "output":
            raise SSPExportError(f"{r} is not an output; only outputs can be extra connectors")
        extra.append(r)
    connectors = {n: {} for n in names}     # inst -> {var: kind}, ordered
    for src, dst, _ in system._conns:
        si, sv = _split(src)
        di, dv = _split(dst)
        connectors[si].setdefault(sv, "output")
        connectors[di].setdefault(dv, "input")
    for r in extra:
        i, v = _split(r)
        connectors[i].setdefault(v, "output")
    for n, c in system._comps.items():
        for v in c.start_values:
            # a bound variable that is not connected (a parameter, or an input held at its
            # start value) is a value fixed for the run: kind "parameter" (fmpy would feed an
            # unconnected "input" connector with 0.0 at every step)
            connectors[n].setdefault(v, "parameter")

    ssd = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
           ' xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
           ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
           f' version="1.0" name={quoteattr(name)} generationTool="fingersim.cosim">',
           f'  <ssd:System name={quoteattr(name)}>']
    ssd.append('    <ssd:Elements>')
    for n in names:
        ssd.append(f'      <ssd:Component name={quoteattr(n)} type="application/x-fmu-sharedlibrary"'
                   f' source="resources/{n}.fmu">')
        if connectors[n]:
            ssd.append('        <ssd:Connectors>')
            for v, kind in connectors[n].items():
                ssd.append(f'          <ssd:Connector name={quoteattr(v)} kind="{kind}"><ssc:Real/>'
                           '</ssd:Connector>')
            ssd.append('        </ssd:Connectors>')
        if system._comps[n].start_values:
            ssd += ['        <ssd:ParameterBindings>',
                    f'          <ssd:ParameterBinding source={quoteattr(_ssv_name(n))}/>',
                    '        </ssd:ParameterBindings>']
        ssd.append('      </ssd:Component>')
    ssd.append('    </ssd:Elements>')
    if system._conns:
        ssd.append('    <ssd:Connections>')
        for src, dst, _ in system._conns:
            si, sv = _split(src)
            di, dv = _split(dst)
            ssd.append(f'      <ssd:Connection startElement={quoteattr(si)} startConnector={quoteattr(sv)}'
                       f' endElement={quoteattr(di)} endConnector={quoteattr(dv)}/>')
        ssd.append('    </ssd:Connections>')
    ssd.append('  </ssd:System>')
    exp = [f'startTime="{_finite(start_time, "start_time")!r}"']
    if stop_time is not None:
        exp.append(f'stopTime="{_finite(stop_time, "stop_time")!r}"')
    if step is not None:
        h = _finite(step, "step")
        if h <= 0:
            raise ExperimentError(f"the communication step must be > 0, got {h:g}")
        ssd += [f'  <ssd:DefaultExperiment {" ".join(exp)}>',
                '    <ssd:Annotations>',
                f'      <ssc:Annotation type="{_SSP_ANNOTATION}">',
                f'        <fs:FixedStepMaster xmlns:fs="{_SSP_NS}" stepSize="{h!r}"/>',
                '      </ssc:Annotation>',
                '    </ssd:Annotations>',
                '  </ssd:DefaultExperiment>']
    else:
        ssd.append(f'  <ssd:DefaultExperiment {" ".join(exp)}/>')
    ssd.append('</ssd:SystemStructureDescription>')

    path = os.fspath(path)
    tmp = path + ".part"
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", "\n".join(ssd) + "\n")
            for n in names:
                z.write(system._comps[n].path, f"resources/{n}.fmu")
            for n, c in system._comps.items():
                if c.start_values:
                    z.writestr(_ssv_name(n), _ssv(n, c.start_values))
        os.replace(tmp, path)
    except OSError as e:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise SSPExportError(f"cannot write {path}: {e}") from None
    return path


def _ssv(instance, start_values):
    """One component's parameter set (names as in its FMU)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
             f' version="1.0" name={quoteattr(instance)}>',
             '  <ssv:Parameters>']
    for v, val in start_values.items():
        lines.append(f'    <ssv:Parameter name={quoteattr(v)}><ssv:Real value="{val!r}"/></ssv:Parameter>')
    lines += ['  </ssv:Parameters>', '</ssv:ParameterSet>']
    return "\n".join(lines) + "\n"


def bound_start_values(path):
    """``{instance: {variable: value}}`` of an archive's component-level ParameterBindings
    (inline or in .ssv files), read with fmpy's schema-validating SSD reader."""
    ssd = read_ssd(os.fspath(path))
    out = {}
    for comp in ssd.system.elements:
        for binding in getattr(comp, "parameterBindings", []):
            for pset in binding.parameterValues:
                for prm in pset.parameters:
                    out.setdefault(comp.name, {})[prm.name] = float(prm.value)
    return out


def _experiment(path):
    """(start, stop, step) from an archive written by :meth:`System.to_ssp`; None where absent."""
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon", "fs": _SSP_NS}
    de = root.find("ssd:DefaultExperiment", ns)
    start = stop = step = None
    if de is not None:
        start = float(de.get("startTime")) if de.get("startTime") else None
        stop = float(de.get("stopTime")) if de.get("stopTime") else None
        fs = de.find(f"ssd:Annotations/ssc:Annotation[@type='{_SSP_ANNOTATION}']/fs:FixedStepMaster", ns)
        if fs is not None:
            step = float(fs.get("stepSize"))
    return start, stop, step


def run_ssp(path, stop_time=None, step=None, start_time=None):
    """Run an archive from :meth:`System.to_ssp` with ``fmpy.ssp.simulation.simulate_ssp``.

    Times default to the archive's DefaultExperiment (and its step
    annotation); the components' ParameterBindings (:func:`bound_start_values`)
    are passed as fmpy's ``parameter_set`` (names ``"Instance.variable"``)
    because fmpy reads but does not apply an archive's ParameterBindings.

    Returns
    -------
    numpy.ndarray
        fmpy's structured result, unchanged: ``time`` and one field per
        connector (``"Instance.variable"``).

    Notes
    -----
    fmpy's SSP simulator (0.3.x) is a plain Jacobi scheme that differs from
    :meth:`System.run` in four ways:

    1. every connected input is 0.0 during the first step (the master hands it
       the source's value at the start time);
    2. outputs are read right after each component's ``doStep`` and never
       again after new inputs are set, so a direct-feedthrough output carries
       the inputs of the previous step, and a chain of feedthrough components
       adds one step of delay per component (the master propagates in
       feedthrough order at each communication point);
    3. the row labelled ``t_k`` holds the values reached at ``t_k + h``, and
       there is no row for the start time;
    4. time advances as ``t += h`` while ``t < stop`` (the master uses
       ``t_k = start + k h``); with an accumulated round-off the run can take
       one step more.

    Hence, for an archive whose connections start at outputs without direct
    feedthrough (e.g. a state output feeding an algebraic component), the two
    agree exactly: fmpy's row ``k`` equals the master's row ``k + 1`` for
    every connector without feedthrough on connected inputs (all outputs of
    components without connected inputs, and every connected input), and, for
    a stateless component, its outputs in fmpy's row ``k >= 1`` equal the
    master's row ``k``. With feedthrough sources the results differ by O(h).
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise CosimError(f"no SSP archive at {path}")
    try:
        a_start, a_stop, a_step = _experiment(path)
        bound = bound_start_values(path)
    except Exception as e:  # zipfile, XML and fmpy's schema validation (a bare Exception) errors
        raise SSPExportError(f"{path} is not an SSP archive written by fingersim.cosim: {e}") from None
    start = _finite(start_time if start_time is not None else (a_start or 0.0), "start_time")
    stop = stop_time if stop_time is not None else a_stop
    h = step if step is not None else a_step
    if stop is None or h is None:
        raise ExperimentError(f"{path} has no default stop time / step: pass stop_time and step")
    stop, h = _finite(stop, "stop_time"), _finite(h, "step")
    if h <= 0:
        raise ExperimentError(f"the communication step must be > 0, got {h:g}")
    if stop <= start:
        raise ExperimentError(f"stop_time ({stop:g}) must be greater than start_time ({start:g})")
    params = [Parameter(name=f"{inst}.{var}", type="Real", value=val)
              for inst, values in bound.items() for var, val in values.items()]
    params = ParameterSet(name="bindings", parameters=params) if params else None
    return simulate_ssp(path, start_time=start, stop_time=stop, step_size=h, parameter_set=params)


def align_with_master(ssp_result: np.ndarray, master_result: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows of an fmpy SSP run and of the master's run of the same system at the same times.

    fmpy's row k holds the values reached at ``t_(k+1)`` and it has no row for
    the start time (see :func:`run_ssp`), so its rows ``0..N-1`` go with the
    master's rows ``1..N``; an extra last row of fmpy's (from its accumulated
    time) is dropped.

    Parameters
    ----------
    ssp_result : numpy.ndarray
        What :func:`run_ssp` returns.
    master_result : numpy.ndarray
        What :meth:`System.run` returns for the same system, stop time and step.

    Returns
    -------
    ssp_rows, master_rows : numpy.ndarray
        The aligned rows (N each, the master's times in ``master_rows["time"]``).
    """
    n = len(master_result) - 1
    return ssp_result[:n], master_result[1:n + 1]


def compare_with_master(ssp_result: np.ndarray, master_result: np.ndarray) -> dict:
    """Largest absolute difference of every connector between an fmpy SSP run and the master's run.

    Parameters
    ----------
    ssp_result, master_result : numpy.ndarray
        As for :func:`align_with_master`.

    Returns
    -------
    dict
        ``{"Instance.variable": max |fmpy - master|}`` over the aligned rows, for
        every connector of fmpy's result that the master recorded (fmpy also
        lists the bound parameters' connectors; those the master did not record
        are left out).
    """
    q, r = align_with_master(ssp_result, master_result)
    names = [nm for nm in ssp_result.dtype.names if nm != "time" and nm in master_result.dtype.names]
    return {nm: float(np.max(np.abs(q[nm] - r[nm]))) for nm in names}
