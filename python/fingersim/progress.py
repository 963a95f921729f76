"""Progress bars: shown only when stderr is a terminal, never under ``fingersim -q``.

Every progress bar of fingersim is made by :func:`bar`, so logs of a
non-interactive run (CI, ``make demo > log``) carry no bar frames.
"""

from __future__ import annotations

from tqdm import tqdm

__all__ = ["bar", "set_quiet"]

_QUIET = [False]


def set_quiet(quiet=True):
    """Show no progress bar at all (the command line's ``-q``)."""
    _QUIET[0] = bool(quiet)


def bar(iterable=None, **kw):
    """A tqdm progress bar that is disabled when stderr is not a terminal (or when quiet).

    Parameters
    ----------
    iterable : iterable, optional
    **kw
        tqdm's options (``total``, ``desc``, ``unit``, ``leave``...).
    """
    return tqdm(iterable, disable=True if _QUIET[0] else None, **kw)
