"""The conftest rebuilds an FMU whose model definition, generator or runtime changed."""

import shutil
import zipfile

from conftest import _expected_sources, stale_reason
from fingersim.catalog import build
from fingersim.models import dcmotor


def test_fresh_fmus_are_not_stale(fmu_dir):
    for name in ("DCMotor", "VelocityController"):
        model = build(name)
        gen = _expected_sources(model)
        for v in (2, 3):
            assert stale_reason(fmu_dir / f"fmi{v}" / f"{name}.fmu", model, v, gen) is None


def test_a_changed_model_makes_its_fmu_stale(fmu_dir):
    model = dcmotor.build()
    model.variable("R").start *= 1.01           # another default parameter value
    reason = stale_reason(fmu_dir / "fmi2" / "DCMotor.fmu", model, 2, _expected_sources(model))
    assert reason in ("sources/DCMotor_model.c changed", "modelDescription.xml changed"), reason


def test_a_changed_runtime_makes_the_fmu_stale(fmu_dir, tmp_path):
    model = build("DCMotor")
    src = fmu_dir / "fmi3" / "DCMotor.fmu"
    old = tmp_path / "old.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(old, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "sources/fm_runtime.c":
                data += b"\n/* an older runtime */\n"
            zout.writestr(item, data)
    assert stale_reason(old, model, 3, _expected_sources(model)) == "sources/fm_runtime.c changed"
    assert stale_reason(tmp_path / "none.fmu", model, 3, _expected_sources(model)) == "missing"
    shutil.copy(src, tmp_path / "copy.fmu")
    assert stale_reason(tmp_path / "copy.fmu", model, 3, _expected_sources(model)) is None
