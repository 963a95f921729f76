"""FMU documentation (documentation/index.html) and fmu/README.md, generated
from the model definition and the FMI variable table."""

from __future__ import annotations

import html

from .kernels import cs_only
from .variables import dependencies, fmi_variables

__all__ = ["fmu_documentation", "interface_markdown", "platform_rows", "SOLVER_TEXT", "INTERFACE_TEXT",
           "MACOS_TEXT", "COMPATIBILITY", "compatibility_markdown", "importer_notes", "FEEDTHROUGH_TEXT"]

SOLVER_TEXT = (
    "Co-Simulation integrates the states inside the FMU over each communication step with an "
    "embedded Runge-Kutta method of order 5 with an order-4 error estimate (Dormand-Prince 5(4), "
    "`cs_method` = 0), with the L-stable Rosenbrock method RODAS3 of order 3 with an order-2 "
    "error estimate (`cs_method` = 1; Sandu et al. 1997), with the linearly implicit Euler "
    "method with polynomial extrapolation (`cs_method` = 2; the method of LIMEX and SEULEX, "
    "Hairer and Wanner, Solving ODEs II, section IV.9: columns of 1, 2, 3, ... L-stable substeps "
    "added until the extrapolated error estimate meets the tolerance, the Jacobian once per "
    "internal step), or with the exponential Rosenbrock method exprb43 of order 4 with an "
    "order-3 error estimate (`cs_method` = 3; Hochbruck, Ostermann and Schweitzer 2009: the "
    "linearisation at the start of each internal step is integrated exactly through the matrix "
    "functions phi_k(h J), computed by scaling and squaring once per internal step, so the step "
    "size is limited by the nonlinearity, not by the stiffness; three evaluations of der(x) and "
    "one Jacobian per internal step); the stiff methods use the exact Jacobian of the derivatives "
    "(a generated CasADi kernel). For a model whose der(x) is affine in the states with a "
    "Jacobian that depends on the parameters only, and not on time, exprb43 is the exact "
    "solution x + h phi_1(h J) der(x) and takes the whole communication step at once, phi_1(h J) "
    "kept while the step and the parameters are unchanged. The default `cs_method` is chosen per "
    "model: 3 where the stiffness ratio of the linearisation at the documented start (largest "
    "over smallest nonzero decay rate) exceeds 1e4 or where der(x) is affine in the states as "
    "above, else 0; every method stays selectable. Derivatives that depend on none of "
    "time, states and implicit unknowns are integrated exactly (x + h der(x)); "
    "adaptive internal steps with relative tolerance `cs_rtol` (default 1e-10, tunable, within "
    "[1e-14, 1e-2]; an importer's tolerance outside that range is used clipped, with a warning) and "
    "absolute tolerance `cs_rtol` times each state's nominal value; inputs are held constant over "
    "the step. One fmiDoStep does at most 100000 internal steps (else the step is discarded "
    "with a message) and at most 1000000 sample instants (else it is refused with an error); a "
    "step ending after the stopTime given at initialization is an error. Implicit unknowns are solved "
    "in closed form where their equations are triangular (blocks of one or two unknowns that are "
    "linear, quadratic, lines or circles, e.g. the points of a planar linkage; the closed form is "
    "derived from the residuals by the generator and checked like a Newton result), otherwise and "
    "as the fallback by Newton's method (CasADi `fast_newton`) at every "
    "stage where the derivatives depend on them (else only at the end of the step), "
    "warm-started from the previous solution. A model may declare branch indicators (signs that "
    "identify its solution branch, e.g. the UnderactuatedFinger's crank direction, loop assembly "
    "mode and phalanx orientation, with the signs of the documented assembly): a solution off "
    "the branch, or a failed Newton solve, is retried by continuation from the last solution on "
    "the branch in 2 to 64 substeps (states, parameters and time linear in between), then by "
    "homotopy from the model's documented start (default parameters and state starts, the "
    "model's guess); so a Co-Simulation result does not depend on the communication step. "
    "If no solution on the branch is found the call fails with a message (a step: Discard). A Newton failure inside a step returns Discard with a "
    "message and restores the state at the start of the step. "
    "Sampled-data models (discrete-time states, Co-Simulation only) update their discrete "
    "states at the instants t0 + k * sample_period inside fmiDoStep: at a sample instant the "
    "outputs are first evaluated with the held discrete state and the current inputs, then the "
    "update is applied; between sample instants the outputs use the updated state. A "
    "communication step equal to the sample period gives the textbook discrete-time behaviour "
    "y_k = g(x_k, u_k), x_{k+1} = f(x_k, u_k); with a shorter step a new command becomes visible "
    "one communication step after its sample instant, not one sample period after it. "
    "Model Exchange exposes the same equations to the importer's integrator. Directional (and in FMI 3 adjoint) derivatives are "
    "CasADi automatic differentiation, with the implicit unknowns eliminated by the implicit "
    "function theorem."
)


#: how start values, bounds and state setting behave (FMU documentation and fmu/README.md)
INTERFACE_TEXT = (
    "Initial states: every continuous state is `initial=\"exact\"` with the model's default "
    "start value, and so is every discrete-time state; set a state's start value (fmi2SetReal / "
    "fmi3SetFloat64, or an importer's start values) in Instantiated or Initialization mode, "
    "in Model Exchange and Co-Simulation alike. The start value is the state's one initial "
    "value: no parameter duplicates it (UnderactuatedFinger's initial crank angle is the start "
    "of `alpha`). After initialization a Co-Simulation state belongs to the FMU's integrator "
    "and setting it is an error; a Model Exchange instance also accepts fmi2SetReal / "
    "fmi3SetFloat64 on a continuous state in Event and Continuous-Time mode, with the effect of "
    "fmiSetContinuousStates on that element (a compatibility behaviour: CasADi's DaeBuilder "
    "sets states this way, and the Modelica Association's Reference FMUs accept it). "
    "Bounds: an input (or a state value set as above) within 1e-6 x max(1, |bound|) of its "
    "min/max is accepted silently (solvers and finite differences do not keep to bounds, FMI "
    "3.0 section 2.2.6.3); beyond that the value is used and a warning (fmiWarning, category "
    "logStatusWarning) is logged once per variable until Reset. A non-finite value is an error "
    "(fmiError), and so is a parameter or solver setting outside its bounds. Calculated values "
    "outside their bounds are reported as a warning once per variable. "
    "FMU states: a serialized state carries its format version, FMI version, interface type, "
    "the model's name and token and a checksum; every field (sizes, finiteness, ranges, the "
    "machine state, the sample counter) is checked before the instance is touched, and a "
    "rejected state changes no value of the instance. FreeInstance also frees FMU states the "
    "importer did not free. Co-Simulation with hasEventMode = false: fmi3InstantiateCoSimulation "
    "with eventModeUsed = true fails, and fmi3EnterEventMode is an error. "
    "Errors: a call that returns fmiError (a call out of sequence included) leaves the instance "
    "in FMI 2's state error or FMI 3's Terminated, as the standards require: later calls are "
    "refused except the getters (for debugging), the FMU-state functions, fmiSetDebugLogging, "
    "fmiReset and fmiFreeInstance; restoring an FMU state taken before (fmiSetFMUstate) or "
    "fmiReset leads out of it. Logging: FMI 3 with loggingOn = false never calls logMessage "
    "(until fmi3SetDebugLogging switches logging on); FMI 2 reports Warning, Discard and Error "
    "messages through the logger whatever loggingOn is (the importer shows them in debug mode, "
    "FMI 2.0.4 section 2.1.3) and sends the call trace (category logCalls) only with loggingOn."
)


MACOS_TEXT = (
    "macOS (FMI 2 `darwin64`, FMI 3 `x86_64-darwin` / `aarch64-darwin`): no binary. fingersim is "
    "built and tested on Debian Linux, where no macOS compiler or loader is available, so a macOS "
    "binary could be neither built nor tested here. The FMU's C99 sources in `sources/` (listed "
    "in modelDescription.xml `<SourceFiles>` for FMI 2 and in `sources/buildDescription.xml` for "
    "FMI 3) are complete: an importer that compiles sources builds it, or by hand "
    "`clang -shared -fPIC -O2 -std=c99 -fvisibility=hidden -I<FMI headers> -Isources sources/*.c "
    "-o <Model>.dylib` (untested)."
)


def platform_rows(built, fmi_version):
    """(folder, system, build command, how tested) per built platform.

    ``built`` holds ``(Platform, compiler version)`` pairs from the builder.
    """
    rows = []
    for p, version in built:
        folder = f"binaries/{p.folders[fmi_version]}/"
        cmd = " ".join(p.command(["sources/*.c"], ["<FMI headers>", "sources"],
                                 f"{folder}<Model>{p.suffix}"))
        rows.append((folder, p.system, f"{cmd}  ({version})" if version else cmd, p.tested))
    return rows


def _platforms_html(built, fmi_version):
    e = html.escape
    rows = "\n".join(f"<tr><td>{e(f)}</td><td>{e(s)}</td><td><code>{e(c)}</code></td><td>{e(t)}</td></tr>"
                     for f, s, c, t in platform_rows(built, fmi_version))
    return ("<h2>Platforms</h2>\n<p>Every binary is compiled from the C sources in <code>sources/</code> "
            "with the same optimisation and warnings-as-errors policy.</p>\n<table border=\"1\">\n"
            "<tr><th>binary</th><th>system</th><th>built with</th><th>tested</th></tr>\n"
            f"{rows}\n</table>\n<p>{e(MACOS_TEXT)}</p>")


#: Compatibility with importers, measured by tests/test_interop.py and
#: tests/test_fmu_compose.py (run by `make test`): importer, FMI versions,
#: interface, what was run, measured deviation, notes. Deviations of signals
#: are max |difference| over each signal's range (the worst signal).
COMPATIBILITY = (
    ("FMPy 0.3.32", "2.0, 3.0", "ME, CS",
     "every FMU: `fmpy validate`, `simulate_fmu` (CVode for ME), the project's master, SSP archives",
     "reference of the rows below", "validation reports nothing"),
    ("libcosim (libcosimpy 0.0.6)", "2.0", "CS",
     "every FMU alone over its default experiment, inputs at their start values, against FMPy",
     "<= 7.2e-12 (FingerDynamics domega_dip; UnderactuatedFinger 1.2e-13, DCMotor 1.5e-15, "
     "FingerInverseDynamics, HandKinematics, VelocityController 0)",
     "its FMI Library logs a spurious \"Start attribute is required for this causality, variability "
     "and initial combination\" for `time` (the independent variable must not have a start: a "
     "bug of the FMI Library, not of the FMU); doStep gets the step as a difference of "
     "integer-nanosecond times"),
    ("libcosim (libcosimpy 0.0.6)", "2.0", "CS",
     "FingerDynamics -> FingerInverseDynamics chain under constant torques (theta_pip leaves its "
     "bound at once), cs_rtol = 1e-12, against the project's master",
     "states 7.9e-11, accelerations 1.3e-7 (stiff: damping over inertia ~2e5 1/s times the state "
     "difference); torques recovered by the inverse dynamics to 2.6e-15 relative",
     "libcosim delays every connection by one communication step (Jacobi); the comparison "
     "shifts the receiving side by one step"),
    ("libcosim (libcosimpy 0.0.6)", "2.0", "CS",
     "VelocityController -> DCMotor -> UnderactuatedFinger loop (V3 fed back), 1 s, against the "
     "project's master", "crank angle and tip position 1.1e-3 at h = 1 ms, 5.6e-4 at 0.5 ms (the "
     "first-order coupling error of libcosim's Jacobi scheme: halving h halves it)",
     "libcosim does not re-evaluate feedthrough outputs after setting inputs"),
    ("libcosim (libcosimpy 0.0.6)", "2.0", "CS",
     "the same loop from an SSP archive of `System.to_ssp` (component-level ParameterBindings of a "
     "parameter and an unconnected input)", "bitwise equal to the run given through libcosim's API "
     "with the same start values",
     "libcosim ignores system-level bindings and bindings of state start values (hence `to_ssp` "
     "binds per component and refuses state start values)"),
    ("fmu-manipulation-toolbox 2.0 (`fmucontainer`)", "2.0", "CS",
     "a container of the loop's SSP archive run in FMPy, against the master",
     "tip speed after 1 s 2.3e-6 relative (transients 5.5e-2 of the range: Jacobi coupling)",
     "its SSP reader ignores every ParameterBinding (without them the finger stays still); the "
     "test gives the archive's bindings (`fingersim.cosim.ssp.bound_start_values`) to the "
     "container as its start values"),
    ("libcosim (libcosimpy 0.0.6) and `fmucontainer`", "2.0", "CS",
     "the exoskeleton study's own SSP archives (four controller cases, the source, FingerDynamics and, "
     "with feedforward, FingerInverseDynamics), against the master's run",
     "the two importers agree to <= 5.7e-12 of the range; the feedback-only loop (no feedthrough on any "
     "connection): container bitwise equal to the master, libcosim 5.7e-12; with feedthrough on the "
     "loop 1.1e-2 to 1.7e-2 of the range (Jacobi coupling delays it by a step), the study's tracking "
     "claims still met in both",
     "both couple by Jacobi steps; the container is given the archive's bindings as start values"),
    ("FMPy 0.3.32 (`fingersim.cosim.run_ssp`)", "2.0", "CS",
     "the SSP archives (chain, loop, the exoskeleton study's)",
     "chain: bitwise equal to the master after the documented alignment",
     "FMPy reads but does not apply ParameterBindings: `run_ssp` passes them; it reports "
     "parameter connectors as 0.0"),
    ("libcosim (libcosimpy 0.0.6)", "3.0", "-",
     "loading the FMU", "not run",
     "libcosim refuses FMI 3.0 (\"Unsupported FMI version\") and libcosimpy then crashes the "
     "process (an importer limitation and bug; the test runs it in a subprocess and checks that "
     "it still refuses)"),
    ("fmu-manipulation-toolbox 2.0 (`fmutool -check`)", "2.0, 3.0", "-",
     "every FMU", "clean (\"compliant with FMI-x.0\", no semantic error)", ""),
    ("CasADi 3.8.2 DaeBuilder (FMU import)", "2.0, 3.0", "ME",
     "every Model Exchange FMU: ode and outputs at a given (x, u), Jacobians of both with respect "
     "to x and u, against the FMU's own values and directional derivatives (FMPy)",
     "values identical; Jacobians <= 2.5e-18 of their largest entry",
     "DaeBuilder sets the states with fmi2SetReal / fmi3SetFloat64 after initialization: "
     "accepted by Model Exchange instances (see Start values and bounds); it exposes only "
     "tunable parameters (here cs_rtol, cs_method)"),
)


def compatibility_markdown():
    """The compatibility table (fmu/README.md)."""
    out = ["## Compatibility with importers", "",
           "Measured by `make test` (tests/test_interop.py, tests/test_fmu_compose.py); a deviation "
           "is the largest difference over each signal's range (worst signal).", "",
           "| importer | FMI | interface | run | measured deviation | notes |",
           "|---|---|---|---|---|---|"]
    out += [f"| {' | '.join(row)} |" for row in COMPATIBILITY]
    return out + [""]


#: the generic limitation of importers with outputs that depend directly on inputs
FEEDTHROUGH_TEXT = (
    "Co-Simulation, outputs that depend directly on inputs ({outputs}): an importer that reads the "
    "outputs at a communication point before it sets that point's inputs records them one "
    "communication step late (FMPy 0.3.32 simulate_fmu does: with the moving inputs of the regression "
    "references, the row it records at t_k+1 is the output at t_k). Set the inputs, then read the "
    "outputs; Model Exchange through FMPy is not affected.")


def importer_notes(model, system=None):
    """The importer limitations that affect ``model``'s FMUs: the generic feedthrough one (from
    the structural dependencies) and the ones the model declares
    (:meth:`~fingersim.model.Model.add_importer_note`)."""
    d = dependencies(model, system)
    inputs = {v.name for v in model.inputs}
    through = [v.name for v, dep in zip(model.outputs, d["y"]) if inputs & set(dep)]
    notes = []
    if through:
        shown = ", ".join(through[:6]) + (f" and {len(through) - 6} more" if len(through) > 6 else "")
        notes.append(FEEDTHROUGH_TEXT.format(outputs=shown))
    return notes + list(model.importer_notes)


def _fmt(x):
    return "" if x is None else f"{x:.10g}"


def _interfaces(model):
    return "Co-Simulation only" if cs_only(model) else "Model Exchange and Co-Simulation"


def _sampling_text(model):
    if not model.discretes:
        return ""
    return (f"Discrete-time states ({', '.join(v.name for v in model.discretes)}) are sampled every "
            f"{model.sample_period:g} s from the experiment's start time: at each sample instant inside "
            "a communication step [t, t+h) (start included, end excluded) the model is evaluated with "
            "the held inputs and the discrete states are updated; outputs after the step use the new "
            "values. They are read-only (only their start values may be set before initialization "
            "ends). No Model Exchange interface.")


def fmu_documentation(model, fmi_version, built=(), fvars=None, system=None):
    """HTML page for ``documentation/index.html``; ``built`` as for :func:`platform_rows`, ``fvars`` the
    model's FMI variable table and ``system`` its symbolic system (built here if not given)."""
    notes = "\n".join(f"<li>{html.escape(n)}</li>" for n in importer_notes(model, system))
    e = html.escape
    rows = "\n".join(
        f"<tr><td>{e(v.name)}</td><td>{v.vr}</td><td>{v.causality}</td><td>{v.variability}</td>"
        f"<td>{e(v.unit or '')}</td><td>{e(v.display_unit or '')}</td><td>{_fmt(v.start)}</td>"
        f"<td>{_fmt(v.min)}</td><td>{_fmt(v.max)}</td><td>{e(v.description)}</td></tr>"
        for v in fvars or fmi_variables(model))
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{e(model.name)}</title></head>
<body>
<h1>{e(model.name)} (FMI {fmi_version}.0, {_interfaces(model)})</h1>
<p>{e(model.description)}</p>
<p>Generated by fingersim from its CasADi model definition; nothing in this FMU is
model-specific hand-written code.</p>
<h2>Model</h2>
<pre>{e(model.documentation.strip())}</pre>
<h2>Solver</h2>
<p>{e(SOLVER_TEXT)}</p>
<h2>Start values and bounds</h2>
<p>{e(INTERFACE_TEXT)}</p>{"<p>" + e(_sampling_text(model)) + "</p>" if model.discretes else ""}
{_platforms_html(built, fmi_version)}
<h2>Importer limitations</h2>
{"<ul>" + notes + "</ul>" if notes else "<p>None known.</p>"}
<h2>Default experiment</h2>
<p>{model.start_time:g} s to {model.stop_time:g} s, step {model.step_size:g} s.</p>
<h2>Variables (SI units)</h2>
<table border="1">
<tr><th>name</th><th>vr</th><th>causality</th><th>variability</th><th>unit</th><th>display unit</th>
<th>start</th><th>min</th><th>max</th><th>description</th></tr>
{rows}
</table>
</body></html>
"""


def _platforms_markdown(platforms):
    out = ["## Platforms", "",
           "Every binary is compiled from the FMU's own C sources (`sources/`) with the same "
           "optimisation and warnings-as-errors policy; `fingersim build --platforms "
           f"{','.join(p.name for p in platforms) or 'linux64'}` selects them (default: every "
           "platform whose compiler is installed).", "",
           "| platform | FMI 2 folder | FMI 3 folder | system | compiler (Debian package) | flags | tested |",
           "|---|---|---|---|---|---|---|"]
    def folder(p, v):
        return f"`binaries/{p.folders[v]}/`" if v in p.folders else "none"
    for p in platforms:
        out.append(f"| {p.name} | {folder(p, 2)} | {folder(p, 3)} | {p.system} | "
                   f"`{p.compiler}` ({p.package}) | `{' '.join(p.flag_list())}` | "
                   f"{p.tested} |")
    return out + ["", MACOS_TEXT, ""]


def interface_markdown(models, platforms=()):
    """Markdown describing the interface of every FMU (for fmu/README.md).

    ``platforms``: the :class:`~fingersim.export.fmu.builder.Platform` objects built.
    """
    out = ["# FMUs built by fingersim", "",
           "Generated by `fingersim build` from the model definitions: do not edit.", "",
           "Each model is built as `fmi2/<Model>.fmu` and `fmi3/<Model>.fmu`; each FMU holds "
           "Model Exchange and Co-Simulation (sampled-data models with discrete-time states: "
           "Co-Simulation only), a binary per platform (below) and its C sources. "
           "Value references are the same in both versions. Units are SI; display units are "
           "declared for the papers' units. Each FMU carries `model.png`, an icon generated from "
           "its interface (name, kind, a port per input and output), and `documentation/index.html`, "
           "which also states the importer limitations that affect it (below, per model). "
           "`generationDateAndTime` is the time of the build, or the time given by the environment "
           "variable `SOURCE_DATE_EPOCH` (seconds since 1970, UTC): with it set, two builds of a model "
           "are byte-identical (every archive entry carries the same date).", "",
           *_platforms_markdown(platforms),
           "## Solver", "", SOLVER_TEXT, "",
           "## Start values and bounds", "", INTERFACE_TEXT, ""] + compatibility_markdown()
    for m in models:
        out += [f"## {m.name}", "", m.description, ""]
        if cs_only(m):
            out += [f"Co-Simulation only. {_sampling_text(m)}", ""]
        notes = importer_notes(m)
        if notes:
            out += ["Importer limitations:", ""] + [f"- {n}" for n in notes] + [""]
        out += [
                f"Default experiment: {m.start_time:g} s to {m.stop_time:g} s, step {m.step_size:g} s.",
                "", "| name | vr | causality | variability | unit | display | start | min | max | description |",
                "|---|---|---|---|---|---|---|---|---|---|"]
        for v in fmi_variables(m):
            out.append(f"| `{v.name}` | {v.vr} | {v.causality} | {v.variability} | {v.unit or ''} | "
                       f"{v.display_unit or ''} | {_fmt(v.start)} | {_fmt(v.min)} | {_fmt(v.max)} | "
                       f"{v.description} |")
        out.append("")
    return "\n".join(out)
