"""How precisely evaluated policies pass the ring, by gate swing, from evaluation files.

    python recipes/passage_precision.py results/avg_s1_averaged_train/evaluation.json.gz
    python recipes/passage_precision.py results/avg_s*_averaged_train/evaluation.json.gz --bin-width 30

Reads `recipes/evaluate.py`'s episode records (no simulation) and prints, per
file and per bin of the gate's start angle |θ0|: the outcomes; the
not-passed episodes that crossed the gate plane clear of the ring (within
0.205 m of its centre) but outside the 0.1 m bonus sphere (near misses);
and, of the successes, the median distance from the ring centre where the
drone crossed the plane [m], the median lead along the ring's sideways
motion at the traversal step [m, > 0 ahead of the moving ring] and the
median sideways velocity relative to the ring there [m/s].
A policy whose successes cross far from the centre or ahead of the ring at
the wide swings loses its near misses there (docs/learning.md, session 47).
"""

import argparse
import os

import numpy as np

from agile_rl.evaluation import load_evaluation
from agile_rl.transforms.episode import CRASHED, NOT_PASSED, SUCCESS
from agile_rl.transforms.rewards import GATE_RADIUS, PASSAGE_OPENING


def parse_args(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/passage_precision.py",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("evaluations", nargs="+", metavar="JSON",
                      help="evaluation.json.gz files of recipes/evaluate.py")
  parser.add_argument("--bin-width", type=float, default=15.0, metavar="DEG",
                      help="width of the |θ0| bins [deg], in (0, 90]")
  args = parser.parse_args(argv)
  if not 0 < args.bin_width <= 90:
    parser.error(f"--bin-width={args.bin_width}; allowed values: (0, 90] degrees")
  for path in args.evaluations:
    if not os.path.isfile(path):
      parser.error(f"evaluations: {path}: no such file")
  return args


def _median(values):
  return float(np.median(values)) if len(values) and not np.isnan(values).all() else np.nan


def precision_rows(episodes, bin_width=15.0):
  """Per |θ0| bin [deg] and for all episodes: a dict of counts and medians
  (keys as the printed table's columns)."""
  angle = np.degrees(np.abs(np.asarray(episodes["start_gate_angle"], float)))
  outcome = np.asarray(episodes["outcome"])
  # load_evaluation already reads "never happened" (null) as NaN
  miss = np.asarray(episodes["crossing_miss"], float)  # m
  lead = np.asarray(episodes["traversal_lead"], float)  # m
  mismatch = np.asarray(episodes["traversal_mismatch"], float)  # m/s
  edges = np.arange(0.0, 90.0 + 1e-9, bin_width)
  if edges[-1] < 90.0 - 1e-9:
    edges = np.append(edges, 90.0)
  bins = [(low, high, (angle >= low) & ((angle < high) | (high >= 90.0)))
          for low, high in zip(edges[:-1], edges[1:])]
  bins.append((0.0, 90.0, np.ones(len(angle), dtype=bool)))
  rows = []
  for low, high, chosen in bins:
    success = chosen & (outcome == SUCCESS)
    not_passed = chosen & (outcome == NOT_PASSED)
    near = not_passed & (miss >= GATE_RADIUS) & (miss < PASSAGE_OPENING)
    count = int(chosen.sum())
    rows.append(dict(
        low=low, high=high, episodes=count,
        success=100 * success.sum() / count if count else np.nan,
        crashed=100 * (chosen & (outcome == CRASHED)).sum() / count if count else np.nan,
        not_passed=int(not_passed.sum()), near_misses=int(near.sum()),
        near_miss_median=_median(miss[near]),
        success_miss_median=_median(miss[success]),
        success_lead_median=_median(lead[success]),
        success_mismatch_median=_median(mismatch[success])))
  return rows


def main(argv=None):
  args = parse_args(argv)
  for path in args.evaluations:
    rows = precision_rows(load_evaluation(path)["episodes"], args.bin_width)
    print(f"\n{path}")
    print("| \\|θ0\\| [deg] | episodes | success % | crashed % | not passed | near misses "
          "(median miss, m) | successes' crossing miss [m] | lead [m] | sideways "
          "mismatch [m/s] |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for row in rows:
      print(f"| {row['low']:.0f}–{row['high']:.0f} | {row['episodes']} | {row['success']:.1f} "
            f"| {row['crashed']:.1f} | {row['not_passed']} | {row['near_misses']} "
            f"({row['near_miss_median']:.3f}) | {row['success_miss_median']:.3f} "
            f"| {row['success_lead_median']:+.3f} | {row['success_mismatch_median']:.2f} |")


if __name__ == "__main__":
  main()
