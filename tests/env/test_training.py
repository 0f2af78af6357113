"""Smoke test of the real training and evaluation scripts on their own output."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

TRAINING = Path(__file__).resolve().parents[2] / "training"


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
    # The quasi-static loader cannot roll over: the count README quotes for the rigid one.
    assert "rolled over: 0 of 1" in out
    # Its entry scales the reward: the statistics are saved beside both models.
    assert (run / "vecnormalize.pkl").exists() and (run / "best_vecnormalize.pkl").exists()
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
    where = "ppo.yml: SoilDoze-v0.normalize"
    assert train.normalize_options(True, where) == {"norm_obs": True, "norm_reward": True}
    mixed = train.normalize_options({"norm_obs": False}, where)
    assert mixed == {"norm_obs": False, "norm_reward": True}
    assert train.normalize_options(False, where) == {}
    with pytest.raises(SystemExit, match="SoilDoze-v0.normalize: expected .* got {'clip': 5}"):
        train.normalize_options({"clip": 5}, where)
    # Every entry of the shipped files parses, with the budget rl-zoo3 requires.
    for algo in ("ppo", "sac"):
        for env_id in yaml.safe_load((TRAINING / "hyperparams" / f"{algo}.yml").read_text()):
            params = train.load_hyperparams(algo, env_id)
            assert params["policy_kwargs"]["net_arch"], (algo, env_id)
            assert isinstance(params["n_timesteps"], int) and params["n_timesteps"] > 0
    assert train.load_hyperparams("ppo", "SoilDoze-v0")["n_timesteps"] == 1_200_000


def test_rl_zoo3_trains_from_the_project_hyperparameter_file(tmp_path: Path) -> None:
    # The README's command, with a budget of one PPO rollout (8 envs x 256 steps).
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "rl_zoo3.train",
            "--algo",
            "ppo",
            "--env",
            "SoilDoze-v0",
            "--gym-packages",
            "soildoze",
            "-conf",
            str(TRAINING / "hyperparams" / "ppo.yml"),
            "-n",
            "2048",
            "-f",
            str(tmp_path / "logs"),
            "--seed",
            "0",
            "--device",
            "cpu",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / "logs" / "ppo" / "SoilDoze-v0_1"
    assert (run / "SoilDoze-v0.zip").stat().st_size > 10_000
    # It applied the file's entry: the reward scaling and the budget.
    assert (run / "SoilDoze-v0" / "vecnormalize.pkl").exists()
    # rl-zoo3 freezes the entry it used as a YAML OrderedDict (its own file: trusted).
    config = yaml.unsafe_load((run / "SoilDoze-v0" / "config.yml").read_text())
    assert config["n_envs"] == 8 and config["n_timesteps"] == 1_200_000
    assert config["normalize"] == "dict(norm_obs=False, norm_reward=True)"
    assert "Overwriting n_timesteps with n=2048" in out.stdout


def test_evaluate_scales_observations_as_the_model_was_trained(tmp_path: Path) -> None:
    import gymnasium as gym  # noqa: PLC0415
    from stable_baselines3.common.vec_env import VecNormalize  # noqa: PLC0415

    from soildoze.sb3 import NativeVecEnv  # noqa: PLC0415

    sys.path.insert(0, str(TRAINING))
    from evaluate import observation_normalizer  # noqa: PLC0415 (a script's module)

    venv = gym.make_vec("SoilDoze-v0", num_envs=2, vectorization_mode="vector_entry_point")
    env = VecNormalize(NativeVecEnv(venv, seed=0), norm_obs=True, norm_reward=True)
    env.reset()
    rng = np.random.default_rng(0)
    for k in range(60):
        env.step(rng.uniform(-1, 1, (2, 2)).astype(np.float32))
        if k == 20:
            env.save(str(tmp_path / "best_vecnormalize.pkl"))  # as at a new best model
    env.save(str(tmp_path / "vecnormalize.pkl"))  # as at the end
    obs = np.linspace(-0.3, 0.3, 138).astype(np.float32)
    final = observation_normalizer(tmp_path / "model.zip")(obs)
    best = observation_normalizer(tmp_path / "best_model.zip")(obs)
    np.testing.assert_allclose(final, env.normalize_obs(obs))
    assert not np.allclose(final, obs) and not np.allclose(final, best)
    (tmp_path / "bare").mkdir()
    assert observation_normalizer(tmp_path / "bare" / "model.zip")(obs) is obs


def test_evaluate_reports_where_the_edge_rides() -> None:
    import gymnasium as gym  # noqa: PLC0415

    import soildoze  # noqa: PLC0415

    sys.path.insert(0, str(TRAINING))
    from evaluate import evaluate  # noqa: PLC0415 (a script's module)

    (row,) = evaluate(soildoze.grade_controller, "SoilDoze-v0", 1, 7)
    # The same episode, the edge's height read from info: the scene's target is at 0 m.
    env = gym.make("SoilDoze-v0")
    obs, _ = env.reset(seed=7)
    heights, done = [], False
    while not done:
        obs, _, term, trunc, info = env.step(soildoze.grade_controller(obs))
        heights.append(info["edge_m"][2])
        done = term or trunc
    assert row["edge_above_m"] == pytest.approx(np.mean(heights), abs=1e-6)
    assert row["edge_off_m"] == pytest.approx(np.mean(np.abs(heights)), abs=1e-6)
    # The scripted law holds the edge near the grade (6 mm above it over 50 terrains).
    assert 0.0 < row["edge_above_m"] <= row["edge_off_m"] < 0.02


def test_train_takes_scene_overrides_from_the_command_line(tmp_path: Path) -> None:
    """``--env-kwarg`` reaches the envs and the frozen config (e.g. the rigid machine)."""

    def train(*extra: str) -> subprocess.CompletedProcess[str]:
        args = ["--timesteps", "256", "--n-envs", "2", "--eval-freq", "100000"]
        return subprocess.run(
            [sys.executable, str(TRAINING / "train.py"), *args, "--log-dir", str(tmp_path)]
            + ["--no-progress", *extra],
            capture_output=True,
            text=True,
            cwd=tmp_path,
        )

    done = train("--env-kwarg", "vehicle.dynamics=rigid")
    assert done.returncode == 0, done.stderr
    config = yaml.safe_load((tmp_path / "ppo_SoilDoze-v0_1" / "config.yml").read_text())
    assert config["env_kwargs"] == {"vehicle.dynamics": "rigid"}
    # The value reaches the scene: a machine there is none of is refused, naming the key.
    bad = train("--env-kwarg", "vehicle.dynamics=wheels")
    assert bad.returncode != 0 and "vehicle.dynamics" in bad.stderr
    malformed = train("--env-kwarg", "novalue")
    assert malformed.returncode != 0 and "expected KEY=VALUE" in malformed.stderr
