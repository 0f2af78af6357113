"""Train PPO (default) or SAC on a SoilDoze env with the native vector env.

``python training/train.py --env SoilDoze-v0 --algo ppo --timesteps 200000 --seed 0``
(``--env-kwarg vehicle.dynamics=rigid``, repeatable: a ``gym.make`` keyword over the
YAML's ``env_kwargs``)

Hyperparameters come from ``training/hyperparams/<algo>.yml``, keyed by env id (a missing
id is an error), in rl-zoo3's format: ``python -m rl_zoo3.train --algo ppo --env SoilDoze-v0
--gym-packages soildoze -conf training/hyperparams/ppo.yml`` reads the same files with the
same meaning (``n_timesteps`` the budget, ``n_envs``, ``policy``, ``normalize``,
``policy_kwargs``, ``env_kwargs``, ``lin_<value>`` schedules; the rest goes to the
algorithm). Each run gets its own numbered folder under ``--log-dir`` with its config
frozen (``config.yml``), TensorBoard logs, checkpoints, the evaluation log of an
``EvalCallback`` on a separate env (``evaluations.npz``) and the final model.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

import soildoze
from soildoze.sb3 import NativeVecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluate import add_env_kwarg_option  # noqa: E402 (the scripts' one --env-kwarg)

ALGOS = {"ppo": PPO, "sac": SAC}
HERE = Path(__file__).resolve().parent
#: VecNormalize statistics saved beside ``best_model.zip`` and ``model.zip``.
BEST_STATS = "best_vecnormalize.pkl"
FINAL_STATS = "vecnormalize.pkl"


def load_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The hyperparameters of ``algo`` for ``env_id`` from its YAML file."""
    path = HERE / "hyperparams" / f"{algo}.yml"
    table = yaml.safe_load(path.read_text())
    if env_id not in table:
        raise SystemExit(f"{path}: no entry for env id {env_id!r}; expected one of {sorted(table)}")
    params = dict(table[env_id])
    if not isinstance(params.get("n_timesteps"), int | float) or params["n_timesteps"] < 1:
        raise SystemExit(
            f"{path}: {env_id}.n_timesteps: expected a positive number of steps (rl-zoo3 "
            f"needs it), got {params.get('n_timesteps')!r}"
        )
    params["n_timesteps"] = int(params["n_timesteps"])
    for key in ("policy_kwargs", "normalize"):
        if isinstance(params.get(key), str):
            # "dict(net_arch=[...])" as rl-zoo writes it, parsed without eval.
            call = ast.parse(params[key], mode="eval").body
            if not (isinstance(call, ast.Call) and getattr(call.func, "id", "") == "dict"):
                raise SystemExit(f"{path}: {env_id}.{key}: expected dict(...), got {params[key]}")
            params[key] = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
    for key in ("learning_rate", "clip_range"):
        if isinstance(params.get(key), str):
            params[key] = LinearSchedule(params[key], f"{path}: {env_id}.{key}")
    params["normalize"] = normalize_options(
        params.get("normalize", False), f"{path}: {env_id}.normalize"
    )
    return params


class LinearSchedule:
    """rl-zoo's ``lin_<value>``: the value falling linearly to 0 over the run.

    SB3 calls it with the progress remaining, 1 at the start and 0 at the end; it prints
    as it was written, so the frozen config shows it.
    """

    def __init__(self, text: str, where: str) -> None:
        try:
            if not text.startswith("lin_"):
                raise ValueError
            self.start = float(text[len("lin_") :])
        except ValueError:
            raise SystemExit(f"{where}: expected a number or lin_<number>, got {text!r}") from None
        self.text = text

    def __call__(self, remaining: float) -> float:
        """The value at ``remaining`` (1 to 0) of the run."""
        return remaining * self.start

    def __str__(self) -> str:
        return self.text


def normalize_options(value: Any, where: str) -> dict[str, bool]:
    """rl-zoo's ``normalize`` entry: ``true``, or a mapping of VecNormalize's switches."""
    if value is False or value is None:
        return {}
    if value is True:
        return {"norm_obs": True, "norm_reward": True}
    if isinstance(value, dict) and set(value) <= {"norm_obs", "norm_reward"}:
        return {"norm_obs": True, "norm_reward": True, **{k: bool(v) for k, v in value.items()}}
    raise SystemExit(
        f"{where}: expected true, false or a mapping of norm_obs/norm_reward, got {value!r}"
    )


class SaveNormalizer(BaseCallback):
    """Saves the training env's VecNormalize statistics beside each new best model."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        normalizer = self.model.get_vec_normalize_env()
        if normalizer is not None:
            normalizer.save(str(self.path))
        return True


def next_run_dir(log_dir: Path, algo: str, env_id: str) -> Path:
    """``log_dir/<algo>_<env>_<n>``, n one more than the highest there.

    Runs started together may pick the same n: the folder is claimed by creating it, and
    one that another run created first moves this one on to the next n.
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    prefix = f"{algo}_{env_id}_"
    taken = [
        int(p.name[len(prefix) :])
        for p in log_dir.glob(prefix + "*")
        if p.name[len(prefix) :].isdigit()
    ]
    n = max(taken, default=0) + 1
    while True:
        run = log_dir / f"{prefix}{n}"
        try:
            run.mkdir()
            return run
        except FileExistsError:
            n += 1


def make_vec(env_id: str, n_envs: int, seed: int, **env_kwargs: Any) -> VecEnv:
    """The native vector env behind SB3's VecEnv interface, with episode statistics.

    ``env_kwargs`` are scene overrides (rl-zoo's ``env_kwargs``), e.g.
    ``{"task.max_lift_rate_m_s": 0.5}``.
    """
    venv = gym.make_vec(
        env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs
    )
    return VecMonitor(NativeVecEnv(venv, seed=seed))


def main(argv: list[str] | None = None) -> Path:
    """Trains and returns the run folder."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--env",
        default="SoilDoze-v0",
        choices=sorted([*soildoze.ENV_IDS, *soildoze.LEVEL_ENV_IDS]),
    )
    p.add_argument("--algo", default="ppo", choices=sorted(ALGOS))
    p.add_argument("--timesteps", type=int, default=None, help="override the YAML's n_timesteps")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=None, help="override the YAML's n_envs")
    p.add_argument("--device", default="cpu")
    p.add_argument("--log-dir", type=Path, default=Path("runs"))
    p.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=5)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_env_kwarg_option(p, "over the YAML's env_kwargs")
    args = p.parse_args(argv)
    params = load_hyperparams(args.algo, args.env)
    timesteps = args.timesteps or params.pop("n_timesteps")
    params.pop("n_timesteps", None)
    n_envs = args.n_envs or int(params.pop("n_envs", 1))
    params.pop("n_envs", None)
    policy = params.pop("policy", "MlpPolicy")
    env_kwargs = {**dict(params.pop("env_kwargs", None) or {}), **dict(args.env_kwarg)}
    normalize = params.pop("normalize")
    run = next_run_dir(args.log_dir, args.algo, args.env)
    frozen = {
        "env": args.env,
        "algo": args.algo,
        "timesteps": timesteps,
        "seed": args.seed,
        "n_envs": n_envs,
        "device": args.device,
        "policy": policy,
        "env_kwargs": env_kwargs,
        "normalize": normalize,
        "hyperparams": params,
        "argv": sys.argv if argv is None else argv,
        "soildoze": soildoze.__version__,
    }
    (run / "config.yml").write_text(yaml.safe_dump(json.loads(json.dumps(frozen, default=str))))
    env = make_vec(args.env, n_envs, args.seed, **env_kwargs)
    eval_env = make_vec(args.env, 1, args.seed + 10_000, **env_kwargs)
    if normalize:
        env = VecNormalize(env, gamma=params.get("gamma", 0.99), **normalize)
        # EvalCallback copies the running statistics into a like-wrapped env before each
        # evaluation; it reports raw returns.
        eval_env = VecNormalize(
            eval_env,
            norm_reward=False,
            training=False,
            **{k: v for k, v in normalize.items() if k != "norm_reward"},
        )
    model = ALGOS[args.algo](
        policy,
        env,
        seed=args.seed,
        device=args.device,
        tensorboard_log=str(run / "tb"),
        verbose=0,
        **params,
    )
    per_call = max(args.eval_freq // n_envs, 1)
    callbacks = [
        EvalCallback(
            eval_env,
            n_eval_episodes=args.eval_episodes,
            eval_freq=per_call,
            log_path=str(run),
            best_model_save_path=str(run),
            deterministic=True,
            callback_on_new_best=SaveNormalizer(run / BEST_STATS) if normalize else None,
        ),
        CheckpointCallback(save_freq=max(5 * per_call, 1), save_path=str(run / "checkpoints")),
    ]
    start = time.perf_counter()
    model.learn(timesteps, callback=callbacks, progress_bar=not args.no_progress)
    wall = time.perf_counter() - start
    model.save(run / "model")
    if normalize:
        env.save(str(run / FINAL_STATS))
    (run / "wall_time_s.txt").write_text(f"{wall:.1f}\n")
    print(f"trained {timesteps} steps in {wall:.0f} s: {run}")
    return run


if __name__ == "__main__":
    main()
