"""Env steps per second with random rotor thrusts: naive ParallelEnv, BatchedGateEnv, raw mujoco.batch.

(a) the naive design: TorchRL `ParallelEnv` of `--workers` processes, each a
    `ComposerGateEnv` (one composer `Environment`, one Python step per sim);
(b) `BatchedGateEnv` with `--num-envs` simulations on `--nthread` threads,
    stepped by a TorchRL rollout (random actions, automatic partial resets);
(c) raw `mujoco.batch.Batch.step` on the same model and thread count, with
    random controls written each step: the physics limit.
Prints the three rates and the ratios b/a and b/c.
"""

import os
import time

import mujoco
import mujoco.batch
import numpy as np
import torch
from torchrl.envs import EnvCreator, ParallelEnv

from agile_rl.envs import BatchedGateEnv, ComposerGateEnv
from agile_rl.envs.crazyflie import MAX_ROTOR_THRUST


def add_arguments(parser):
  parser.add_argument("--num-envs", type=int, default=1024,
                      help="simulations of the batched env and raw batch")
  parser.add_argument("--nthread", type=int, default=os.cpu_count() or 1,
                      help="MuJoCo threads for (b) and (c)")
  parser.add_argument("--workers", type=int, default=2,
                      help="ParallelEnv processes for (a)")
  parser.add_argument("--seconds", type=float, default=5.0,
                      help="approximate measuring time per figure")


def _rate(step, steps_per_call, seconds):
  """env-steps/s of `step()`, after a warm-up, over about `seconds`."""
  for _ in range(3):
    step()
  calls, start = 0, time.perf_counter()
  while time.perf_counter() - start < seconds:
    step()
    calls += 1
  return calls * steps_per_call / (time.perf_counter() - start)


def _random_policy_rate(env, seconds):
  """env-steps/s of the collector's inner loop: a random action, then
  `step_and_maybe_reset` (which resets the simulations that are done)."""
  td = env.reset()
  action_spec = env.action_spec
  def step():
    nonlocal td
    td.set("action", action_spec.rand())
    _, td = env.step_and_maybe_reset(td)
  try:
    return _rate(step, env.batch_size.numel(), seconds)
  finally:
    env.close()


def naive_parallel(workers, seconds):
  env = ParallelEnv(workers, EnvCreator(ComposerGateEnv))
  env.set_seed(0)
  return _random_policy_rate(env, seconds)


def batched(num_envs, nthread, seconds):
  return _random_policy_rate(
      BatchedGateEnv(num_envs, nthread=nthread, seed=0), seconds)


def raw_batch(num_envs, nthread, seconds):
  model = BatchedGateEnv(1, seed=0).model
  batch = mujoco.batch.Batch(model, num_envs, nthread=nthread, persistent=True)
  ctrl = batch.bind("ctrl")
  rng = np.random.default_rng(0)
  nstep = 4
  def step():
    ctrl[:] = rng.uniform(0.0, MAX_ROTOR_THRUST, ctrl.shape)
    batch.step(nstep=nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)
  return _rate(step, num_envs, seconds)


def run(args):
  torch.set_num_threads(1)  # the envs' work is MuJoCo's; keep torch out of its way
  a = naive_parallel(args.workers, args.seconds)
  b = batched(args.num_envs, args.nthread, args.seconds)
  c = raw_batch(args.num_envs, args.nthread, args.seconds)
  return {
      "benchmark": "env",
      "cpus": os.cpu_count(),
      "num_envs": args.num_envs,
      "nthread": args.nthread,
      "workers": args.workers,
      "a_parallel_composer_steps_per_s": round(a),
      "b_batched_steps_per_s": round(b),
      "c_raw_batch_steps_per_s": round(c),
      "b_over_a": round(b / a, 2),
      "b_over_c": round(b / c, 3),
  }
