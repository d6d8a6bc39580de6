"""Replays a run's logged judging windows through the curriculum and the rollback rule.

    python recipes/replay_rollback.py --curves results/curves/bounds_s0 -- --curriculum-rollback-below 0.5
    python recipes/replay_rollback.py --curves runs/<run> -- --curriculum-rollback-below 0.4

Would `--curriculum-rollback-below F` have changed a finished run, and
where? The rule acts only through its rollbacks: until the first one a run
with it takes the same float path as the run without it (37a and 36b,
docs/learning.md). This feeds the run's logged counts of judged episodes
and successes per update (`train/episodes_judged`,
`train/success_rate_judged`, `train/batches_joined`) through the recipe's
own `StartCurriculum` and `LevelRollback`, built from `ppo_sync_plus`'s
settings and the flags after `--`, checks that the replayed levels match
the logged ones, and prints the first rollback (after it the run would have
gone its own way, so the log says nothing more) or, if none, the lowest
ratio of a full window's rate to its level's best: how far the run was
from one. A resume restarts the judging window, which the log does not
record: past a resume the replay is close, not exact.
"""

import argparse
import csv
import json
import os

from ppo import make_curriculum, parse_args
from ppo_sync_plus import DEFAULTS

from agile_rl.objectives.rollback import LevelRollback


def logged(curves, name):
  """{frames: value} of a run's `scalars/train/<name>.csv`."""
  path = os.path.join(curves, "scalars", "train", f"{name}.csv")
  if not os.path.exists(path):
    raise SystemExit(f"--curves {curves}: no {path}; allowed: a run folder "
                     "or results/curves/<run> with the training scalars")
  with open(path) as f:
    return {int(float(frames)): float(value) for frames, value in csv.reader(f)}


def replay(config, episodes, success_rate, batches, levels):
  """The rule over the logged updates; returns a dict of what happened."""
  curriculum = make_curriculum(config)
  rollback = LevelRollback(config.curriculum_rollback_below,
                           config.curriculum_rollback_min_best)
  lowest = None
  for frames in sorted(episodes):
    judged = int(episodes[frames])
    succeeded = round(success_rate.get(frames, 0.0) * judged)
    curriculum.update(succeeded, judged, batches=int(batches.get(frames, 1)))
    if frames in levels and abs(curriculum.level - levels[frames]) > 1e-6:
      return {"mismatch_at_frames": frames, "replayed_level": curriculum.level,
              "logged_level": levels[frames],
              "note": "the flags after -- are not the run's"}
    if curriculum.done:
      continue
    rate, full = curriculum.window_rate, curriculum.window_full
    if rollback.observe(curriculum.level, rate, full, lambda: {}) is not None:
      return {"first_rollback_at_frames": frames, "level": curriculum.level,
              "window_rate": rate, "level_best_window_rate": rollback.best_rate}
    if rate is not None and full and rollback.best_rate >= rollback.min_best:
      ratio = rate / rollback.best_rate
      if lowest is None or ratio < lowest["ratio"]:
        lowest = {"ratio": ratio, "at_frames": frames, "level": curriculum.level}
  return {"first_rollback_at_frames": None, "replayed_to_frames": max(episodes),
          "lowest_window_to_best_ratio": lowest}


def main(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/replay_rollback.py",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("--curves", required=True, metavar="DIR",
                      help="a run folder or results/curves/<run> (its scalars/train/*.csv)")
  parser.add_argument("flags", nargs="*", metavar="-- FLAGS",
                      help="ppo_sync_plus flags of the run and the rule, e.g. "
                           "--curriculum-rollback-below 0.5")
  args = parser.parse_args(argv)
  config, _ = parse_args("replay_rollback", argv=args.flags, **DEFAULTS)
  if not config.curriculum_rollback_below:
    parser.error("--curriculum-rollback-below=0 (off): nothing to replay; "
                 "allowed values after --: (0, 1)")
  if config.curriculum == "none":
    parser.error("--curriculum none: the rule acts on curriculum levels; "
                 "allowed: a run with a curriculum")
  result = replay(config, logged(args.curves, "episodes_judged"),
                  logged(args.curves, "success_rate_judged"),
                  logged(args.curves, "batches_joined"),
                  logged(args.curves, "curriculum_level"))
  print(json.dumps({"curves": args.curves,
                    "below": config.curriculum_rollback_below,
                    "min_best": config.curriculum_rollback_min_best, **result}))


if __name__ == "__main__":
  main()
