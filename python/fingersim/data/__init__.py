"""Published tables of the two papers, as CSV files (see SOURCES.md)."""

from __future__ import annotations

import csv
from importlib import resources

__all__ = ["read_table", "table_path"]


def table_path(name):
    """Path of the packaged CSV ``name`` (without or with ``.csv``)."""
    fname = name if name.endswith(".csv") else name + ".csv"
    path = resources.files(__name__).joinpath(fname)
    if not path.is_file():
        raise FileNotFoundError(f"no packaged table {fname!r}")
    return path


def read_table(name):
    """Rows of a packaged CSV as a list of dicts; numeric cells become floats."""
    rows = []
    with table_path(name).open(newline="") as fh:
        for row in csv.DictReader(fh):
            out = {}
            for k, v in row.items():
                try:
                    out[k] = float(v)
                except (TypeError, ValueError):
                    out[k] = v
            rows.append(out)
    return rows
