"""The exceptions of fingersim: one root, :class:`FingersimError`.

Every exception that fingersim raises on purpose derives from
:class:`FingersimError`, so ``except fingersim.FingersimError`` catches all of
them. Two narrow branches tell what went wrong, and the command line maps
them to its exit status (:attr:`FingersimError.exit_status`):

- :class:`UserError` (exit status 2): a mistake in what was asked: an unknown
  model, parameter, variable or study name, a bad value, a missing file;
- :class:`DefinitionError` (exit status 1): a model definition, a controller
  design or an export that cannot be what it claims (bad names, unknown
  units, unsupported operations);
- :class:`ComputationError` (exit status 1): building, solving or simulating
  failed (a compiler error, no Newton convergence, an integrator failure, a
  non-finite value).

The exceptions of the modules keep their names and their former
built-in bases (``ValueError``, ``KeyError``, ``RuntimeError``,
``FileNotFoundError``), so code that caught those still works.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["FingersimError", "UserError", "DefinitionError", "ComputationError", "UnknownNameError",
           "UnknownParameterError", "UnknownVariableError", "did_you_mean"]


class FingersimError(Exception):
    """The root of every exception that fingersim raises."""

    #: exit status of the ``fingersim`` command when this error ends it
    exit_status = 1


class UserError(FingersimError):
    """A mistake in what was asked (unknown name, bad value, missing file)."""

    exit_status = 2


class DefinitionError(FingersimError):
    """A model definition, design or export is not valid."""


class ComputationError(FingersimError):
    """Building, solving or simulating failed."""


class UnknownNameError(UserError, KeyError):
    """A name (model, study, parameter, variable, instance) that does not exist where it was used.

    Every "unknown ..." mistake of fingersim is one of its subclasses and
    reads the same way: build it with :meth:`of`, which names the owner,
    suggests the closest known name and lists the known ones.
    """

    #: what kind of name the class stands for, as the message says it
    kind = "name"

    @classmethod
    def of(cls, name, known: Iterable = (), where: str | None = None, kind: str | None = None):
        """The error for ``name``, not one of ``known`` (of ``where``, e.g. a model name).

        Parameters
        ----------
        name : str
            The name that was asked for.
        known : iterable of str
            The names that exist there (listed in the message; the closest is suggested).
        where : str, optional
            The owner of the names (a model, an instance, an FMU), put in front.
        kind : str, optional
            The kind of name, instead of the class's :attr:`kind`.

        Returns
        -------
        UnknownNameError
            An instance of ``cls`` (raise it).
        """
        known = [str(k) for k in known]
        msg = (f"{where}: " if where else "") + f"unknown {kind or cls.kind} {name!r}{did_you_mean(name, known)}"
        msg += f"; known: {', '.join(known)}" if known else "; there are none"
        err = cls(msg)
        err.name, err.known = name, known
        return err

    def __str__(self):
        # KeyError would print the message in quotes
        return str(self.args[0]) if self.args else ""


class UnknownParameterError(UnknownNameError):
    """A parameter name that the model (or FMU) does not have."""

    kind = "parameter"


class UnknownVariableError(UnknownNameError):
    """A variable (input, output, state) name that the model, FMU or instance does not have."""

    kind = "variable"


def _closest(name, known):
    """The known name closest to a misspelt ``name`` (case first ignored if that finds it), or None."""
    known = [str(k) for k in known]
    text = str(name)
    lower = {k.lower(): k for k in reversed(known)}
    if text.lower() in lower:
        return lower[text.lower()]
    close = difflib.get_close_matches(text, known, n=1, cutoff=0.6)
    if close:
        return close[0]
    hit = difflib.get_close_matches(text.lower(), list(lower), n=1, cutoff=0.6)
    return lower[hit[0]] if hit else None


def did_you_mean(name, known) -> str:
    """``" (did you mean 'X'?)"`` for the known name closest to a misspelt ``name``, else ``""``
    (for the one-line messages of unknown names; :meth:`UnknownNameError.of` uses the same search)."""
    close = _closest(name, known)
    return f" (did you mean {close!r}?)" if close is not None else ""
