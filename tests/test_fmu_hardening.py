"""Hardening of the FMU runtime (issue 11): bounded doStep work, validated
deserialised states, tolerance bounds, errors the standard requires."""

import ctypes
import math
import struct

import numpy as np
import pytest
from fmpy import read_model_description

from fmi_driver import Driver, ERROR, OK, WARNING, assert_refused_in_error_state, status_of

VERSIONS = (2, 3)


def _path(fmu_dir, model, version):
    return fmu_dir / f"fmi{version}" / f"{model}.fmu"


# ------------------------------------------------------------- (2) bounded work

@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("h", [1e6, 1e8, 1e300])
def test_huge_step_of_a_sampled_controller_is_refused_at_once(fmu_dir, version, h):
    """VelocityController (1 ms samples): h = 1e6 s would be 1e9 samples. Refused
    before any work, with the limit in the message; the instance is then in the
    error state, and steps again from an FMU state restored."""
    d = Driver(_path(fmu_dir, "VelocityController", version), "CS")
    try:
        d.init(0.0)
        s = d.get_state()
        assert status_of(lambda: d.step(0.0, h)) == ERROR
        assert "sample instants" in d.last_message() and "at most 1000000" in d.last_message()
        assert_refused_in_error_state(d)
        d.set_state(s)
        assert status_of(lambda: d.step(0.0, 1e-3)) == OK
    finally:
        d.free()


# ------------------------------------------------------------- (3) state blobs

def _blob(d, steps=5):
    d.init(0.0)
    t = 0.0
    for _ in range(steps):
        d.step(t, 1e-3)
        t += 1e-3
    s = d.get_state()
    return s, d.serialize(s), t


HEADER = struct.Struct("<8s15I")   # magic, version, fmi, type, sizes..., name_len, token_len, checksum


def _payload_offset(blob):
    h = HEADER.unpack_from(blob)
    return HEADER.size + h[12] + h[13]


def _reseal(blob):
    """Recompute the checksum of a blob whose payload was edited (FNV-1a 64 of
    name, token and payload), so that only the payload validation can reject it."""
    h = list(HEADER.unpack_from(blob))
    c = 14695981039346656037
    for byte in blob[HEADER.size:]:
        c = ((c ^ byte) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    h[14], h[15] = c & 0xFFFFFFFF, c >> 32
    return HEADER.pack(*h) + blob[HEADER.size:]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model", ["DCMotor", "VelocityController"])
def test_corrupted_blobs_are_rejected_and_leave_the_instance_as_it_was(fmu_dir, model, version):
    md = read_model_description(str(_path(fmu_dir, model, version)))
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    d = Driver(_path(fmu_dir, model, version), "CS")
    try:
        s, blob, t = _blob(d)
        before = d.get(*outs)
        off = _payload_offset(blob)
        n = (len(blob) - off) // 8
        cases = {"flipped byte": blob[:off + 3] + bytes([blob[off + 3] ^ 0x40]) + blob[off + 4:],
                 "truncated": blob[:-5]}
        for k, what in ((0, "time NaN"), (n - 1, "sample counter 1e300"), (n - 1, "sample counter -1"),
                        (n - 1, "sample counter 0.5")):
            value = {"time NaN": math.nan, "sample counter 1e300": 1e300, "sample counter -1": -1.0,
                     "sample counter 0.5": 0.5}[what]
            edited = bytearray(blob)
            struct.pack_into("<d", edited, off + 8 * k, value)
            cases[what] = _reseal(bytes(edited))
        # the machine-state field (a zero would wedge the instance)
        k_state = n - 1 - 1 - len([v for v in md.modelVariables if v.variability == "discrete"]) - 2 - 3
        edited = bytearray(blob)
        struct.pack_into("<d", edited, off + 8 * k_state, 0.0)
        cases["machine state 0"] = _reseal(bytes(edited))
        for what, bad in cases.items():
            assert status_of(lambda: d.deserialize(bad)) == ERROR, what
            assert "serialized state" in d.last_message(), (what, d.last_message())
            assert d.get(*outs) == before, what
        # the intact blob still works, and the instance steps on
        s2 = d.deserialize(blob)
        d.set_state(s2)
        assert d.get(*outs) == before
        assert status_of(lambda: d.step(t, 1e-3)) == OK
        assert status_of(lambda: d.fmu.reset()) == OK
    finally:
        d.free()


def test_fmi2_blob_is_refused_by_the_fmi3_binary(fmu_dir):
    d2 = Driver(_path(fmu_dir, "DCMotor", 2), "CS")
    d3 = Driver(_path(fmu_dir, "DCMotor", 3), "CS")
    try:
        _, blob, _ = _blob(d2)
        d3.init(0.0)
        assert status_of(lambda: d3.deserialize(blob)) == ERROR
        assert "FMI 2" in d3.last_message()
    finally:
        d2.free()
        d3.free()


# ------------------------------------------------------------- (4) tolerances

@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("rtol", [10.0, 0.1, 1e-16])
def test_cs_rtol_outside_its_range_is_an_error(fmu_dir, version, rtol):
    d = Driver(_path(fmu_dir, "DCMotor", version), "CS")
    try:
        assert status_of(lambda: d.set(cs_rtol=rtol)) == ERROR
        assert "cs_rtol" in d.last_message()
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_importer_tolerance_beyond_the_range_is_clipped_with_a_warning(fmu_dir, version):
    """SetupExperiment(tolerance = 10) used to make Dormand-Prince unstable
    (DCMotor: 5e301 A with OK). Now the integrator uses 1e-2 and says so; the
    current stays within that tolerance of a run at the default tolerance."""
    ref = Driver(_path(fmu_dir, "DCMotor", version), "CS")
    d = Driver(_path(fmu_dir, "DCMotor", version), "CS")
    try:
        ref.init(0.0)
        d.init(0.0, tolerance=10.0)
        assert any("tolerance = 10" in m and "uses 0.01" in m for m in d.messages()), d.messages()
        t = 0.0
        for _ in range(50):
            ref.step(t, 1e-3)
            d.step(t, 1e-3)
            t += 1e-3
        i_ref, i = ref.get1("current"), d.get1("current")
        # within the clipped tolerance: 1e-2 times the current's nominal 0.1 A
        assert math.isfinite(i) and abs(i - i_ref) < 1e-2 * 0.1
    finally:
        ref.free()
        d.free()


# ------------------------------------------------------------- (5) the standard

@pytest.mark.parametrize("version", VERSIONS)
def test_step_past_the_stop_time_is_an_error(fmu_dir, version):
    d = Driver(_path(fmu_dir, "DCMotor", version), "CS")
    try:
        d.init(0.0, stop=0.01)
        d.step(0.0, 0.01)                       # up to the stop time: fine
        assert status_of(lambda: d.step(0.01, 1e-3)) == ERROR
        assert "stopTime" in d.last_message()
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_an_error_leaves_the_instance_in_the_error_state(fmu_dir, version, kind):
    """After a call returns Error the instance is in FMI 2's state "error" or
    FMI 3's Terminated: every call the standard does not allow there is refused
    (the step or SetTime, setting a value, initialisation), the getters still
    answer (for debugging); an FMU state restored or Reset leads out of it."""
    d = Driver(_path(fmu_dir, "DCMotor", version), kind)
    state = "error" if version == 2 else "terminated"
    try:
        d.init(0.0)
        before = d.get_state()
        current = d.get1("current")
        assert status_of(lambda: d.set(voltage=math.nan)) == ERROR
        assert "not finite" in d.last_message()
        assert_refused_in_error_state(d)
        assert status_of(lambda: d.set(voltage=1.0)) == ERROR
        assert f"called in state {state}" in d.last_message()
        assert d.get1("current") == current          # getters answer in the error state
        d.set_state(before)                    # back to the state taken before the error
        if kind == "CS":
            assert status_of(lambda: d.step(0.0, 1e-3)) == OK
        else:
            assert status_of(lambda: d.fmu.setTime(1e-3)) == OK
        assert status_of(lambda: d.set(voltage=math.inf)) == ERROR
        d.reset()                              # Reset: instantiated again
        d.init(0.0)
        assert d.get1("current") == current
        d.free_state(before)
    finally:
        d.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_logger_with_logging_off(fmu_dir, version):
    """FMI 3 (3.0, fmi3Instantiate*): with loggingOn = false the FMU never calls
    logMessage, not even for an Error, until fmi3SetDebugLogging switches it on.
    FMI 2 (2.0.4, 2.1.3): loggingOn switches debug logging only; an Error is
    still reported through the logger (the importer shows it), the call trace
    (category logCalls) is not sent."""
    d = Driver(_path(fmu_dir, "DCMotor", version), "CS", logging=False)
    try:
        d.init(0.0)
        d.step(0.0, 1e-3)
        assert status_of(lambda: d.set(voltage=math.nan)) == ERROR
        if version == 3:
            assert not d.logs
            d.reset()
            d.fmu.setDebugLogging(True, [])
            assert status_of(lambda: d.set(voltage=math.nan)) == ERROR
            assert "not finite" in d.last_message()
        else:
            assert [(st, cat) for st, cat, _ in d.logs] == [(ERROR, "logStatusError")], d.logs
            assert "not finite" in d.last_message()
    finally:
        d.free()


def test_fmi3_event_mode_requests_are_refused(fmu_dir):
    from fmpy import fmi3
    path = _path(fmu_dir, "DCMotor", 3)
    md = read_model_description(str(path))
    assert md.coSimulation.hasEventMode is False or md.coSimulation.hasEventMode in (None, "false")
    probe = Driver(path, "CS")
    try:
        logs = []
        f = fmi3.FMU3Slave(guid=md.guid, unzipDirectory=probe.dir, modelIdentifier="DCMotor",
                           instanceName="ev")
        with pytest.raises(Exception):
            f.instantiate(eventModeUsed=True, loggingOn=True,
                          logMessage=lambda env, st, cat, msg: logs.append(msg.decode()))
        assert any("eventModeUsed" in m for m in logs), logs
        probe.init(0.0)
        assert status_of(lambda: probe.fmu.enterEventMode()) == ERROR
        probe.reset()
        probe.init(0.0)
        probe.fmu.terminate()
        assert status_of(lambda: probe.set(voltage=1.0)) == ERROR
        assert "terminated" in probe.last_message()
    finally:
        probe.fmu.freeInstance()


# ------------------------------------------------------------- (1) one branch, any step

@pytest.mark.parametrize("version", VERSIONS)
def test_linkage_stays_on_its_branch_whatever_the_communication_step(fmu_dir, version):
    """omega = 1 rad/s for 3 s: every step size ends at the same tip position
    (X3/Y3 = -35.1/-60.7 mm), one 3 s step included (it used to end at
    +14.1/+78.6 mm on the other assembly branch, with OK)."""
    ends = {}
    for h in (3.0, 1.5, 0.1, 1e-3):
        d = Driver(_path(fmu_dir, "UnderactuatedFinger", version), "CS")
        try:
            d.set(omega=1.0)
            d.init(0.0)
            n = int(round(3.0 / h))
            for k in range(n):
                assert status_of(lambda: d.step(k * h, h)) == OK, d.messages()[-3:]
            ends[h] = np.array(d.get("X3", "Y3"))
        finally:
            d.free()
    ref = ends[1e-3]
    assert ref == pytest.approx([-0.0351, -0.0607], abs=1e-4)
    for h, e in ends.items():
        assert np.max(np.abs(e - ref)) < 1e-9, (h, e, ref)


@pytest.mark.parametrize("version", VERSIONS)
def test_linkage_initial_angle_far_from_the_guess_stays_on_the_branch(fmu_dir, version):
    """alpha starting at 4.8 rad: the same assembly as reached by turning the
    crank there in small steps (-26.8/-63.8 mm), not the mirrored one."""
    d = Driver(_path(fmu_dir, "UnderactuatedFinger", version), "CS")
    walk = Driver(_path(fmu_dir, "UnderactuatedFinger", version), "CS")
    try:
        d.set(alpha=4.8)
        d.init(0.0)
        x3 = np.array(d.get("X3", "Y3"))
        walk.set(omega=1.0)
        walk.init(0.0)
        h = (4.8 - 1.658) / 1000
        for k in range(1000):
            walk.step(k * h, h)
        assert walk.get1("alpha") == pytest.approx(4.8, abs=1e-9)
        assert np.max(np.abs(x3 - np.array(walk.get("X3", "Y3")))) < 1e-9
        assert x3 == pytest.approx([-0.0268, -0.0638], abs=1e-4)
    finally:
        d.free()
        walk.free()


STATEFUL = ["UnderactuatedFinger", "FingerDynamics", "DCMotor", "VelocityController"]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model", STATEFUL)
def test_cs_result_independent_of_the_communication_step(fmu_dir, model, version):
    """One long step against many short ones over 0.2 s (inputs at their start
    values): the states (continuous and discrete) agree to 1e-6 relative, the
    integrator's tolerance (cs_rtol = 1e-10 per internal step) accumulated.
    (Outputs that are stiff functions of the states, such as FingerDynamics'
    accelerations, amplify the same differences by their gain, c/I ~ 2e5 1/s.)"""
    md = read_model_description(str(_path(fmu_dir, model, version)))
    states = [v.derivative.name for v in md.modelVariables if v.derivative is not None] + \
        [v.name for v in md.modelVariables if v.variability == "discrete"]
    T = 0.2
    res = []
    for n in (1, 200):
        d = Driver(_path(fmu_dir, model, version), "CS")
        try:
            d.init(0.0)
            h = T / n
            for k in range(n):
                assert status_of(lambda: d.step(k * h, h)) == OK, d.messages()[-3:]
            res.append(np.array(d.get(*states)))
        finally:
            d.free()
    dev = np.max(np.abs(res[0] - res[1]) / np.maximum(np.abs(res[1]), 1e-6))
    print(f"{model} FMI {version}: one step vs 200, worst state {dev:.1e} relative")
    assert dev < 1e-6
