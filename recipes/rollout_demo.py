"""A short demo rollout of the swinging-gate env with an open-loop rotor-thrust policy.

Until the PPO recipes exist, this is the Quickstart's main job: it builds the
batched env and flies every drone for one episode with equal thrust on its four
rotors, a drone-specific fraction above or below hover. No rotor makes a torque,
so the drones stay level and climb or sink; those that sink below 0.2 m crash,
the others fly the whole 700 steps. It prints what happened and how fast.

    python recipes/rollout_demo.py --num-envs 1024 --seed 0
"""

import argparse
import time

import torch
from tensordict.nn import TensorDictModule

from agile_rl.envs import make_base_env
from agile_rl.envs.crazyflie import HOVER_ROTOR_THRUST
from agile_rl.envs.termination import MAX_EPISODE_STEPS


class ClimbOrSink(torch.nn.Module):
  """Rotor thrusts [N]: hover thrust times (1 + u), u ~ U(-spread, spread)
  drawn once per drone, the same on all four rotors."""

  def __init__(self, batch_size, spread):
    super().__init__()
    u = (2 * torch.rand(*batch_size, 1) - 1) * spread
    self.register_buffer("thrust", HOVER_ROTOR_THRUST * (1 + u).expand(
        *batch_size, 4).clone())

  def forward(self, position):
    return self.thrust


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument("--num-envs", type=int, default=1024)
  parser.add_argument("--num-workers", type=int, default=1)
  parser.add_argument("--ranges", default="train", help="'train' or 'test'")
  parser.add_argument("--spread", type=float, default=0.02,
                      help="largest fraction of hover thrust added or removed")
  parser.add_argument("--seed", type=int, default=0)
  args = parser.parse_args()

  torch.manual_seed(args.seed)
  env = make_base_env(args.num_envs, args.num_workers, ranges=args.ranges,
                      seed=args.seed)
  policy = TensorDictModule(ClimbOrSink(env.batch_size, args.spread),
                            in_keys=[("drone", "position")], out_keys=["action"])
  start = time.perf_counter()
  with torch.no_grad():
    # One episode: crashed drones stop there (their later steps are ignored).
    rollout = env.rollout(MAX_EPISODE_STEPS, policy, break_when_any_done=False)
  seconds = time.perf_counter() - start
  env.close()

  done = rollout["next", "done"].squeeze(-1)
  terminated = rollout["next", "terminated"].squeeze(-1)
  truncated = rollout["next", "truncated"].squeeze(-1)
  first_done = done.float().cumsum(-1).eq(1) & done  # each episode's last step
  steps = done.numel()
  print(f"{args.num_envs} drones, {rollout.shape[-1]} control steps "
        f"({steps} env steps) in {seconds:.2f} s: {steps / seconds:,.0f} env-steps/s")
  print(f"crashed: {(first_done & terminated).sum().item()}, "
        f"flew all {MAX_EPISODE_STEPS} steps: {(first_done & truncated).sum().item()}")
  crash_steps = (first_done & terminated).nonzero()[:, -1].float() + 1
  if len(crash_steps):
    print(f"crash steps: first {crash_steps.min():.0f}, "
          f"median {crash_steps.median():.0f}")


if __name__ == "__main__":
  main()
