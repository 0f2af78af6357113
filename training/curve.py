"""Plot learning curves from run folders beside the random and scripted baselines.

``python training/curve.py runs/ppo_SoilDoze-v0_* --out learning_curve.png``: one curve
per algorithm (the run folder's prefix, as ``train.py`` names it: ``runs/ppo_...`` and
``runs/sac_...`` in one plot), each seed faint and their mean bold.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import matplotlib

import soildoze  # noqa: F401 (registers the ids)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from evaluate import add_env_kwarg_option, evaluate, load_policy  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    """Command line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--env", default="SoilDoze-v0")
    p.add_argument("--episodes", type=int, default=5, help="baseline episodes")
    p.add_argument("--seed", type=int, default=10_000, help="first baseline terrain seed")
    p.add_argument("--out", type=Path, default=Path("learning_curve.png"))
    add_env_kwarg_option(p, "for the baselines' env, as the runs were trained with")
    args = p.parse_args(argv)
    kwargs = dict(args.env_kwarg)
    fig, ax = plt.subplots(figsize=(6.4, 3.8))
    # Runs grouped by algorithm, the run folder's prefix (train.py's `<algo>_<env>_<n>`).
    groups: dict[str, list[Path]] = {}
    for run in args.runs:
        groups.setdefault(run.name.split("_")[0].upper(), []).append(run)
    colors = iter(("tab:blue", "tab:purple", "tab:orange", "tab:brown"))
    for algo, runs in groups.items():
        color = next(colors, "tab:gray")
        curves = []
        for run in runs:
            data = np.load(run / "evaluations.npz")
            steps, mean = data["timesteps"], data["results"].mean(axis=1)
            curves.append((steps, mean))
            ax.plot(steps, mean, color=color, alpha=0.35, lw=1)
        n = min(len(c[0]) for c in curves)
        ax.plot(
            curves[0][0][:n],
            np.mean([c[1][:n] for c in curves], axis=0),
            color=color,
            lw=2,
            label=f"{algo}, mean of {len(curves)} seeds",
        )
    env = gym.make(args.env, **kwargs)  # the baselines' policies are of its spaces
    for name, color in (("scripted", "tab:green"), ("random", "tab:red")):
        policy = load_policy(name, env, 0)
        rows = evaluate(policy, args.env, args.episodes, args.seed, env_kwargs=kwargs)
        ret = np.mean([r["return"] for r in rows])
        ax.axhline(ret, color=color, ls="--", label=f"{name} ({ret:.2f})")
        if name == "scripted":
            # The bar the learned policy is held to (README, "Training").
            ax.axhline(0.8 * ret, color=color, ls=":", label=f"80 % of scripted ({0.8 * ret:.2f})")
        print(f"{name}: mean return {ret:.3f}")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("mean evaluation return")
    ax.set_title(" ".join([args.env, *(f"{k}={v}" for k, v in kwargs.items())]))
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
