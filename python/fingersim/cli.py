"""The ``fingersim`` command line: argument parsing and messages only."""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

from fmpy.validation import validate_fmu

from . import catalog, population, runner, sweep
from .cosim.single import fmu_description
from .errors import FingersimError, UserError
from .export.fmu.builder import PLATFORMS, build_fmus
from .export.fmu.docs import interface_markdown

__all__ = ["main", "UserError", "STUDIES"]

STUDIES = runner.STUDIES


def _one_line(e):
    text = str(e.args[0]) if len(e.args) == 1 else str(e)
    return text.strip().splitlines()[0] if text.strip() else type(e).__name__


def _progress(msg):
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
        raise UserError(f"unknown platform {unknown[0] if unknown else requested!r}; "
                        f"known: {', '.join(PLATFORMS)}")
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
        raise UserError(f"unknown model {unknown[0]!r}; known: {', '.join(catalog.MODELS)}")
    platforms = _build_platforms(getattr(args, "platforms", None))
    out = Path(args.out)
    built = [catalog.build(name) for name in names]
    t0 = time.time()

    def report(path, made):
        _progress(f"built {path} [{', '.join(made)}] ({time.time() - t0:.1f} s)")
    build_fmus([(m, v, out / f"fmi{v}" / f"{m.name}.fmu") for m in built for v in args.fmi],
               platforms=platforms, jobs=getattr(args, "jobs", None), progress=report)
    if not args.model:
        (out / "README.md").write_text(interface_markdown(built, [PLATFORMS[n] for n in platforms]))
    return 0


def cmd_validate(args):
    fmus = sorted(Path(args.dir).glob("fmi*/*.fmu"))
    if not fmus:
        raise UserError(f"no FMUs under {args.dir}/fmi2 or {args.dir}/fmi3: run `fingersim build` first")
    bad = 0
    for f in fmus:
        problems = validate_fmu(str(f))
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
    return 0


def cmd_modelica(args):
    written = catalog.write_modelica(Path(args.out))
    _progress(f"wrote {len(written)} files under {Path(args.out) / 'FingerSim'}")
    return 0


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
                          workers=args.workers, restart=args.restart)
    _sweep_summary("grid", res)
    return 0


def parser():
    p = argparse.ArgumentParser(prog="fingersim", description=__doc__.splitlines()[0] if __doc__ else None)
    sub = p.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build FMUs (FMI 2 and 3) of every model into fmu/")
    b.add_argument("--model", action="append", help="only this model (repeatable)")
    b.add_argument("--fmi", type=int, action="append", choices=(2, 3), help="FMI version (default both)")
    b.add_argument("--out", default="fmu", help="output folder (default fmu)")
    b.add_argument("--platforms", metavar="LIST",
                   help="comma-separated binaries to compile: linux64 (gcc), win64 (x86_64-w64-mingw32-gcc), "
                        "aarch64-linux (aarch64-linux-gnu-gcc; FMI 3 only); "
                        "default every platform whose compiler is installed")
    b.add_argument("--jobs", "-j", type=_positive_int, metavar="N",
                   help="compiler jobs run side by side (default: the number of CPUs)")
    mo = sub.add_parser("modelica", help="regenerate the Modelica package modelica/FingerSim")
    mo.add_argument("--out", default="modelica", help="folder that receives FingerSim/ (default modelica)")
    v = sub.add_parser("validate", help="validate every built FMU with fmpy")
    v.add_argument("--dir", default="fmu")
    s = sub.add_parser("study", help="run a study (or all) into results/NAME/")
    s.add_argument("name", help=f"one of {', '.join(STUDIES)}, all")
    s.add_argument("--out", "--results", dest="out", default="results",
                   help="folder of the results folders (default results)")
    s.add_argument("--fmu-dir", default="fmu")
    a = sub.add_parser("all", help="build the FMUs, regenerate the Modelica package, validate, "
                                   "run every study (what `make demo` runs)")
    a.add_argument("--out", default=".", help="folder that receives fmu/, modelica/ and results/ "
                                               "(default the current directory)")
    sw = sub.add_parser("sweep", help="run a sweep of FMU runs on dask.distributed, written per task "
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
    pop.add_argument("--fmu-dir", default="fmu")
    pop.add_argument("--percentiles", default="5,25,50,75,95")
    pop.add_argument("--subjects-per-sex", type=int, help="only the first subjects of Table 9 per sex")
    pop.add_argument("--fmi", type=int, choices=(2, 3), default=3, help="FMI version of the FMUs (default 3)")
    for q in (g, pop):
        q.add_argument("--out", required=True, help="the sweep's folder (rerun into it to resume)")
        q.add_argument("--scheduler", default=None,
                       help="'local' (default: a LocalCluster), 'serial' (this process), or the address of "
                            "a running dask scheduler, tcp://HOST:PORT")
        q.add_argument("--workers", type=int, help="worker processes of the LocalCluster (default: CPUs)")
        q.add_argument("--restart", action="store_true", help="discard what --out holds")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    if getattr(args, "fmi", 1) is None:
        args.fmi = [2, 3]
    handlers = {"build": cmd_build, "validate": cmd_validate, "study": cmd_study, "all": cmd_all,
                "modelica": cmd_modelica, "sweep": cmd_sweep}
    try:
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
