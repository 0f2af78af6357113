"""Smoke test of the real training and evaluation scripts on their own output."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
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
    # SoilDoze-v0's entry normalises observations: the statistics of the final and of the
    # best model (saved at different steps) are picked by the model's name, and a model
    # without them sees raw observations.
    sys.path.insert(0, str(TRAINING))
    from evaluate import observation_normalizer  # noqa: PLC0415 (a script's module)

    obs = np.linspace(-0.3, 0.3, 138).astype(np.float32)
    final = observation_normalizer(run / "model.zip")(obs)
    best = observation_normalizer(run / "best_model.zip")(obs)
    assert np.all(np.isfinite(final)) and not np.allclose(final, obs)
    assert not np.allclose(final, best)
    bare = tmp_path / "bare" / "model.zip"
    bare.parent.mkdir()
    bare.write_bytes((run / "model.zip").read_bytes())
    assert observation_normalizer(bare)(obs) is obs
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


def test_rl_zoo_entries_parse_and_bad_ones_name_the_field() -> None:
    sys.path.insert(0, str(TRAINING))
    import train  # noqa: PLC0415 (a script's module)

    lr = train.LinearSchedule("lin_3e-4", "ppo.yml: SoilDoze-v0.learning_rate")
    # SB3 passes the progress remaining: 1 at the start, 0 at the end.
    assert lr(1.0) == pytest.approx(3e-4) and lr(0.25) == pytest.approx(7.5e-5) and lr(0.0) == 0
    assert str(lr) == "lin_3e-4"
    with pytest.raises(SystemExit, match=r"SoilDoze-v0.learning_rate: expected .* got 'cos_1'"):
        train.LinearSchedule("cos_1", "ppo.yml: SoilDoze-v0.learning_rate")
    assert train.normalize_options(True) == {"norm_obs": True, "norm_reward": True}
    assert train.normalize_options({"norm_obs": False}) == {"norm_obs": False, "norm_reward": True}
    assert train.normalize_options(False) == {}
    with pytest.raises(SystemExit, match="normalize: expected .* got {'clip': 5}"):
        train.normalize_options({"clip": 5})
    # Every entry of the shipped files parses.
    for algo in ("ppo", "sac"):
        for env_id in yaml.safe_load((TRAINING / "hyperparams" / f"{algo}.yml").read_text()):
            params = train.load_hyperparams(algo, env_id)
            assert params["policy_kwargs"]["net_arch"], (algo, env_id)
