"""The quick report runs, keeps its invariants and writes every section."""

from __future__ import annotations

from pathlib import Path

from soildoze.research import report


def test_quick_report_holds_its_invariants(tmp_path: Path) -> None:
    # main() exits non-zero if any case is non-finite, loses soil or gains speed.
    report.main(["--quick", "--out", str(tmp_path)])
    text = (tmp_path / "report.md").read_text()
    for section in (
        "Error against run time",
        "erosion.max_iterations",
        "Pareto",
        "Cost scaling",
        "Stiff and extreme cases",
        "Subsystems on and off",
        "Throughput",
    ):
        assert section in text
    assert "| NO |" not in text
    for png in ("fidelity.png", "pareto.png", "scaling.png"):
        assert (tmp_path / png).stat().st_size > 1000
    # One line per knob on why its default was chosen, each from measured numbers.
    reasons = [line for line in text.splitlines() if line.startswith("- `")]
    assert len(reasons) == 6
    assert all("ms per simulated s" in line for line in reasons)
