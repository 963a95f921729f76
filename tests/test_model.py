"""The model definition rejects inconsistent models with a clear message."""

import casadi as ca
import pytest

from fingersim.model import Model, ModelDefinitionError
from fingersim.units import UnitError


def small():
    m = Model("Decay", "exponential decay")
    k = m.add_parameter("k", 2.0, "1/s", "rate constant", min=0.0)
    x = m.add_state("x", 1.0, "1", "quantity")
    m.set_derivative("x", -k * x)
    return m


def test_valid_model_passes_and_evaluates():
    m = small().validate()
    f = m.functions()["ode"]
    assert float(f(0, 3.0, ca.DM(0, 1), 2.0, ca.DM(0, 1), ca.DM(0, 1))) == pytest.approx(-6.0)


@pytest.mark.parametrize("name", ["1x", "a b", "time", "for", ""])
def test_bad_names(name):
    m = Model("M", "m")
    with pytest.raises(ModelDefinitionError, match="not a valid identifier"):
        m.add_parameter(name, 1.0, "m", "a length")


def test_duplicate_name():
    m = small()
    with pytest.raises(ModelDefinitionError, match="defined twice"):
        m.add_parameter("k", 1.0, "1/s", "again")


def test_unknown_unit_and_display_unit():
    m = Model("M", "m")
    with pytest.raises(UnitError, match="unknown unit 'furlong'"):
        m.add_parameter("a", 1.0, "furlong", "a length")
    with pytest.raises(UnitError, match="display unit 'deg' is not defined for 'm'"):
        m.add_parameter("b", 1.0, "m", "a length", display_unit="deg")


def test_missing_derivative():
    m = Model("M", "m")
    m.add_state("x", 0.0, "m", "position")
    with pytest.raises(ModelDefinitionError, match="state 'x' has no derivative"):
        m.validate()


def test_residual_count_mismatch():
    m = Model("M", "m")
    m.add_implicit("z", 1.0, "m", "an unknown")
    with pytest.raises(ModelDefinitionError, match="1 implicit unknowns but 0 residual"):
        m.validate()


def test_undeclared_symbol():
    m = Model("M", "m")
    x = m.add_state("x", 0.0, "m", "position")
    m.set_derivative("x", x * ca.SX.sym("stray"))
    with pytest.raises(ModelDefinitionError, match="undeclared symbols \\['stray'\\]"):
        m.validate()


def test_start_outside_bounds_and_nonfinite():
    m = Model("M", "m")
    with pytest.raises(ModelDefinitionError, match="outside"):
        m.add_parameter("L", -1.0, "m", "a length", min=0.0)
    with pytest.raises(ModelDefinitionError, match="not finite"):
        m.add_parameter("L2", float("nan"), "m", "a length")


def test_linear_system_shape_checked():
    m = Model("M", "m")
    with pytest.raises(ModelDefinitionError, match="expected \\(2, 2\\)"):
        m.add_linear(["a", "b"], ca.SX.eye(3), ca.SX.zeros(2, 1), "bad", unit="m")
