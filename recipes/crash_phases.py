"""How a policy's episodes end: the drone's attitude and speed before its crashes and traversals.

    python recipes/crash_phases.py --checkpoint runs/<run>/checkpoint.pt --gate-angle 60 72
    python recipes/crash_phases.py --checkpoint policies/sync_plus_widen.pt --gate-angle 0 90 --episodes 2048

Runs deterministic episodes with the gate's start angle θ0 uniform in
[low, high] degrees and the drone's start over the train ranges, and prints,
for each way an episode ends (flipped, gate contact, other crashes; and the
successes), its share and the medians of the drone's |roll| and |pitch|
[deg], its offset from the ring centre (x, y, z [m], world frame) and its
velocity (x, y, z and speed [m/s], world frame) 30, 10 and 0 control steps
before the end: for crashes their last step with a recorded attitude (one
before the crash), for successes the traversal step. A flip that comes at
8 m/s pitched forward is a dash at the ring, one at hover speed a lost
attitude (docs/learning.md, runs 25a and 25b).
"""

import argparse
import dataclasses

import numpy as np

from agile_rl import load_policy
from agile_rl.envs.initial_state import RANGES
from agile_rl.envs.termination import CRASH_CAUSES
from agile_rl.evaluation import run_episodes
from agile_rl.transforms.episode import SUCCESS

STEPS_BEFORE = (30, 10, 0)
ENDINGS = {name: code for code, name in CRASH_CAUSES.items()
           if name in ("flipped", "gate contact")}


def parse_args(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/crash_phases.py",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("--checkpoint", required=True, metavar="PATH",
                      help="a policy file or training checkpoint")
  parser.add_argument("--gate-angle", type=float, nargs=2, default=(0.0, 90.0),
                      metavar=("LOW", "HIGH"),
                      help="the gate's start angle θ0 range [deg], 0 <= LOW <= HIGH <= 90")
  parser.add_argument("--episodes", type=int, default=1024,
                      help="episodes, one per simulation, each path recorded")
  parser.add_argument("--seed", type=int, default=0)
  args = parser.parse_args(argv)
  low, high = args.gate_angle
  if not 0 <= low <= high <= 90:
    parser.error(f"--gate-angle={low:g} {high:g}; allowed values: "
                 "0 <= LOW <= HIGH <= 90 degrees")
  if args.episodes < 1:
    parser.error(f"--episodes={args.episodes}; allowed values: integers >= 1")
  return args


def roll_pitch(quaternion):
  """Roll and pitch [deg] of world-frame quaternions (w, x, y, z), (..., 4)."""
  w, x, y, z = np.moveaxis(quaternion, -1, 0)
  roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
  pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
  return np.degrees(roll), np.degrees(pitch)


def main(argv=None):
  args = parse_args(argv)
  low, high = np.radians(args.gate_angle)
  ranges = dataclasses.replace(RANGES["train"], gate_angle=(low, high))
  # the loaded policy flies with the controller it was trained with
  result = run_episodes(load_policy(args.checkpoint), args.episodes, ranges=ranges,
                        seed=args.seed, num_envs=args.episodes,
                        trajectories=args.episodes)
  episodes, paths = result["episodes"], result["trajectories"]
  # one episode per simulation: path i is the episode of simulation i
  order = np.argsort(episodes["simulation"])
  cause, outcome = episodes["crash_cause"][order], episodes["outcome"][order]
  traversal = episodes["traversal_step"][order]
  attitude = paths["qpos"][..., 3:7]  # the drone's free joint comes first
  offset = paths["drone_position"] - paths["gate_position"]
  velocity = paths["drone_linear_velocity"]
  recorded = ~np.isnan(attitude[..., 0])

  endings = {name: cause == code for name, code in ENDINGS.items()}
  endings["other crashes"] = (cause > 0) & ~np.isin(cause, list(ENDINGS.values()))
  endings["success"] = outcome == SUCCESS
  print(f"{args.checkpoint}: θ0 in [{args.gate_angle[0]:g}, {args.gate_angle[1]:g}]°, "
        f"{args.episodes} episodes")
  print("| ending | share | steps before | abs roll [deg] | abs pitch [deg] "
        "| offset from ring x, y, z [m] | velocity x, y, z [m/s] | speed [m/s] |")
  print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
  for name, chosen in endings.items():
    index = np.flatnonzero(chosen)
    if not len(index):
      print(f"| {name} | 0.0 % | – | – | – | – | – | – |")
      continue
    if name == "success":
      events = traversal[index]
    else:  # the last step with an attitude (the crash step's is blanked;
      # a crash at the first step has none: its rows read NaN there)
      events = np.array([np.flatnonzero(recorded[i])[-1] if recorded[i].any() else 0
                         for i in index])
    for before in STEPS_BEFORE:
      step = np.maximum(events - before, 0)
      roll, pitch = roll_pitch(attitude[index, step])
      where, moving = offset[index, step], velocity[index, step]
      x, y, z = np.nanmedian(where, axis=0)
      vx, vy, vz = np.nanmedian(moving, axis=0)
      speed = np.nanmedian(np.linalg.norm(moving, axis=-1))
      print(f"| {name} | {100 * chosen.mean():.1f} % | {before} "
            f"| {np.nanmedian(np.abs(roll)):.0f} | {np.nanmedian(np.abs(pitch)):.0f} "
            f"| {x:+.2f}, {y:+.2f}, {z:+.2f} | {vx:+.2f}, {vy:+.2f}, {vz:+.2f} "
            f"| {speed:.2f} |")


if __name__ == "__main__":
  main()
