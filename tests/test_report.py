"""The quick report runs, keeps its invariants and writes every section."""

from __future__ import annotations

from pathlib import Path

from soildoze import report


def test_quick_report_holds_its_invariants(tmp_path: Path) -> None:
    # main() exits non-zero if any case is non-finite, loses soil or gains speed.
    report.main(["--quick", "--out", str(tmp_path)])
    text = (tmp_path / "report.md").read_text()
    for section in (
        "Error against run time",
        "Stiff and extreme cases",
        "Subsystems on and off",
        "Throughput",
    ):
        assert section in text
    assert "| NO |" not in text
    assert (tmp_path / "fidelity.png").stat().st_size > 1000
