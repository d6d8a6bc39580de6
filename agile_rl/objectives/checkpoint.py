"""Checkpoints of a PPO run: data only (torch.load(weights_only=True)), written atomically."""

import dataclasses
import os
import tempfile

import torch

from agile_rl.objectives.config import with_current_names

FORMAT = "agile_rl.ppo/1"
REQUIRED = ("format", "config", "actor", "critic", "optimizer", "iteration",
            "frames", "lr", "torch_rng")
# Config fields a checkpoint's networks depend on: resuming with others fails.
ARCHITECTURE = ("actor_hidden", "critic_hidden", "distribution",
                "normalize_observations", "privileged_critic", "normalize_value",
                "mirror_symmetric", "hidden_dtype")


def save_checkpoint(path, state):
  """Writes `state` (a dict of tensors, numbers, strings, lists and dicts) to
  `path` through a temporary file in the same folder and a rename, so a crash
  mid-write leaves the previous checkpoint intact. Its "format" defaults to
  a PPO checkpoint's."""
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  _write_atomically(path, "wb", lambda file: torch.save({"format": FORMAT, **state}, file))


def load_checkpoint(path, config=None):
  """Reads a checkpoint written by `save_checkpoint`.

  Args:
    path: the file.
    config: a `PPOConfig` to resume with, or None; its architecture fields
      must match the checkpoint's.

  Raises:
    FileNotFoundError: no such file.
    ValueError: a truncated or corrupt file, not an agile_rl checkpoint, or a
      checkpoint of another architecture than `config`; the message names the
      file and the mismatch.
  """
  state = read_state(path)
  path = os.fspath(path)
  if not isinstance(state, dict) or state.get("format") != FORMAT:
    found = state.get("format") if isinstance(state, dict) else type(state).__name__
    raise ValueError(f"checkpoint {path!r} is not an agile_rl PPO checkpoint "
                     f"(format {found!r}, expected {FORMAT!r})")
  missing = [key for key in REQUIRED if key not in state]
  if missing:
    raise ValueError(f"checkpoint {path!r} lacks {', '.join(missing)}")
  state["config"] = with_current_names(state["config"])
  if config is not None:
    mine = config.to_dict()
    # a field newer than the checkpoint: it was trained with its default
    defaults = {f.name: f.default for f in dataclasses.fields(config)}
    theirs = {name: state["config"].get(name, defaults[name]) for name in ARCHITECTURE}
    differ = [f"{name}: checkpoint {theirs[name]!r}, "
              f"config {mine[name]!r}" for name in ARCHITECTURE
              if _same(theirs[name]) != _same(mine[name])]
    if differ:
      raise ValueError(f"checkpoint {path!r} was trained with another "
                       f"architecture: {'; '.join(differ)}")
  return state


def read_state(path):
  """The dict of a torch file read as data only (weights_only), with a clear
  error naming the file if it is missing, truncated or corrupt."""
  path = os.fspath(path)
  if not os.path.isfile(path):
    raise FileNotFoundError(f"checkpoint {path!r} does not exist")
  try:
    state = torch.load(path, map_location="cpu", weights_only=True)
  except Exception as error:  # noqa: BLE001
    # garbage through the unpickler fails in many ways (RuntimeError,
    # UnpicklingError, BadZipFile, EOFError, even IndexError): all mean corrupt
    raise ValueError(f"checkpoint {path!r} is truncated or corrupt "
                     f"({type(error).__name__}: {error})") from None
  return state


def _plain_file_mode(path):
  """The permission bits `path` would have if written in place: its own if it
  exists, else what open() gives under the umask. A temporary file is private
  (0600), and renamed over `path` it would hide a run's checkpoints, policies
  and csv files from the other users of a shared machine."""
  try:
    return os.stat(path).st_mode & 0o7777
  except FileNotFoundError:
    umask = os.umask(0)  # reading the umask means setting it
    os.umask(umask)
    return 0o666 & ~umask


def _same(value):
  return tuple(value) if isinstance(value, (list, tuple)) else value


def set_aside_scalars_after(run_dir, frames):
  """Moves the rows past `frames` env steps of the csv scalars under
  run_dir/scalars to a `<name>.csv.dropped` beside each file, so that a run
  resumed from a checkpoint at `frames` continues its csv files from there.
  A run killed between checkpoints (SIGKILL, a power cut) logged iterations
  its checkpoint does not hold, and the resume logs those steps again; the
  rows are kept aside, not deleted. Returns the number of rows moved."""
  moved = 0
  for folder, _, names in os.walk(os.path.join(run_dir, "scalars")):
    for name in names:
      if not name.endswith(".csv"):
        continue
      path = os.path.join(folder, name)
      with open(path) as f:
        rows = [row for row in f if row.strip()]
      is_past = [float(row.split(",")[0]) > frames for row in rows]
      if not any(is_past):
        continue
      moved += sum(is_past)
      past = [row for row, is_row_past in zip(rows, is_past) if is_row_past]
      if not _ends_with(path + ".dropped", past):
        # not there yet; if it is, an earlier call appended them and then
        # failed to rewrite the csv file, and this retry finishes its work
        with open(path + ".dropped", "a") as f:
          f.writelines(past)
      kept = [row for row, is_row_past in zip(rows, is_past) if not is_row_past]
      _write_atomically(path, "w", lambda file: file.writelines(kept))
  return moved


def _ends_with(path, rows):
  """Whether the file at `path` exists and its last lines are `rows` (not
  empty: a shorter file's slice is shorter than `rows`)."""
  if not os.path.isfile(path):
    return False
  with open(path) as f:
    lines = [line for line in f if line.strip()]
  return lines[-len(rows):] == rows


def _write_atomically(path, mode, write):
  """Calls `write(file)` on a temporary file beside `path` (opened with
  `mode`) and renames it over `path`: a crash mid-write leaves the old file
  whole, and a failed write leaves no temporary file behind."""
  handle, temporary = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)),
                                       suffix=".tmp")
  try:
    with os.fdopen(handle, mode) as file:
      write(file)
    os.chmod(temporary, _plain_file_mode(path))
    os.replace(temporary, path)
  except BaseException:
    if os.path.exists(temporary):
      os.remove(temporary)
    raise
