"""Evaluate a policy under the thesis's protocol: 5000 deterministic episodes, its table.

    python recipes/evaluate.py --checkpoint policies/sync.pt --ranges train
    python recipes/evaluate.py --policy random --ranges test
    python recipes/evaluate.py --checkpoint runs/ppo_sync_s0/best.pt --video sync.gif

Prints success / crashed / not passed (and the strict success of SPEC section
8) with counts, percentages and Wilson 95 % intervals, beside the thesis's
numbers for the same reward, with the crashes' causes (gate contact, flipped,
ground, lost) and the drone's sideways velocity relative to the ring at
traversals and at gate contacts and the side of the moving ring that hit
the drone (its trailing side: the drone was late), and writes evaluation.json.gz (the summary and
every episode: start state, outcome, crash cause, traversal step, final
distance, return, those velocities, the lead along the ring's motion; the paths of --trajectories episodes),
summary.json and table.md into --out (default results/<policy>_<ranges>).
"""

import argparse
import os
import sys
import time

import torch

from agile_rl import load_policy
from agile_rl.envs.initial_state import RANGES
from agile_rl.evaluation import (markdown_table, run_episodes, summarize,
                                 write_evaluation)
from agile_rl.objectives.policy import controller_options, read_policy
from agile_rl.transforms.rewards import REWARDS


def parse_args(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/evaluate.py",
                                   description=__doc__.splitlines()[0])
  which = parser.add_mutually_exclusive_group(required=True)
  which.add_argument("--checkpoint", metavar="PATH",
                     help="a training checkpoint or a policies/*.pt file")
  which.add_argument("--policy", choices=["random"],
                     help="a baseline instead of a checkpoint")
  parser.add_argument("--episodes", type=int, default=5000)
  parser.add_argument("--ranges", choices=sorted(RANGES), default="train")
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--reward", choices=sorted(REWARDS), default=None,
                      help="reward of the recorded return (default: the "
                           "checkpoint's; sync for --policy random)")
  parser.add_argument("--num-envs", type=int, default=1024,
                      help="simulations stepped side by side")
  parser.add_argument("--trajectories", type=int, default=8,
                      help="episodes whose whole path is recorded (figures, video)")
  parser.add_argument("--out", default=None, metavar="DIR",
                      help="output directory (default results/<policy>_<ranges>)")
  parser.add_argument("--video", default=None, metavar="PATH.gif",
                      help="also render recorded episodes to this gif")
  parser.add_argument("--video-episodes", type=int, default=2,
                      help="recorded episodes in the gif, one after the other")
  parser.add_argument("--hide-gate-after-passage", choices=["true", "false"],
                      default=None,
                      help="the observation shows a still ring after the passage "
                           "(make_env; beyond the thesis); default: as the "
                           "policy was trained")
  parser.add_argument("--threads", type=int, default=None,
                      help="torch threads (default: torch's)")
  args = parser.parse_args(argv)
  for name in ("episodes", "num_envs"):
    if getattr(args, name) < 1:
      parser.error(f"--{name.replace('_', '-')}={getattr(args, name)}; "
                   "allowed values: integers >= 1")
  if args.trajectories < 0:
    parser.error(f"--trajectories={args.trajectories}; allowed values: integers >= 0")
  if args.video and not args.trajectories:
    parser.error("--video needs --trajectories >= 1")
  return args


def main(argv=None):
  args = parse_args(argv)
  if args.threads:
    torch.set_num_threads(args.threads)
  if args.checkpoint:
    config = read_policy(args.checkpoint)["config"]  # clear error if bad
    policy, reward = load_policy(args.checkpoint), args.reward or config["reward"]
    name = os.path.splitext(os.path.basename(args.checkpoint))[0]
    if name in ("checkpoint", "best"):  # runs/<run>/best.pt -> <run>_best
      name = f"{os.path.basename(os.path.dirname(os.path.abspath(args.checkpoint)))}_{name}"
    thesis_policy = config["reward"]
    controller = controller_options(args.checkpoint)  # as trained
  else:
    policy, reward, name, thesis_policy = "random", args.reward or "sync", "random", "random"
    controller = {}
  if args.hide_gate_after_passage is not None:
    controller["hide_gate_after_passage"] = args.hide_gate_after_passage == "true"
  out = args.out or os.path.join("results", f"{name}_{args.ranges}")

  start = time.perf_counter()
  result = run_episodes(policy, args.episodes, ranges=args.ranges, seed=args.seed,
                        reward=reward, num_envs=args.num_envs,
                        trajectories=args.trajectories, **controller)
  seconds = time.perf_counter() - start
  summary = summarize(result["episodes"])
  metadata = {"policy": name, "checkpoint": args.checkpoint, "ranges": args.ranges,
              "seed": args.seed, "reward": reward, "episodes": args.episodes,
              **controller,
              "thesis_policy": thesis_policy, "wall_time_s": round(seconds, 1),
              "command": "python recipes/evaluate.py " + " ".join(
                  sys.argv[1:] if argv is None else argv)}
  json_path, table_path = write_evaluation(out, result, summary, metadata)
  print(markdown_table(summary, f"{name}, {args.ranges} ranges", thesis_policy,
                       args.ranges))
  print(f"mean return {summary['mean_return']:.1f}, median final distance "
        f"{summary['median_final_distance']:.2f} m, median closest approach to "
        f"the gate {summary['median_closest_gate_distance']:.2f} m; "
        f"{args.episodes} episodes in {seconds:.0f} s")
  print(f"wrote {json_path} and {table_path}")
  if args.video:
    from agile_rl.evaluation.video import render_trajectories, write_gif
    frames = render_trajectories(result["trajectories"]["qpos"],
                                 episodes=args.video_episodes, every=3,
                                 width=240, height=180)
    write_gif(frames, args.video, fps=20)
    print(f"wrote {args.video} ({len(frames)} frames)")


if __name__ == "__main__":
  main()
