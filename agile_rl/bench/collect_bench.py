"""Env steps per second of torchrl's Collector over make_env, with policy networks against a random policy.

Each figure is a `Collector` over its own `make_env(--num-envs,
reward="sync")` (one process, MuJoCo's pool of `--nthread` threads) that
yields batches of --num-envs x --horizon steps, as the training recipes'
collectors do (stochastic actions):
  random:  uniform random actions in [-1, 1]^4, the baseline: the env's cost;
  thesis:  the [256, 256, 128] actor (`ppo_sync`'s default, thesis 3.2.1);
  small:   the [128, 128] actor (`ppo_sync_plus`).
They are measured in alternating rounds, so that a slow spell of a shared
machine hits all of them; figures are medians over rounds, ratios medians of
the per-round ratios (policy / random: the share of the env's speed kept).
"""

import os
import time

import numpy as np
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

from agile_rl.envs import make_env
from agile_rl.objectives import PPOConfig, make_actor_critic

ACTORS = {"thesis": (256, 256, 128), "small": (128, 128)}


def add_arguments(parser):
  parser.add_argument("--num-envs", type=int, default=1024, help="simulations")
  parser.add_argument("--horizon", type=int, default=PPOConfig.horizon,
                      help="control steps per env per batch")
  parser.add_argument("--nthread", type=int, default=os.cpu_count() or 1,
                      help="MuJoCo threads")
  parser.add_argument("--torch-threads", type=int, default=os.cpu_count() or 1,
                      help="torch intra-op threads (the policy's forward pass)")
  parser.add_argument("--rounds", type=int, default=5,
                      help="alternating measuring rounds")
  parser.add_argument("--batches", type=int, default=3,
                      help="batches per figure and round")


def _collector(num_envs, horizon, nthread, hidden):
  env = make_env(num_envs, reward="sync", nthread=nthread, seed=0)
  policy = None if hidden is None else make_actor_critic(hidden, hidden)[0]
  return Collector(env, policy, frames_per_batch=num_envs * horizon,
                   total_frames=-1, exploration_type=ExplorationType.RANDOM,
                   auto_register_policy_transforms=False)


def _rate(iterator, batches):
  """env-steps/s over `batches` batches of a running collector."""
  start, frames = time.perf_counter(), 0
  for _ in range(batches):
    frames += next(iterator).numel()
  return frames / (time.perf_counter() - start)


def run(args):
  torch.set_num_threads(args.torch_threads)
  names = ("random", *ACTORS)
  collectors = {name: _collector(args.num_envs, args.horizon, args.nthread,
                                 ACTORS.get(name)) for name in names}
  rates = {name: [] for name in names}
  try:
    iterators = {name: iter(c) for name, c in collectors.items()}
    for iterator in iterators.values():
      next(iterator)  # warm up: first reset, allocations
    for _ in range(args.rounds):
      for name in names:
        rates[name].append(_rate(iterators[name], args.batches))
  finally:
    for collector in collectors.values():
      collector.shutdown()
  rates = {name: np.array(r) for name, r in rates.items()}
  result = {
      "benchmark": "collect",
      "cpus": os.cpu_count(),
      "num_envs": args.num_envs,
      "horizon": args.horizon,
      "nthread": args.nthread,
      "torch_threads": args.torch_threads,
      "rounds": args.rounds,
      "target_steps_per_s": 60_000,
  }
  for name in names:
    result[f"{name}_steps_per_s"] = round(float(np.median(rates[name])))
  for name in ACTORS:
    result[f"{name}_over_random"] = round(float(np.median(rates[name] / rates["random"])), 3)
  return result
