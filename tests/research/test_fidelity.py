"""soildoze.research.fidelity: the quick study runs, keeps the ledger and matches the FEE."""

from soildoze.research import fidelity


def test_fidelity_study_runs_and_keeps_the_ledger(tmp_path):
    fidelity.main(["--quick", "--out", str(tmp_path)])
    text = (tmp_path / "fidelity.md").read_text()
    assert text.count("\n") == 2 + sum(len(v) for v in fidelity.QUICK_KNOBS.values())
    assert (tmp_path / "fidelity.png").stat().st_size > 10_000
    rows = fidelity.study({"slices": [2, 10]}, duration_s=0.5)
    assert all(r.ledger < 1e-9 and r.fee_err < 0.02 for r in rows)
    assert rows[-1].terrain_err == 0.0 and rows[0].terrain_err >= 0.0
