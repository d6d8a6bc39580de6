"""Per-episode state that transforms keep in the tensordict, and its partial resets."""

import torch


def reset_mask(tensordict, batch_shape, device):
  """The ``"_reset"`` mask of a reset call, shape batch_shape + (1,); all True
  when the call carries none (a full reset)."""
  reset = None if tensordict is None else tensordict.get("_reset", None)
  if reset is None:
    return torch.ones((*batch_shape, 1), dtype=torch.bool, device=device)
  return reset.reshape(*batch_shape, 1)


def carry_over(tensordict, tensordict_reset, key, fresh):
  """Writes `key` into tensordict_reset: `fresh` where the reset mask is set,
  the value the simulation had before the reset elsewhere."""
  mask = reset_mask(tensordict, tensordict_reset.batch_size, fresh.device)
  previous = None if tensordict is None else tensordict.get(key, None)
  if previous is None:
    value = fresh
  else:
    value = torch.where(mask.expand_as(fresh), fresh, previous)
  tensordict_reset.set(key, value)
  return tensordict_reset
