"""The ``fingersim`` command line: argument parsing and messages only."""

from __future__ import annotations

import argparse
import functools
import os
import re
import sys
import time
from pathlib import Path

from fmpy import platform as fmpy_platform, platform_tuple as fmpy_platform_tuple
from fmpy.validation import validate_fmu

from . import __version__, catalog, crosscheck, population, progress, references, regression, runner, sweep
from .cosim.single import fmu_description
from .errors import FingersimError, UserError, did_you_mean
from .export.fmu.builder import PLATFORMS, build_fmus
from .export.fmu.docs import interface_markdown

__all__ = ["main", "UserError", "STUDIES"]

STUDIES = runner.STUDIES


def _one_line(e):
    text = str(e.args[0]) if len(e.args) == 1 else str(e)
    return text.strip().splitlines()[0] if text.strip() else type(e).__name__


#: -1 quiet, 0 normal, 1 verbose (set by :func:`main`)
_VERBOSITY = [0]


def _progress(msg):
    """A progress line on stderr (not under -q)."""
    if _VERBOSITY[0] >= 0:
        print(msg, file=sys.stderr, flush=True)


def _detail(msg):
    """A detail line on stderr (only under -v)."""
    if _VERBOSITY[0] > 0:
        print(msg, file=sys.stderr, flush=True)


def _build_platforms(requested):
    """The platforms to build: the requested ones (each compiler must be installed), or
    by default every platform whose compiler is installed (the others are named)."""
    if requested is None:
        names = [n for n, p in PLATFORMS.items() if p.available()]
        for n, p in PLATFORMS.items():
            if not p.available():
                _progress(f"fingersim: no {n} binaries: {', '.join(p.missing())} not found "
                          f"(install the Debian package(s) {p.package})")
        if not names:
            raise UserError("no C compiler found for any platform: "
                            + "; ".join(f"{n}: {p.compiler} ({p.package})" for n, p in PLATFORMS.items()))
        return names
    names = list(dict.fromkeys(n.strip() for n in requested.split(",") if n.strip()))
    unknown = [n for n in names if n not in PLATFORMS]
    if unknown or not names:
        bad = unknown[0] if unknown else requested
        raise UserError(f"unknown platform {bad!r}{did_you_mean(bad, PLATFORMS)}; known: {', '.join(PLATFORMS)}")
    missing = [n for n in names if not PLATFORMS[n].available()]
    if missing:
        p = PLATFORMS[missing[0]]
        raise UserError(f"cannot build {missing[0]} binaries: {', '.join(p.missing())} not found "
                        f"(install the Debian package(s) {p.package}, or leave {missing[0]} out of --platforms)")
    return names


def _positive_int(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, not {text!r}")
    return n


def cmd_build(args):
    names = args.model or catalog.names()
    unknown = [n for n in names if n not in catalog.MODELS]
    if unknown:
        raise UserError(f"unknown model {unknown[0]!r}{did_you_mean(unknown[0], catalog.MODELS)}; "
                        f"known: {', '.join(catalog.MODELS)}")
    platforms = _build_platforms(getattr(args, "platforms", None))
    out = Path(args.out)
    built = {name: catalog.build(name) for name in names}
    t0 = time.time()

    def report(path, made):
        _progress(f"built {path} [{', '.join(made)}] ({time.time() - t0:.1f} s)")
        _detail(f"  {path.stat().st_size / 1e3:.0f} kB")
    build_fmus([(m, v, out / f"fmi{v}" / f"{m.name}.fmu") for m in built.values() for v in args.fmi],
               platforms=platforms, jobs=getattr(args, "jobs", None), progress=report)
    # the README describes every FMU in the folder: the ones built now and those built before
    present = [n for n in catalog.MODELS if any((out / f"fmi{v}" / f"{n}.fmu").is_file() for v in (2, 3))]
    models = [built[n] if n in built else catalog.build(n) for n in present]
    (out / "README.md").write_text(interface_markdown(models, [PLATFORMS[n] for n in platforms]))
    _detail(f"wrote {out / 'README.md'} ({len(models)} models)")
    return 0


def cmd_validate(args):
    fmus = sorted(Path(args.dir).glob("fmi*/*.fmu"))
    if not fmus:
        raise UserError(f"no FMUs under {args.dir}/fmi2 or {args.dir}/fmi3: run `fingersim build` first")
    bad = 0
    for f in fmus:
        problems = validate_fmu(str(f))
        if problems or _VERBOSITY[0] >= 0:
            print(f"{f}: {'OK' if not problems else str(len(problems)) + ' problem(s)'}")
        for p in problems:
            print(f"  {p}")
        bad += bool(problems)
    return 1 if bad else 0


def cmd_study(args):
    names = list(STUDIES) if args.name == "all" else [args.name]
    for n in names:   # check every name before running any
        runner.load_study(n)
    for name in names:
        out = Path(args.out) / name
        t0 = time.time()
        _progress(f"study {name} ...")
        runner.run_study(name, out, fmu_dir=Path(args.fmu_dir))
        _progress(f"study {name}: wrote {out}/report.md ({time.time() - t0:.1f} s)")
        _detail("  " + ", ".join(sorted(p.name for p in out.iterdir())))
    return 0


def cmd_modelica(args):
    written = catalog.write_modelica(Path(args.out))
    _progress(f"wrote {len(written)} files under {Path(args.out) / 'FingerSim'}")
    return 0


def _reference_arg(text):
    """A reference given as a CSV file or as the name of a shipped reference (a catalog model)."""
    if Path(text).is_file() or text.endswith(".csv"):
        return regression.read_result(text), None, None
    ref = references.reference_files(text)
    return regression.read_result(ref.result), ref.inputs, ref.tolerances


def cmd_compare(args):
    if args.tolerances and (args.rtol is not None or args.atol is not None):
        raise UserError("give either --tolerances FILE or --rtol/--atol, not both")
    reference, ref_inputs, ref_tol = _reference_arg(args.reference)
    tolerances = args.tolerances or (ref_tol if args.rtol is None and args.atol is None else None)
    nominals = None
    if args.result.endswith(".fmu"):
        if not Path(args.result).is_file():
            raise regression.ComparisonInputError(f"{args.result}: no such FMU")
        inputs = args.inputs or ref_inputs
        iface = {"cs": "CoSimulation", "me": "ModelExchange", None: None}[args.interface]
        result = regression.run_fmu_like(args.result, reference, inputs=inputs, interface=iface)
        nominals = regression.nominal_values(args.result)
    else:
        if args.inputs or args.interface:
            raise UserError("--inputs and --interface apply to an FMU result, not to a CSV file")
        result = regression.read_result(args.result)
    c = regression.compare(result, reference, tolerances=tolerances, rtol=args.rtol, atol=args.atol,
                           nominals=nominals)
    if not args.quiet_report:
        report = c.report(worst=len(c.signals) if _VERBOSITY[0] > 0 else args.worst)
        print(report.splitlines()[0] if _VERBOSITY[0] < 0 else report)
    if args.plot:
        c.plot(args.plot, worst=min(args.worst, 4))
        _progress(f"wrote {args.plot}")
    return 0 if c.passed else 1


def cmd_references(args):
    written = references.write_references(args.fmu_dir, args.out, progress=_detail)
    _progress(f"wrote {len(written)} references under {args.out}")
    return 0


def cmd_crosscheck(args):
    if args.importer:
        crosscheck.check_command(args.importer)
    cases = crosscheck.write_bundle(args.out, args.fmu_dir, models=args.model, fmi_versions=args.fmi)
    platforms = [args.platform] if args.platform else [fmpy_platform, fmpy_platform_tuple]
    run = [c for c in cases if c.platform in platforms]
    if args.importer and not run:
        raise UserError(f"no case for platform {args.platform!r}; the bundle has "
                        + ", ".join(sorted({c.platform for c in cases})))
    _progress(f"wrote {len(cases)} cross-check cases under {Path(args.out) / 'fmus'}")
    if not args.importer:
        return 0
    results = crosscheck.run_importer(args.importer, run, Path(args.out) / "results", timeout=args.timeout,
                                      progress=print if _VERBOSITY[0] >= 0 else None, show_command=_detail)
    counts = {s: sum(r.status == s for r in results) for s in ("pass", "fail", "error")}
    print(f"crosscheck: {counts['pass']} passed, {counts['fail']} failed, {counts['error']} errors "
          f"of {len(results)} cases (importer output under {Path(args.out) / 'results'})")
    return 0 if counts["pass"] == len(results) else 1


def cmd_all(args):
    out = Path(args.out)
    fmu_dir = out / "fmu"
    cmd_build(argparse.Namespace(model=None, fmi=[2, 3], out=fmu_dir, platforms=None))
    cmd_modelica(argparse.Namespace(out=out / "modelica"))
    rc = cmd_validate(argparse.Namespace(dir=fmu_dir))
    if rc:
        raise UserError("FMU validation reported problems (see above)")
    return cmd_study(argparse.Namespace(name="all", out=out / "results", fmu_dir=fmu_dir))


def _assignments(items, what, parse):
    out = {}
    for item in items or ():
        name, eq, value = item.partition("=")
        if not eq or not name.strip():
            raise UserError(f"{what} {item!r}: write NAME=VALUE")
        out[name.strip()] = parse(value)
    return out


def _sweep_summary(name, res):
    _progress(f"sweep {name}: {len(res.ids)} tasks, {res.computed} computed, {res.reused} reused from "
              f"{res.out_dir} ({res.scheduler}, {res.workers} worker(s), {res.wall_s:.1f} s)")


def cmd_sweep(args):
    if args.kind == "population":
        pcts = [int(p) if p == int(p) else p for p in sweep.parse_values(args.percentiles)]
        res = population.run_population_sweep(args.out, fmu_dir=args.fmu_dir, scheduler=args.scheduler,
                                              workers=args.workers, percentiles=pcts,
                                              subjects_per_sex=args.subjects_per_sex, restart=args.restart,
                                              fmi_version=args.fmi)
        for name, r in res.items():
            _sweep_summary(name, r)
        return 0
    axes = _assignments(args.param, "--param", sweep.parse_values)
    if not axes:
        raise UserError("give at least one --param NAME=VALUES")
    fixed = _assignments(args.set, "--set", lambda v: sweep.parse_values(v)[0])
    desc = fmu_description(args.fmu)
    names = list(axes) + list(fixed) + list(args.output or [])
    for n in names:
        desc.variable(n)
    desc.with_start_values({**fixed, **{k: v[0] for k, v in axes.items()}})   # settable, finite
    task = functools.partial(sweep.fmu_grid_task, stop_time=args.stop, step=args.step,
                             outputs=list(args.output) if args.output else None, start_values=fixed,
                             series=not args.no_series)
    res = sweep.run_sweep(task, sweep.grid(**axes), args.out, fmus={"fmu": args.fmu}, scheduler=args.scheduler,
                          workers=args.workers, restart=args.restart, batch=args.batch)
    _sweep_summary("grid", res)
    return 0


DESCRIPTION = """\
fingersim: Modelica/FMU components for prosthetic and human fingers.

Each model is defined once (CasADi); fingersim generates from it native-C FMUs
(FMI 2.0 and 3.0, Model Exchange and Co-Simulation) and a Modelica package, runs
the studies that reproduce two papers over those FMUs, and tests FMUs for
regressions against references shipped with it.

Start with `fingersim all` (build every FMU, write the Modelica package, validate,
run every study), or `fingersim build` and then `fingersim study NAME`.
`fingersim COMMAND --help` describes the options of a command.
"""


def _epilog():
    return (f"models: {', '.join(catalog.MODELS)}\n"
            f"studies: {', '.join(STUDIES)} (or all)\n\n"
            "exit status: 0 success; 1 a build, simulation or comparison failed; 2 a usage mistake "
            "(one line on stderr)")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2) that suggest the closest known choice."""

    def error(self, message):
        m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if m:
            choices = re.findall(r"'([^']*)'", m.group(2))
            message += did_you_mean(m.group(1), choices)
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _verbosity_options(p, default):
    """-q/--quiet and -v/--verbose, accepted before and after the command."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=-1, default=default,
                   help="print only results and errors (no progress lines, no progress bars)")
    g.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const=1, default=default,
                   help="print more detail (sizes of what was written, every signal of a comparison, "
                        "the importer's command lines)")


def parser():
    """The argument parser of the ``fingersim`` command."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = _Parser(prog="fingersim", description=DESCRIPTION, epilog=_epilog(), formatter_class=fmt)
    p.add_argument("--version", action="version", version=f"fingersim {__version__}")
    _verbosity_options(p, 0)
    common = argparse.ArgumentParser(add_help=False)
    _verbosity_options(common, argparse.SUPPRESS)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    def command(name, help, description=None):
        return sub.add_parser(name, help=help, description=description or help[0].upper() + help[1:] + ".",
                              parents=[common], formatter_class=fmt, epilog=_epilog())
    b = command("build", "build the FMUs (FMI 2 and 3) of every model into fmu/",
                "Build fmi2/<Model>.fmu and fmi3/<Model>.fmu for every model (or those given) into --out, "
                "with a binary per platform whose compiler is installed, and write --out/README.md "
                "describing every FMU in --out.")
    b.add_argument("--model", action="append", metavar="NAME",
                   help=f"only this model (repeatable): {', '.join(catalog.MODELS)}")
    b.add_argument("--fmi", type=int, action="append", choices=(2, 3),
                   help="only this FMI version (repeatable; default both)")
    b.add_argument("--out", default="fmu", help="output folder (default fmu)")
    b.add_argument("--platforms", metavar="LIST",
                   help="comma-separated binaries to compile: linux64 (gcc), win64 (x86_64-w64-mingw32-gcc), "
                        "aarch64-linux (aarch64-linux-gnu-gcc; FMI 3 only); "
                        "default every platform whose compiler is installed")
    b.add_argument("--jobs", "-j", type=_positive_int, metavar="N",
                   help="compiler jobs run side by side (default: the number of CPUs)")
    mo = command("modelica", "write the Modelica package FingerSim (generated, self-contained)")
    mo.add_argument("--out", default="modelica", help="folder that receives FingerSim/ (default modelica)")
    v = command("validate", "validate every built FMU with fmpy (modelDescription, files, variables)")
    v.add_argument("--dir", default="fmu", help="folder of the built FMUs (default fmu)")
    s = command("study", "run a study (or all) into results/NAME/",
                "Run a study over the built FMUs: its report.md (the paper's numbers beside ours), "
                "metrics.json, CSV data and figures go to --out/NAME/, replacing the previous folder only "
                "when the study succeeded.")
    s.add_argument("name", metavar="NAME", help=f"one of {', '.join(STUDIES)}, or all")
    s.add_argument("--out", "--results", dest="out", default="results",
                   help="folder of the results folders (default results)")
    s.add_argument("--fmu-dir", default="fmu", help="folder of the built FMUs (default fmu)")
    a = command("all", "build the FMUs, write the Modelica package, validate, run every study "
                       "(what `make demo` runs)")
    a.add_argument("--out", default=".", help="folder that receives fmu/, modelica/ and results/ "
                                               "(default the current directory)")
    c = command(
        "compare", "compare a result (CSV or FMU run) with a reference, signal by signal",
        "Compare RESULT with REFERENCE at the reference's time points, each signal within "
        "|result - reference| <= atol + rtol |reference|. Default tolerances: atol = 1e-4 of the "
        "signal's range in the reference (at least 1e-3 of its largest magnitude; its nominal value if "
        "it is zero throughout), rtol = 0; a shipped reference brings its tolerance file. "
        "Exit status 0: every signal within tolerance, 1: a deviation, 2: a usage error.")
    c.add_argument("result", metavar="RESULT",
                   help="a CSV file as fmpy writes it, or an FMU (run at the reference's time points)")
    c.add_argument("reference", metavar="REFERENCE", help="a CSV file, or a model name for its shipped reference "
                                                          f"({', '.join(catalog.MODELS)})")
    c.add_argument("--rtol", type=float, help="relative tolerance of every signal (replaces the default 0)")
    c.add_argument("--atol", type=float, help="absolute tolerance of every signal, in its unit "
                                              "(replaces the default 1e-4 of its range)")
    c.add_argument("--tolerances", metavar="FILE", help='per-signal tolerance file (CSV "name","atol","rtol")')
    c.add_argument("--inputs", metavar="FILE", help="input CSV for an FMU result (default the shipped "
                                                    "reference's inputs)")
    c.add_argument("--interface", choices=("cs", "me"), help="interface of an FMU result (default cs)")
    c.add_argument("--plot", metavar="FILE.png", help="plot the worst signals into this image")
    c.add_argument("--worst", type=int, default=5, metavar="N", help="signals in the report (default 5)")
    c.add_argument("--no-report", dest="quiet_report", action="store_true", help="print no report, exit status only")
    x = command(
        "crosscheck", "write the FMUs with inputs and references in the FMI cross-check layout, "
                      "and run an importer on every case",
        "Write fmus/<2.0|3.0>/<cs|me>/<platform>/fingersim/<version>/<Model>/ (the FMU, "
        "<Model>_in.csv, <Model>_ref.csv, <Model>_ref.opt, ReadMe.md) under --out. With --importer, "
        "run that command on every case of this machine's platform and compare its output with "
        "the reference (per-signal tolerances as `fingersim compare`). Placeholders of the command: "
        + ", ".join("{" + p + "}" for p in crosscheck.PLACEHOLDERS)
        + ". Exit status 0: every case passed, 1: a case failed or the importer failed.")
    x.add_argument("--out", default="crosscheck", help="folder of the bundle (default crosscheck)")
    x.add_argument("--fmu-dir", default="fmu", help="folder of the built FMUs (default fmu)")
    x.add_argument("--model", action="append", metavar="NAME", help="only this model (repeatable)")
    x.add_argument("--fmi", type=int, action="append", choices=(2, 3), help="FMI version (default both)")
    x.add_argument("--importer", metavar="COMMAND",
                   help='importer command line, e.g. "python -m fmpy simulate {fmu} --interface-type {fmi_type} '
                        '--input-file {inputs} --output-file {output} --output-interval {step} '
                        '--relative-tolerance {rtol}"')
    x.add_argument("--platform", help="run the importer on the cases of this platform "
                                      f"(default this machine's: {fmpy_platform}, {fmpy_platform_tuple})")
    x.add_argument("--timeout", type=float, default=600.0, metavar="SECONDS", help="seconds per case (default 600)")
    r = command("references", "regenerate the shipped regression references from the built FMUs",
                "Simulate every model's FMI 3 FMU over its default experiment with the reference inputs and "
                "write <Model>_ref.csv, <Model>_in.csv and <Model>_tol.csv (what `make references` runs; "
                "review the diff before committing).")
    r.add_argument("--fmu-dir", default="fmu", help="folder of the built FMUs (default fmu)")
    r.add_argument("--out", default=str(references.REFERENCE_DIR),
                   help="folder of the references (default the package's)")
    sw = command("sweep", "run a sweep of FMU runs on dask.distributed, written per task "
                          "into --out (rerun to resume)")
    swk = sw.add_subparsers(dest="kind", required=True)
    g = swk.add_parser("grid", help="every combination of start values over one Co-Simulation FMU")
    g.add_argument("fmu", help="the .fmu file (FMI 2 or 3, Co-Simulation)")
    g.add_argument("--param", action="append", metavar="NAME=VALUES",
                   help="a swept start value: a,b,c or start:stop:count (repeatable)")
    g.add_argument("--set", action="append", metavar="NAME=VALUE", help="a start value common to every task")
    g.add_argument("--stop", type=float, required=True, help="stop time (s), from 0")
    g.add_argument("--step", type=float, required=True, help="communication step (s)")
    g.add_argument("--output", action="append", metavar="NAME", help="variable to record (default every output)")
    g.add_argument("--no-series", action="store_true", help="write the per-task summaries only")
    pop = swk.add_parser("population", help="the population sweep: the linkage and the no-load test over "
                                            "DIN 33402-2 hands (fingersim.population)")
    pop.add_argument("--fmu-dir", default="fmu", help="folder of the built FMUs (default fmu)")
    pop.add_argument("--percentiles", default="5,25,50,75,95",
                     help="DIN 33402-2 percentiles of the hands (default 5,25,50,75,95)")
    pop.add_argument("--subjects-per-sex", type=int, help="only the first subjects of Table 9 per sex")
    pop.add_argument("--fmi", type=int, choices=(2, 3), default=3, help="FMI version of the FMUs (default 3)")
    g.add_argument("--batch", type=int, help="tasks per dask task on a cluster (default: about "
                                             f"{sweep.BATCHES_PER_WORKER} batches per worker)")
    for q in (g, pop):
        q.add_argument("--out", required=True, help="the sweep's folder (rerun into it to resume)")
        q.add_argument("--scheduler", default=None,
                       help="'local' (default: a LocalCluster), 'serial' (this process), or the address of "
                            "a running dask scheduler, tcp://HOST:PORT")
        q.add_argument("--workers", type=int, help="worker processes of the LocalCluster (default: CPUs)")
        q.add_argument("--restart", action="store_true", help="discard what --out holds")
    return p


#: the commands and the options that name a folder or file they write
_OUTPUTS = {"build": ("out",), "modelica": ("out",), "study": ("out",), "all": ("out",),
            "crosscheck": ("out",), "references": ("out",)}


def _check_writable(folder):
    """A folder the command will write into: created if missing; a UserError if that is impossible."""
    p = Path(folder)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UserError(f"cannot write to {p}: a file of that name exists (give --out a folder)") from None
    except OSError as e:
        raise UserError(f"cannot write to {p}: {e.strerror or e}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise UserError(f"cannot write to {p}: permission denied")


def main(argv=None):
    """Run the ``fingersim`` command; return its exit status."""
    args = parser().parse_args(argv)
    _VERBOSITY[0] = args.verbosity
    progress.set_quiet(args.verbosity < 0)
    if getattr(args, "fmi", 1) is None:
        args.fmi = [2, 3]
    handlers = {"build": cmd_build, "validate": cmd_validate, "study": cmd_study, "all": cmd_all,
                "modelica": cmd_modelica, "sweep": cmd_sweep, "compare": cmd_compare,
                "references": cmd_references, "crosscheck": cmd_crosscheck}
    try:
        for name in _OUTPUTS.get(args.command, ()):
            _check_writable(getattr(args, name))
        if getattr(args, "plot", None):
            _check_writable(Path(args.plot).parent)
        return handlers[args.command](args)
    except FingersimError as e:
        # one line: the first line of the message (a compiler log follows on the next lines)
        print(f"fingersim: error: {_one_line(e)}", file=sys.stderr)
        return e.exit_status
    except OSError as e:   # a file or folder that cannot be read or written
        print(f"fingersim: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("fingersim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
