"""The generated Modelica package FingerSim: up to date, loads, simulates with
rumoca, agrees with the CasADi model definitions, the paper tables and the FMUs."""

import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import rumoca  # noqa: E402  (a test dependency: installed by `make test`)

from fingersim.export import modelica as mo  # noqa: E402
from fingersim.model import Model  # noqa: E402
from fingersim import catalog  # noqa: E402
from fingersim.catalog import MODELS  # noqa: E402
from fingersim.models import linkage  # noqa: E402
from fingersim.simulate import Simulator, simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELICA = ROOT / "modelica"
PKG = MODELICA / mo.PACKAGE
#: agreement of every signal with the CasADi model, relative to the signal's max magnitude
REL_TOL = 1e-6
POINTS = ("X1", "Y1", "X2", "Y2", "X3", "Y3")


def _classes(folder, prefix):
    """(class name, file) of every class listed in the package.order files, recursively."""
    out = [(prefix, folder / "package.mo")]
    for name in (folder / "package.order").read_text().split():
        if (folder / name).is_dir():
            out += _classes(folder / name, f"{prefix}.{name}")
        else:
            out.append((f"{prefix}.{name}", folder / f"{name}.mo"))
    return out


CLASSES = _classes(PKG, mo.PACKAGE) if (PKG / "package.order").is_file() else []
EXAMPLES = [n.rsplit(".", 1)[1] for n, _ in CLASSES if n.startswith(f"{mo.PACKAGE}.Examples.")]


@pytest.fixture(scope="module")
def models():
    return {name: builder() for name, builder in MODELS.items()}


@pytest.fixture(scope="module")
def examples(models):
    return {ex.name: ex for ex in catalog.examples(models)}


@pytest.fixture(scope="module")
def session():
    return rumoca.Session(roots=[str(MODELICA)])


def _grid(ex):
    n = int(round((ex.stop_time - ex.start_time) / ex.interval))
    g = ex.start_time + ex.interval * np.arange(n + 1)
    if g[-1] < ex.stop_time - 1e-12:
        g = np.append(g, ex.stop_time)
    return np.minimum(g, ex.stop_time)


def _rows(t, grid):
    """Row of each grid time in a rumoca result: the first of the rows reported at that time.

    At an event rumoca reports the values before it (at t_k minus a few ulp) and after it
    (at t_k); the first is the left limit, which is fingersim's value at a sample instant
    (outputs evaluated with the held xd(k) before the update). At the start time rumoca
    reports only the values after the first sample (see :func:`_reference`).
    """
    t = np.asarray(t)
    idx = []
    for tk in grid:
        near = np.nonzero(np.abs(t - tk) < 1e-9)[0]
        idx.append(int(near[0]) if len(near) else int(np.argmin(np.abs(t - tk))))
    return np.array(idx)


def _reference(flat, grid):
    """fingersim's run of a flat model on ``grid``; with discrete states, at the start time
    the right limit (the outputs after the first sample's update), which is what rumoca
    reports there: it has no row before the event at the start time."""
    ref = simulate(flat, grid)
    if flat.discretes:
        sim = Simulator(flat)
        t0, u0 = float(grid[0]), np.zeros(len(flat.inputs))
        x0 = sim.initial_state(t0, u0)
        _, _, z0 = sim.evaluate(t0, x0, u0)
        sim.xd = np.array(sim.fun["update"](t0, x0, u0, sim.p, z0, sim.xd)).ravel()
        y0, _, _ = sim.evaluate(t0, x0, u0)
        for v, val in zip(flat.outputs, y0):
            ref[v.name][0] = val
    return ref


def _simulate_rumoca(session, path, cls, ex):
    m = session.load(str(path), model=cls)
    return m.simulate((ex.start_time, ex.stop_time), dt=ex.interval,
                      config=rumoca.SimConfig(rtol=ex.tolerance, atol=ex.tolerance * 1e-2))


@pytest.fixture(scope="module")
def runs(session, examples):
    """Each example simulated once with rumoca at its experiment annotation, and by CasADi."""
    out = {}
    for name, ex in examples.items():
        res = _simulate_rumoca(session, PKG / "Examples" / f"{name}.mo", f"{mo.PACKAGE}.Examples.{name}", ex)
        grid = _grid(ex)
        idx = _rows(res.time, grid)
        assert np.max(np.abs(np.asarray(res.time)[idx] - grid)) < 1e-9, name
        out[name] = (res, idx, _reference(ex.flat_model(), grid))
    return out


def _signals(ex):
    for inst, comp in ex.components:   # (fingersim's run does not record discrete states)
        for v in [s for s in comp.states if s.output] + comp.outputs:
            yield inst, comp, v


# ------------------------------------------------------------------ package
def test_committed_package_is_up_to_date(tmp_path, models):
    catalog.write_modelica(tmp_path, models)
    new = {p.relative_to(tmp_path).as_posix(): p.read_text() for p in (tmp_path / mo.PACKAGE).rglob("*")
           if p.is_file()}
    old = {p.relative_to(MODELICA).as_posix(): p.read_text() for p in PKG.rglob("*") if p.is_file()}
    assert sorted(new) == sorted(old), "file set differs: run `fingersim modelica` and commit"
    stale = [k for k in new if new[k] != old[k]]
    assert not stale, f"{stale} differ from the generator's output: run `fingersim modelica` and commit"


def test_every_file_is_marked_generated():
    for p in PKG.rglob("*.mo"):
        assert p.read_text().startswith("// Generated by `fingersim modelica`"), p


def test_package_structure(examples):
    names = {n for n, _ in CLASSES}
    for sub in ("Interfaces", "Linkage", "Dynamics", "Sources", "Examples"):
        assert f"{mo.PACKAGE}.{sub}" in names
    for name in MODELS:
        assert catalog.LAYOUT.class_path(name) in names
    assert set(EXAMPLES) == set(examples)
    for d in [PKG] + [p for p in PKG.rglob("*") if p.is_dir()]:
        assert (d / "package.mo").is_file() and (d / "package.order").is_file(), d
    for _, f in CLASSES:
        text = f.read_text()
        assert "Documentation(info=\"<html>" in text, f
    for name in EXAMPLES:
        text = (PKG / "Examples" / f"{name}.mo").read_text()
        assert "experiment(StartTime=" in text and "Tolerance=" in text and "Interval=" in text


@pytest.mark.parametrize("name,path", CLASSES, ids=[n for n, _ in CLASSES])
def test_every_class_loads(session, name, path):
    diags = [d for d in rumoca.validate(str(path), model=name) if d.level == "error"]
    assert not diags, [d.message for d in diags]
    if path.name != "package.mo" and f"{mo.PACKAGE}.Interfaces." not in name:
        model = session.load(str(path), model=name)   # flattened and compiled
        assert model.structure().is_balanced, model.summary()


def test_interfaces_are_msl_compatible_and_self_contained():
    for c, prefix in (("RealInput", "input"), ("RealOutput", "output")):
        text = (PKG / "Interfaces" / f"{c}.mo").read_text()
        assert f"connector {c} = {prefix} Real" in text
    # no reference to the Modelica Standard Library outside strings and comments
    for f in PKG.rglob("*.mo"):
        code = re.sub(r'"(?:[^"\\]|\\.)*"', '""', f.read_text())
        code = re.sub(r"//[^\n]*", "", code)
        assert "Modelica." not in code, f


# ------------------------------------------------------------------ diagrams
_EXTENT = r"extent=\{\{(-?[\d.]+),(-?[\d.]+)\},\{(-?[\d.]+),(-?[\d.]+)\}\}"


def _connector_centres(path):
    """connector name -> centre of its Placement, read from a generated block's text."""
    out = {}
    for m in re.finditer(r"Interfaces\.Real(?:Input|Output) (\w+)[^\n]*\n\s*annotation\(Placement\("
                         r"transformation\(" + _EXTENT, path.read_text()):
        x0, y0, x1, y1 = map(float, m.group(2, 3, 4, 5))
        out[m.group(1)] = ((x0 + x1) / 2, (y0 + y1) / 2)
    return out


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_diagram_is_wired(name):
    """Every component of an example has a Placement and every connect a Line
    from the source connector's centre to the destination connector's centre
    (both read back from the blocks' Placement annotations, scaled into the
    component's extent), inside the example's Diagram extent; every block
    carries an Icon that names it, its connectors placed inputs left, outputs
    right."""
    text = (PKG / "Examples" / f"{name}.mo").read_text()
    comps = {}
    for m in re.finditer(r"^  (FingerSim\.[\w.]+) (\w+)[^\n]*\n\s*annotation\(Placement\(transformation\("
                         + _EXTENT, text, re.M):
        x0, y0, x1, y1 = map(float, m.group(3, 4, 5, 6))
        comps[m.group(2)] = (m.group(1), (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 200)
    declared = re.findall(r"^  FingerSim\.[\w.]+ (\w+)", text, re.M)
    assert declared and set(declared) == set(comps), (declared, comps)
    dx = re.search(r"Diagram\(coordinateSystem\(" + _EXTENT, text)
    assert dx, "no Diagram extent"
    xmin, ymin, xmax, ymax = map(float, dx.groups())
    connects = re.findall(r"connect\((\w+)\.(\w+), (\w+)\.(\w+)\)\s*annotation\(Line\(points=\{(.*?)\}, "
                          r"color=", text)
    assert connects and len(connects) == text.count("connect("), name
    for a, pa, b, pb, pts in connects:
        pts = [tuple(map(float, q.split(","))) for q in re.findall(r"\{(-?[\d.]+,-?[\d.]+)\}", pts)]
        for inst, port, end in ((a, pa, pts[0]), (b, pb, pts[-1])):
            cls, cx, cy, scale = comps[inst]
            block = PKG.joinpath(*cls.split(".")[1:]).with_suffix(".mo")
            px, py = _connector_centres(block)[port]
            assert end == pytest.approx((cx + scale * px, cy + scale * py), abs=0.051), (inst, port, end)
        assert pts[0][0] < pts[-1][0] or a == b, (a, b, pts)    # outputs (right) feed inputs (left)
        assert all(xmin <= x <= xmax and ymin <= y <= ymax for x, y in pts), pts
        # horizontal and vertical segments only
        assert all(p[0] == q[0] or p[1] == q[1] for p, q in zip(pts, pts[1:])), pts


def test_every_block_has_an_icon_with_its_connectors():
    for name in MODELS:
        path = PKG.joinpath(*catalog.LAYOUT.class_path(name).split(".")[1:]).with_suffix(".mo")
        text = path.read_text()
        assert "Icon(coordinateSystem(" in text and 'textString="%name"' in text, path
        centres = _connector_centres(path)
        n_ports = len(re.findall(r"Interfaces\.Real(?:Input|Output) \w+", text))
        assert len(centres) == n_ports > 0, path
        for port, (x, _) in centres.items():
            is_input = re.search(rf"Interfaces\.RealInput {port}\b", text) is not None
            assert (x < -100) if is_input else (x > 100), (path, port, x)


# ----------------------------------------------------------------- examples
@pytest.mark.parametrize("name", EXAMPLES)
def test_example_simulates(runs, name):
    res, idx, _ = runs[name]
    assert len(idx) > 10
    for n in res.names:
        assert np.all(np.isfinite(np.asarray(res[n]))), n


def _worst_deviation(res, idx, ref, signals):
    """(max over signals of max |rumoca - fingersim| / max |fingersim|, signal name)."""
    worst = (0.0, "")
    for inst, _, v in signals:
        ours = np.asarray(res[f"{inst}.{v.name}"])[idx]
        theirs = ref[f"{inst}_{v.name}"]
        scale = np.max(np.abs(theirs))
        dev = np.max(np.abs(ours - theirs)) / scale if scale > 0 else np.max(np.abs(ours))
        worst = max(worst, (dev, f"{inst}.{v.name}"))
    return worst


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_agrees_with_casadi(runs, examples, name):
    """Every output of every component within 1e-6 of its max magnitude.

    Measured (rumoca 0.10.2): LinkagePaperRun 1.1e-9 (Ax3), NoLoadInverseDynamics
    0 (exact), NoLoadForwardDynamics 6.0e-9 (domega_dip, a stiff joint: c/I ~ 2000/s),
    VelocityControllerStep 1.9e-9 (motor.current; the sampled controller.command agrees
    to 2.2e-16 at every sample instant, compared on the rows before the events).
    """
    res, idx, ref = runs[name]
    worst = _worst_deviation(res, idx, ref, _signals(examples[name]))
    assert worst[0] < REL_TOL, worst


def test_linkage_reproduces_paper_tables(runs):
    res, idx, ref = runs["LinkagePaperRun"]
    t = np.asarray(res.time)[idx]
    for number, cols in ((2, POINTS), (3, ("Vx3", "Vy3", "V3")), (4, ("Ax3", "Ay3", "A3"))):
        times, tab = linkage.paper_table(number)
        rows = [int(np.argmin(np.abs(t - tk))) for tk in times]
        assert np.allclose(t[rows], times, atol=1e-9)
        for c in cols:
            ours = np.asarray(res[f"finger.{c}"])[idx][rows] * 1e3
            err = np.max(np.abs(ours - tab[c]))
            assert err < 0.02, (number, c, err)      # mm, mm/s, mm/s2


def test_linkage_stays_on_the_constraint_manifold(runs):
    res, idx, _ = runs["LinkagePaperRun"]
    drift = np.asarray(res["finger.constraint_drift"])
    assert np.max(np.abs(drift)) < 1e-9      # m (the residuals are scaled to lengths)


def test_forward_dynamics_follows_the_motion_law(runs):
    res, idx, _ = runs["NoLoadForwardDynamics"]
    for j in ("mcp", "pip", "dip"):
        law = np.asarray(res[f"motion.theta_{j}"])
        assert np.max(np.abs(np.asarray(res[f"finger.theta_{j}"]) - law)) < 1e-8 * np.max(np.abs(law))


# ------------------------------------------- initial position for any parameters
def _linkage_cases():
    from fingersim.anthropometry import linkage_scale
    return {"alpha0=0.75": dict(alpha0=0.75), "alpha0=1.0": dict(alpha0=1.0), "alpha0=1.658": {},
            "DIN man": dict(scale=linkage_scale("M", 50)), "DIN woman": dict(scale=linkage_scale("F", 50))}


def _modifiers(finger, default):
    """Modifiers of the block that give it ``finger``'s parameters and initial crank angle."""
    mods = [f"{v.name}={v.start!r}" for v in finger.parameters
            if v.start != default.variable(v.name).start]
    a0 = finger.variable("alpha").start
    if a0 != default.variable("alpha").start:
        mods.append(f"alpha(start={a0!r})")
    return mods


def _linkage_run(tmp_path, name, mods):
    """LinkagePaperRun with the finger's modifiers ``mods``, run by rumoca through a user's
    model that modifies the generated example."""
    cls = "Run_" + re.sub(r"\W", "_", name)
    mod = f"(finger({', '.join(mods)}))" if mods else ""
    (tmp_path / f"{cls}.mo").write_text(f"model {cls}\n  extends {mo.PACKAGE}.Examples.LinkagePaperRun{mod};\n"
                                        f"end {cls};\n")
    return rumoca.Session(roots=[str(MODELICA), str(tmp_path)]), tmp_path / f"{cls}.mo", cls


@pytest.mark.parametrize("case", list(_linkage_cases()))
def test_linkage_initial_position_follows_the_parameters(tmp_path, models, fmu_dir, case):
    """rumoca runs LinkagePaperRun with the crank starting at alpha0 = 0.75, 1.0 and
    1.658 rad and with the linkage scaled to the DIN 33402 man and woman (50th
    percentile): the block's initial position is continued from the documented
    start, so it starts on the FMU's branch; every output agrees with the CasADi
    model built for those parameters and with the FMU given them (1e-6 of each
    signal's range), the constraint drift stays <= 1e-9 m."""
    from fingersim.fmurun import run_fmu
    finger = linkage.build(**_linkage_cases()[case])
    ex = [e for e in catalog.examples({"UnderactuatedFinger": finger}) if e.name == "LinkagePaperRun"][0]
    session, path, cls = _linkage_run(tmp_path, case, _modifiers(finger, models["UnderactuatedFinger"]))
    res = _simulate_rumoca(session, path, cls, ex)
    grid = _grid(ex)
    idx = _rows(res.time, grid)
    ref = _reference(ex.flat_model(), grid)
    assert np.max(np.abs(np.asarray(res["finger.constraint_drift"]))) <= 1e-9
    start = {v.name: v.start for v in finger.parameters}
    start["alpha"] = finger.variable("alpha").start
    fmu = run_fmu(fmu_dir / "fmi3" / "UnderactuatedFinger.fmu", "CoSimulation", ex.stop_time, ex.interval,
                  start_values=start, rtol=ex.tolerance)
    rows = [int(np.argmin(np.abs(fmu["time"] - tk))) for tk in grid]
    for v in [s for s in finger.states if s.output] + finger.outputs:
        theirs = ref[f"finger_{v.name}"]
        span = np.ptp(theirs) or np.max(np.abs(theirs)) or 1.0
        ours = np.asarray(res[f"finger.{v.name}"])[idx]
        assert np.max(np.abs(ours - theirs)) <= 1e-6 * span, (case, "rumoca", v.name)
        assert np.max(np.abs(fmu[v.name][rows] - theirs)) <= 1e-6 * span, (case, "FMU", v.name)


def test_linkage_that_cannot_assemble_fails_at_initialization(tmp_path, models):
    """A link D-2 of 10 mm cannot close the loop: rumoca stops at the initialization
    with the block's assertion message."""
    ex = [e for e in catalog.examples(models) if e.name == "LinkagePaperRun"][0]
    session, path, cls = _linkage_run(tmp_path, "short_link", ["L2=0.01"])
    with pytest.raises(Exception, match="the mechanism cannot be assembled"):
        _simulate_rumoca(session, path, cls, ex)


# --------------------------------------------------------------------- FMUs
@pytest.mark.parametrize("label,version,interface", [i for i in __import__(
    "fingersim.fmurun", fromlist=["INTERFACES"]).INTERFACES])
def test_examples_agree_with_fmus(runs, examples, fmu_dir, label, version, interface):
    """The examples with one FMU model (sources are functions of time) against that FMU.

    The sources are sampled on the output grid and given to fmpy as the input
    signal; the forward-dynamics example (two FMU models in series) is covered
    by its components.
    """
    from fingersim.fmurun import run_fmu
    checked = 0
    for name, ex in examples.items():
        fmu_comps = [(inst, m) for inst, m in ex.components if m.name in MODELS]
        if len(fmu_comps) != 1:
            continue
        inst, m = fmu_comps[0]
        res, idx, ref = runs[name]
        grid = _grid(ex)
        start, signal = {}, None
        varying = []
        for v in m.inputs:
            src = ex.connections[f"{inst}.{v.name}"]
            vals = np.asarray(res[src])[idx]
            if np.ptp(vals) == 0:
                start[v.name] = float(vals[0])
            else:
                varying.append((v.name, vals))
        if varying:
            signal = np.zeros(len(grid), dtype=[("time", float)] + [(n, float) for n, _ in varying])
            signal["time"] = grid
            for n, vals in varying:
                signal[n] = vals
        # fmpy's co-simulation holds the inputs of t_k over the step and records the
        # outputs at t_k+1: for a model without states that is a lag of one step
        lag = 1 if interface == "CoSimulation" and varying else 0
        if lag and m.states:
            continue
        out = run_fmu(fmu_dir / f"fmi{version}" / f"{m.name}.fmu", interface, ex.stop_time, ex.interval,
                      start_values=start, inputs=signal, rtol=ex.tolerance)
        rows = [int(np.argmin(np.abs(out["time"] - tk))) for tk in grid]
        assert np.allclose(out["time"][rows], grid, atol=1e-9)
        for v in [s for s in m.states if s.output] + m.outputs:
            ours = np.asarray(res[f"{inst}.{v.name}"])[idx][:len(rows) - lag]
            fmu = out[v.name][rows][lag:]
            scale = np.max(np.abs(fmu))
            dev = np.max(np.abs(ours - fmu)) / scale if scale > 0 else np.max(np.abs(ours))
            assert dev < REL_TOL, (name, label, v.name, dev)
        checked += 1
    assert checked


# -------------------------------------------------------- the printer itself
def _ops_model():
    """Outputs that exercise every supported operation (functions of time only)."""
    m = Model("OpsCheck", "every operation of the expression printer")
    a = m.add_parameter("a", 0.7, "1", "a number")
    b = m.add_parameter("b", -1.3, "1", "another number")
    t = m.t
    s = 0.3 + 0.5 * ca.sin(3 * t)           # in (-0.2, 0.8)
    w = a * t + b                            # crosses zero at t = 1.857
    exprs = {
        "add_sub": (w + s) - (a - (b - s)), "mul_div": w * s / (a / (b * s + 2)),
        "neg": -(-w) - (-(s * a)), "sq": w ** 2 + (-s) ** 2, "pow": (s + 1) ** (a + t),
        "constpow": (s + 1) ** 3.5, "powneg": (s + 2) ** -1.5,
        "sqrt": ca.sqrt(s + 1), "trig": ca.sin(w) + ca.cos(s) * ca.tan(s),
        "atrig": ca.asin(s) + ca.acos(s) + ca.atan(w), "atan2": ca.atan2(w, s - 0.5),
        "exp_log": ca.exp(s) * ca.log(s + 1.5), "fabs": ca.fabs(w), "sign": ca.sign(w) * s,
        "minmax": ca.fmin(w, s) + ca.fmax(w, -s), "floorceil": ca.floor(3 * s) + ca.ceil(2 * w),
        "ifelse": ca.if_else(w < s, s * 2, -w), "ifelse2": ca.if_else(ca.logic_and(w <= 0, s > 0.1), s, w),
        "or_not": ca.if_else(ca.logic_or(w > 0.2, ca.logic_not(s < 0.4)), 1.0, -1.0),
        "eq_ne": ca.if_else(ca.logic_and(w == w, s != w), s, 0),
        "ifzero": ca.if_else(w < 0, s, 0), "boolnum": (w < s) * 3 + (s >= 0.3),
        "hyp": ca.sinh(s) + ca.cosh(s) - ca.tanh(w), "fmod": ca.fmod(5 * t + 0.1, 0.7),
        "shared": (ca.sin(w) * s) * (ca.sin(w) * s) + ca.sin(w),
    }
    for k, e in exprs.items():
        m.add_output("y_" + k, e, "1", k)
    return m.validate(), exprs


def test_printer_operations_numerically(tmp_path):
    m, exprs = _ops_model()
    mo.write_package(tmp_path, {"OpsCheck": m})
    s = rumoca.Session(roots=[str(tmp_path)])
    model = s.load(str(tmp_path / mo.PACKAGE / mo.DEFAULT_SUBPACKAGE / "OpsCheck.mo"),
                   model=f"{mo.PACKAGE}.{mo.DEFAULT_SUBPACKAGE}.OpsCheck")
    res = model.simulate((0.0, 3.0), dt=0.05, config=rumoca.SimConfig(rtol=1e-10, atol=1e-12))
    t = np.asarray(res.time)
    f = m.functions()["out"]
    p = [v.start for v in m.parameters]
    extra = [ca.DM(0, 1)] * (f.n_in() - 4)

    def y(tk):
        return np.array(f(tk, ca.DM(0, 1), ca.DM(0, 1), p, *extra)).ravel()

    compared = points = 0
    for i in range(len(t)):
        if i + 1 < len(t) and t[i + 1] - t[i] < 1e-9 or i and t[i] - t[i - 1] < 1e-9:
            continue     # an event instant: the tool reports both sides
        points += 1
        yk, lo, hi = y(t[i]), y(t[i] - 1e-7), y(t[i] + 1e-7)
        for k, name in enumerate(exprs):
            if abs(lo[k] - hi[k]) > 1e-4:
                continue  # a discontinuity of the expression right here
            assert np.asarray(res["y_" + name])[i] == pytest.approx(yk[k], rel=1e-12, abs=1e-12), \
                (name, t[i])
            compared += 1
    assert points > 50 and compared > 0.9 * len(exprs) * points


def test_shared_subexpressions_do_not_blow_up():
    x = ca.SX.sym("x")
    e = x
    for _ in range(60):
        e = ca.sin(e) * e + e        # a DAG whose tree has 3^60 nodes
    pr = mo.ExpressionPrinter({"x": "x"})
    h = pr.add(e)
    pr.finish()
    text = pr.text(h) + "".join(t for _, t in pr.temporaries)
    assert len(text) < 60 * 40
    assert 59 <= len(pr.temporaries) <= 130


def test_precedence_and_booleans():
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    cases = {
        x - (y - x): "x - (y - x)", x * (y * x): "x*(y*x)", x / (y / x): "x/(y/x)",
        (-x) ** y: "(-x)^y", x ** (-y): "x^(-y)", -(x + y): "-(x + y)", x * (-y): "-x*y",
        ca.if_else(x < y, x, y): "if x < y then x else y",
        ca.if_else(x, y, 0): "if abs(x) > 0 then y else 0.0",
        (x < y) + 1: "(if x < y then 1.0 else 0.0) + 1.0",
    }
    for e, expected in cases.items():
        pr = mo.ExpressionPrinter({"x": "x", "y": "y"})
        h = pr.add(e)
        pr.finish()
        assert pr.text(h) == expected


def test_unsupported_operation_raises():
    x = ca.SX.sym("x")
    pr = mo.ExpressionPrinter({"x": "x"})
    pr.add(ca.erf(x))
    with pytest.raises(mo.ModelicaExportError, match="OP_ERF"):
        pr.finish()


def test_reserved_names_raise():
    m = Model("Bad", "bad name")
    m.add_parameter("der", 1.0, "1", "a parameter named like the operator der")
    with pytest.raises(mo.ModelicaExportError, match="keyword"):
        mo.block_text(m, "FingerSim.Blocks.Bad")


def test_implicit_with_input_is_written_algebraically():
    m = Model("Cubic", "z^3 + z = u")
    u = m.add_input("u", 2.0, "1", "right-hand side")
    z = m.add_implicit("z", 1.0, "1", "the root")
    m.add_residual(z ** 3 + z - u, "cubic")
    m.add_output("y", 2 * z, "1", "twice the root")
    m.validate()
    assert mo.implicit_form(m) == "algebraic"
    text = mo.block_text(m, "FingerSim.Blocks.Cubic")
    assert "  0 = z*z^2 + z - u" in text and "der(z)" not in text and "constraint_drift" not in text


def test_implicit_without_input_is_integrated_on_the_manifold(models):
    m = models["UnderactuatedFinger"]
    assert mo.implicit_form(m) == "manifold"
    text = mo.block_text(m, "FingerSim.Linkage.UnderactuatedFinger")
    init = text.split("initial equation")[1].split("\nequation")[0]
    # the initial position from the generated continuation, checked by assertions
    names = ", ".join(v.name for v in m.implicits)
    assert f"  {{{names}}} = initialPosition(" in init and "function initialPosition" in text
    assert init.count("  assert(") == 1 + len(m.branches)
    for v in m.implicits:
        assert f"der({v.name}) = " in text and f"Real {v.name}(" in text
    assert "constraint manifold" in text and math.isfinite(len(text))


# ----------------------------------------------------------- sampled blocks
def test_sampled_block_form(models):
    """Discrete states: ``discrete Real`` with fixed start values, one when-clause updating them
    from the left limits pre() of the discrete states and inputs, outputs of the current values."""
    m = models["VelocityController"]
    assert catalog.LAYOUT.class_path(m.name) == f"{mo.PACKAGE}.Control.{m.name}"
    text = mo.block_text(m, catalog.LAYOUT.class_path(m.name))
    code = text.split("\nequation\n")[1].split("  annotation(")[0]
    when = code.split("  when sample(sample_start, sample_period) then\n")[1].split("  end when;")[0]
    for v in m.discretes:
        assert f"  discrete Real {v.name}(" in text and f"start={mo._num(v.start)}, fixed=true" in text
        assert f"\n    {v.name} = " in "\n" + when
    for v in m.discretes:
        assert f"pre({v.name})" in when
    for v in m.inputs:   # through a protected copy: rumoca compiles no pre() of a top-level input
        assert f"pre({v.name}_left)" in when and f"  {v.name}_left = {v.name};" in code
    outside = re.sub(r"//[^\n]*", "", code.replace(when, ""))
    assert "pre(" not in outside
    for v in m.outputs:
        assert f"  {v.name} = " in outside
    assert f'final parameter Real sample_period(final quantity="Time", final unit="s") = ' \
           f'{mo._num(m.sample_period)}' in text
    assert "Discrete (sampled) states" in text and "anti-windup" in text


def _sampled_chain_models():
    """Two sampled blocks in series (the second reads the first's feedthrough output) and a
    continuous block integrating the second's output: the sampled semantics end to end."""
    from fingersim.models import sources
    ts = 1e-3
    src = sources.step_source("ChainSignal", "a lagged step", [
        ("w", 0.2, 1.0, 4.5 * ts, 5 * ts, "1", "the driving signal", None)])
    a = Model("SampledA", "first sampled block")
    a.sample_period = ts
    u = a.add_input("u", 0.0, "1", "input")
    xa = a.add_discrete_state("xa", 0.5, "1", "state of A", output=True)
    a.set_update("xa", 0.5 * xa + u + 1.0)
    a.add_output("ya", 2.0 * xa + u, "1", "output with feedthrough")
    a.validate()
    b = Model("SampledB", "second sampled block (nonlinear, shared subexpressions)")
    b.sample_period = ts
    ub = b.add_input("u", 0.0, "1", "input")
    xb = b.add_discrete_state("xb", -0.3, "1", "first state of B")
    xb2 = b.add_discrete_state("xb2", 0.1, "1", "second state of B")
    s = ca.sin(xb + ub)
    b.set_update("xb", 0.8 * xb + 0.1 * s * s + 0.05 * ub * xb2)
    b.set_update("xb2", xb2 - 0.2 * s + 0.01 * ub)
    b.add_output("yb", xb - 0.5 * xb2 + 0.1 * ub, "1", "output")
    b.validate()
    c = Model("ContinuousC", "first-order lag of B's output")
    uc = c.add_input("u", 0.0, "1", "input")
    v = c.add_state("v", 0.0, "1", "lagged signal", output=True)
    c.set_derivative("v", (uc - v) / 3e-3)
    c.add_output("dv", (uc - v) / 3e-3, "1/s", "rate of the lagged signal")
    c.validate()
    return src, a, b, c


def test_chained_sampled_blocks_agree_with_fingersim(tmp_path):
    """rumoca against fingersim on a grid twice as fine as the samples (from t0 = 2.5 ms: the
    example sets sample_start = t0): at every sample the
    rows before the event (and at the start time the values after the first update), and the
    points between samples; the second block must update from the first's output before
    its update (pre(u)), the continuous block must integrate the held value after it."""
    src, a, b, c = _sampled_chain_models()
    files = mo.package_files({m.name: m for m in (a, b, c)})
    P = mo.PACKAGE
    files[f"{P}/Sources/{src.name}.mo"] = mo.block_text(src, f"{P}.Sources.{src.name}")
    files[f"{P}/Sources/package.mo"] = mo._package_text(f"{P}.Sources", "sources", "<html></html>")
    files[f"{P}/Sources/package.order"] = src.name + "\n"
    ex = mo.Example("SampledChain", "two sampled blocks and a continuous one",
                    [("src", src), ("a", a), ("b", b), ("c", c)],
                    {"a.u": "src.w", "b.u": "a.ya", "c.u": "b.yb"}, start_time=2.5e-3,
                    stop_time=0.0425, interval=5e-4)
    ex.paths = {"src": f"{P}.Sources.{src.name}", "a": mo.class_path(a.name), "b": mo.class_path(b.name),
                "c": mo.class_path(c.name)}
    files[f"{P}/Examples/{ex.name}.mo"] = mo.example_text(ex)
    files[f"{P}/Examples/package.mo"] = mo._package_text(f"{P}.Examples", "examples", "<html></html>")
    files[f"{P}/Examples/package.order"] = ex.name + "\n"
    files[f"{P}/package.order"] = "Interfaces\nSources\nBlocks\nExamples\n"
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert "discrete FingerSim.Interfaces.RealOutput xa(" in files[f"{P}/Blocks/SampledA.mo"]
    assert "  discrete Real upd1 " in files[f"{P}/Blocks/SampledB.mo"]
    assert "SampledB b(sample_start = 0.0025)" in files[f"{P}/Examples/{ex.name}.mo"]
    res = _simulate_rumoca(rumoca.Session(roots=[str(tmp_path)]), tmp_path / P / "Examples" / f"{ex.name}.mo",
                           f"{P}.Examples.{ex.name}", ex)
    grid = _grid(ex)
    idx = _rows(res.time, grid)
    assert np.max(np.abs(np.asarray(res.time)[idx] - grid)) < 1e-9
    ref = _reference(ex.flat_model(), grid)
    # the start time is a real test of the right limit: the first update changes every output
    assert abs(ref["a_ya"][0] - simulate(ex.flat_model(), grid)["a_ya"][0]) > 0.5
    worst = _worst_deviation(res, idx, ref, _signals(ex))
    assert worst[0] < REL_TOL, worst


def test_controller_example_is_exact_at_the_samples(runs, examples, models):
    """The sampled command equals fingersim's at every sample instant (no integration in it:
    measured 2.2e-16 relative) and the run saturates, so the anti-windup path is exercised."""
    name = f"{models['VelocityController'].name}Step"
    res, idx, ref = runs[name]
    ours, theirs = np.asarray(res["controller.command"])[idx], ref["controller_command"]
    assert np.max(np.abs(ours - theirs)) <= 1e-12 * np.max(np.abs(theirs))
    cmax = next(v.start for v in models["VelocityController"].parameters if v.name == "command_max")
    assert np.count_nonzero(theirs >= cmax) > 50
