"""Where a training checkpoint's advantages go at one curriculum level: its
stochastic episodes by outcome, with their returns and the critic's values.

    python recipes/outcome_advantages.py --level 0.4 --gate-angle 18 36 --checkpoints runs/<run>/checkpoints/*.pt

`recipes/level_outcomes.py` says how the deterministic policy does; this
says what the training sees. Each of `--sims` simulations flies one episode
from `ppo_sync_plus`'s start ranges at `--level` (θ0 uniform in `--gate-angle`
degrees, the ring solid, the passage opening and the gated r_target as the
training has them there) with the actions sampled as in training, and the
episodes are split into classes:

  success             the thesis's success (700 steps, within 0.1 m of the ring centre)
  off-centre passage  through the ring (`GatePassage` paid) outside the bonus sphere, 700 steps
  passed, crashed     through the ring, then crashed
  gate contact        crashed into the ring before any passage
  other crash         flipped, ground or lost before any passage
  no passage          700 steps without passing through (hovering, or flying around the ring)

For each class: its share, the discounted return from the start G0 (γ of the
checkpoint; the sum of the per-term returns printed beside it), the
critic's V(s0), G0 - V(s0), and the mean GAE advantage (γ, λ of the
checkpoint) of its approach steps: before any passage, the drone within
1.5 m of the ring centre. A class with a large share and a large negative
approach advantage pushes the policy away from the ring (docs/learning.md,
run 39c). Returns are in the reward's units (before value normalisation).
"""

import argparse

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from agile_rl.envs import find_transforms, make_env
from agile_rl.envs.termination import MAX_EPISODE_STEPS, crash_cause
from agile_rl.objectives.checkpoint import load_checkpoint
from agile_rl.objectives.networks import GaussianHead
from agile_rl.objectives.policy import build_actor_critic, config_from_dict
from agile_rl.transforms.episode import CRASHED, SUCCESS
from agile_rl.transforms.rewards import (GATE_BONUS_PAID_KEY, GatePassage,
                                         TargetAfterPassage)
from level_outcomes import level_start_ranges

APPROACH_DISTANCE = 1.5
"""Drone to ring-centre distance [m] within which a step before any passage
counts as the approach."""

GATE_CONTACT = 1  # agile_rl.envs.termination.CRASH_CAUSES

CLASSES = ("success", "off-centre passage", "passed, crashed", "gate contact",
           "other crash", "no passage")


def training_networks(path):
  """(config, actor, critic) of a training checkpoint, as its run built them."""
  state = load_checkpoint(path)
  if "critic" not in state:
    raise ValueError(f"{path!r} has no critic: a training checkpoint "
                     "(runs/<run>/checkpoint.pt or checkpoints/*.pt) is needed, not a policy file")
  config = config_from_dict(state["config"])
  actor, critic, _ = build_actor_critic(config)
  actor.load_state_dict(state["actor"])
  critic.load_state_dict(state["critic"])
  return config, actor, critic


def level_env(config, level, ranges, sims, seed):
  """The checkpoint's env at a curriculum level past the first: the ring
  solid, r_target gated, `GatePassage`'s opening as the training narrows it."""
  env = make_env(sims, 1, reward=config.reward, gate_bonus=config.gate_bonus,
                 rate_loop=config.rate_loop, rate_d_gains=config.rate_d_gains,
                 yaw_rate_max=config.yaw_rate_max, passage_opening=config.passage_opening,
                 passage_full_speed=config.passage_full_speed,
                 passage_max_speed=config.passage_max_speed,
                 sync_before_passage=config.sync_before_passage, ranges=config.ranges,
                 seed=seed, training=False,
                 hide_gate_after_passage=config.hide_gate_after_passage)
  env.base_env.set_ranges(ranges)
  env.base_env.set_gate_solid_fraction(1.0)
  for target in find_transforms(env, TargetAfterPassage):
    target.gated = True
  if config.curriculum_passage_opening:
    progress = level.progress
    for passage in find_transforms(env, GatePassage):
      passage.opening = (config.passage_opening + progress
                         * (config.curriculum_passage_opening - config.passage_opening))
  return env


def first_episodes(env, actor, critic, gamma, lmbda):
  """Runs each simulation's first episode with sampled actions; returns a
  dict of per-episode numpy arrays (G0, V0, per-term returns, class, the
  sum and count of the approach steps' GAE advantages)."""
  sims, steps = env.batch_size[0], MAX_EPISODE_STEPS
  reward = torch.zeros(sims, steps)
  value = torch.zeros(sims, steps)
  end_value = torch.zeros(sims)  # V of the last next state, 0 after a crash
  approach = torch.zeros(sims, steps, dtype=torch.bool)
  length = torch.full((sims,), steps)
  alive = torch.ones(sims, dtype=torch.bool)
  outcome = torch.zeros(sims, dtype=torch.long)
  passed = torch.zeros(sims, dtype=torch.bool)
  cause = torch.zeros(sims, dtype=torch.long)
  terms = {}
  td = env.reset()
  with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
    for t in range(steps):
      value[:, t] = critic(td.select(*critic.in_keys))["state_value"].squeeze(-1)
      td, td_next = env.step_and_maybe_reset(actor(td))
      step = td["next"]
      live = alive.float()
      reward[:, t] = step["reward"].squeeze(-1) * live
      for name, term in step["reward_terms"].items():
        terms.setdefault(name, torch.zeros(sims))
        terms[name] += gamma ** t * term.squeeze(-1).float() * live
      through = (step[GATE_BONUS_PAID_KEY] | step[GatePassage.memory, "paid"]).squeeze(-1)
      distance = torch.linalg.vector_norm(
          step["drone", "position"].float() - step["gate", "position"].float(), dim=-1)
      approach[:, t] = alive & ~through & (distance < APPROACH_DISTANCE)
      ended = step["done"].squeeze(-1) & alive
      if ended.any():
        ids = torch.nonzero(ended).squeeze(-1)
        length[ids] = t + 1
        outcome[ids] = step["episode", "outcome"][ids].squeeze(-1).long()
        passed[ids] = through[ids]
        cause[ids] = torch.from_numpy(crash_cause(
            step["drone", "position"][ids].float().numpy(),
            step["drone", "quaternion"][ids].float().numpy(),
            step["gate", "position"][ids].float().numpy())).long()
        bootstrap = critic(step[ids].select(*critic.in_keys))["state_value"].squeeze(-1)
        end_value[ids] = torch.where(step["terminated"][ids].squeeze(-1), 0.0, bootstrap)
        alive &= ~ended
      td = td_next
      if not alive.any():
        break
  # GAE backwards along each first episode
  advantage = torch.zeros(sims, steps)
  running = torch.zeros(sims)
  for t in reversed(range(steps)):
    last = length - 1 == t
    next_value = end_value if t == steps - 1 else torch.where(last, end_value, value[:, t + 1])
    delta = reward[:, t] + gamma * next_value - value[:, t]
    running = delta + gamma * lmbda * torch.where(last, 0.0, running)
    advantage[:, t] = torch.where(t < length, running, 0.0)
  crashed = outcome == CRASHED
  klass = torch.full((sims,), CLASSES.index("no passage"))
  klass[~passed & crashed] = CLASSES.index("other crash")
  klass[~passed & crashed & (cause == GATE_CONTACT)] = CLASSES.index("gate contact")
  klass[passed & crashed] = CLASSES.index("passed, crashed")
  klass[passed & ~crashed] = CLASSES.index("off-centre passage")
  klass[outcome == SUCCESS] = CLASSES.index("success")
  return {"G0": (reward * gamma ** torch.arange(steps)).sum(1).numpy(),
          "V0": value[:, 0].numpy(), "class": klass.numpy(),
          "terms": {name: total.numpy() for name, total in terms.items()},
          "approach_advantage": (advantage * approach).sum(1).numpy(),
          "approach_steps": approach.sum(1).numpy()}


def main(argv=None):
  parser = argparse.ArgumentParser(prog="python recipes/outcome_advantages.py",
                                   description=__doc__.splitlines()[0])
  parser.add_argument("--level", type=float, required=True,
                      help="curriculum level, 0 < LEVEL <= 2 (ppo_sync_plus: 1 is the "
                           "train ranges, 2 the test ranges)")
  parser.add_argument("--gate-angle", type=float, nargs=2, default=None,
                      metavar=("LOW", "HIGH"),
                      help="θ0 range [deg], 0 <= LOW <= HIGH <= 90 (default: the level's)")
  parser.add_argument("--checkpoints", nargs="+", required=True, metavar="PATH",
                      help="training checkpoints (with their critic)")
  parser.add_argument("--sims", type=int, default=1024,
                      help="simulations, one episode each (>= 1)")
  parser.add_argument("--seed", type=int, default=0)
  args = parser.parse_args(argv)
  if not 0 < args.level <= 2:  # level 0's ring is a ghost (no crashes)
    parser.error(f"--level {args.level:g}; allowed values: (0, 2]")
  if args.gate_angle is not None:
    low, high = args.gate_angle
    if not 0 <= low <= high <= 90:
      parser.error(f"--gate-angle {low:g} {high:g}; allowed: 0 <= LOW <= HIGH <= 90")
  if args.sims < 1:
    parser.error(f"--sims {args.sims}; allowed values: >= 1")
  level, ranges = level_start_ranges(args.level, args.gate_angle)
  try:  # every file read before any episode runs
    networks = [training_networks(path) for path in args.checkpoints]
  except (FileNotFoundError, ValueError) as error:
    parser.error(f"--checkpoints: {error}")
  angles = np.degrees(ranges.gate_angle)
  print(f"level {args.level:g}, θ0 in [{angles[0]:g}, {angles[1]:g}]°, "
        f"{args.sims} stochastic episodes")
  for path, (config, actor, critic) in zip(args.checkpoints, networks):
    torch.manual_seed(args.seed)
    head = next(m for m in actor.modules() if isinstance(m, GaussianHead))
    head.std_min = config.action_std_min_at(args.level)  # the level's floor
    env = level_env(config, level, ranges, args.sims, args.seed)
    try:
      episodes = first_episodes(env, actor, critic, config.gamma, config.lmbda)
    finally:
      env.close()
    names = list(episodes["terms"])
    print(f"\n{path}: G0 {episodes['G0'].mean():.1f}, V0 {episodes['V0'].mean():.1f}")
    print("| class | share | G0 | V0 | G0 - V0 | approach advantage | approach steps "
          f"| {' | '.join(names)} |")
    print("| --- |" + " ---: |" * (6 + len(names)))
    for index, name in enumerate(CLASSES):
      members = episodes["class"] == index
      if not members.any():
        print(f"| {name} | 0.0% |" + " – |" * (5 + len(names)))
        continue
      steps = episodes["approach_steps"][members].sum()
      approach = episodes["approach_advantage"][members].sum() / max(steps, 1)
      g0, v0 = episodes["G0"][members].mean(), episodes["V0"][members].mean()
      print(f"| {name} | {members.mean():.1%} | {g0:.1f} | {v0:.1f} | {g0 - v0:.1f} "
            f"| {approach:.1f} | {steps / members.sum():.1f} | "
            + " | ".join(f"{episodes['terms'][term][members].mean():.1f}" for term in names)
            + " |")


if __name__ == "__main__":
  main()
