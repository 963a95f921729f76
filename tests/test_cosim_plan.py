"""The master's compiled plan (issue 13, goal 3) does exactly the work of a hand-written loop.

fingersim.cosim.bench.bare_loop writes the prosthetic speed loop out by hand
(direct ctypes calls on the FMUs' own C functions); System.run must give the
same numbers bit for bit, so that the benchmark's ratio of their costs is the
master's overhead and nothing else. The ratio itself is reported by the
benchmark (master_overhead), not asserted here: no timed tests.
"""

import numpy as np
import pytest

from fingersim.cosim import System
from fingersim.cosim.bench import bare_loop, master_overhead, speed_loop


@pytest.mark.parametrize("version", [2, 3])
def test_master_equals_the_hand_written_loop_bit_for_bit(fmu_dir, version):
    a = speed_loop(fmu_dir, version).run(0.3, 1e-3, progress=False)
    b = bare_loop(fmu_dir, 0.3, 1e-3, version)
    assert a.dtype == b.dtype
    for name in a.dtype.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    # the loop moves (a comparison of constants would prove nothing)
    assert np.ptp(a["finger.V3"]) > 1e-3 and np.ptp(a["ctrl.command"]) > 0.1


def test_master_overhead_reports_a_ratio_of_identical_runs(fmu_dir):
    m = master_overhead(fmu_dir, 2, stop_time=0.05, step=1e-3, rounds=2)
    assert m["identical"] and m["steps"] == 50
    assert m["ratio"] == pytest.approx(m["master_us_per_step"] / m["bare_us_per_step"])


def test_delayed_loop_and_blocks_keep_their_values(fmu_dir):
    """A delayed connection and a stateful block through the plan's slots: the delayed
    input is the source's previous value, the block sees the values it is given."""
    seen = []
    s = System()
    s.add_fmu("finger", f"{fmu_dir}/fmi2/UnderactuatedFinger.fmu")
    s.add_block("law", lambda t, u: (seen.append(u["v"]), -0.4 - 0.1 * t)[1], inputs=["v"], outputs=["w"])
    s.connect("law.w", "finger.omega")
    s.connect("finger.V3", "law.v", delay=True)
    r = s.run(0.05, 1e-3, record=["finger.alpha"], progress=False)
    np.testing.assert_array_equal(r["law.v"][1:], r["finger.V3"][:-1])
    np.testing.assert_array_equal(np.array(seen), r["law.v"])
    np.testing.assert_array_equal(r["finger.omega"], -0.4 - 0.1 * r["time"])
    assert r["law.v"][0] == 0.0 and np.all(np.diff(r["finger.alpha"]) < 0)
