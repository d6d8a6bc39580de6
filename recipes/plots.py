"""All figures of the report from the runs' logs and the evaluation files, as PNG.

    python recipes/plots.py --runs runs/ppo_target_s0 runs/ppo_sparse_s0 \\
        runs/ppo_sync_s0 runs/ppo_sync_s1 \\
        --evaluations results/*/evaluation.json.gz --out docs/figures

Writes learning_curves.png (fig. 4.1: runs grouped by recipe, i.e. by name
without the seed, mean and spread over seeds) and, per evaluation file, <name>_trajectories.png (4.2),
<name>_heatmaps.png (4.3, 4.4) and <name>_positions.png (4.5).
"""

import argparse
import os
import re

import numpy as np

from agile_rl.evaluation import load_evaluation
from agile_rl.evaluation.figures import (learning_curves, position_figure,
                                         success_heatmaps, trajectory_figure)
from agile_rl.transforms.episode import SUCCESS


def run_label(folder):
  """A run folder's recipe: its name without the seed (ppo_sync_s1 -> ppo_sync)."""
  return re.sub(r"_s\d+$", "", os.path.basename(os.path.normpath(folder)))


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--runs", nargs="*", default=[], metavar="DIR",
                      help="training run folders (runs/<run>)")
  parser.add_argument("--evaluations", nargs="*", default=[], metavar="JSON",
                      help="evaluation.json.gz files of recipes/evaluate.py")
  parser.add_argument("--out", default="docs/figures", metavar="DIR")
  args = parser.parse_args(argv)
  if not args.runs and not args.evaluations:
    parser.error("nothing to plot: give --runs and/or --evaluations")
  for path in args.runs:
    if not os.path.isdir(os.path.join(path, "scalars")):
      parser.error(f"--runs {path}: not a run folder (no scalars/ inside)")
  for path in args.evaluations:
    if not os.path.isfile(path):
      parser.error(f"--evaluations {path}: no such file")

  written = []
  if args.runs:
    groups = {}
    for folder in args.runs:
      groups.setdefault(run_label(folder), []).append(folder)
    written.append(learning_curves(groups, os.path.join(args.out, "learning_curves.png")))
  for path in args.evaluations:
    evaluation = load_evaluation(path)
    name = os.path.basename(os.path.dirname(os.path.abspath(path)))
    episodes, paths = evaluation["episodes"], evaluation["trajectories"]
    written.append(success_heatmaps(episodes, os.path.join(args.out, f"{name}_heatmaps.png"),
                                    title=f"{name}: success rate"))
    if paths:
      written.append(trajectory_figure(paths, os.path.join(args.out, f"{name}_trajectories.png"),
                                       title=name))
      # The recorded paths are the first episodes of the first simulations:
      # show a successful one when there is one.
      recorded = len(paths["drone_position"])
      first = _first_episode_indices(episodes, recorded)
      outcomes = np.asarray(episodes["outcome"])[first]
      pick = int(np.flatnonzero(outcomes == SUCCESS)[0]) if (outcomes == SUCCESS).any() else 0
      step = int(np.asarray(episodes["traversal_step"])[first[pick]])
      written.append(position_figure(paths, pick, step,
                                     os.path.join(args.out, f"{name}_positions.png"),
                                     title=f"{name}: episode {pick}"))
  for path in written:
    print(f"wrote {path}")


def _first_episode_indices(episodes, recorded):
  """Indices into the episode records (kept in the order episodes ended) of
  the first episodes of simulations 0..recorded-1: the recorded paths."""
  simulation = np.asarray(episodes["simulation"])
  episode = np.asarray(episodes["episode_index"])
  return np.array([int(np.flatnonzero((simulation == i) & (episode == 0))[0])
                   for i in range(recorded)])


if __name__ == "__main__":
  main()
