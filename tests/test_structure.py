"""The structure of the package: one exception root, layers without import cycles,
generic exporters, no imports hidden in functions."""

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import pytest

import fingersim
from fingersim.errors import FingersimError

PKG = Path(fingersim.__file__).parent


def _modules():
    """Dotted name -> source path of every module of the package."""
    out = {}
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _resolve(module, node):
    """Absolute module name of an ImportFrom node inside ``module``."""
    if node.level == 0:
        return node.module
    is_pkg = MODULES[module].name == "__init__.py"
    base = module.split(".")
    base = base if is_pkg else base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _imports(module, body_only=True):
    """fingersim modules imported by ``module`` at module level (including ``if``/``try`` blocks)."""
    tree = ast.parse(MODULES[module].read_text())
    found = set()
    nodes = []

    def visit(stmts):
        for s in stmts:
            if isinstance(s, (ast.Import, ast.ImportFrom)):
                nodes.append(s)
            elif isinstance(s, ast.If) and isinstance(s.test, ast.Name) and s.test.id == "TYPE_CHECKING":
                continue                     # not executed: names for type checkers only
            elif isinstance(s, (ast.If, ast.Try)):
                visit(s.body)
                visit(s.orelse)
                for h in getattr(s, "handlers", []):
                    visit(h.body)
                visit(getattr(s, "finalbody", []))
    visit(tree.body)
    for n in nodes:
        if isinstance(n, ast.Import):
            targets = [a.name for a in n.names]
        else:
            base = _resolve(module, n)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in n.names]
        for t in targets:
            if not t.startswith("fingersim"):
                continue
            while t not in MODULES:
                t = t.rsplit(".", 1)[0]
            found.add(t)
            # importing a.b.c runs the packages a and a.b first (unless they contain the importer)
            parts = t.split(".")
            for k in range(1, len(parts)):
                anc = ".".join(parts[:k])
                if not (module == anc or module.startswith(anc + ".")):
                    found.add(anc)
    found.discard(module)
    return found


GRAPH = {m: _imports(m) for m in MODULES}


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def strong(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in graph:
        if v not in index:
            strong(v)
    return out


def test_the_graph_sees_imports():
    assert "fingersim.model" in GRAPH["fingersim.models.linkage"]
    assert "fingersim.export.modelica.blocks" in GRAPH["fingersim.export.modelica.package"]
    assert "fingersim.models" in GRAPH["fingersim.catalog"]


def test_cycle_detection_works():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles():
    assert _cycles(GRAPH) == []


def _importers(prefix):
    return {m: deps for m, deps in GRAPH.items() if m == prefix or m.startswith(prefix + ".")}


def _forbidden(deps, prefixes):
    return sorted(d for d in deps for p in prefixes if d == p or d.startswith(p + "."))


@pytest.mark.parametrize("layer,forbidden", [
    # exporters receive models as arguments: they never import a model, the catalog or control
    ("fingersim.export", ["fingersim.models", "fingersim.catalog", "fingersim.control", "fingersim.designs",
                          "fingersim.cosim", "fingersim.anthropometry", "fingersim.hand", "fingersim.cli"]),
    # the models are physics: no controllers, no exporters, no catalog
    ("fingersim.models", ["fingersim.control", "fingersim.export", "fingersim.catalog", "fingersim.designs",
                          "fingersim.cosim", "fingersim.compose", "fingersim.cli"]),
    # the generic machinery names no model
    ("fingersim.control", ["fingersim.models", "fingersim.catalog", "fingersim.designs", "fingersim.cli"]),
    ("fingersim.cosim", ["fingersim.models", "fingersim.catalog", "fingersim.control", "fingersim.cli"]),
    ("fingersim.compose", ["fingersim.models", "fingersim.catalog", "fingersim.export", "fingersim.cli"]),
    ("fingersim.model", ["fingersim.models", "fingersim.catalog", "fingersim.export", "fingersim.control"]),
    ("fingersim.errors", ["fingersim."]),
])
def test_layers(layer, forbidden):
    bad = {m: _forbidden(deps, forbidden) for m, deps in _importers(layer).items()}
    assert not {m: b for m, b in bad.items() if b}


def test_no_imports_inside_functions():
    """Imports inside functions only where they defer a heavy dependency (said in a comment)."""
    bad = []
    for name, path in MODULES.items():
        lines = path.read_text().split("\n")
        for node in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        before = "\n".join(lines[max(0, sub.lineno - 4):sub.lineno - 1])
                        if "deferred" not in before:
                            bad.append(f"{name}:{sub.lineno}")
    assert not bad


def _exception_classes():
    for name in MODULES:
        if name.endswith("__main__"):
            continue
        mod = importlib.import_module(name)
        for _, obj in inspect.getmembers(mod, inspect.isclass):
            if issubclass(obj, BaseException) and obj.__module__ == name:
                yield obj


def test_one_exception_root():
    classes = set(_exception_classes())
    assert len(classes) >= 27
    assert not sorted(c.__qualname__ for c in classes if not issubclass(c, FingersimError))


def test_exceptions_keep_their_builtin_bases():
    from fingersim.catalog import UnknownModelError
    from fingersim.control import DesignError, PlantMismatchError
    from fingersim.cosim import UnknownVariableError
    from fingersim.export.fmu.builder import BuildError
    from fingersim.fmurun import FmuNotFoundError
    from fingersim.models.finger_dynamics import FingerParameterError
    assert issubclass(BuildError, RuntimeError) and BuildError.exit_status == 1
    assert issubclass(FmuNotFoundError, FileNotFoundError) and FmuNotFoundError.exit_status == 2
    assert issubclass(FingerParameterError, KeyError) and FingerParameterError.exit_status == 2
    assert issubclass(DesignError, ValueError) and DesignError.exit_status == 1
    assert PlantMismatchError.exit_status == 2 and UnknownVariableError.exit_status == 2
    assert issubclass(UnknownModelError, KeyError)


def test_every_unknown_name_is_one_error_with_one_message_form():
    """An unknown model, study, parameter, variable or instance name: a subclass of
    UnknownNameError (a user mistake, a KeyError), with the owner, a suggestion and the list."""
    from fingersim import catalog, cosim, runner
    from fingersim.errors import UnknownNameError, UnknownParameterError
    from fingersim.models import dcmotor, finger_dynamics, grasp_object, hand_kinematics, linkage
    simulate = importlib.import_module("fingersim.simulate")   # the module (fingersim.simulate is the function)
    names = [c for c in _exception_classes() if c.__name__.startswith("Unknown") or "ParameterError" in c.__name__]
    assert len(names) >= 8
    for c in names:
        assert issubclass(c, UnknownNameError) and issubclass(c, KeyError) and c.exit_status == 2, c
    cases = [
        (lambda: catalog.build("DCmotor"), "unknown model 'DCmotor' (did you mean 'DCMotor'?)"),
        (lambda: runner.load_study("linkage_kinematic"), "did you mean 'linkage_kinematics'?"),
        (lambda: dcmotor.build({"Rr": 1.0}), "DCMotor: unknown parameter 'Rr' (did you mean 'R'?)"),
        (lambda: grasp_object.build(stiffness=1.0), "GraspObject: unknown parameter 'stiffness'"),
        (lambda: linkage.build(masses={"m_crnk": 1.0}), "did you mean 'm_crank'?"),
        (lambda: finger_dynamics.parameter_values({"m4": 1.0}), "finger dynamics: unknown parameter 'm4'"),
        (lambda: hand_kinematics.build(params={"nope": 1.0}), "hand kinematics: unknown parameter 'nope'"),
        (lambda: simulate.Simulator(dcmotor.build(), {"Lmm": 1.0}), "DCMotor: unknown parameter 'Lmm' (did you "
                                                                     "mean 'Lm'?)"),
    ]
    for call, text in cases:
        with pytest.raises(UnknownNameError) as e:
            call()
        assert text in str(e.value) and "; known: " in str(e.value), str(e.value)
        assert str(e.value).count("\n") == 0 and not str(e.value).startswith(("'", '"'))
    assert issubclass(cosim.UnknownVariableError, UnknownNameError)
    assert isinstance(UnknownParameterError.of("x", [], where="M"), UnknownParameterError)
    assert str(UnknownParameterError.of("x", [], where="M")) == "M: unknown parameter 'x'; there are none"


def test_every_module_imports_alone():
    for m in pkgutil.walk_packages(fingersim.__path__, "fingersim."):
        if not m.name.endswith("__main__"):
            importlib.import_module(m.name)


def test_no_test_module_imports_another():
    """Each test module runs alone (``pytest tests/test_x.py``): shared test code lives in
    helper modules (no ``test_`` prefix) or in conftest.py, never in another test module."""
    tests = Path(__file__).resolve().parent
    offenders = []
    for f in sorted(tests.glob("test_*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            mods = []
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            offenders += [(f.name, m) for m in mods if m.split(".")[-1].startswith("test_") or m.startswith("tests.")]
    assert not offenders


# ------------------------------------------------------------------ thin studies
STUDIES_DIR = Path(__file__).resolve().parent.parent / "studies"
#: the longest function a study may have: a study orchestrates library functions, writes
#: its files, draws its figures and assembles its report from short section builders
STUDY_FUNCTION_LINES = 60


def _long_study_functions(path):
    tree = ast.parse(path.read_text())
    return sorted((n.end_lineno - n.lineno + 1, n.name) for n in ast.walk(tree)
                  if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
                  and n.end_lineno - n.lineno + 1 > STUDY_FUNCTION_LINES)


STUDIES = sorted(p.stem for p in STUDIES_DIR.glob("*.py") if p.stem != "__init__")


def test_the_studies_are_found():
    assert len(STUDIES) >= 8 and "prosthetic_grasp" in STUDIES


@pytest.mark.parametrize("study", STUDIES)
def test_studies_are_thin(study):
    """Every function of a study is at most STUDY_FUNCTION_LINES long (library logic lives in
    the library, reports are built from short sections)."""
    long = _long_study_functions(STUDIES_DIR / f"{study}.py")
    assert not long, f"studies/{study}.py: functions longer than {STUDY_FUNCTION_LINES} lines: {long}"
