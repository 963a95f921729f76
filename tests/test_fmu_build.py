"""The batch builder: shared objects (runtime once per platform and FMI version, each
model's generated sources once), FMUs identical to one-by-one builds, clear failures."""

import zipfile

import pytest
from fmpy import simulate_fmu

from fingersim import catalog
from fingersim.export.fmu import builder


def _record(monkeypatch):
    calls = []
    run = builder._run

    def recording(cmd, what):
        calls.append(list(map(str, cmd)))
        return run(cmd, what)
    monkeypatch.setattr(builder, "_run", recording)
    return calls


def test_runtime_and_kernels_compiled_once(monkeypatch, tmp_path):
    # one generation date for both builds (else generationDateAndTime tells them apart)
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1765800000")
    calls = _record(monkeypatch)
    models = [catalog.build("DCMotor"), catalog.build("ProstheticCoupling")]
    paths = builder.build_fmus([(m, v, tmp_path / f"fmi{v}" / f"{m.name}.fmu") for m in models for v in (2, 3)],
                               platforms=["linux64"], jobs=2)
    compiled = sorted(c[c.index("-c") + 1].rsplit("/", 1)[1] for c in calls if "-c" in c)
    assert compiled == sorted(["fm_runtime.c", "fmi2.c", "fmi3.c", "DCMotor_kernels.c", "DCMotor_model.c",
                               "ProstheticCoupling_kernels.c", "ProstheticCoupling_model.c"])
    assert sum("-c" not in c for c in calls) == 4          # one link per FMU
    # the batch FMUs equal the one-by-one FMU in every file but the binary, and simulate the same
    single = builder.build_fmu(catalog.build("DCMotor"), 3, tmp_path / "single" / "DCMotor.fmu")
    batch = paths[1]
    with zipfile.ZipFile(single) as a, zipfile.ZipFile(batch) as b:
        assert a.namelist() == b.namelist()
        for n in a.namelist():
            if not n.startswith("binaries/"):
                assert a.read(n) == b.read(n), n
    ra, rb = simulate_fmu(str(single)), simulate_fmu(str(batch))
    for n in ra.dtype.names:
        assert (ra[n] == rb[n]).all(), n


def test_compile_failure_names_the_unit(monkeypatch, tmp_path):
    import dataclasses
    monkeypatch.setitem(builder.PLATFORMS, "linux64",
                        dataclasses.replace(builder.PLATFORMS["linux64"],
                                            flags=builder.PLATFORMS["linux64"].flags + ("-DFM_NO_SUCH=(",
                                                                                        "-Wundef-no-such")))
    with pytest.raises(builder.BuildError, match="compiling .* for linux64 failed"):
        builder.build_fmu(catalog.build("DCMotor"), 2, tmp_path / "x.fmu")
    assert not (tmp_path / "x.fmu").exists()


def test_jobs_must_be_positive(capsys):
    from fingersim.cli import main
    with pytest.raises(SystemExit) as e:
        main(["build", "--jobs", "0", "--out", "/tmp/fingersim_unused"])
    assert e.value.code == 2 and "positive integer" in capsys.readouterr().err
