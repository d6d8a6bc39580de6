"""Env steps per second with random rotor thrusts: naive ParallelEnv, BatchedGateEnv, raw mujoco.batch.

(a) the naive design: TorchRL `ParallelEnv` of `--workers` processes, each a
    `ComposerGateEnv` (one composer `Environment`, one Python step per sim);
(b) `BatchedGateEnv` with `--num-envs` simulations on `--nthread` threads,
    under the collector's inner loop (random action, `step_and_maybe_reset`,
    so crashed drones are reset);
(d) the full stack, `make_env(--num-envs, reward="sync")` (CTBR controller,
    observation, reward terms, episode bookkeeping), random policy actions in
    [-1, 1]^4, under the same loop;
(c) raw `mujoco.batch.Batch.step` on the same model and thread count, with
    random controls written each step: the physics limit. So that it steps
    states like (b)'s (near the gate, not drones fallen far away), all its
    simulations restart from (b)'s start states once per (b)'s mean episode
    length under the random policy.
The three are measured in alternating rounds, so that a slow spell of a shared
machine hits all of them; the figures are medians over rounds and the ratios
b/a and b/c medians of the per-round ratios.
"""

import os
import time

import mujoco
import mujoco.batch
import numpy as np
import torch
from dm_control import mjcf
from torchrl.envs import EnvCreator, ParallelEnv

from agile_rl.envs import BatchedGateEnv, ComposerGateEnv, make_env
from agile_rl.envs.crazyflie import MAX_ROTOR_THRUST
from agile_rl.envs.task import SwingingGateTask


def add_arguments(parser):
  parser.add_argument("--num-envs", type=int, default=1024,
                      help="simulations of the batched env and raw batch")
  parser.add_argument("--nthread", type=int, default=os.cpu_count() or 1,
                      help="MuJoCo threads for (b) and (c)")
  parser.add_argument("--workers", type=int, default=2,
                      help="ParallelEnv processes for (a)")
  parser.add_argument("--rounds", type=int, default=5,
                      help="alternating measuring rounds")
  parser.add_argument("--seconds", type=float, default=1.5,
                      help="measuring time per figure and round")


def _rate(step, steps_per_call, seconds):
  """env-steps/s of `step()` over about `seconds`."""
  calls, start = 0, time.perf_counter()
  while time.perf_counter() - start < seconds:
    step()
    calls += 1
  return calls * steps_per_call / (time.perf_counter() - start)


class CollectorLoop:
  """The collector's inner loop with a random policy: a random action, then
  `step_and_maybe_reset` (which resets the simulations that are done)."""

  def __init__(self, env):
    self.env = env
    self.steps_per_call = env.batch_size.numel()
    self._td = env.reset()
    self.steps = self.episodes = 0

  def __call__(self):
    self._td.set("action", self.env.action_spec.rand())
    td, self._td = self.env.step_and_maybe_reset(self._td)
    self.steps += self.steps_per_call
    self.episodes += int(td["next", "done"].sum())

  @property
  def mean_episode_length(self):
    return self.steps / max(self.episodes, 1)


class RawBatch:
  """`Batch.step` of the task's model with random controls: no TorchRL, no
  termination checks; every `restart_every` steps all simulations go back to
  the `start` state rows."""

  def __init__(self, num_envs, nthread, start, restart_every):
    task = SwingingGateTask()
    self._physics = mjcf.Physics.from_mjcf_model(task.root_entity.mjcf_model)
    self._batch = mujoco.batch.Batch(self._physics.model.ptr, num_envs,
                                     nthread=nthread, persistent=True)
    self._ctrl = self._batch.bind("ctrl")
    self._rng = np.random.default_rng(0)
    self._nstep = task.physics_steps_per_control_step
    self._start = start
    self._restart_every = max(1, int(round(restart_every)))
    self._calls = 0
    self.steps_per_call = num_envs

  def __call__(self):
    if self._calls % self._restart_every == 0:
      self._batch.state[:] = self._start
      self._batch.forward()
    self._calls += 1
    self._ctrl[:] = self._rng.uniform(0.0, MAX_ROTOR_THRUST, self._ctrl.shape)
    self._batch.step(nstep=self._nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)


def batched_loops(num_envs, nthread):
  """(b), (d) and (c) for one number of simulations and threads, warmed up:
  (b) steps 50 times first, which calibrates its episode length for (c)."""
  batched = CollectorLoop(BatchedGateEnv(num_envs, nthread=nthread, seed=0))
  full = CollectorLoop(make_env(num_envs, reward="sync", nthread=nthread, seed=0))
  start = batched.env.batch.state.copy()
  for _ in range(50):
    batched()
  full()
  raw = RawBatch(num_envs, nthread, start, batched.mean_episode_length)
  return batched, full, raw


def run(args):
  torch.set_num_threads(1)  # the envs' work is MuJoCo's; keep torch out of its way
  naive = ParallelEnv(args.workers, EnvCreator(ComposerGateEnv))
  naive.set_seed(0)
  loops = {"a": CollectorLoop(naive)}
  rates = {name: [] for name in ("a", "b", "c", "d")}
  try:
    loops["a"]()
    loops["b"], loops["d"], loops["c"] = batched_loops(args.num_envs, args.nthread)
    for _ in range(args.rounds):
      for name, loop in loops.items():
        rates[name].append(_rate(loop, loop.steps_per_call, args.seconds))
  finally:
    for loop in loops.values():
      if isinstance(loop, CollectorLoop):
        loop.env.close()
  rates = {name: np.array(r) for name, r in rates.items()}
  return {
      "benchmark": "env",
      "cpus": os.cpu_count(),
      "num_envs": args.num_envs,
      "nthread": args.nthread,
      "workers": args.workers,
      "rounds": args.rounds,
      "b_mean_episode_steps": round(loops["b"].mean_episode_length, 1),
      "d_mean_episode_steps": round(loops["d"].mean_episode_length, 1),
      "a_parallel_composer_steps_per_s": round(float(np.median(rates["a"]))),
      "b_batched_steps_per_s": round(float(np.median(rates["b"]))),
      "c_raw_batch_steps_per_s": round(float(np.median(rates["c"]))),
      "d_make_env_sync_steps_per_s": round(float(np.median(rates["d"]))),
      "b_over_a": round(float(np.median(rates["b"] / rates["a"])), 2),
      "b_over_c": round(float(np.median(rates["b"] / rates["c"])), 3),
      "b_over_c_per_round": [round(float(x), 3)
                             for x in rates["b"] / rates["c"]],
      "d_over_b": round(float(np.median(rates["d"] / rates["b"])), 3),
  }
