"""The running mean of a network's weights over a run's last updates.

Late in a run the success of neighbouring checkpoints swings by up to 12
points (docs/learning.md, run 44a: 77-97 % over its last 21 M steps) while
their mean weights fly near the best of them (44b: 93.5 % against the final
checkpoint's 85.4 %). `WeightAverage` keeps that mean during training, so no
checkpoint needs keeping for it; the training recipes write it as a policy
file (`--average-actor-last`), and `policy.average_policies` averages policy
files with it after the fact.
"""

import contextlib

import torch


class WeightAverage:
  """Equal-weight mean of the state dicts `update` saw: floating-point
  entries (weights, log std, observation statistics) are averaged, integer
  entries are the last state's. The sums are kept in float64, so the mean of
  thousands of updates loses no digits of float32 weights; the mean comes
  back in each entry's own dtype."""

  def __init__(self):
    self.count = 0
    self.first_step = self.last_step = None  # of the states taken in
    self._mean = None  # float64, the floating-point entries
    self._last = None  # the last state: its integer entries, every dtype

  def update(self, state, step=None):
    """Takes in `state` (a state dict, e.g. ``module.state_dict()``; `step`:
    e.g. the env steps so far, recorded as first_step and last_step).

    Raises:
      ValueError: `state`'s keys differ from those of the first state.
    """
    if self._last is not None and set(state) != set(self._last):
      raise ValueError("WeightAverage.update: the state's keys differ from "
                       "the first state's; only one network's states average")
    self.count += 1
    self.first_step = step if self.count == 1 else self.first_step
    self.last_step = step
    self._last = {key: value.detach().clone() for key, value in state.items()}
    if self._mean is None:
      self._mean = {key: value.to(torch.float64, copy=True)
                    for key, value in self._last.items() if torch.is_floating_point(value)}
      return
    for key, mean in self._mean.items():  # mean += (x - mean) / n
      mean.add_(self._last[key].to(torch.float64).sub(mean), alpha=1.0 / self.count)

  def averaged_state_dict(self):
    """The mean state dict (the last state's keys, order and dtypes); raises
    ValueError before any update."""
    if self._last is None:
      raise ValueError("WeightAverage: no update taken in yet; nothing to average")
    return {key: (self._mean[key].to(value.dtype) if key in self._mean
                  else value.clone())
            for key, value in self._last.items()}

  @contextlib.contextmanager
  def swapped_in(self, module):
    """Within the block `module` holds the averaged state (e.g. to evaluate
    it); afterwards exactly its own again."""
    own = {key: value.detach().clone() for key, value in module.state_dict().items()}
    module.load_state_dict(self.averaged_state_dict())
    try:
      yield module
    finally:
      module.load_state_dict(own)

  def state_dict(self):
    return {"count": self.count, "first_step": self.first_step,
            "last_step": self.last_step,
            "mean": None if self._mean is None
            else {key: value.clone() for key, value in self._mean.items()},
            "last": None if self._last is None
            else {key: value.clone() for key, value in self._last.items()}}

  def load_state_dict(self, state):
    self.count = int(state["count"])
    self.first_step, self.last_step = state["first_step"], state["last_step"]
    self._mean = (None if state["mean"] is None
                  else {key: value.to(torch.float64, copy=True)
                        for key, value in state["mean"].items()})
    last = state.get("last")
    if last is None and self._mean is not None:
      # written before the last state was kept (session 45): every entry of
      # our actors is float32 (weights, log std, observation statistics)
      last = {key: value.to(torch.float32) for key, value in self._mean.items()}
    self._last = None if last is None else {key: value.clone() for key, value in last.items()}
