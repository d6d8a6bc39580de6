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

import os
import tempfile

import numpy as np

from agile_rl.bench.recipe_runs import check_recipe, read_scalars, run_recipe
from agile_rl.objectives.config import PPOConfig

RECIPES = ("ppo_sync", "ppo_sync_plus")


def add_arguments(parser):
  parser.add_argument("--iterations", type=int, default=6,
                      help="PPO iterations per run (the first is dropped)")
  parser.add_argument("--num-envs", type=int, default=PPOConfig.num_envs)
  parser.add_argument("--horizon", type=int, default=PPOConfig.horizon)
  parser.add_argument("--minibatch-size", type=int, default=PPOConfig.minibatch_size)
  parser.add_argument("--rounds", type=int, default=3,
                      help="alternating rounds of the two recipes")


def _update_times(recipe, args, run_dir):
  """One short training run; returns per-iteration (update s, iteration s)."""
  batch = args.num_envs * args.horizon
  folder = run_recipe(recipe, ["--num-envs", args.num_envs, "--horizon", args.horizon,
                               "--minibatch-size", args.minibatch_size,
                               "--total-frames", batch * args.iterations,
                               "--eval-every", 0], run_dir, recipe)
  column = lambda name: np.array([v for _, v in read_scalars(folder, "train", name)])
  share = column("update_share")[1:]
  iteration = batch / column("env_steps_per_s")[1:]
  return share * iteration, iteration


def run(args):
  for recipe in RECIPES:
    check_recipe(recipe)
  if args.iterations < 2:
    raise SystemExit(f"--iterations={args.iterations}; allowed values: integers >= 2")
  batch = args.num_envs * args.horizon
  epochs = PPOConfig.epochs
  samples, shares = {r: [] for r in RECIPES}, {r: [] for r in RECIPES}
  with tempfile.TemporaryDirectory() as tmp:
    for round_ in range(args.rounds):
      for recipe in RECIPES:
        update, iteration = _update_times(recipe, args, os.path.join(tmp, str(round_)))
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
