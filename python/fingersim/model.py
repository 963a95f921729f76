"""The model definition: the one source of truth of every fingersim model.

A :class:`Model` holds

* variables with full metadata (name, causality, variability, unit,
  display unit, start, min, max, description), and
* CasADi expressions over the symbols of those variables:

  - explicit states ``der(x) = f(t, x, u, p, z, v)``,
  - outputs ``y = g(t, x, u, p, z, v)``,
  - implicit unknowns ``z`` defined by residuals ``0 = r(t, x, u, p, z)``
    with a warm-startable initial guess (solved by Newton's method),
  - linear unknowns ``v`` defined by linear systems ``A v = b`` whose
    coefficients may depend on everything above (and on earlier linear
    unknowns); they are kept as linear systems so that every exporter can
    write them as what they are (a factorised solve in C, a linear equation
    system in Modelica),
  - discrete states ``xd`` updated at the instants ``t = t0 + k * sample_period``
    (t0 the start time of the simulation)
    by ``xd+ = h(t, x, u, p, z, xd)`` (sampled-data controllers); every
    other expression may use them (they are held between samples),
  - assertions: conditions that must hold, each with a message.

Everything else of the project (C kernels, modelDescription.xml, Modelica
text, documentation, linearisation) is generated from this structure; the
model modules under :mod:`fingersim.models` build it and contain physics
only.
"""

from __future__ import annotations

import keyword
import math
import re
from dataclasses import dataclass, field

import casadi as ca

from .units import check_unit, check_display_unit
from .errors import DefinitionError

__all__ = ["Variable", "Model", "ModelDefinitionError"]

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: longest variable / model name (FMI tools and C identifiers stay well inside it)
MAX_NAME_LENGTH = 64
#: names the FMU runtime appends to every model with states (its solver settings)
RESERVED_NAMES = frozenset({"time", "cs_rtol", "cs_method"})
#: characters a description or message may not hold: C0 controls except tab, DEL, C1 controls
#: (they break XML 1.0 or the generated C strings)
_CONTROL = re.compile(r"[\x00-\x08\x0a-\x1f\x7f-\x9f]")


def check_text(owner, field, text):
    """Refuse a description or message that cannot be written to XML and C as it is."""
    if not isinstance(text, str):
        raise ModelDefinitionError(f"{owner}: {field} must be a string, not {type(text).__name__}")
    m = _CONTROL.search(text)
    if m:
        raise ModelDefinitionError(f"{owner}: {field} contains the control character "
                                   f"{m.group()!r} at position {m.start()}")
    return text


class ModelDefinitionError(DefinitionError, ValueError):
    """A model definition is inconsistent (bad name, unit, size, missing equation)."""


@dataclass
class Variable:
    """One scalar variable of a model.

    Parameters
    ----------
    name : str
        Identifier, unique in the model.
    kind : str
        Role in the equations: ``'parameter'``, ``'input'``, ``'state'``,
        ``'discrete'`` (xd), ``'output'``, ``'implicit'`` (z) or ``'linear'`` (v).
    unit : str
        SI unit in Modelica syntax (``'m'``, ``'rad/s'``, ``'N.m'``).
    description : str
        One line saying what the variable is.
    start : float, optional
        Start value (parameters, inputs), initial guess (implicit unknowns).
    display_unit : str, optional
        Unit a tool should show (``'mm'``, ``'deg'``).
    min, max : float, optional
        Inclusive bounds.
    tunable : bool
        Parameters only: may change during a simulation.
    output : bool
        States only: also exposed as an FMI/Modelica output.
    nominal : float
        Typical magnitude (scaling of tolerances).
    """

    name: str
    kind: str
    unit: str
    description: str
    start: float | None = None
    display_unit: str | None = None
    min: float | None = None
    max: float | None = None
    tunable: bool = False
    output: bool = False
    nominal: float = 1.0
    sym: ca.SX | None = field(default=None, repr=False)


@dataclass
class LinearSystem:
    """Linear unknowns ``v`` defined by ``A v = b`` (A square, regular)."""

    names: list
    A: ca.SX
    b: ca.SX
    description: str


@dataclass
class Assertion:
    """A condition (CasADi boolean expression) that must hold, and its message."""

    condition: ca.SX
    message: str


def block_solve(A, b):
    """The solution of ``A v = b`` (SX) by substitution over the blocks of A's pattern.

    The block-triangular form of A's sparsity (Dulmage-Mendelsohn, CasADi
    ``Sparsity.btf``) splits the unknowns into blocks, each solved once
    the blocks it uses are: a 1 x 1 block by one division, a
    2 x 2 block by Cramer's rule, a larger one by CasADi's dense solve (QR).
    Systems with the same A share every block factor, so once common
    subexpressions are merged the factorization is computed once for all
    of them (the velocity, acceleration and sensitivity solves of a
    linkage). A dense A is one block: ``ca.solve``.
    """
    n = A.shape[0]
    nb, rowperm, colperm, rowblock, colblock, _, _ = A.sparsity().btf()
    if nb <= 1:
        return ca.densify(ca.solve(A, b))
    blocks = [(list(rowperm[rowblock[k]:rowblock[k + 1]]), list(colperm[colblock[k]:colblock[k + 1]]))
              for k in range(nb)]
    v = [None] * n
    while blocks:
        # the next block is one whose rows use no unknown of another unsolved block
        for k, (rows, cols) in enumerate(blocks):
            used = {j for i in rows for j in range(n) if A.sparsity().has_nz(i, j)}
            solved = [j for j in used if j not in cols]
            if all(v[j] is not None for j in solved):
                break
        else:
            return ca.densify(ca.solve(A, b))   # no block-triangular order: one dense solve
        blocks.pop(k)
        rhs = b[rows]
        if solved:
            rhs = rhs - ca.mtimes(A[rows, solved], ca.vertcat(*[v[j] for j in solved]))
        blk = A[rows, cols]
        if len(cols) == 1:
            sol = [rhs[0] / blk[0, 0]]
        elif len(cols) == 2:
            det = blk[0, 0] * blk[1, 1] - blk[0, 1] * blk[1, 0]
            sol = [(rhs[0] * blk[1, 1] - blk[0, 1] * rhs[1]) / det,
                   (blk[0, 0] * rhs[1] - rhs[0] * blk[1, 0]) / det]
        else:
            x = ca.solve(blk, rhs)
            sol = [x[i] for i in range(len(cols))]
        for j, e in zip(cols, sol):
            v[j] = e
    return ca.densify(ca.vertcat(*v))


class Model:
    """A model definition (variables plus CasADi equations).

    Parameters
    ----------
    name : str
        Model identifier (also the FMU's model identifier).
    description : str
        One sentence for documentation and the FMU.
    start_time, stop_time, step_size : float
        The default experiment.
    documentation : str
        Longer text (Markdown-ish plain text) for the FMU documentation and
        the Modelica ``Documentation`` annotation.

    Examples
    --------
    >>> m = Model('Decay', 'exponential decay')
    >>> k = m.add_parameter('k', 2.0, '1/s', 'rate constant', min=0.0)
    >>> x = m.add_state('x', 1.0, '1', 'the decaying quantity', output=True)
    >>> m.set_derivative('x', -k * x)
    >>> m.validate()
    """

    def __init__(self, name: str, description: str, start_time: float = 0.0, stop_time: float = 1.0,
                 step_size: float = 1e-3, documentation: str = "", version: str = "0.1.0") -> None:
        if not isinstance(name, str) or not _IDENT.match(name) or len(name) > MAX_NAME_LENGTH:
            raise ModelDefinitionError(f"model name {name!r} is not an identifier of at most "
                                       f"{MAX_NAME_LENGTH} characters")
        check_text(name, "description", description)
        self.name = name
        self.description = description
        self.documentation = documentation
        self.version = version
        self.start_time = float(start_time)
        self.stop_time = float(stop_time)
        self.step_size = float(step_size)
        self.t = ca.SX.sym("time")
        self.variables: list[Variable] = []
        self._by_name: dict[str, Variable] = {}
        self._der: dict[str, ca.SX] = {}
        self._x0: dict[str, ca.SX] = {}
        self._outputs: dict[str, ca.SX] = {}
        self.residuals: list[tuple[ca.SX, str]] = []
        #: unit of each residual (None: not declared), in the order of :attr:`residuals`
        self.residual_units: list[str | None] = []
        self.linear_systems: list[LinearSystem] = []
        self.assertions: list[Assertion] = []
        #: branch indicators of the implicit equations: (expression, description)
        self.branches: list[tuple[ca.SX, str]] = []
        self._update: dict[str, ca.SX] = {}
        self.sample_period: float | None = None
        self.newton_tolerance = 1e-12
        #: measured limitations of importers with this model (:meth:`add_importer_note`)
        self.importer_notes: list[str] = []

    # ------------------------------------------------------------------ build
    def add_importer_note(self, text):
        """Record a measured limitation of an importer with this model; the FMU documentation
        (``documentation/index.html``, ``fmu/README.md``) states it.

        Parameters
        ----------
        text : str
            One paragraph: the importer and version, what fails, the measurement, the workaround.
        """
        check_text(self.name, "importer note", text)
        self.importer_notes.append(text)

    def _add(self, var: Variable) -> ca.SX:
        if not isinstance(var.name, str) or not _IDENT.match(var.name) or keyword.iskeyword(var.name):
            raise ModelDefinitionError(f"{self.name}: variable name {var.name!r} is not a valid identifier")
        if len(var.name) > MAX_NAME_LENGTH:
            raise ModelDefinitionError(f"{self.name}: variable name {var.name[:20]!r}... is longer than "
                                       f"{MAX_NAME_LENGTH} characters")
        if var.name in RESERVED_NAMES:
            raise ModelDefinitionError(f"{self.name}: variable name {var.name!r} is not a valid identifier "
                                       f"here: reserved ({', '.join(sorted(RESERVED_NAMES))} are defined "
                                       "by every FMU)")
        check_text(f"{self.name}.{var.name}", "description", var.description)
        if not (math.isfinite(var.nominal) and var.nominal > 0):
            raise ModelDefinitionError(f"{self.name}: {var.name}.nominal = {var.nominal} must be finite and > 0")
        if var.name in self._by_name:
            raise ModelDefinitionError(f"{self.name}: variable {var.name!r} is defined twice")
        check_unit(var.unit)
        if var.display_unit is not None:
            check_display_unit(var.unit, var.display_unit)
        if not var.description:
            raise ModelDefinitionError(f"{self.name}: variable {var.name!r} has no description")
        for bound in ("start", "min", "max"):
            val = getattr(var, bound)
            if val is not None and not math.isfinite(float(val)):
                raise ModelDefinitionError(f"{self.name}: {var.name}.{bound} = {val} is not finite")
        if var.min is not None and var.max is not None and var.min > var.max:
            raise ModelDefinitionError(f"{self.name}: {var.name} has min {var.min} > max {var.max}")
        if var.start is not None and var.kind in ("parameter", "input", "state"):
            if var.min is not None and var.start < var.min or var.max is not None and var.start > var.max:
                raise ModelDefinitionError(
                    f"{self.name}: start {var.start} of {var.name} is outside [{var.min}, {var.max}]")
        var.sym = ca.SX.sym(var.name)
        self.variables.append(var)
        self._by_name[var.name] = var
        return var.sym

    def add_parameter(self, name: str, start: float, unit: str, description: str, *, display_unit: str | None = None,
                      min: float | None = None, max: float | None = None, tunable: bool = False) -> ca.SX:
        """Declare a parameter and return its symbol."""
        return self._add(Variable(name, "parameter", unit, description, float(start),
                                  display_unit, min, max, tunable=tunable))

    def add_input(self, name: str, start: float, unit: str, description: str, *, display_unit: str | None = None,
                  min: float | None = None, max: float | None = None) -> ca.SX:
        """Declare an input and return its symbol."""
        return self._add(Variable(name, "input", unit, description, float(start),
                                  display_unit, min, max))

    def add_state(self, name: str, start: float, unit: str, description: str, *, display_unit: str | None = None,
                  min: float | None = None, max: float | None = None, output: bool = True,
                  nominal: float = 1.0) -> ca.SX:
        """Declare a continuous state with a numeric ``start``.

        The start value is the state's one source of its initial value: an FMU
        declares the state ``initial="exact"`` with this start (settable before
        initialization ends), the Modelica block ``start = ..., fixed = true``.
        """
        x0 = ca.SX(start)
        if x0.shape != (1, 1) or not x0.is_constant() or not math.isfinite(float(x0)):
            raise ModelDefinitionError(
                f"{self.name}: start of state {name!r} must be a finite number, not {start!r} "
                "(a state's start is its one initial value; no parameter may also define it)")
        sym = self._add(Variable(name, "state", unit, description, float(x0), display_unit,
                                 min, max, output=output, nominal=float(nominal)))
        self._x0[name] = x0
        return sym

    def add_discrete_state(self, name: str, start: float, unit: str, description: str, *,
                           display_unit: str | None = None, output: bool = False) -> ca.SX:
        """Declare a discrete state (held between samples) with a numeric start; return it."""
        return self._add(Variable(name, "discrete", unit, description, float(start), display_unit,
                                  output=output))

    def set_update(self, name: str, expr: ca.SX) -> None:
        """Define the sample update ``name(k+1) = expr`` (evaluated at ``t = t0 + k * sample_period``)."""
        var = self._get(name, "discrete")
        if name in self._update:
            raise ModelDefinitionError(f"{self.name}: the update of {name} is defined twice")
        self._update[var.name] = ca.SX(expr)

    def set_derivative(self, name: str, expr: ca.SX) -> None:
        """Define ``der(name) = expr``."""
        var = self._get(name, "state")
        if name in self._der:
            raise ModelDefinitionError(f"{self.name}: der({name}) is defined twice")
        self._der[var.name] = ca.SX(expr)

    def add_implicit(self, name: str, guess: float, unit: str, description: str, *, display_unit: str | None = None,
                     nominal: float = 1.0) -> ca.SX:
        """Declare an implicit unknown z (solved by Newton from ``guess``) and return it."""
        return self._add(Variable(name, "implicit", unit, description, float(guess),
                                  display_unit, nominal=float(nominal)))

    def add_residual(self, expr: ca.SX, description: str, *, unit: str | None = None) -> None:
        """Add one residual equation ``0 = expr`` of the implicit unknowns (``unit``: of ``expr``)."""
        if unit is not None:
            check_unit(unit)
        self.residuals.append((ca.SX(expr), check_text(self.name, "residual description", description)))
        self.residual_units.append(unit)

    def add_linear(self, names: list[str], A, b, description: str, *, unit: str | list[str],
                   display_unit: str | None = None) -> ca.SX:
        """Declare linear unknowns ``v`` (one per name) defined by ``A v = b``.

        Returns the vector of their symbols. ``unit`` is a unit or a list of
        units, one per name.
        """
        A = ca.SX(A)
        b = ca.SX(b)
        n = len(names)
        if A.shape != (n, n) or b.shape != (n, 1):
            raise ModelDefinitionError(
                f"{self.name}: linear system {description!r}: A is {A.shape}, b is {b.shape}, "
                f"expected ({n}, {n}) and ({n}, 1)")
        units = unit if isinstance(unit, (list, tuple)) else [unit] * n
        syms = [self._add(Variable(nm, "linear", un, f"{description}: {nm}", None, display_unit))
                for nm, un in zip(names, units)]
        self.linear_systems.append(LinearSystem(list(names), A, b, description))
        return ca.vertcat(*syms)

    def add_output(self, name: str, expr: ca.SX, unit: str, description: str, *, display_unit: str | None = None,
                   min: float | None = None, max: float | None = None) -> ca.SX:
        """Declare an output ``name = expr``."""
        sym = self._add(Variable(name, "output", unit, description, None, display_unit, min, max))
        self._outputs[name] = ca.SX(expr)
        return sym

    def add_assertion(self, condition: ca.SX, message: str) -> None:
        """Require ``condition`` (a CasADi boolean expression) to hold; else fail with message."""
        self.assertions.append(Assertion(ca.SX(condition), check_text(self.name, "assertion message", message)))

    def add_branch(self, indicator: ca.SX, description: str) -> None:
        """Declare a branch indicator of the implicit equations.

        ``indicator`` is a scalar expression of t, states, inputs, parameters,
        implicit unknowns and discrete states whose sign identifies the
        solution branch (e.g. the orientation of a triangle of an assembly).
        Its sign at the model's documented start (default parameters, state
        and input start values, the implicit unknowns' guesses) is the
        branch: the FMU runtime keeps every solution on it, by continuation
        when a direct Newton solve lands elsewhere, and otherwise fails with
        a message.
        """
        self.branches.append((ca.SX(indicator), check_text(self.name, "branch description", description)))

    # ---------------------------------------------------------------- access
    def _get(self, name, kind=None):
        try:
            var = self._by_name[name]
        except KeyError:
            raise ModelDefinitionError(f"{self.name}: no variable named {name!r}") from None
        if kind is not None and var.kind != kind:
            raise ModelDefinitionError(f"{self.name}: {name!r} is a {var.kind}, not a {kind}")
        return var

    def variable(self, name: str) -> Variable:
        """Return the :class:`Variable` called ``name``."""
        return self._get(name)

    def of_kind(self, kind):
        """Variables of one kind, in declaration order."""
        return [v for v in self.variables if v.kind == kind]

    @property
    def states(self):
        return self.of_kind("state")

    @property
    def inputs(self):
        return self.of_kind("input")

    @property
    def parameters(self):
        return self.of_kind("parameter")

    @property
    def outputs(self):
        return self.of_kind("output")

    @property
    def discretes(self):
        return self.of_kind("discrete")

    @property
    def implicits(self):
        return self.of_kind("implicit")

    @property
    def linears(self):
        return self.of_kind("linear")

    def vec(self, kind):
        """Column vector of the symbols of one kind."""
        vs = self.of_kind(kind)
        return ca.vertcat(*[v.sym for v in vs]) if vs else ca.SX(0, 1)

    def der(self, name):
        return self._der[name]

    def state_start(self, name):
        return self._x0[name]

    def output_expr(self, name):
        return self._outputs[name]

    def substitute(self, old: ca.SX, new: ca.SX) -> None:
        """Replace the symbols ``old`` by the expressions ``new`` in every expression of the model.

        Derivatives, start values, outputs, residuals, linear systems, sample
        updates, assertions and branch indicators; the variables themselves are
        unchanged. :func:`fingersim.compose.compose` uses it to close the
        connections of a composition once every component is in.

        Parameters
        ----------
        old : casadi.SX
            Column vector of symbols.
        new : casadi.SX
            Column vector of expressions, one per symbol of ``old``.
        """
        if old.shape[0] == 0:
            return

        def sub(e):
            return ca.substitute(ca.SX(e), old, new)
        for d in (self._der, self._x0, self._outputs, self._update):
            for k in d:
                d[k] = sub(d[k])
        self.residuals = [(sub(e), desc) for e, desc in self.residuals]
        self.linear_systems = [LinearSystem(ls.names, sub(ls.A), sub(ls.b), ls.description)
                               for ls in self.linear_systems]
        self.assertions = [Assertion(sub(a.condition), a.message) for a in self.assertions]
        self.branches = [(sub(b), desc) for b, desc in self.branches]

    # ----------------------------------------------------------- expressions
    def substitute_linear(self, exprs, blocks=False):
        """Replace every linear unknown in ``exprs`` by its solve ``A \\ b``.

        The linear systems are eliminated in reverse declaration order, so a
        system may use the unknowns of earlier ones. ``blocks``: solve each by
        :func:`block_solve` (the FMU kernels), else by CasADi's dense solve.
        """
        out = ca.SX(exprs)
        for ls in reversed(self.linear_systems):
            v = ca.vertcat(*[self._by_name[n].sym for n in ls.names])
            sol = block_solve(ls.A, ls.b) if blocks else ca.solve(ls.A, ls.b)
            out = ca.substitute(out, v, sol)
        return out

    def explicit(self, blocks=False):
        """Return ``(xdot, y, r)`` with all linear unknowns eliminated.

        Each is a column vector over ``t, x, u, p, z``; ``blocks`` as for
        :meth:`substitute_linear`.
        """
        xdot = ca.vertcat(*[self._der[v.name] for v in self.states]) if self.states else ca.SX(0, 1)
        y = ca.vertcat(*[self._outputs[v.name] for v in self.outputs]) if self.outputs else ca.SX(0, 1)
        r = ca.vertcat(*[e for e, _ in self.residuals]) if self.residuals else ca.SX(0, 1)
        both = self.substitute_linear(ca.vertcat(xdot, y), blocks)
        return both[: xdot.shape[0]], both[xdot.shape[0]:], r

    def update_expr(self, blocks=False):
        """Sample update of the discrete states (column vector, linear unknowns eliminated)."""
        if not self.discretes:
            return ca.SX(0, 1)
        return self.substitute_linear(ca.vertcat(*[self._update[v.name] for v in self.discretes]), blocks)

    def start_expr(self):
        """Initial states as an expression of the parameters (column vector)."""
        return ca.vertcat(*[self._x0[v.name] for v in self.states]) if self.states else ca.SX(0, 1)

    def branch_expr(self):
        return ca.vertcat(*[b for b, _ in self.branches]) if self.branches else ca.SX(0, 1)

    def assertion_expr(self):
        return ca.vertcat(*[a.condition for a in self.assertions]) if self.assertions else ca.SX(0, 1)

    def functions(self, blocks: bool = False) -> dict[str, ca.Function]:
        """CasADi Functions of the model with ``(t, x, u, p, z, xd)`` arguments.

        Returns a dict with ``'ode'``, ``'out'``, ``'resid'``, ``'start'``,
        ``'asserts'``, ``'update'``; each maps ``(t, x, u, p, z, xd)`` to one
        column vector. ``blocks``: the linear systems solved by
        :func:`block_solve` (what the FMU kernels use; equal to the dense
        solve up to rounding), else by CasADi's dense solve.
        """
        args = [self.t, self.vec("state"), self.vec("input"), self.vec("parameter"), self.vec("implicit"),
                self.vec("discrete")]
        names = ["t", "x", "u", "p", "z", "xd"]
        xdot, y, r = self.explicit(blocks)
        return {
            "update": ca.Function("update", args, [self.update_expr(blocks)], names, ["xd_next"]),
            "ode": ca.Function("ode", args, [xdot], names, ["xdot"]),
            "out": ca.Function("out", args, [y], names, ["y"]),
            "resid": ca.Function("resid", args, [r], names, ["r"]),
            "start": ca.Function("start", args, [self.start_expr()], names, ["x0"]),
            "asserts": ca.Function("asserts", args, [self.assertion_expr()], names, ["a"]),
            "branch": ca.Function("branch", args, [self.branch_expr()], names, ["b"]),
        }

    def defaults(self) -> dict[str, list[float]]:
        """Dict of default numeric vectors: ``p`` (parameter starts), ``u`` (input starts), ``z`` (guess)."""
        return {
            "p": [v.start for v in self.parameters],
            "u": [v.start for v in self.inputs],
            "z": [v.start for v in self.implicits],
            "xd": [v.start for v in self.discretes],
        }

    # ------------------------------------------------------------ validation
    def validate(self) -> None:
        """Check the definition; raise :class:`ModelDefinitionError` on the first problem."""
        for v in self.states:
            if v.name not in self._der:
                raise ModelDefinitionError(f"{self.name}: state {v.name!r} has no derivative (set_derivative)")
        nz, nr = len(self.implicits), len(self.residuals)
        if nz != nr:
            raise ModelDefinitionError(
                f"{self.name}: {nz} implicit unknowns but {nr} residual equations")
        for expr, desc in self.residuals:
            if expr.shape != (1, 1):
                raise ModelDefinitionError(f"{self.name}: residual {desc!r} is not scalar")
        known = {v.name for v in self.variables} | {"time"}
        lin = {v.name for v in self.linears}
        xdot, y, r = self.explicit()
        checks = [("der", xdot), ("outputs", y), ("residuals", r), ("start", self.start_expr()),
                  ("assertions", self.assertion_expr()), ("updates", self.update_expr()),
                  ("branch indicators", self.branch_expr())]
        for what, e in checks:
            names = {s.name() for s in ca.symvar(e)}
            unknown = names - known
            if unknown:
                raise ModelDefinitionError(f"{self.name}: {what} use undeclared symbols {sorted(unknown)}")
            if names & lin:
                raise ModelDefinitionError(f"{self.name}: {what} still use linear unknowns {sorted(names & lin)}")
        z_in_r = {s.name() for s in ca.symvar(r)}
        for v in self.implicits:
            if v.name not in z_in_r:
                raise ModelDefinitionError(f"{self.name}: implicit unknown {v.name!r} appears in no residual")
        for v in self.discretes:
            if v.name not in self._update:
                raise ModelDefinitionError(f"{self.name}: discrete state {v.name!r} has no update (set_update)")
        if self.discretes and not (self.sample_period and self.sample_period > 0):
            raise ModelDefinitionError(f"{self.name}: discrete states need a positive sample_period")
        exp = (self.start_time, self.stop_time, self.step_size)
        if not (all(math.isfinite(v) for v in exp) and self.stop_time > self.start_time and self.step_size > 0):
            raise ModelDefinitionError(f"{self.name}: bad default experiment (start {self.start_time}, stop "
                                       f"{self.stop_time}, step {self.step_size}): finite, stop > start, step > 0")
        check_text(self.name, "documentation", self.documentation.replace("\n", " "))
        return self

    def __repr__(self):
        counts = ", ".join(f"{len(self.of_kind(k))} {k}" for k in
                           ("parameter", "input", "state", "discrete", "implicit", "linear", "output"))
        return f"<Model {self.name}: {counts}>"
