"""`make_base_env`: the batched env, or a `ParallelEnv` of them."""

import functools
import os

from torchrl.envs import EnvCreator, ParallelEnv

from agile_rl.envs.batched_env import BatchedGateEnv, check_positive_int
from agile_rl.envs.initial_state import start_ranges


def make_base_env(num_envs, num_workers=1, ranges="train", seed=None,
                  training=True, nthread=None, **env_kwargs):
  """`num_envs` simulations of the swinging-gate task, raw keys, rotor-thrust action.

  Args:
    num_envs: total simulations (>= 1, divisible by num_workers).
    num_workers: processes. 1 gives a `BatchedGateEnv` in this process (no
      subprocess); more give `ParallelEnv(num_workers, BatchedGateEnv(
      num_envs // num_workers))`. On a small machine one process with MuJoCo's
      thread pool is fastest (see README, Performance); workers pay off with
      many cores.
    ranges: start ranges, "train" or "test".
    seed: seed of the start states; each worker and each simulation gets a
      distinct seed derived from it. None: fresh entropy.
    training: the two-stage start scheme (see `SwingingGateTask`).
    nthread: MuJoCo threads per process; None: the CPUs divided among workers.
    **env_kwargs: for `BatchedGateEnv` (dtype, physics_timestep, integrator).

  Returns:
    A TorchRL env of batch size [num_envs] (one worker) or
    [num_workers, num_envs // num_workers].
  """
  num_envs = check_positive_int("num_envs", num_envs)
  num_workers = check_positive_int("num_workers", num_workers)
  if num_envs % num_workers:
    raise ValueError(
        f"num_envs={num_envs} is not divisible by num_workers={num_workers}; "
        f"allowed num_envs: multiples of {num_workers}")
  start_ranges(ranges)  # fail on a bad preset before any process starts
  if nthread is None:
    nthread = max(1, (os.cpu_count() or 1) // num_workers)
  make = functools.partial(BatchedGateEnv, num_envs // num_workers,
                           ranges=ranges, training=training, nthread=nthread,
                           **env_kwargs)
  if num_workers == 1:
    return make(seed=seed)
  env = ParallelEnv(num_workers, EnvCreator(make))
  if seed is not None:
    env.set_seed(seed)
  return env


def start_state_dicts(base_env):
  """The start-state samplers of `make_base_env`'s env, one dict per process
  (`BatchedGateEnv.start_state_dict`): for a checkpoint."""
  states = base_env.start_state_dict()  # a ParallelEnv asks each worker
  return states if isinstance(states, list) else [states]


def load_start_state_dicts(base_env, states):
  """Restores `start_state_dicts(...)` into an env made with the same
  num_envs, num_workers and seed; ValueError (before any worker changes) if
  the saved samplers are not this env's."""
  own = start_state_dicts(base_env)
  if len(states) != len(own):
    raise ValueError(
        f"the saved start-state samplers are from {len(states)} processes, "
        f"this env has {len(own)}: saved with another num_workers")
  saved = {tuple(s["simulation_seeds"].tolist()) for s in states}
  if any(tuple(s["simulation_seeds"].tolist()) not in saved for s in own):
    raise ValueError(
        "the saved start-state samplers' simulation seeds are not this env's: "
        "saved with another seed or num_envs")
  base_env.load_start_state_dict(list(states))
