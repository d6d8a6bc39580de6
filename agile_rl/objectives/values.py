"""The critic's values of a collected batch, for GAE, in one pass.

torchrl's `GAE` with a value network evaluates it twice, on the batch's
observations and on its ``"next"`` ones. In a collector's batch (auto-reset
envs, time the last dimension) the next observation of step t is the
observation of step t + 1, except where an episode ended (the next one is
the end state, step t + 1 holds the new episode's start) and at the row's
last step. `write_state_values` evaluates the critic on the observations
once and on those next observations only: the same values to float
rounding (the matrix products of other batch shapes round differently),
~0.43x GAE's time on a 1024 x 64 batch of the [128, 128] mirrored critic
(session 21). The rounding is enough for a training run to leave the path
that two passes take within a few iterations (run 22a against 21a), so
`PPOConfig.gae_value_passes=2` keeps torchrl's two passes to repeat a run
from before session 22 step for step.
"""

import torch


@torch.no_grad()
def write_state_values(critic, batch, value_key="state_value"):
  """Writes `value_key` and ("next", `value_key`) of `critic` (state values,
  (..., time, 1), in the reward's units) into `batch` ([..., time] from a
  collector) for a `GAE(value_network=None)`; returns `batch`."""
  values = critic(batch.select(*critic.in_keys))[value_key]
  next_values = torch.empty_like(values)
  next_values[..., :-1, :] = values[..., 1:, :]
  # the next observations that are not the following step's observation
  own = batch["next", "done"].squeeze(-1).clone()
  own[..., -1] = True
  next_values[own] = critic(batch["next"][own].select(*critic.in_keys))[value_key]
  batch[value_key] = values
  batch["next", value_key] = next_values
  return batch
