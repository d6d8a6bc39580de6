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
"""

import csv
import os
import subprocess
import sys
import tempfile

from agile_rl.bench.update_bench import RECIPE_DIR

THRESHOLDS = (0.9, 0.975)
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


def _read(folder, group, name):
  path = os.path.join(folder, "scalars", group, f"{name}.csv")
  with open(path) as f:
    return [(int(float(step)), float(value)) for step, value in csv.reader(f)]


def _time_to_success(folder):
  evaluations = _read(folder, "eval", "success_rate")
  wall = dict(_read(folder, "train", "wall_time_s"))
  result = {"evaluations": len(evaluations),
            "best_success": max((v for _, v in evaluations), default=None),
            "frames": max(wall), "wall_time_s": round(wall[max(wall)], 1)}
  for threshold in THRESHOLDS:
    first = next(((step, value) for step, value in evaluations if value >= threshold), None)
    key = f"{100 * threshold:g}"
    result[f"frames_to_{key}"] = first and first[0]
    result[f"seconds_to_{key}"] = first and round(wall[first[0]], 1)
  return result


def run(args):
  if not os.path.isdir(RECIPE_DIR):
    raise SystemExit(f"recipes/ not found at {RECIPE_DIR}: the train benchmark "
                     "runs the recipes of a source checkout (pip install -e .)")
  if not os.path.isfile(os.path.join(RECIPE_DIR, f"{args.recipe}.py")):
    raise SystemExit(f"--recipe={args.recipe!r}: no recipes/{args.recipe}.py")
  result = {"benchmark": "train", "cpus": os.cpu_count(), "recipe": args.recipe,
            "frames_budget": args.frames, "seed": args.seed}
  with tempfile.TemporaryDirectory() as tmp:
    for name, flags in CONFIGURATIONS.items():
      command = [sys.executable, os.path.join(RECIPE_DIR, f"{args.recipe}.py"), *flags,
                 "--total-frames", str(args.frames), "--eval-every", str(args.eval_every),
                 "--seed", str(args.seed), "--logger", "csv", "--run-dir", tmp,
                 "--run-name", name, "--eval-video-every", "0"]
      for option in ("num_envs", "minibatch_size", "eval_episodes"):
        if getattr(args, option):
          command += ["--" + option.replace("_", "-"), str(getattr(args, option))]
      out = subprocess.run(command, env=dict(os.environ, MUJOCO_GL="disable"),
                           capture_output=True, text=True)
      if out.returncode:
        raise RuntimeError(f"{args.recipe} ({name}) failed:\n{out.stderr[-3000:]}")
      result[name] = _time_to_success(os.path.join(tmp, name))
  thesis, default = result["thesis"]["seconds_to_90"], result["default"]["seconds_to_90"]
  result["default_over_thesis_seconds_to_90"] = (
      round(default / thesis, 3) if thesis and default else None)
  return result
