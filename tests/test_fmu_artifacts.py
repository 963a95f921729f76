"""What tool users expect in an FMU: a generated icon, a real generation time (reproducible with
SOURCE_DATE_EPOCH) and the importer limitations in its documentation."""

import datetime as dt
import struct
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fingersim.catalog import MODELS
from fingersim.errors import UserError
from fingersim.export.fmu.builder import build_fmu
from fingersim.export.fmu.icon import ICON_PIXELS


def _png_size(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("model", list(MODELS))
def test_every_fmu_has_an_icon_and_a_generation_time(fmu_dir, model, version):
    path = fmu_dir / f"fmi{version}" / f"{model}.fmu"
    with zipfile.ZipFile(path) as z:
        assert _png_size(z.read("model.png")) == (ICON_PIXELS, ICON_PIXELS)
        doc = z.read("documentation/index.html").decode()
    stamp = read_model_description(str(path)).generationDateAndTime
    when = dt.datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%SZ")
    assert when.year >= 2024
    assert "<h2>Importer limitations</h2>" in doc


def test_source_date_epoch_makes_builds_byte_identical(monkeypatch, tmp_path):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1765800000")   # 2025-12-15 12:00:00 UTC
    a = build_fmu(MODELS["DCMotor"](), 3, tmp_path / "a" / "DCMotor.fmu")
    b = build_fmu(MODELS["DCMotor"](), 3, tmp_path / "b" / "DCMotor.fmu")
    assert a.read_bytes() == b.read_bytes()
    assert read_model_description(str(a)).generationDateAndTime == "2025-12-15T12:00:00Z"
    assert {i.date_time for i in zipfile.ZipFile(a).infolist()} == {(2025, 12, 15, 12, 0, 0)}
    assert validate_fmu(str(a)) == []
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1765800001")
    c = build_fmu(MODELS["DCMotor"](), 3, tmp_path / "c" / "DCMotor.fmu")
    assert c.read_bytes() != a.read_bytes()


@pytest.mark.parametrize("value", ["yesterday", "12", "-5"])
def test_a_bad_source_date_epoch_is_a_user_error(monkeypatch, tmp_path, value):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(UserError, match="SOURCE_DATE_EPOCH"):
        build_fmu(MODELS["DCMotor"](), 2, tmp_path / "DCMotor.fmu")
    assert not (tmp_path / "DCMotor.fmu").exists()


def test_icons_differ_between_models(fmu_dir):
    icons = {m: zipfile.ZipFile(fmu_dir / "fmi3" / f"{m}.fmu").read("model.png") for m in MODELS}
    assert len(set(icons.values())) == len(icons)


def _doc(fmu_dir, model):
    return zipfile.ZipFile(fmu_dir / "fmi3" / f"{model}.fmu").read("documentation/index.html").decode()


def test_documentation_states_the_importer_limitations(fmu_dir):
    fd = _doc(fmu_dir, "FingerDynamics")
    assert "CVode fails" in fd and "Model Exchange with time-varying torque inputs" in fd
    assert "one communication step late" in fd   # domega_* depend directly on the torques
    hk = _doc(fmu_dir, "HandKinematics")
    assert "one communication step late" in hk and "thumb_tip_x" in hk and "CVode" not in hk
    assert "None known." in _doc(fmu_dir, "VelocityController")   # outputs only from sampled states
