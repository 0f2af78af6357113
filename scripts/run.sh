#!/usr/bin/env bash
# Sets up the environment and runs the main job: trains PPO briefly on SoilDoze-v0 with the
# native vector env, evaluates it beside the scripted baseline and random actions, and
# leaves the learning curve and an animation in the run's folder under runs/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
py=.venv/bin/python
$py training/train.py --env SoilDoze-v0 --timesteps "${SOILDOZE_TIMESTEPS:-50000}" --seed 0 \
    --eval-freq 10000 --log-dir runs --no-progress
run="$(ls -d runs/ppo_SoilDoze-v0_* | sort -V | tail -1)"
$py training/evaluate.py "$run/model.zip" --episodes 5 --gif "$run/episode.gif"
$py training/evaluate.py scripted --episodes 5
$py training/evaluate.py random --episodes 5
$py training/curve.py "$run" --out "$run/learning_curve.png"
echo "learning curve: $run/learning_curve.png, animation: $run/episode.gif"
