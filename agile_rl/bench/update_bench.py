"""PPO update samples per second and the update's share of wall time, from the training recipes themselves.

Each round runs `recipes/ppo_sync.py` (the thesis's [256, 256, 128] actor
and critic, PPOConfig's minibatches) and `recipes/ppo_sync_plus.py` ([128,
128], privileged critic) for --iterations iterations with a csv logger and
no evaluation, and reads the recipes' own per-iteration timing
(``train/env_steps_per_s``, ``train/update_share``), so what is measured is
the training loop users run, not a copy of it. The first iteration of each
run (allocations, first reset) is dropped. Samples per second of the update
count every sample of every epoch: epochs x batch / update seconds. Rounds
alternate the two recipes; figures are medians over rounds, the ratio
plus / sync the median of the per-round ratios.
"""

import csv
import os
import subprocess
import sys
import tempfile

import numpy as np

from agile_rl.objectives.config import PPOConfig

RECIPES = ("ppo_sync", "ppo_sync_plus")
RECIPE_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), "recipes")


def add_arguments(parser):
  parser.add_argument("--iterations", type=int, default=6,
                      help="PPO iterations per run (the first is dropped)")
  parser.add_argument("--num-envs", type=int, default=PPOConfig.num_envs)
  parser.add_argument("--horizon", type=int, default=PPOConfig.horizon)
  parser.add_argument("--minibatch-size", type=int, default=PPOConfig.minibatch_size)
  parser.add_argument("--rounds", type=int, default=3,
                      help="alternating rounds of the two recipes")


def _column(run_dir, name):
  with open(os.path.join(run_dir, "scalars", "train", f"{name}.csv")) as f:
    return np.array([float(row[1]) for row in csv.reader(f)])


def _run_recipe(recipe, args, run_dir):
  """One short training run; returns per-iteration (update s, iteration s)."""
  batch = args.num_envs * args.horizon
  command = [sys.executable, os.path.join(RECIPE_DIR, f"{recipe}.py"),
             "--num-envs", str(args.num_envs), "--horizon", str(args.horizon),
             "--minibatch-size", str(args.minibatch_size),
             "--total-frames", str(batch * args.iterations), "--eval-every", "0",
             "--logger", "csv", "--run-dir", run_dir, "--run-name", recipe]
  env = dict(os.environ, MUJOCO_GL="disable")
  out = subprocess.run(command, env=env, capture_output=True, text=True)
  if out.returncode:
    raise RuntimeError(f"{recipe} failed:\n{out.stderr[-3000:]}")
  folder = os.path.join(run_dir, recipe)
  share = _column(folder, "update_share")[1:]
  iteration = batch / _column(folder, "env_steps_per_s")[1:]
  return share * iteration, iteration


def run(args):
  if not os.path.isdir(RECIPE_DIR):
    raise SystemExit(f"recipes/ not found at {RECIPE_DIR}: the update benchmark "
                     "runs the recipes of a source checkout (pip install -e .)")
  if args.iterations < 2:
    raise SystemExit(f"--iterations={args.iterations}; allowed values: integers >= 2")
  batch = args.num_envs * args.horizon
  epochs = PPOConfig.epochs
  samples, shares = {r: [] for r in RECIPES}, {r: [] for r in RECIPES}
  with tempfile.TemporaryDirectory() as tmp:
    for round_ in range(args.rounds):
      for recipe in RECIPES:
        update, iteration = _run_recipe(recipe, args, os.path.join(tmp, str(round_)))
        samples[recipe].append(epochs * batch / np.median(update))
        shares[recipe].append(float(np.median(update / iteration)))
  result = {"benchmark": "update", "cpus": os.cpu_count(), "num_envs": args.num_envs,
            "horizon": args.horizon, "minibatch_size": args.minibatch_size,
            "epochs": epochs, "iterations": args.iterations, "rounds": args.rounds,
            "target_update_share": 0.5}
  for recipe in RECIPES:
    result[f"{recipe}_update_samples_per_s"] = round(float(np.median(samples[recipe])))
    result[f"{recipe}_update_share"] = round(float(np.median(shares[recipe])), 3)
  result["plus_over_sync"] = round(float(np.median(
      np.array(samples["ppo_sync_plus"]) / np.array(samples["ppo_sync"]))), 2)
  return result
