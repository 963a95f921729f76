"""Writing study and simulation results."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

__all__ = ["write_csv", "write_rows"]


def write_csv(path, columns, names=None, fmt="%.17g"):
    """Write columns of numbers as CSV with a header line.

    Parameters
    ----------
    path : str or path-like
    columns : mapping or numpy structured array
        Column name -> 1-D array (all of one length), or a structured array.
    names : sequence of str, optional
        The columns to write, in order (default: all).
    fmt : str
        Number format (default: exact round trip of doubles).
    """
    if names is None:
        names = list(columns.dtype.names) if hasattr(columns, "dtype") and columns.dtype.names \
            else list(columns)
    if not names:
        raise ValueError("write_csv: no columns to write")
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    np.savetxt(os.fspath(path), data, delimiter=",", header=",".join(names), comments="", fmt=fmt)


def write_rows(path: str | os.PathLike, rows: Iterable[Mapping], keys: Sequence[str],
               float_format: str = ".10g") -> None:
    """Write rows (dicts of numbers and strings) as CSV with a header line.

    Parameters
    ----------
    path : str or path-like
    rows : iterable of dict
        One dict a row; every key of ``keys`` must be in it.
    keys : sequence of str
        The columns, in order (the header line).
    float_format : str
        Format specification of the floats (default: 10 significant digits);
        everything else is written with ``str``.
    """
    with open(os.fspath(path), "w") as fh:
        fh.write(",".join(keys) + "\n")
        for r in rows:
            fh.write(",".join(format(r[k], float_format) if isinstance(r[k], float) else str(r[k]) for k in keys)
                     + "\n")
