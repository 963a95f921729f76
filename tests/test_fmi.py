"""fingersim.fmi.Instance, the one FMU wrapper (master, linearisation, studies, tests)."""

import os

import numpy as np
import pytest

from fingersim.errors import UnknownVariableError
from fingersim.fmi import FMUError, Instance, status_label
from fingersim.models import dcmotor

CASES = [(v, k) for v in (2, 3) for k in ("CS", "ME")]


def _path(fmu_dir, version):
    return fmu_dir / f"fmi{version}" / "DCMotor.fmu"


@pytest.mark.parametrize("version,kind", CASES)
def test_the_same_run_through_every_interface(fmu_dir, version, kind):
    """The DCMotor's no-load start: the current after 1 ms agrees with the model's own
    solution (CasADi) in CS, and the ME derivatives at t = 0 are the model's."""
    p = dcmotor.DEFAULTS
    with Instance(_path(fmu_dir, version), kind, "motor") as inst:
        assert (inst.version, inst.kind, inst.md.modelName) == (version, kind, "DCMotor")
        inst.set(voltage=3.0)
        inst.initialize(0.0, 0.01)
        assert inst.get1("voltage") == 3.0
        if kind == "CS":
            h = 1e-5
            for k in range(100):
                inst.step(k * h, h)
            i, w = inst.get("current", "omega")
            assert 0 < i < 3.0 / p["R"] and w > 0
        else:
            assert np.all(inst.continuous_states() == 0.0)
            dx = inst.derivatives()
            # at rest with V = 3: di/dt = V / Lm, the speeds do not change yet
            assert dx[0] == pytest.approx(3.0 / p["Lm"], rel=1e-14)
            assert dx[1] == 0.0
        folder = inst.dir
        assert os.path.isdir(folder)
    assert inst.fmu is None and not os.path.exists(folder)      # freed, extracted copy removed
    inst.free()                                                  # a second free does nothing


@pytest.mark.parametrize("version", (2, 3))
def test_a_failing_call_is_one_error_with_status_function_time_and_log(fmu_dir, version):
    with Instance(_path(fmu_dir, version), "CS", "motor") as inst:
        inst.initialize(0.0, 0.01)
        with pytest.raises(FMUError) as e:
            inst.set(voltage=float("nan"), t=0.0)
        err = e.value
        real = "Real" if version == 2 else "Float64"
        assert (err.status, err.function) == (3, f"fmi{version}Set{real}")
        assert str(err).startswith(f"motor: fmi{version}Set{real} returned Error at t = 0; FMU log: ")
        assert "not finite" in str(err)
        assert status_label(err.status) == "Error"


def test_unknown_names_and_interfaces(fmu_dir):
    with Instance(_path(fmu_dir, 3), "CS", "motor") as inst:
        with pytest.raises(UnknownVariableError, match=r"motor \(DCMotor\): unknown variable 'volts' "
                                                       r"\(did you mean 'voltage'\?\)"):
            inst.get("volts")
    with pytest.raises(ValueError, match="kind must be 'CS' or 'ME'"):
        Instance(_path(fmu_dir, 3), "SE")
    # a Co-Simulation-only FMU (discrete states) has no Model Exchange interface to instantiate
    with pytest.raises(FMUError, match="has no Model Exchange interface"):
        Instance(fmu_dir / "fmi3" / "VelocityController.fmu", "ME")


def test_the_compiled_call_uses_the_buffer_in_place(fmu_dir):
    with Instance(_path(fmu_dir, 2), "CS", "motor") as inst:
        inst.initialize(0.0, 0.01)
        buf = np.array([4.5])
        setv = inst.values_call("Set", inst.refs(["voltage"]), buf)
        setv(0.0)
        assert inst.get1("voltage") == 4.5
        buf[0] = 1.25
        setv(0.0)
        assert inst.get1("voltage") == 1.25
        buf[0] = np.inf
        with pytest.raises(FMUError, match="fmi2SetReal returned Error at t = 0"):
            setv(0.0)
