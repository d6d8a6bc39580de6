"""Where a policy crosses the gate plane: its offset from the ring centre and its heading.

    python recipes/crossings.py --checkpoint policies/sync_plus.pt --gate-angle 0
    python recipes/crossings.py --checkpoint runs/<run>/best.pt --gate-angle 15 --episodes 512

Runs deterministic episodes with the gate's start angle θ0 uniform in
[-gate-angle, +gate-angle] degrees (0: the gate hangs still) and the drone's
start over the train ranges, and prints, by θ0 bin, the outcomes and the
median crossing point of the gate plane relative to the ring centre (y, z in
m, world frame) and the drone's heading there (yaw, degrees): a bias that the
success rate alone does not show (docs/learning.md, "The still gate").
`--hold-heading` replaces the policy's yaw-rate command a3 by 0 (the rate
loop then keeps the heading it starts with).
"""

import argparse
import dataclasses

import numpy as np
import torch

from agile_rl import controller_options, load_policy
from agile_rl.envs.initial_state import RANGES
from agile_rl.evaluation import run_episodes
from agile_rl.evaluation.crossings import first_crossings
from agile_rl.transforms.episode import CRASHED, NOT_PASSED, SUCCESS


def parse_args(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/crossings.py",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("--checkpoint", required=True, metavar="PATH",
                      help="a policy file or training checkpoint")
  parser.add_argument("--gate-angle", type=float, default=0.0, metavar="DEG",
                      help="largest |θ0| [deg], 0 to 90 (0: a still gate)")
  parser.add_argument("--episodes", type=int, default=256)
  parser.add_argument("--bins", type=int, default=6, help="θ0 bins over the range")
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--hold-heading", action="store_true",
                      help="override the policy's yaw-rate command with 0")
  args = parser.parse_args(argv)
  if not 0 <= args.gate_angle <= 90:
    parser.error(f"--gate-angle={args.gate_angle}; allowed values: 0 to 90 degrees")
  for name in ("episodes", "bins"):
    if getattr(args, name) < 1:
      parser.error(f"--{name}={getattr(args, name)}; allowed values: integers >= 1")
  return args


class HeldHeading(torch.nn.Module):
  """The policy with its yaw-rate command a3 replaced by 0."""

  def __init__(self, policy):
    super().__init__()
    self.policy = policy

  def forward(self, tensordict):
    tensordict = self.policy(tensordict)
    action = tensordict["action"].clone()
    action[..., 3] = 0.0
    tensordict["action"] = action
    return tensordict


def main(argv=None):
  args = parse_args(argv)
  bound = np.radians(args.gate_angle)
  ranges = dataclasses.replace(RANGES["train"], gate_angle=(-bound, bound))
  policy = load_policy(args.checkpoint)
  if args.hold_heading:
    policy = HeldHeading(policy)
  result = run_episodes(policy, args.episodes, ranges=ranges, seed=args.seed,
                        num_envs=args.episodes, trajectories=args.episodes,
                        **controller_options(args.checkpoint))
  episodes = result["episodes"]
  offsets, headings = first_crossings(result["trajectories"])
  angle = np.degrees(episodes["start_gate_angle"])
  outcome = episodes["outcome"]
  print(f"{args.checkpoint}: θ0 in ±{args.gate_angle:g}°, {args.episodes} episodes"
        + (", heading held" if args.hold_heading else ""))
  print("| θ0 [deg] | episodes | success | crashed | not passed | crossing y [m] "
        "| crossing z [m] | heading at crossing [deg] |")
  print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
  everything = (-args.gate_angle, args.gate_angle, np.ones(len(angle), dtype=bool))
  bins = [everything]
  if args.gate_angle and args.bins > 1:
    edges = np.linspace(-args.gate_angle, args.gate_angle, args.bins + 1)
    index = np.clip(np.digitize(angle, edges) - 1, 0, args.bins - 1)  # last bin closed
    bins = [(edges[i], edges[i + 1], index == i) for i in range(args.bins)] + bins
  with np.errstate(all="ignore"):
    for low, high, chosen in bins:
      count = int(chosen.sum())
      rates = [100 * np.mean(outcome[chosen] == k) if count else np.nan
               for k in (SUCCESS, CRASHED, NOT_PASSED)]
      y, z = (np.nanmedian(offsets[chosen], axis=0) if count else (np.nan, np.nan))
      heading = np.nanmedian(headings[chosen]) if count else np.nan
      print(f"| {low:+.1f} … {high:+.1f} | {count} | {rates[0]:.1f} % | {rates[1]:.1f} % "
            f"| {rates[2]:.1f} % | {y:+.3f} | {z:+.3f} | {heading:+.1f} |")


if __name__ == "__main__":
  main()
