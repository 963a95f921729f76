"""modelDescription.xml (FMI 2.0 and 3.0) and buildDescription.xml writers.

Both versions are written from one :func:`fmi_variables` table and one
:func:`dependencies` analysis, so value references, units and the model
structure agree between them and with the generated C table.
"""

from __future__ import annotations

import datetime as _dt
import os
from xml.sax.saxutils import quoteattr

from ... import __version__
from ...errors import UserError
from ...units import UNITS, DISPLAY_UNITS
from .kernels import cs_only
from .variables import dependencies, fmi_variables, model_token

__all__ = ["model_description", "build_description", "LOG_CATEGORIES", "generation_time",
           "SourceDateEpochError"]


class SourceDateEpochError(UserError, ValueError):
    """``SOURCE_DATE_EPOCH`` is set but is not a count of seconds."""


def generation_time() -> _dt.datetime:
    """When an FMU is generated: now (UTC, whole seconds), or the time given by the environment
    variable ``SOURCE_DATE_EPOCH`` (seconds since 1970-01-01 UTC, the reproducible-builds
    convention), so that two builds of the same model are byte-identical."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    if epoch is None or epoch == "":
        return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
    try:
        seconds = int(epoch)
        if seconds < 315532800:   # the zip format cannot store times before 1980
            raise ValueError
        return _dt.datetime.fromtimestamp(seconds, _dt.timezone.utc)
    except (ValueError, OverflowError, OSError):
        raise SourceDateEpochError(f"SOURCE_DATE_EPOCH={epoch!r} is not a count of seconds since 1970 "
                                   "(at least 315532800, 1980-01-01)") from None

#: log categories of the runtime (name, description)
LOG_CATEGORIES = (
    ("logStatusError", "errors: the FMU cannot continue this call"),
    ("logStatusDiscard", "discarded steps (e.g. Newton failure inside a step)"),
    ("logStatusWarning", "warnings"),
    ("logCalls", "a trace of every FMI call"),
)


def _num(v):
    return repr(float(v))


def _attrs(**kw):
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None)


def _units_xml(fvars, indent="  "):
    used = sorted({v.unit for v in fvars if v.unit})
    lines = [f"{indent}<UnitDefinitions>"]
    for u in used:
        base = UNITS[u]
        disp = DISPLAY_UNITS.get(u, {})
        base_attr = "".join(f' {k}="{e}"' for k, e in base.items())
        lines.append(f'{indent}  <Unit name={quoteattr(u)}>')
        lines.append(f"{indent}    <BaseUnit{base_attr}/>")
        for dname, (factor, offset) in disp.items():
            off = f' offset="{_num(offset)}"' if offset else ""
            lines.append(f'{indent}    <DisplayUnit name={quoteattr(dname)} factor="{_num(factor)}"{off}/>')
        lines.append(f"{indent}  </Unit>")
    lines.append(f"{indent}</UnitDefinitions>")
    return lines


def _deps(model, system=None):
    """Map unknown name -> list of known names, for outputs/derivatives/initial unknowns."""
    d = dependencies(model, system)
    states = [v.name for v in model.states]
    cont, init = {}, {}
    for i, v in enumerate(model.states):
        cont[f"der({v.name})"] = d["xdot"][i]
        init[f"der({v.name})"] = d["init_xdot"][i]
        cont[v.name] = [v.name]                  # a state output is the state itself
    for i, v in enumerate(model.outputs):
        cont[v.name] = d["y"][i]
        init[v.name] = d["init_y"][i]
    for v in model.discretes:
        cont[v.name] = []                        # held between samples: no continuous dependency
        init[v.name] = []                        # initial = "exact"
    del states
    return cont, init


def model_description(model, fmi_version, sources=(), generation_tool=None, system=None, fvars=None,
                      generated=None):
    """Return modelDescription.xml text for FMI ``2`` or ``3``.

    Parameters
    ----------
    model : Model
    fmi_version : int
        2 or 3.
    sources : sequence of str
        Source file names (FMI 2 ``<SourceFiles>``; FMI 3 lists them in
        buildDescription.xml instead).
    generation_tool : str, optional
    system, fvars : optional
        The model's :func:`~fingersim.export.fmu.symbolic.symbolic_system` and
        :func:`~fingersim.export.fmu.variables.fmi_variables` (built here if
        not given; :func:`~fingersim.export.fmu.builder.build_fmu` builds each
        once per FMU).
    generated : datetime.datetime, optional
        ``generationDateAndTime`` (default :func:`generation_time`).
    """
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version must be 2 or 3, not {fmi_version!r}")
    fvars = fvars or fmi_variables(model)
    cont, init = _deps(model, system)
    by_name = {v.name: v for v in fvars}
    tool = generation_tool or f"fingersim {__version__} (CasADi code generation)"
    date = (generated or generation_time()).astimezone(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    token = model_token(model, fvars)
    has_states = bool(model.states)
    me = not cs_only(model)   # discrete-time states: Co-Simulation only
    caps_common = dict(modelIdentifier=model.name)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if fmi_version == 2:
        lines.append(
            "<fmiModelDescription" + _attrs(
                fmiVersion="2.0", modelName=model.name, guid=token, description=model.description,
                author="fingersim", version=model.version, generationTool=tool,
                generationDateAndTime=date, variableNamingConvention="structured",
                numberOfEventIndicators=0) + ">")
        src = [f'      <File name={quoteattr(s)}/>' for s in sources if s.endswith(".c")]

        def block(tag, extra):
            out = ["  <" + tag + _attrs(**caps_common, **extra) + ">"]
            if src:
                out += ["    <SourceFiles>"] + src + ["    </SourceFiles>"]
            out.append(f"  </{tag}>")
            return out
        flags = dict(needsExecutionTool="false", canBeInstantiatedOnlyOncePerProcess="false",
                     canNotUseMemoryManagementFunctions="false", canGetAndSetFMUstate="true",
                     canSerializeFMUstate="true", providesDirectionalDerivative="true")
        if me:
            lines += block("ModelExchange", dict(**flags, completedIntegratorStepNotNeeded="true"))
        lines += block("CoSimulation", dict(**flags, canHandleVariableCommunicationStepSize="true",
                                            canInterpolateInputs="false", maxOutputDerivativeOrder=0,
                                            canRunAsynchronuously="false"))
    else:
        lines.append(
            "<fmiModelDescription" + _attrs(
                fmiVersion="3.0", modelName=model.name, instantiationToken=token,
                description=model.description, author="fingersim", version=model.version,
                generationTool=tool, generationDateAndTime=date,
                variableNamingConvention="structured") + ">")
        flags = dict(needsExecutionTool="false", canBeInstantiatedOnlyOncePerProcess="false",
                     canGetAndSetFMUState="true", canSerializeFMUState="true",
                     providesDirectionalDerivatives="true", providesAdjointDerivatives="true")
        if me:
            lines.append("  <ModelExchange" + _attrs(**caps_common, **flags,
                                                     needsCompletedIntegratorStep="false") + "/>")
        # A purely sampled-data model (discrete states only) steps internally
        # exactly at its sample period: FMI 3 fixedInternalStepSize tells the
        # importer so (fmpy uses it as the default communication step). With
        # continuous states the internal steps are adaptive (the sample
        # instants only split them), so the attribute is not given then. Any
        # communication step size works (samples inside a step are performed
        # in order), hence canHandleVariableCommunicationStepSize stays true.
        fixed = _num(model.sample_period) if model.discretes and not model.states else None
        lines.append("  <CoSimulation" + _attrs(**caps_common, **flags,
                                                canHandleVariableCommunicationStepSize="true",
                                                fixedInternalStepSize=fixed,
                                                maxOutputDerivativeOrder=0,
                                                providesIntermediateUpdate="false",
                                                canReturnEarlyAfterIntermediateUpdate="false",
                                                hasEventMode="false") + "/>")
    lines += _units_xml(fvars)
    lines.append("  <LogCategories>")
    for name, desc in LOG_CATEGORIES:
        lines.append(f"    <Category{_attrs(name=name, description=desc)}/>")
    lines.append("  </LogCategories>")
    lines.append("  <DefaultExperiment" + _attrs(
        startTime=_num(model.start_time), stopTime=_num(model.stop_time),
        stepSize=_num(model.step_size) if fmi_version == 3 or True else None,
        tolerance="1e-10") + "/>")
    lines.append("  <ModelVariables>")
    index = {v.name: i + 1 for i, v in enumerate(fvars)}  # FMI 2 1-based indices
    for v in fvars:
        real = dict(unit=v.unit, displayUnit=v.display_unit,
                    min=_num(v.min) if v.min is not None else None,
                    max=_num(v.max) if v.max is not None else None,
                    nominal=_num(v.nominal) if v.nominal not in (None, 1.0) else None,
                    start=_num(v.start) if v.start is not None else None)
        if v.kind == "time":
            real.pop("start")
        if fmi_version == 2:
            if v.derivative_of is not None:
                real["derivative"] = index[fvars[v.derivative_of].name]
            lines.append("    <ScalarVariable" + _attrs(
                name=v.name, valueReference=v.vr, description=v.description,
                causality=v.causality, variability=v.variability, initial=v.initial) + ">")
            order = ["unit", "displayUnit", "min", "max", "nominal", "start", "derivative"]
            lines.append("      <Real" + _attrs(**{k: real.get(k) for k in order}) + "/>")
            lines.append("    </ScalarVariable>")
        else:
            if v.derivative_of is not None:
                real["derivative"] = v.derivative_of
            order = ["unit", "displayUnit", "min", "max", "nominal", "start", "derivative"]
            lines.append("    <Float64" + _attrs(
                name=v.name, valueReference=v.vr, description=v.description,
                causality=v.causality, variability=v.variability, initial=v.initial,
                **{k: real.get(k) for k in order}) + "/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    outputs = [v for v in fvars if v.causality == "output"]
    derivs = [v for v in fvars if v.kind == "derivative"]
    init_unknowns = [v for v in fvars if v.initial == "calculated" and v.kind != "time"]

    def ref(name):
        return index[name] if fmi_version == 2 else by_name[name].vr

    def unknown(tag, v, deps):
        dep_refs = sorted(ref(n) for n in deps)
        attrs = {"index" if fmi_version == 2 else "valueReference": ref(v.name),
                 "dependencies": " ".join(str(r) for r in dep_refs)}
        return f"    <{tag}" + _attrs(**attrs) + "/>"

    if fmi_version == 2:
        if outputs:
            lines.append("    <Outputs>")
            lines += ["  " + unknown("Unknown", v, cont[v.name]) for v in outputs]
            lines.append("    </Outputs>")
        if derivs:
            lines.append("    <Derivatives>")
            lines += ["  " + unknown("Unknown", v, cont[v.name]) for v in derivs]
            lines.append("    </Derivatives>")
        if init_unknowns:
            lines.append("    <InitialUnknowns>")
            lines += ["  " + unknown("Unknown", v, init[v.name]) for v in init_unknowns]
            lines.append("    </InitialUnknowns>")
    else:
        lines += [unknown("Output", v, cont[v.name]) for v in outputs]
        lines += [unknown("ContinuousStateDerivative", v, cont[v.name]) for v in derivs]
        lines += [unknown("InitialUnknown", v, init[v.name]) for v in init_unknowns]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    del has_states
    return "\n".join(lines) + "\n"


def build_description(model, sources):
    """FMI 3 ``sources/buildDescription.xml`` listing the C sources."""
    files = "\n".join(f"      <SourceFile name={quoteattr(s)}/>" for s in sources if s.endswith(".c"))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier={quoteattr(model.name)}>\n'
        '    <SourceFileSet language="C99">\n'
        f"{files}\n"
        "    </SourceFileSet>\n"
        '    <Library name="m"/>\n'
        "  </BuildConfiguration>\n"
        "</fmiBuildDescription>\n"
    )
