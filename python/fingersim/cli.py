"""The ``fingersim`` command line: argument parsing and messages only."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fmpy.validation import validate_fmu

from . import catalog, runner
from .errors import FingersimError, UserError
from .export.fmu.builder import PLATFORMS, build_fmu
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


def cmd_build(args):
    names = args.model or catalog.names()
    unknown = [n for n in names if n not in catalog.MODELS]
    if unknown:
        raise UserError(f"unknown model {unknown[0]!r}; known: {', '.join(catalog.MODELS)}")
    platforms = _build_platforms(getattr(args, "platforms", None))
    out = Path(args.out)
    built = []
    for name in names:
        model = catalog.build(name)
        for v in args.fmi:
            t0 = time.time()
            path = build_fmu(model, v, out / f"fmi{v}" / f"{name}.fmu", platforms=platforms)
            made = [n for n in platforms if PLATFORMS[n].supports(v)]
            _progress(f"built {path} [{', '.join(made)}] ({time.time() - t0:.1f} s)")
        built.append(model)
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
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    if getattr(args, "fmi", 1) is None:
        args.fmi = [2, 3]
    handlers = {"build": cmd_build, "validate": cmd_validate, "study": cmd_study, "all": cmd_all,
                "modelica": cmd_modelica}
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
