"""Every FMU's default experiment against its committed reference (fmpy result validation).

Regenerate the references with `make references` after an intended change.
"""

from pathlib import Path

import pytest
from fmpy.util import read_csv, validate_result

from reference_runs import CASES, reference_run

REF = Path(__file__).resolve().parent / "reference"


@pytest.mark.parametrize("model,version,iface", CASES)
def test_matches_reference(fmu_dir, model, version, iface):
    ref_file = REF / model / f"fmi{version}_{iface}.csv"
    assert ref_file.is_file(), f"missing reference {ref_file}: run `make references`"
    reference = read_csv(str(ref_file))
    result = reference_run(fmu_dir, model, version, iface)
    assert set(reference.dtype.names) == set(result.dtype.names)
    assert validate_result(result, reference, stop_time=float(reference["time"][-1])) == 0
