"""The scaling table: env steps per second over numbers of simulations and MuJoCo threads.

For every pair of --num-envs and --nthread it measures, as `env` does,
  batched:   `BatchedGateEnv` under the collector's inner loop (random rotor
             thrusts, `step_and_maybe_reset`);
  make_env:  the full stack, `make_env(n, reward="sync")`, random policy actions;
  raw:       `mujoco.batch.Batch.step` of the same model: the physics limit;
and, for every --workers, the naive design (`ParallelEnv` of that many
processes over `ComposerGateEnv`, one simulation each) as the baseline.
All are measured in alternating rounds, so that a slow spell of a shared
machine hits all of them; figures are medians over rounds.

Derived, per thread count and pair of successive sizes n1 < n2: the cost of
doubling the simulations, (t(n2) / t(n1)) ** (1 / log2(n2 / n1)) with t the
wall time of one step of all simulations (2.0: cost linear in simulations;
the performance target: at most 2.1 past 256); per size, the speed-up of the most
threads over one.
"""

import math
import os

import numpy as np
import torch
from torchrl.envs import EnvCreator, ParallelEnv

from agile_rl.bench.env_bench import CollectorLoop, _rate, batched_loops
from agile_rl.envs import ComposerGateEnv

KINDS = ("batched", "make_env", "raw")


def add_arguments(parser):
  parser.add_argument("--num-envs", type=int, nargs="+", default=[256, 1024, 4096],
                      help="numbers of simulations, increasing")
  parser.add_argument("--nthread", type=int, nargs="+", default=[1, 2],
                      help="MuJoCo thread counts")
  parser.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                      help="ParallelEnv processes of the naive design")
  parser.add_argument("--rounds", type=int, default=3,
                      help="alternating measuring rounds")
  parser.add_argument("--seconds", type=float, default=1.0,
                      help="measuring time per figure and round")


def check_arguments(args):
  """Refuses bad sizes before anything is built."""
  for name in ("num_envs", "nthread", "workers"):
    values = getattr(args, name)
    if any(v < 1 for v in values):
      raise SystemExit(f"--{name.replace('_', '-')} {' '.join(map(str, values))}: "
                       "allowed values: integers >= 1")
  if sorted(set(args.num_envs)) != args.num_envs:
    raise SystemExit(f"--num-envs {' '.join(map(str, args.num_envs))}: allowed values: "
                     "distinct numbers in increasing order, e.g. 256 1024 4096")
  if args.rounds < 1 or args.seconds <= 0:
    raise SystemExit(f"--rounds {args.rounds} --seconds {args.seconds}: allowed values: "
                     "rounds >= 1, seconds > 0")


def run(args):
  check_arguments(args)
  torch.set_num_threads(1)  # the envs' work is MuJoCo's; keep torch out of its way
  loops, naive = {}, {}
  try:
    for workers in args.workers:
      env = ParallelEnv(workers, EnvCreator(ComposerGateEnv))
      env.set_seed(0)
      naive[workers] = CollectorLoop(env)
    for nthread in args.nthread:
      for num_envs in args.num_envs:
        for kind, loop in zip(KINDS, batched_loops(num_envs, nthread)):
          loops[kind, num_envs, nthread] = loop
    rates = {key: [] for key in [*loops, *naive]}
    for _ in range(args.rounds):
      for key, loop in [*loops.items(), *naive.items()]:
        rates[key].append(_rate(loop, loop.steps_per_call, args.seconds))
  finally:
    for loop in [*naive.values(), *loops.values()]:
      if isinstance(loop, CollectorLoop):
        loop.env.close()
  median = {key: float(np.median(r)) for key, r in rates.items()}

  table = [{"kind": kind, "num_envs": n, "nthread": t,
            "steps_per_s": round(median[kind, n, t]),
            "ms_per_step": round(1e3 * n / median[kind, n, t], 3)}
           for kind, n, t in loops]
  doubling = {}
  for kind in KINDS:
    for t in args.nthread:
      for n1, n2 in zip(args.num_envs, args.num_envs[1:]):
        # time per step grows by (n2/n1) * rate(n1)/rate(n2); per doubling:
        growth = (n2 / n1) * median[kind, n1, t] / median[kind, n2, t]
        doubling[f"{kind}_nthread{t}_{n1}_to_{n2}"] = round(
            growth ** (1 / math.log2(n2 / n1)), 3)
  most, least = max(args.nthread), min(args.nthread)
  thread_speedup = {f"{kind}_{n}": round(median[kind, n, most] / median[kind, n, least], 3)
                    for kind in KINDS for n in args.num_envs} if most != least else {}
  return {
      "benchmark": "scaling",
      "cpus": os.cpu_count(),
      "rounds": args.rounds,
      "seconds": args.seconds,
      "table": table,
      "naive_parallel_composer_steps_per_s": {
          str(w): round(median[w]) for w in args.workers},
      "time_per_step_growth_per_doubling": doubling,
      "worst_growth_per_doubling": max(doubling.values()) if doubling else None,
      f"speedup_{most}_over_{least}_threads": thread_speedup,
      "batched_over_naive_best": round(
          max(median["batched", n, t] for n in args.num_envs for t in args.nthread)
          / max(median[w] for w in args.workers), 1),
  }
