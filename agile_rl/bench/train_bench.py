"""Time to success: wall seconds and env steps until a recipe's periodic evaluation first reaches 90 % and 97.5 % success.

Runs a training recipe (default `ppo_sync`) twice, one after the other:
  thesis:  the thesis's configuration, [256, 256, 128] actor and critic,
           16-step horizon (SPEC section 7), as the baseline;
  default: the recipe's own defaults (the tuned configuration);
each for at most --frames env steps, with the periodic evaluation (256
deterministic episodes on the train ranges) every --eval-every iterations,
and reads the recipe's csv logs: the first evaluation at or above each
threshold, its env steps and the run's wall time (`train/wall_time_s`,
which includes the evaluations) at that iteration. A threshold not reached
within the budget is reported as null, with the best evaluation reached.
The ratio default / thesis of the seconds to 90 % is given when both reach it.

Two runs of the thesis's budget take hours, more than one sitting may have:
with --work-dir the runs are kept in that folder, one per configuration, and
a later call with the same folder reads a run that reached the budget,
resumes one that stopped (its checkpoint.pt; the recipe's wall time counts
over resumes) and starts the ones not there. --configurations picks which
to run. Runs made in different sittings may have met a different machine
load: each configuration reports its own env steps per second beside its
seconds, so a ratio of seconds can be read against the ratio of speeds.
"""

import contextlib
import json
import os
import tempfile

from agile_rl.bench.recipe_runs import check_recipe, read_scalars, run_recipe
from agile_rl.objectives.checkpoint import read_state

THRESHOLDS = (0.9, 0.975)
SETTINGS = "bench_settings.json"  # a kept run's recipe and options, beside its scalars
CONFIGURATIONS = {
    "thesis": ["--actor-hidden", "256", "256", "128", "--critic-hidden", "256", "256",
               "128", "--horizon", "16"],
    "default": [],
}


def add_arguments(parser):
  parser.add_argument("--recipe", default="ppo_sync",
                      help="recipe under recipes/, e.g. ppo_sync or ppo_sync_plus")
  parser.add_argument("--frames", type=int, default=65_536_000,
                      help="env-step budget of each run (the thesis's 65.5 M)")
  parser.add_argument("--eval-every", type=int, default=25,
                      help="iterations between evaluations")
  parser.add_argument("--num-envs", type=int, default=None,
                      help="simulations (default: the recipe's)")
  parser.add_argument("--minibatch-size", type=int, default=None,
                      help="samples per minibatch (default: the recipe's)")
  parser.add_argument("--eval-episodes", type=int, default=None,
                      help="episodes per evaluation (default: the recipe's 256)")
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--configurations", nargs="+", choices=sorted(CONFIGURATIONS),
                      default=list(CONFIGURATIONS),
                      help="which configurations to run (default: both)")
  parser.add_argument("--work-dir", default=None, metavar="DIR",
                      help="keep the runs in DIR/<configuration> and resume or read "
                           "them on a later call (default: a temporary folder)")


def _time_to_success(folder):
  evaluations = read_scalars(folder, "eval", "success_rate")
  wall = dict(read_scalars(folder, "train", "wall_time_s"))
  frames = max(wall)
  result = {"evaluations": len(evaluations),
            "best_success": max((v for _, v in evaluations), default=None),
            "frames": frames, "wall_time_s": round(wall[frames], 1),
            "steps_per_s": round(frames / wall[frames]) if wall[frames] else None}
  for threshold in THRESHOLDS:
    first = next(((step, value) for step, value in evaluations if value >= threshold), None)
    key = f"{100 * threshold:g}"
    result[f"frames_to_{key}"] = first and first[0]
    result[f"seconds_to_{key}"] = first and round(wall[first[0]], 1)
  return result


def _frames_done(folder):
  """Env steps of a kept run's last logged iteration; 0 for no run there."""
  path = os.path.join(folder, "scalars", "train", "wall_time_s.csv")
  if not os.path.isfile(path):
    return 0
  return max((step for step, _ in read_scalars(folder, "train", "wall_time_s")), default=0)


def _flags(args, name):
  """The recipe's options for configuration `name`, but the budget and a resume."""
  flags = [*CONFIGURATIONS[name], "--eval-every", args.eval_every, "--seed", args.seed,
           "--eval-video-every", 0]
  for option in ("num_envs", "minibatch_size", "eval_episodes"):
    if getattr(args, option):
      flags += ["--" + option.replace("_", "-"), getattr(args, option)]
  return [str(flag) for flag in flags]


def _check(args):
  """Named errors for bad options, before any run starts."""
  for option in ("frames", "eval_every"):
    if getattr(args, option) <= 0:
      raise SystemExit(f"--{option.replace('_', '-')} {getattr(args, option)}: "
                       "must be a positive integer")
  if args.work_dir is None:
    return
  if os.path.exists(args.work_dir) and not os.path.isdir(args.work_dir):
    raise SystemExit(f"--work-dir {args.work_dir}: exists and is not a folder")
  for name in args.configurations:
    folder = os.path.join(args.work_dir, name)
    done = _frames_done(folder)
    if done and done < args.frames and not os.path.isfile(
        os.path.join(folder, "checkpoint.pt")):
      # Training afresh would append a second run to its csv scalars.
      raise SystemExit(f"--work-dir {args.work_dir}: {folder} holds a run that stopped "
                       f"at {done} frames without a checkpoint.pt to resume; move it "
                       "away or pick another --work-dir")
    kept = _read_settings(folder) or {}
    kept = {key: kept.get(key) for key in ("recipe", "flags")}
    wanted = {"recipe": args.recipe, "flags": _flags(args, name)}
    if done and kept != wanted:
      raise SystemExit(f"--work-dir {args.work_dir}: {folder} holds a run of {kept}, "
                       f"this call asks for {wanted}; pick another --work-dir")


def _read_settings(folder):
  path = os.path.join(folder, SETTINGS)
  if not os.path.isfile(path):
    return None
  with open(path) as f:
    return json.load(f)


def run(args):
  check_recipe(args.recipe)
  _check(args)
  result = {"benchmark": "train", "cpus": os.cpu_count(), "recipe": args.recipe,
            "frames_budget": args.frames, "seed": args.seed}
  with contextlib.ExitStack() as stack:
    work_dir = args.work_dir or stack.enter_context(tempfile.TemporaryDirectory())
    os.makedirs(work_dir, exist_ok=True)
    for name in args.configurations:
      folder = os.path.join(work_dir, name)
      done = _frames_done(folder)
      resumes = (_read_settings(folder) or {}).get("resumed_at_frames", [])
      if done < args.frames:
        flags = [*_flags(args, name), "--total-frames", str(args.frames)]
        if done:
          checkpoint = os.path.join(folder, "checkpoint.pt")
          flags += ["--resume", checkpoint]
          # the checkpoint's, not the csv's last step: a run killed between
          # checkpoints resumes from the earlier one (and sets the rows past it aside)
          resumes.append(read_state(checkpoint)["frames"])
        os.makedirs(folder, exist_ok=True)
        with open(os.path.join(folder, SETTINGS), "w") as f:
          json.dump({"recipe": args.recipe, "flags": _flags(args, name),
                     "resumed_at_frames": resumes}, f)
        log = os.path.join(work_dir, f"{name}.log") if args.work_dir else None
        run_recipe(args.recipe, flags, work_dir, name, log_path=log)
      result[name] = _time_to_success(folder)
      # False for a run stopped early (Ctrl-C, SIGTERM): a later call resumes it
      result[name]["reached_budget"] = result[name]["frames"] >= args.frames
      result[name]["resumed_at_frames"] = resumes
  thesis = result.get("thesis", {}).get("seconds_to_90")
  default = result.get("default", {}).get("seconds_to_90")
  result["default_over_thesis_seconds_to_90"] = (
      round(default / thesis, 3) if thesis and default else None)
  return result
