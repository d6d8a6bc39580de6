"""rl-games' bounds loss: keeps the policy's Gaussian mean where its actions
still respond to it.

Past |loc| ~ 3 the tanh-squashed action is at 0.995 of its range: moving the
mean changes almost nothing the drone does, the action's gradient through
the tanh vanishes, and beyond ~8 the float32 action no longer tells which
pre-tanh value it came from, so PPO's ratio at those samples is computed at
the wrong point and clipped. A policy that an oversized update throws there
stays (run 33a, docs/learning.md). The penalty is zero inside the bound, so
a policy that never leaves it follows its path without it.
"""

import torch


def bounds_loss(loc, bound):
  """Mean over the batch of sum over the action dimensions of
  relu(|loc| - bound)^2: ``loc`` (..., 4) the Gaussian's mean in its own units
  (pre-tanh for the "tanh_normal" policy), ``bound`` > 0 in the same units."""
  return (torch.relu(loc.abs() - bound) ** 2).sum(-1).mean()


def share_beyond(loc, bound):
  """Fraction of the (sample, action) entries of ``loc`` with |loc| > bound."""
  return (loc.abs() > bound).float().mean().item()
