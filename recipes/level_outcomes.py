"""How policies do at one curriculum level: deterministic outcomes at the level's start ranges.

    python recipes/level_outcomes.py --level 0.4 --gate-angle 18 36 --checkpoints runs/<run>/checkpoints/*.pt

The training's judged success rate mixes the stochastic policy of up to an
episode's length back; this runs each checkpoint's deterministic policy from
the start ranges of `ppo_sync_plus`'s curriculum at `--level` (drone ranges
of the level, gate start angle θ0 uniform in [LOW, HIGH] degrees, e.g. the
level's faster half, which judges it) and prints success, crashed, not
passed, the crash causes and the median closest approach to the gate and
final distance to the target [m] (docs/learning.md, run 38c).
"""

import argparse
import dataclasses

import numpy as np

from agile_rl import load_policy
from agile_rl.envs.termination import CRASH_CAUSES
from agile_rl.evaluation import run_episodes
from agile_rl.transforms.episode import CRASHED, NOT_PASSED, SUCCESS
from ppo import make_curriculum, parse_args
from ppo_sync_plus import DEFAULTS


def level_start_ranges(level, gate_angle=None):
  """(curriculum, start ranges) of `ppo_sync_plus`'s own curriculum started at
  `level`; `gate_angle` (LOW, HIGH) [deg] replaces the level's θ0 range."""
  config, _ = parse_args("level", argv=["--curriculum-start", str(level)], **DEFAULTS)
  curriculum = make_curriculum(config)
  ranges = curriculum.ranges
  if gate_angle is not None:
    ranges = dataclasses.replace(ranges, gate_angle=tuple(np.radians(gate_angle)))
  return curriculum, ranges


def main(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/level_outcomes.py",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("--level", type=float, required=True,
                      help="curriculum level, 0 to 2 (ppo_sync_plus: 1 is the train "
                           "ranges, 2 the test ranges)")
  parser.add_argument("--gate-angle", type=float, nargs=2, required=True,
                      metavar=("LOW", "HIGH"), help="θ0 range [deg], 0 <= LOW <= HIGH <= 90")
  parser.add_argument("--checkpoints", nargs="+", required=True, metavar="PATH",
                      help="policy files or training checkpoints")
  parser.add_argument("--episodes", type=int, default=1024)
  parser.add_argument("--seed", type=int, default=0)
  args = parser.parse_args(argv)
  low, high = args.gate_angle
  if not 0 <= low <= high <= 90:
    parser.error(f"--gate-angle {low:g} {high:g}; allowed: 0 <= LOW <= HIGH <= 90")
  if not 0 <= args.level <= 2:
    parser.error(f"--level {args.level:g}; allowed values: [0, 2]")
  if args.episodes < 1:
    parser.error(f"--episodes {args.episodes}; allowed values: >= 1")
  _, ranges = level_start_ranges(args.level, (low, high))
  print(f"level {args.level:g}, θ0 in [{low:g}, {high:g}]°, {args.episodes} episodes")
  print("| checkpoint | success | crashed | not passed | crash causes "
        "| closest to gate [m] | final distance [m] |")
  print("| --- | ---: | ---: | ---: | --- | ---: | ---: |")
  for path in args.checkpoints:
    episodes = run_episodes(load_policy(path), args.episodes, ranges=ranges,
                            seed=args.seed, num_envs=min(args.episodes, 1024))["episodes"]
    outcome, cause = episodes["outcome"], episodes["crash_cause"]
    causes = ", ".join(f"{name} {int((cause == code).sum())}"
                       for code, name in CRASH_CAUSES.items() if code and (cause == code).any())
    print(f"| {path} | {np.mean(outcome == SUCCESS):.1%} | {np.mean(outcome == CRASHED):.1%} "
          f"| {np.mean(outcome == NOT_PASSED):.1%} | {causes or '–'} "
          f"| {np.median(episodes['closest_gate_distance']):.2f} "
          f"| {np.median(episodes['final_distance']):.2f} |")


if __name__ == "__main__":
  main()
