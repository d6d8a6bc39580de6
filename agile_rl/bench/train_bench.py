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

import os
import tempfile

from agile_rl.bench.recipe_runs import check_recipe, read_scalars, run_recipe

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


def _time_to_success(folder):
  evaluations = read_scalars(folder, "eval", "success_rate")
  wall = dict(read_scalars(folder, "train", "wall_time_s"))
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
  check_recipe(args.recipe)
  result = {"benchmark": "train", "cpus": os.cpu_count(), "recipe": args.recipe,
            "frames_budget": args.frames, "seed": args.seed}
  with tempfile.TemporaryDirectory() as tmp:
    for name, flags in CONFIGURATIONS.items():
      flags = [*flags, "--total-frames", args.frames, "--eval-every", args.eval_every,
               "--seed", args.seed, "--eval-video-every", 0]
      for option in ("num_envs", "minibatch_size", "eval_episodes"):
        if getattr(args, option):
          flags += ["--" + option.replace("_", "-"), getattr(args, option)]
      result[name] = _time_to_success(run_recipe(args.recipe, flags, tmp, name))
  thesis, default = result["thesis"]["seconds_to_90"], result["default"]["seconds_to_90"]
  result["default_over_thesis_seconds_to_90"] = (
      round(default / thesis, 3) if thesis and default else None)
  return result
