"""The random-policy baseline: uniform actions in [-1, 1]^4, one episode per simulation.

    python recipes/random_baseline.py --episodes 1000 --ranges train

Prints the outcome rates (success, crashed, not passed) and the mean episode
return as JSON; the thesis reports 100 % crashed on both range presets.
"""

import argparse
import json

import torch

from agile_rl.envs import make_env
from agile_rl.envs.termination import MAX_EPISODE_STEPS
from agile_rl.transforms.episode import OUTCOMES, first_episodes


def random_baseline(episodes, ranges="train", reward="sync", seed=0):
  torch.manual_seed(seed)
  env = make_env(episodes, reward=reward, ranges=ranges, seed=seed,
                 training=False)
  with torch.no_grad():
    rollout = env.rollout(MAX_EPISODE_STEPS, break_when_any_done=False)  # random actions
  env.close()
  first = first_episodes(rollout)
  result = {f"{name}_rate": first[f"{name}_rate"] for name in OUTCOMES.values()}
  result["episode_return"] = first["return"].mean().item()
  result["episode_length"] = first["step_count"].float().mean().item()
  result.update(episodes=len(first["outcome"]), ranges=ranges, reward=reward, seed=seed)
  return result


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--episodes", type=int, default=1000)
  parser.add_argument("--ranges", default="train", help="'train' or 'test'")
  parser.add_argument("--reward", default="sync",
                      help="'target', 'sparse' or 'sync' (for the return)")
  parser.add_argument("--seed", type=int, default=0)
  args = parser.parse_args()
  print(json.dumps(random_baseline(args.episodes, args.ranges, args.reward,
                                   args.seed)))


if __name__ == "__main__":
  main()
