"""The README's "Use it from Python" block runs and does what it says."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _snippet():
    text = (ROOT / "README.md").read_text()
    section = text.split("## Use it from Python", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_readme_snippet_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)          # the snippet writes build/*.fmu into the current directory
    ns = {}
    exec(compile(_snippet(), "README.md", "exec"), ns)
    out = capsys.readouterr().out
    assert (tmp_path / "build" / "DCMotor.fmu").is_file()
    assert (tmp_path / "build" / "MotorSpeedController.fmu").is_file()
    # integral action: the speed settles at the 2 rad/s set point
    omega = ns["result"]["motor.omega"]
    assert abs(omega[-1] - 2.0) < 1e-3, omega[-1]
    assert abs(omega[len(omega) // 2] - 2.0) < 2e-2
    assert ns["margins"]["phase_margin_deg"] > 30.0 and ns["margins"]["gain_margin_dB"] > 6.0
    assert out.startswith("omega = 2.00")
