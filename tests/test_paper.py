"""`ngfmu paper` regenerates the figures and the report from the FMUs."""

from __future__ import annotations

import re

from ngfmu.cli import main


def test_paper_writes_figures_and_report(fmu_dir, tmp_path, capsys):
    assert main(["paper", "--dist", str(fmu_dir), "--out", str(tmp_path)]) == 0
    assert "report.md" in capsys.readouterr().out
    for i in range(1, 6):
        png = tmp_path / f"fig{i}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 30_000
    report = (tmp_path / "report.md").read_text()
    for i in range(1, 6):
        assert f"fig{i}.png" in report
    # the one-arc-minute-a-day gap of (4.1) vs (4.2): pi m11^2 = 1.08 arcmin
    gaps = [float(x) for x in re.findall(r"([0-9.]+)\s*(?:\u2032|arcmin)", report)]
    assert any(1.0 < abs(g) < 1.2 for g in gaps)
