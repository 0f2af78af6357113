"""Every seeded rollout gives the bytes recorded in ``tests/golden/rollouts.json``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "golden"))
import rollouts  # noqa: E402

RECORD = json.loads(rollouts.RECORD.read_text())


def test_recorded_rollouts_are_reproduced_byte_for_byte() -> None:
    now = rollouts.compute(RECORD)
    moved = [name for name in RECORD if now[name]["sha256"] != RECORD[name]["sha256"]]
    assert not moved, f"rollouts whose bytes moved: {moved}"


@pytest.mark.parametrize("name", [n for n in RECORD if "keys" in RECORD[n]])
def test_the_record_covers_the_info(name: str) -> None:
    # An empty key list would hash nothing of the info: the record must hold its keys.
    assert len(RECORD[name]["keys"]) >= 8
