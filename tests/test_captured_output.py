"""fingersim.fmurun.captured_output: expected messages of native code and of fmpy go into the
caller's hands, not to the terminal (make demo prints no expected [ERROR] or [WARNING])."""

import ctypes
import os
import sys

import pytest

from fingersim.fmurun import captured_output


def test_python_and_native_output_is_captured(capfd):
    libc = ctypes.CDLL(None)
    with captured_output() as lines:
        print("[WARNING] from python")
        print("to stderr", file=sys.stderr)
        libc.printf(b"[ERROR] from C stdio %d\n", 7)            # buffered in the C library
        os.write(2, b"raw to fd 2\n")
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert sorted(lines) == sorted(["[WARNING] from python", "to stderr", "[ERROR] from C stdio 7",
                                    "raw to fd 2"])
    print("after")
    assert capfd.readouterr().out == "after\n"   # the descriptors are restored


def test_the_streams_are_restored_after_an_exception(capfd):
    with pytest.raises(RuntimeError):
        with captured_output():
            os.write(1, b"lost\n")
            raise RuntimeError("CVode failed")
    os.write(1, b"visible\n")
    assert capfd.readouterr().out == "visible\n"


def test_a_failing_cvode_run_prints_nothing(fmu_dir, capfd):
    """The finger_dynamics study's demonstration: FingerDynamics in ME under fmpy with a torque
    staircase at rtol 1e-10 fails in CVode, and SUNDIALS prints an [ERROR] line to fd 2: captured."""
    import numpy as np
    from fingersim.fmurun import run_fmu
    t = np.linspace(0.0, 0.01, 11)
    names = ["tau_mcp", "tau_pip", "tau_dip", "F1x", "F1y", "F2x", "F2y", "F3x", "F3y"]
    sig = np.zeros(len(t), dtype=[("time", float)] + [(n, float) for n in names])
    sig["time"] = t
    sig["tau_mcp"] = np.where(np.arange(len(t)) % 2, -0.05, 0.05)   # jumps at every output instant
    with captured_output() as lines:
        with pytest.raises(RuntimeError, match="error test failed"):
            run_fmu(fmu_dir / "fmi3" / "FingerDynamics.fmu", "ModelExchange", 0.01, 1e-3, inputs=sig, rtol=1e-10)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert any(ln.startswith("[ERROR]") and "cvHandleFailure" in ln for ln in lines), lines
