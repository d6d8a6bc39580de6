"""PPO update samples per second and the update's share of wall time, from the training recipes themselves.

Each round runs `recipes/ppo_sync.py` (the thesis's [256, 256, 128] actor
and critic, PPOConfig's minibatches) and `recipes/ppo_sync_plus.py` ([128,
128], privileged critic) for --iterations iterations with a csv logger and
no evaluation, and reads the recipes' own per-iteration timing
(``train/env_steps_per_s``, ``train/update_share``), so what is measured is
the training loop users run, not a copy of it. Each recipe also runs with
``--hidden-dtype bfloat16`` (hidden layers in bfloat16, `networks.run_mlp`)
and with ``--compile-networks true`` (`torch.compile` of both networks;
its compilation falls in the first iteration, which is dropped).
The first iteration of each run (allocations, first reset) is dropped.
Samples per second of the update count every sample of every epoch: epochs x
batch / update seconds. Rounds alternate the runs; figures are medians over
rounds, the ratios (plus / sync, bfloat16 / float32 and compiled / eager of
each recipe) medians of the per-round ratios. ``--variants`` runs a subset
(a ratio needs both of its runs).
"""

import os
import tempfile

import numpy as np

from agile_rl.bench.recipe_runs import check_recipe, read_scalars, run_recipe
from agile_rl.objectives.config import PPOConfig

RECIPES = ("ppo_sync", "ppo_sync_plus")
# name in the JSON -> (recipe, extra flags)
VARIANTS = {"ppo_sync": ("ppo_sync", []),
            "ppo_sync_bf16": ("ppo_sync", ["--hidden-dtype", "bfloat16"]),
            "ppo_sync_compiled": ("ppo_sync", ["--compile-networks", "true"]),
            "ppo_sync_plus": ("ppo_sync_plus", []),
            "ppo_sync_plus_bf16": ("ppo_sync_plus", ["--hidden-dtype", "bfloat16"]),
            "ppo_sync_plus_compiled": ("ppo_sync_plus", ["--compile-networks", "true"])}
# ratio in the JSON -> (numerator, denominator)
RATIOS = {"plus_over_sync": ("ppo_sync_plus", "ppo_sync"),
          **{f"{recipe}_bf16_over_float32": (f"{recipe}_bf16", recipe) for recipe in RECIPES},
          **{f"{recipe}_compiled_over_eager": (f"{recipe}_compiled", recipe)
             for recipe in RECIPES}}


def add_arguments(parser):
  parser.add_argument("--iterations", type=int, default=6,
                      help="PPO iterations per run (the first is dropped)")
  parser.add_argument("--num-envs", type=int, default=PPOConfig.num_envs)
  parser.add_argument("--horizon", type=int, default=PPOConfig.horizon)
  parser.add_argument("--minibatch-size", type=int, default=PPOConfig.minibatch_size)
  parser.add_argument("--rounds", type=int, default=3,
                      help="alternating rounds of the variants")
  parser.add_argument("--variants", nargs="+", default=list(VARIANTS), metavar="NAME",
                      help=f"which runs (default all): {', '.join(VARIANTS)}")


def _update_times(variant, args, run_dir):
  """One short training run; returns per-iteration (update s, iteration s)."""
  recipe, flags = VARIANTS[variant]
  batch = args.num_envs * args.horizon
  folder = run_recipe(recipe, ["--num-envs", args.num_envs, "--horizon", args.horizon,
                               "--minibatch-size", args.minibatch_size,
                               "--total-frames", batch * args.iterations,
                               "--eval-every", 0, *flags], run_dir, variant)
  column = lambda name: np.array([v for _, v in read_scalars(folder, "train", name)])
  share = column("update_share")[1:]
  iteration = batch / column("env_steps_per_s")[1:]
  return share * iteration, iteration


def run(args):
  unknown = [name for name in args.variants if name not in VARIANTS]
  if unknown:
    raise SystemExit(f"--variants {' '.join(unknown)}: allowed values: {', '.join(VARIANTS)}")
  variants = list(dict.fromkeys(args.variants))
  for recipe in RECIPES:
    check_recipe(recipe)
  if args.iterations < 2:
    raise SystemExit(f"--iterations={args.iterations}; allowed values: integers >= 2")
  batch = args.num_envs * args.horizon
  epochs = PPOConfig.epochs
  samples, shares = {v: [] for v in variants}, {v: [] for v in variants}
  with tempfile.TemporaryDirectory() as tmp:
    for round_ in range(args.rounds):
      for variant in variants:
        update, iteration = _update_times(variant, args, os.path.join(tmp, str(round_)))
        samples[variant].append(epochs * batch / np.median(update))
        shares[variant].append(float(np.median(update / iteration)))
  result = {"benchmark": "update", "cpus": os.cpu_count(), "num_envs": args.num_envs,
            "horizon": args.horizon, "minibatch_size": args.minibatch_size,
            "epochs": epochs, "iterations": args.iterations, "rounds": args.rounds,
            "variants": variants,
            "target_update_share": 0.5}
  for variant in variants:
    result[f"{variant}_update_samples_per_s"] = round(float(np.median(samples[variant])))
    result[f"{variant}_update_share"] = round(float(np.median(shares[variant])), 3)
  for name, (a, b) in RATIOS.items():
    if a in samples and b in samples:
      result[name] = round(float(np.median(np.array(samples[a]) / np.array(samples[b]))), 2)
  return result
