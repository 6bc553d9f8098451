"""The main job, end to end: `vrs reproduce` writes the report with every scenario's row."""

import json

import pytest

from vrs_symbolic.cli import main
from vrs_symbolic.scenarios import known_scenarios


@pytest.mark.slow
def test_reproduce_writes_report_metrics_and_figures(tmp_path):
    out = tmp_path / "reports"
    assert main(["reproduce", "--out", str(out)]) == 0
    report = (out / "REPORT.md").read_text()
    for name in known_scenarios():
        assert f"`{name}`" in report
        m = json.loads((out / "metrics" / f"{name}.json").read_text())
        assert m["scenario"] == name
    assert (out / "figures" / "fig6_vrs.png").stat().st_size > 10_000
    assert (out / "figures" / "fig10_modules.png").stat().st_size > 10_000
    # the paper's fig9 diverges with its own gains at 10 Hz: the report must say so, not hide it
    assert json.loads((out / "metrics" / "fig9.json").read_text())["diverged"] is True
    assert "diverges" in report
    assert "## Stability verification" in report


def test_reproduce_rejects_unknown_scenario(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--scenario", "fig99"]) == 2
    assert "known scenarios" in capsys.readouterr().err
