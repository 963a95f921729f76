"""Composition of connected models into one model definition.

:func:`compose` connects model definitions output to input by name and
returns one flat :class:`~fingersim.model.Model` (variables named
``instance_variable``) that simulates the whole signal flow at once: the
monolithic reference of a co-simulation and of a Modelica example.
:class:`Example` is such a composition with an experiment (the Modelica
examples of the catalog).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca

from .errors import DefinitionError
from .model import Model

__all__ = ["Example", "compose", "check_connections", "CompositionError", "SUPPORTED_KINDS"]

#: the variable kinds a composed component may have
SUPPORTED_KINDS = frozenset(("parameter", "input", "state", "discrete", "implicit", "linear", "output"))


class CompositionError(DefinitionError, ValueError):
    """Models cannot be composed (an input not connected, a connection to no earlier output)."""


def check_connections(name, components, connections):
    """Check that every input of every component is connected to an output of an earlier one."""
    outs = set()
    for inst, m in components:
        for v in m.inputs:
            src = connections.get(f"{inst}.{v.name}")
            if src is None:
                raise CompositionError(f"example {name}: input {inst}.{v.name} is not connected")
            if src not in outs:
                raise CompositionError(
                    f"example {name}: {inst}.{v.name} is connected to {src}, which is not an "
                    "output of an earlier component")
        for v in m.outputs + [s for s in m.states + m.discretes if s.output]:
            outs.add(f"{inst}.{v.name}")


def compose(name: str, components: Sequence[tuple[str, Model]], connections: Mapping[str, str],
            description: str = "", start_time: float = 0.0, stop_time: float = 1.0, interval: float = 1e-3,
            documentation: str = "") -> Model:
    """One model of connected models.

    Parameters
    ----------
    name : str
        Name of the composed model.
    components : sequence of (str, Model)
        ``(instance, Model)`` pairs in signal-flow order (the inputs of a
        component come from earlier ones).
    connections : dict
        ``'instance.input'`` -> ``'instance.output'``; every input must be connected.
    description, documentation : str
    start_time, stop_time, interval : float
        The default experiment of the composed model.

    Returns
    -------
    Model
        Parameters, states, discrete states, implicit and linear unknowns
        and outputs of every component, named ``instance_variable``; its
        inputs are none (every input is connected).
    """
    check_connections(name, components, connections)
    flat = Model(name, description, start_time, stop_time, interval,
                 documentation=documentation)
    flat.newton_tolerance = min(m.newton_tolerance for _, m in components)
    signal = {}
    for inst, m in components:
        for v in m.variables:
            if v.kind not in SUPPORTED_KINDS:
                raise CompositionError(f"{m.name}: variables of kind {v.kind!r} are not supported")
        old, new = [m.t], [flat.t]

        def sub(e):
            return ca.substitute(ca.SX(e), ca.vertcat(*old), ca.vertcat(*new))
        pre = inst + "_"
        for v in m.parameters:
            old.append(v.sym)
            new.append(flat.add_parameter(pre + v.name, v.start, v.unit, v.description,
                                          display_unit=v.display_unit, min=v.min, max=v.max,
                                          tunable=v.tunable))
        for v in m.inputs:
            old.append(v.sym)
            new.append(signal[connections[f"{inst}.{v.name}"]])
        for v in m.states:
            x0 = sub(m.state_start(v.name))
            old.append(v.sym)
            new.append(flat.add_state(pre + v.name, x0, v.unit, v.description,
                                      display_unit=v.display_unit, min=v.min, max=v.max,
                                      output=v.output, nominal=v.nominal))
        if m.discretes:
            if flat.sample_period is not None and flat.sample_period != m.sample_period:
                raise CompositionError(
                    f"example {name}: {inst} samples every {m.sample_period:g} s, an earlier "
                    f"component every {flat.sample_period:g} s (one sample period per example)")
            flat.sample_period = m.sample_period
        for v in m.discretes:
            old.append(v.sym)
            new.append(flat.add_discrete_state(pre + v.name, v.start, v.unit, v.description,
                                               display_unit=v.display_unit, output=v.output))
        for v in m.implicits:
            old.append(v.sym)
            new.append(flat.add_implicit(pre + v.name, v.start, v.unit, v.description,
                                         display_unit=v.display_unit, nominal=v.nominal))
        for ls in m.linear_systems:
            units = [m.variable(n).unit for n in ls.names]
            A, b = sub(ls.A), sub(ls.b)
            syms = flat.add_linear([pre + n for n in ls.names], A, b, ls.description,
                                   unit=units, display_unit=m.variable(ls.names[0]).display_unit)
            for k, n in enumerate(ls.names):
                old.append(m.variable(n).sym)
                new.append(syms[k])
        for v in m.states:
            flat.set_derivative(pre + v.name, sub(m.der(v.name)))
            signal[f"{inst}.{v.name}"] = flat.variable(pre + v.name).sym
        hx = m.update_expr()
        for k, v in enumerate(m.discretes):
            flat.set_update(pre + v.name, sub(hx[k]))
            if v.output:
                signal[f"{inst}.{v.name}"] = flat.variable(pre + v.name).sym
        for (e, desc), unit in zip(m.residuals, m.residual_units):
            flat.add_residual(sub(e), f"{inst}: {desc}", unit=unit)
        for v in m.outputs:
            e = sub(m.output_expr(v.name))
            flat.add_output(pre + v.name, e, v.unit, v.description, display_unit=v.display_unit,
                            min=v.min, max=v.max)
            signal[f"{inst}.{v.name}"] = e
        for a in m.assertions:
            flat.add_assertion(sub(a.condition), f"{inst}: {a.message}")
    return flat.validate()


@dataclass
class Example:
    """A composition of generated blocks that reproduces a paper case.

    ``components`` are ``(instance, Model)`` pairs in signal-flow order (the
    inputs of a component come from earlier ones); ``connections`` map
    ``'instance.input'`` to ``'instance.output'``. Every input must be
    connected.
    """

    name: str
    description: str
    components: list
    connections: dict
    stop_time: float
    interval: float
    tolerance: float = 1e-10
    start_time: float = 0.0
    documentation: str = ""
    paths: dict = field(default_factory=dict)   # instance -> class path

    def check(self):
        check_connections(self.name, self.components, self.connections)
        return self

    def flat_model(self):
        """The example as one CasADi :class:`~fingersim.model.Model` (names ``instance_var``).

        The reference for the Modelica run: its outputs are every output of
        every component, its states every state (and manifold unknown) of
        every component.
        """
        self.check()
        return compose(self.name, self.components, self.connections, self.description,
                       start_time=self.start_time, stop_time=self.stop_time, interval=self.interval,
                       documentation=self.documentation)
