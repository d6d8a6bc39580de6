"""The running mean of a network's weights over a run's last updates.

Late in a run the success of neighbouring checkpoints swings by up to 12
points (docs/learning.md, run 44a: 77-97 % over its last 21 M steps) while
their mean weights fly near the best of them (44b: 93.5 % against the final
checkpoint's 85.4 %). `WeightAverage` keeps that mean during training, so no
checkpoint needs keeping for it; the training recipes write it as a policy
file (`--average-actor-last`).
"""

import contextlib

import torch


class WeightAverage:
  """Equal-weight mean of `module`'s floating-point state (weights, log std,
  observation statistics) over the states `update` saw; integer state is
  the module's at the last update (as `policy.average_policies`). The sums
  are kept in float64, so the mean of thousands of updates loses no digits
  of float32 weights."""

  def __init__(self, module):
    self.module = module
    self.count = 0
    self.first_step = self.last_step = None  # of the updates taken in
    self._mean = None

  def update(self, step=None):
    """Takes in the module's current state (`step`: e.g. the env steps so
    far, recorded as first_step and last_step)."""
    state = self.module.state_dict()
    self.count += 1
    self.first_step = step if self.count == 1 else self.first_step
    self.last_step = step
    if self._mean is None:
      self._mean = {key: value.detach().to(torch.float64, copy=True)
                    for key, value in state.items() if torch.is_floating_point(value)}
      return
    for key, mean in self._mean.items():  # mean += (x - mean) / n
      mean.add_(state[key].detach().to(torch.float64).sub(mean), alpha=1.0 / self.count)

  def averaged_state_dict(self):
    """The module's state dict with the means in place of its floating-point
    entries (in their own dtypes); raises ValueError before any update."""
    if self._mean is None:
      raise ValueError("WeightAverage: no update taken in yet; nothing to average")
    state = self.module.state_dict()
    return {key: (self._mean[key].to(value.dtype) if key in self._mean
                  else value.detach().clone())
            for key, value in state.items()}

  @contextlib.contextmanager
  def swapped_in(self):
    """Within the block the module holds the averaged state (e.g. to
    evaluate it); afterwards exactly its own again."""
    own = {key: value.detach().clone() for key, value in self.module.state_dict().items()}
    self.module.load_state_dict(self.averaged_state_dict())
    try:
      yield self.module
    finally:
      self.module.load_state_dict(own)

  def state_dict(self):
    return {"count": self.count, "first_step": self.first_step,
            "last_step": self.last_step,
            "mean": None if self._mean is None
            else {key: value.clone() for key, value in self._mean.items()}}

  def load_state_dict(self, state):
    self.count = int(state["count"])
    self.first_step, self.last_step = state["first_step"], state["last_step"]
    self._mean = (None if state["mean"] is None
                  else {key: value.to(torch.float64, copy=True)
                        for key, value in state["mean"].items()})
