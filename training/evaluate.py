"""Evaluate a saved model, the scripted baseline or random actions on a SoilDoze env.

``python training/evaluate.py runs/ppo_SoilDoze-v0_1/model.zip --episodes 10 --gif out.gif``
``python training/evaluate.py scripted`` / ``python training/evaluate.py random``
``python training/evaluate.py runs/rllib/checkpoint_586`` (an RLlib checkpoint of
``training/rllib_train.py``; its deterministic policy)

Prints a table over N seeded episodes (seeds ``--seed`` to ``--seed + N - 1``) of the
return, the final RMS grade error over the lane, the volume of soil moved to grade (the
reduction of the volume error), the stalled steps and where the cutting edge rode over
the episode (its mean height above the target grade, and its mean distance from it, from
the observation), and writes an animation of the first episode.
"""

from __future__ import annotations

import argparse
import ast
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import soildoze
from soildoze.observation import proprio_index

Policy = Callable[[NDArray[np.float32]], NDArray[np.float32]]
# The cutting edge's height above the target grade, indexed from the observation's end.
EDGE_ABOVE_TARGET = proprio_index("edge_above_target_m")


def edge_above_target(obs: Any) -> float:
    """The edge's height above the target from an observation (a lane's or a site's)."""
    if isinstance(obs, dict):
        return float(obs["proprio"][soildoze.SITE_PROPRIO_NAMES.index("edge_above_target_m")])
    return float(obs[EDGE_ABOVE_TARGET])


def load_policy(spec: str, env: gym.Env | None, seed: int) -> Policy:
    """``scripted``, ``random`` or the path of an SB3 model (PPO or SAC).

    On ``SoilDozeLevel-v0`` ``scripted`` is the pass planner (``soildoze.LevelPlanner``),
    which keeps state: ``evaluate`` calls a policy's ``reset()``, when it has one, at each
    episode's start. Without ``env`` the policy is a lane's (SoilDoze-v0's actions).
    """
    if spec == "scripted":
        if env is not None and isinstance(env.unwrapped, soildoze.SoilDozeLevelEnv):
            return soildoze.LevelPlanner()  # type: ignore[return-value]
        return soildoze.grade_controller
    if spec == "random":
        rng = np.random.default_rng(seed)
        shape = env.action_space.shape if env is not None else (2,)
        return lambda obs: rng.uniform(-1, 1, shape).astype(np.float32)
    path = Path(spec)
    if not path.exists():
        raise SystemExit(
            f"policy: expected 'scripted', 'random', a model file or an RLlib checkpoint "
            f"folder, got {spec!r}"
        )
    if path.is_dir():
        return rllib_policy(path)
    from stable_baselines3 import PPO, SAC  # noqa: PLC0415 (train extra)

    for cls in (PPO, SAC):
        try:
            model = cls.load(path, device="cpu")
        except (KeyError, ValueError, TypeError):
            continue
        normalize = observation_normalizer(path)
        return lambda obs: model.predict(normalize(obs), deterministic=True)[0]
    raise SystemExit(f"policy: {spec} is neither a PPO nor a SAC model")


def rllib_policy(checkpoint: Path) -> Policy:
    """The deterministic policy of an RLlib checkpoint of ``training/rllib_train.py``.

    The action distribution's mean, clipped to the action box (needs the scale extra).
    """
    module_dir = checkpoint / "learner_group" / "learner" / "rl_module" / "default_policy"
    if not (checkpoint / "rllib_checkpoint.json").exists() or not module_dir.is_dir():
        raise SystemExit(f"policy: {checkpoint} is no RLlib algorithm checkpoint")
    import torch  # noqa: PLC0415 (scale extra)
    from ray.rllib.core.rl_module.rl_module import RLModule  # noqa: PLC0415

    module = RLModule.from_checkpoint(module_dir)

    def act(obs: NDArray[np.float32]) -> NDArray[np.float32]:
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs[None])})
        mean = out["action_dist_inputs"][0, :2].numpy()
        return np.clip(mean, -1.0, 1.0).astype(np.float32)

    return act


def observation_normalizer(model_path: Path) -> Policy:
    """The observation scaling a model was trained with; the identity if it had none.

    Read from the VecNormalize statistics ``train.py`` saves beside the model
    (``vecnormalize.pkl`` for ``model.zip``, ``best_vecnormalize.pkl`` for
    ``best_model.zip``).
    """
    stem = "best_" if model_path.name.startswith("best_") else ""
    stats = model_path.with_name(f"{stem}vecnormalize.pkl")
    if not stats.exists():
        return lambda obs: obs
    with stats.open("rb") as f:
        normalizer = pickle.load(f)  # noqa: S301 (a file train.py wrote)
    normalizer.training = False
    return normalizer.normalize_obs


def add_env_kwarg_option(parser: argparse.ArgumentParser, what: str) -> None:
    """Adds the training scripts' ``--env-kwarg KEY=VALUE`` (repeatable) to ``parser``.

    Each gives a ``gym.make`` keyword (a scene override such as ``vehicle.dynamics=rigid``);
    ``what`` says what it applies to, for the help text. The values collect as a list of
    ``(key, value)`` pairs in ``args.env_kwarg``.
    """
    parser.add_argument(
        "--env-kwarg",
        type=env_kwarg,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"a gym.make keyword {what} (a scene override: vehicle.dynamics=rigid); repeatable",
    )


def env_kwarg(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` as a keyword argument: VALUE a Python literal, else the string."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def evaluate(
    policy: Policy,
    env_id: str,
    episodes: int,
    seed: int,
    gif: Path | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, float]]:
    """Runs the episodes (``env_kwargs`` go to ``gym.make``); returns one row per episode."""
    env = gym.make(env_id, render_mode="rgb_array" if gif else None, **(env_kwargs or {}))
    rows = []
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        if hasattr(policy, "reset"):
            policy.reset()
        error0, rms0 = info["volume_error_m3"], info["rms_error_m"]
        ret, stalls, frames, above, steps = 0.0, 0, [], [], 0
        while True:
            steps += 1
            obs, r, term, trunc, info = env.step(policy(obs))
            ret += float(r)
            above.append(edge_above_target(obs))
            stalls += int(info["stalled"])
            if gif and k == 0 and len(frames) < 400:
                frames.append(env.render())
            if term or trunc:
                break
        rows.append(
            {
                "seed": seed + k,
                "return": ret,
                "rms_error_m": info["rms_error_m"],
                "rms_ratio": info["rms_error_m"] / rms0,
                "moved_m3": error0 - info["volume_error_m3"],
                "stalled_steps": stalls,
                # Where the policy holds the edge: above the target leaves soil uncut,
                # below it digs a trench.
                "edge_above_m": float(np.mean(above)),
                "edge_off_m": float(np.mean(np.abs(above))),
                # Only a machine that can roll over reports it (the rapier3d one).
                "tipped": bool(info.get("tipped", False)),
                "steps": steps,
            }
        )
        if frames:
            import imageio.v2 as imageio  # noqa: PLC0415 (train extra)

            imageio.mimsave(gif, frames[::2], duration=2 / env.metadata["render_fps"], loop=0)
    env.close()
    return rows


def print_table(name: str, rows: list[dict[str, float]]) -> None:
    """A Markdown table of the rows and their mean."""
    print(f"{name}:")
    print(
        "| seed | return | final RMS grade error (m) | volume to grade (m^3) | stalled steps "
        "| edge above target (m) | edge off target (m) |"
    )
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['seed']} | {r['return']:.3f} | {r['rms_error_m']:.4f} | {r['moved_m3']:.3f} "
            f"| {r['stalled_steps']} | {r['edge_above_m']:.4f} | {r['edge_off_m']:.4f} |"
        )
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k not in ("seed", "tipped")}
    print(
        f"| mean | {mean['return']:.3f} | {mean['rms_error_m']:.4f} | {mean['moved_m3']:.3f} "
        f"| {mean['stalled_steps']:.1f} | {mean['edge_above_m']:.4f} | {mean['edge_off_m']:.4f} |"
    )
    ratios = [r["rms_ratio"] for r in rows]
    third = sum(q < 1 / 3 for q in ratios)
    print(
        f"final over initial RMS error: mean {mean['rms_ratio']:.2f} ({min(ratios):.2f}-"
        f"{max(ratios):.2f}), under a third on {third} of {len(rows)}"
    )
    tipped = [r["steps"] for r in rows if r["tipped"]]
    print(f"rolled over: {len(tipped)} of {len(rows)}" + (f", at steps {tipped}" if tipped else ""))


def main(argv: list[str] | None = None) -> None:
    """Command line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("policy", help="'scripted', 'random' or a model .zip")
    p.add_argument(
        "--env",
        default="SoilDoze-v0",
        choices=sorted([*soildoze.ENV_IDS, *soildoze.LEVEL_ENV_IDS]),
    )
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--gif", type=Path, default=None, help="write an animation of episode 1")
    add_env_kwarg_option(p, "for the episodes' env (soil=clay too)")
    args = p.parse_args(argv)
    kwargs = dict(args.env_kwarg)
    env = gym.make(args.env, **kwargs)
    rows = evaluate(
        load_policy(args.policy, env, args.seed),
        args.env,
        args.episodes,
        args.seed,
        args.gif,
        kwargs,
    )
    print_table(args.policy, rows)


if __name__ == "__main__":
    main()
