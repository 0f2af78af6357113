"""Smoke test of the real training and evaluation scripts on their own output."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

TRAINING = Path(__file__).resolve().parents[1] / "training"


def test_train_then_evaluate_a_few_hundred_steps(tmp_path: Path) -> None:
    subprocess.run(
        [
            sys.executable,
            str(TRAINING / "train.py"),
            "--timesteps",
            "512",
            "--n-envs",
            "2",
            "--eval-freq",
            "256",
            "--eval-episodes",
            "1",
            "--log-dir",
            str(tmp_path),
            "--no-progress",
        ],
        check=True,
        cwd=tmp_path,
    )
    run = tmp_path / "ppo_SoilDoze-v0_1"
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["timesteps"] == 512 and config["n_envs"] == 2
    assert (run / "model.zip").exists() and (run / "evaluations.npz").exists()
    assert len(np.load(run / "evaluations.npz")["timesteps"]) >= 1
    out = subprocess.run(
        [
            sys.executable,
            str(TRAINING / "evaluate.py"),
            str(run / "model.zip"),
            "--episodes",
            "1",
            "--gif",
            str(run / "episode.gif"),
        ],
        check=True,
        capture_output=True,
        text=True,
        cwd=tmp_path,
    ).stdout
    assert "| mean |" in out and (run / "episode.gif").stat().st_size > 10_000
    # A second run gets the next number; a missing hyperparameter entry is an error.
    missing = subprocess.run(
        [
            sys.executable,
            str(TRAINING / "train.py"),
            "--algo",
            "sac",
            "--env",
            "SoilDozeParticles-v0",
            "--timesteps",
            "10",
            "--log-dir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert missing.returncode != 0 and "no entry for env id" in missing.stderr
