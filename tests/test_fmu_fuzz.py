"""The seeded FMI call-sequence fuzzer, the leak cycle and the thread check
(tests/fmi_fuzz.c) on every FMU, FMI 2 and 3, compiled from the FMU's own
sources with -fsanitize=address,undefined (issue 11); the thread check also
under ThreadSanitizer (-fsanitize=thread: independent instances in threads
share no mutable state).

Each FMU's harness runs a bounded campaign here (FUZZ_SEQUENCES sequences of
FUZZ_CALLS calls from a fixed seed, reproducible; a failure prints its
seed); `make fuzz` runs a long one. Any sanitizer report fails the test.
"""

import os
import re
import subprocess
import zipfile
from pathlib import Path

import pytest

from fingersim.export.fmu.builder import fmi_header_dir
from fingersim.catalog import MODELS

HERE = Path(__file__).resolve().parent
FUZZ_SEED = int(os.environ.get("FINGERSIM_FUZZ_SEED", "20261215"))
FUZZ_SEQUENCES = int(os.environ.get("FINGERSIM_FUZZ_SEQUENCES", "40"))
FUZZ_CALLS = int(os.environ.get("FINGERSIM_FUZZ_CALLS", "60"))
SANITIZE = {"address": ["-fsanitize=address,undefined", "-fno-sanitize-recover=undefined",
                        "-fno-omit-frame-pointer"],
            "thread": ["-fsanitize=thread", "-fno-omit-frame-pointer"]}
ENV = dict(os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0:exitcode=23",
           UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:exitcode=24",
           TSAN_OPTIONS="halt_on_error=1:exitcode=25")


@pytest.fixture(scope="module")
def harness(fmu_dir, tmp_path_factory):
    """model, version[, sanitizer] -> path of the sanitized harness built from the FMU's sources."""
    root = tmp_path_factory.mktemp("fuzz")
    built = {}

    def get(model, version, sanitizer="address"):
        if (model, version, sanitizer) in built:
            return built[model, version, sanitizer]
        d = root / sanitizer / f"fmi{version}" / model
        with zipfile.ZipFile(Path(fmu_dir) / f"fmi{version}" / f"{model}.fmu") as z:
            z.extractall(d)
        src = d / "sources"
        exe = d / "fuzz"
        cmd = ["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", *SANITIZE[sanitizer],
               f"-DFMI_VERSION={version}", f"-I{fmi_header_dir()}", f"-I{src}", str(HERE / "fmi_fuzz.c"),
               *sorted(str(p) for p in src.glob("*.c")), "-o", str(exe), "-lm", "-lpthread"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr[-3000:]
        built[model, version, sanitizer] = exe
        return exe
    return get


def _run(exe, *args, timeout=600):
    proc = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True, env=ENV,
                          timeout=timeout)
    return proc.returncode, proc.stdout + proc.stderr


CASES = [(m, v) for m in MODELS for v in (2, 3)]
#: models whose fuzzed sequences must reach Co-Simulation steps (all of them do)
BUILT_CS_STEPS = {m: True for m in MODELS}


@pytest.mark.parametrize("model,version", CASES)
def test_fuzzed_call_sequences_follow_the_state_machine(harness, model, version):
    rc, out = _run(harness(model, version), "fuzz", FUZZ_SEED, FUZZ_SEQUENCES, FUZZ_CALLS)
    print(out.strip().splitlines()[-1] if out.strip() else "")
    assert rc == 0, out[-4000:]
    assert "0 failures" in out
    # the campaign reached the interesting states (initialized, stepped or evaluated, restored)
    line = [ln for ln in out.splitlines() if "sequences of" in ln][-1]
    n = {k: int(re.search(rf"(\d+) {k}", line).group(1))
         for k in ("initializations", "steps OK", "states restored", "state blobs rejected", "errors",
                   "recoveries from the error state", "restored states compared")}
    assert n["initializations"] > 10 and n["states restored"] > 5 and n["state blobs rejected"] > 5, line
    # the error state was entered and left again (Reset, SetFMUstate), restored values were compared
    assert n["errors"] > 10 and n["recoveries from the error state"] > 5, line
    assert n["restored states compared"] > 5, line
    if BUILT_CS_STEPS[model]:
        assert n["steps OK"] > 20, line


@pytest.mark.parametrize("model,version", CASES)
def test_no_leak_over_instantiate_step_state_free_cycles(harness, model, version):
    """LeakSanitizer over 20 cycles that leave two FMU states and a deserialized
    one outstanding at FreeInstance (which must free them)."""
    rc, out = _run(harness(model, version), "cycle", 20)
    assert rc == 0 and "LeakSanitizer" not in out, out[-4000:]


THREAD_CASES = [(m, v) for m in MODELS for v in (2, 3)
                if m in ("UnderactuatedFinger", "FingerDynamics", "VelocityController")]


@pytest.mark.parametrize("model,version", THREAD_CASES)
def test_eight_instances_in_threads_bit_identical_to_one(harness, model, version):
    rc, out = _run(harness(model, version), "threads")
    assert rc == 0 and "bit-identical" in out, out[-4000:]


@pytest.mark.parametrize("model,version", CASES)
def test_instances_in_threads_free_of_data_races(harness, model, version):
    """ThreadSanitizer over 8 threads, each instantiating, initialising,
    stepping, taking, serializing and restoring FMU states and freeing its own
    instances (any race report fails: the runtime keeps no global mutable
    state), with the results still bit-identical to one thread."""
    rc, out = _run(harness(model, version, "thread"), "threads")
    assert rc == 0 and "ThreadSanitizer" not in out and "bit-identical" in out, out[-4000:]
