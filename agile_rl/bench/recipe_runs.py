"""Short runs of the training recipes for the benchmarks that time the real loop
(`update`, `train`): the recipes of a source checkout, their csv scalars."""

import csv
import os
import subprocess
import sys

RECIPE_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), "recipes")


def check_recipe(recipe):
  """Exits with a named error unless recipes/<recipe>.py is there."""
  if not os.path.isdir(RECIPE_DIR):
    raise SystemExit(f"recipes/ not found at {RECIPE_DIR}: this benchmark runs "
                     "the recipes of a source checkout (pip install -e .)")
  if not os.path.isfile(os.path.join(RECIPE_DIR, f"{recipe}.py")):
    raise SystemExit(f"recipe {recipe!r}: no recipes/{recipe}.py")


def run_recipe(recipe, flags, run_dir, run_name, log_path=None):
  """Trains `recipe` with `flags` (its command-line options) and a csv
  logger into run_dir/run_name; returns that folder. With `log_path` the
  recipe's output is appended to that file as it runs (for runs of hours,
  to watch), else captured."""
  command = [sys.executable, os.path.join(RECIPE_DIR, f"{recipe}.py"), *map(str, flags),
             "--logger", "csv", "--run-dir", run_dir, "--run-name", run_name]
  env = dict(os.environ, MUJOCO_GL="disable")
  if log_path is None:
    out = subprocess.run(command, env=env, capture_output=True, text=True)
  else:
    with open(log_path, "a") as log:
      out = subprocess.run(command, env=env, stdout=log, stderr=subprocess.STDOUT)
  if out.returncode:
    raise RuntimeError(f"{recipe} ({run_name}) failed:\n{_tail(out.stderr, log_path)}")
  return os.path.join(run_dir, run_name)


def _tail(stderr, log_path, chars=3000):
  """The last `chars` of a failed run's output: its captured stderr, or the
  end of its log file (read only on a failure: after hours it is MBs)."""
  if log_path is None:
    return stderr[-chars:]
  with open(log_path, "rb") as log:
    log.seek(max(0, os.path.getsize(log_path) - chars))
    return log.read().decode(errors="replace")


def read_scalars(folder, group, name):
  """[(env steps, value)] of a run's scalars/<group>/<name>.csv."""
  with open(os.path.join(folder, "scalars", group, f"{name}.csv")) as f:
    return [(int(float(step)), float(value)) for step, value in csv.reader(f)]
