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
    """Models cannot be composed (an input not connected, a connection to no output, an algebraic loop)."""


def _signals(m):
    """The names a model offers to connections: its outputs and its output states."""
    return [v.name for v in m.outputs + [s for s in m.states + m.discretes if s.output]]


def check_connections(name, components, connections):
    """Check the instances and the connections of a composition.

    Every instance name is an identifier used once, every input of every
    component is connected, every connection names an input of a component
    and an output (or output state) of a component. The order of the
    components does not matter; algebraic loops are found by :func:`compose`.
    """
    insts = [inst for inst, _ in components]
    dup = sorted({i for i in insts if insts.count(i) > 1})
    if dup:
        raise CompositionError(f"example {name}: instance names used twice: {', '.join(dup)}")
    outs = {f"{inst}.{s}" for inst, m in components for s in _signals(m)}
    ins = {f"{inst}.{v.name}" for inst, m in components for v in m.inputs}
    for inst, m in components:
        for v in m.inputs:
            src = connections.get(f"{inst}.{v.name}")
            if src is None:
                raise CompositionError(f"example {name}: input {inst}.{v.name} is not connected")
            if src not in outs:
                raise CompositionError(
                    f"example {name}: {inst}.{v.name} is connected to {src}, which is not an output of "
                    f"a component (outputs: {', '.join(sorted(outs))})")
    for dst in connections:
        if dst not in ins:
            raise CompositionError(f"example {name}: {dst} is not an input of a component "
                                   f"(inputs: {', '.join(sorted(ins))})")


def compose(name: str, components: Sequence[tuple[str, Model]], connections: Mapping[str, str],
            description: str = "", start_time: float = 0.0, stop_time: float = 1.0, interval: float = 1e-3,
            documentation: str = "") -> Model:
    """One model of connected models.

    The components may be given in any order and the connections may form
    loops, as long as every loop passes a component whose output there does
    not depend on its inputs at the same instant (a state, a discrete state
    such as a sample-and-hold, or an output of those alone). A loop of direct
    feedthrough (an algebraic loop) is an error naming the loop.

    Parameters
    ----------
    name : str
        Name of the composed model.
    components : sequence of (str, Model)
        ``(instance, Model)`` pairs; the composed variables keep this order.
    connections : dict
        ``'instance.input'`` -> ``'instance.output'``; every input must be connected.
    description, documentation : str
    start_time, stop_time, interval : float
        The default experiment of the composed model.

    Returns
    -------
    Model
        Parameters, states, discrete states, implicit and linear unknowns,
        outputs, assertions and branch indicators of every component, named
        ``instance_variable``; its inputs are none (every input is connected).

    Raises
    ------
    CompositionError
        An input not connected, a connection to no output, components of
        different sample periods, an unsupported variable kind, an algebraic
        loop.
    """
    check_connections(name, components, connections)
    flat = Model(name, description, start_time, stop_time, interval,
                 documentation=documentation)
    flat.newton_tolerance = min(m.newton_tolerance for _, m in components)
    signal, held = {}, {}
    for inst, m in components:
        _add_component(flat, name, inst, m, signal, held)
    order = _feedthrough_order(name, flat, held, signal, connections)
    old, new = [], []
    for dst in order:
        e = ca.substitute(signal[connections[dst]], ca.vertcat(*old), ca.vertcat(*new)) if old \
            else signal[connections[dst]]
        old.append(held[dst])
        new.append(e)
    flat.substitute(ca.vertcat(*old), ca.vertcat(*new))
    flat.linear_systems = _linear_order(name, flat)
    return flat.validate()


def _add_component(flat, name, inst, m, signal, held):
    """Add the variables and equations of one component; its inputs become placeholders in ``held``."""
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
        # the connection is closed when every component is in (the source may come later)
        old.append(v.sym)
        held[f"{inst}.{v.name}"] = ca.SX.sym(f"{pre}{v.name}__in")
        new.append(held[f"{inst}.{v.name}"])
    for v in m.states:
        x0 = sub(m.state_start(v.name))
        old.append(v.sym)
        new.append(flat.add_state(pre + v.name, x0, v.unit, v.description,
                                  display_unit=v.display_unit, min=v.min, max=v.max,
                                  output=v.output, nominal=v.nominal))
    if m.discretes:
        if flat.sample_period is not None and flat.sample_period != m.sample_period:
            raise CompositionError(
                f"example {name}: {inst} samples every {m.sample_period:g} s, another "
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
    for b, desc in m.branches:
        flat.add_branch(sub(b), f"{inst}: {desc}")


def _names(e):
    return {s.name() for s in ca.symvar(ca.SX(e))}


def _feedthrough_order(name, flat, held, signal, connections):
    """The connected inputs in an order in which each one's source needs only earlier ones.

    A source depends on an input placeholder directly, through a linear
    unknown whose system uses it, or through the implicit unknowns if any
    residual uses it. A cycle is an algebraic loop.
    """
    by_sym = {held[d].name(): d for d in held}
    resid = set().union(*[_names(e) for e, _ in flat.residuals]) if flat.residuals else set()
    implicits = {v.name for v in flat.implicits}
    lin = {}
    for ls in flat.linear_systems:
        uses = _names(ls.A) | _names(ls.b)
        for n in ls.names:
            lin[n] = uses

    def inputs_of(names, seen):
        out = set()
        for n in names:
            if n in seen:
                continue
            seen.add(n)
            if n in by_sym:
                out.add(by_sym[n])
            elif n in lin:
                out |= inputs_of(lin[n], seen)
            elif n in implicits:
                out |= inputs_of(resid, seen)
        return out
    needs = {d: inputs_of(_names(signal[connections[d]]), set()) for d in held}
    order, state = [], {}

    def visit(d, path):
        if state.get(d) == "done":
            return
        if state.get(d) == "open":
            loop = path[path.index(d):] + [d]
            raise CompositionError(
                f"example {name}: algebraic loop (every connection on it has direct feedthrough): "
                + " <- ".join(f"{x} = {connections[x]}" for x in loop[:-1])
                + "; break it with a state or a sample-and-hold (fingersim.models.sources.sample_delay)")
        state[d] = "open"
        for e in sorted(needs[d]):
            visit(e, path + [d])
        state[d] = "done"
        order.append(d)
    for d in held:
        visit(d, [])
    return order


def _linear_order(name, flat):
    """The linear systems ordered so that each uses only the unknowns of earlier ones."""
    systems = list(flat.linear_systems)
    owner = {n: k for k, ls in enumerate(systems) for n in ls.names}
    uses = [{owner[n] for n in _names(ls.A) | _names(ls.b) if n in owner} - {k} for k, ls in enumerate(systems)]
    out, done = [], set()
    while len(out) < len(systems):
        ready = [k for k in range(len(systems)) if k not in done and uses[k] <= done]
        if not ready:
            rest = [systems[k].description for k in range(len(systems)) if k not in done]
            raise CompositionError(f"example {name}: the linear systems {rest} use each other's unknowns "
                                   "(an algebraic loop through linear solves)")
        done.add(ready[0])
        out.append(systems[ready[0]])
    return out


@dataclass
class Example:
    """A composition of generated blocks that reproduces a paper case.

    ``components`` are ``(instance, Model)`` pairs (the diagram places them
    in this order, left to right); ``connections`` map
    ``'instance.input'`` to ``'instance.output'``. Every input must be
    connected; loops must pass a state or a sample-and-hold (see :func:`compose`).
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
