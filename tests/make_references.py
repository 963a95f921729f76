"""Regenerate the FMU regression references in tests/reference/<Model>/.

Run `make references` (it builds the FMUs first). Each reference is the
default experiment of one FMU in one interface, simulated with fmpy, every
output recorded. Review the diff before committing new references.
"""

import sys
from pathlib import Path

from fmpy.util import write_csv

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from reference_runs import reference_run, CASES  # noqa: E402


def main():
    for model, version, iface in CASES:
        res = reference_run(ROOT / "fmu", model, version, iface)
        out = ROOT / "tests" / "reference" / model / f"fmi{version}_{iface}.csv"
        out.parent.mkdir(parents=True, exist_ok=True)
        write_csv(str(out), res)
        print(f"wrote {out.relative_to(ROOT)} ({len(res)} rows)")


if __name__ == "__main__":
    main()
