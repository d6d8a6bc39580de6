"""`GateAngleCurriculum`: widen the gate's start-angle range as the policy succeeds.

Beyond the thesis (it trains on the full range from the start). A gate
released near the bottom barely swings, and there the sync and target terms
agree (the ring centre hangs on the line to the target), so flying through
the centre, and its bonus, are found early; each promotion then asks for a
faster swing, up to the full range.
"""

import dataclasses

from agile_rl.envs.initial_state import start_ranges


class GateAngleCurriculum:
  """Start angles theta0 in [-a, a] rad with a = `start`, raised by `step`
  (capped at the preset's own bound) each time the success rate of the
  training episodes that ended over the last `window` iterations (at least
  `min_episodes` of them) reaches `promote_at`.

  Args:
    ranges: the preset ("train", "test" or a `StartRanges`) whose drone
      ranges are kept and whose gate range is the last level.
    start, step: first bound and its increment [rad].
    promote_at: success rate in (0, 1] that promotes.
    window, min_episodes: iterations and episodes the rate is measured over.
  """

  def __init__(self, ranges="train", start=0.1, step=0.15, promote_at=0.8,
               window=10, min_episodes=200):
    self.base = start_ranges(ranges)
    self.final = float(self.base.gate_angle[1])
    if not 0 < start <= self.final:
      raise ValueError(f"curriculum_start={start!r}; allowed values: (0, {self.final:.4f}]")
    if not step > 0:
      raise ValueError(f"curriculum_step={step!r}; allowed values: > 0")
    if not 0 < promote_at <= 1:
      raise ValueError(f"curriculum_promote_at={promote_at!r}; allowed values: (0, 1]")
    self.bound = float(start)
    self.step, self.promote_at = float(step), float(promote_at)
    self.window, self.min_episodes = int(window), int(min_episodes)
    self._successes, self._episodes = [], []

  @property
  def done(self):
    return self.bound >= self.final

  @property
  def ranges(self):
    """The current level's `StartRanges`."""
    low, high = self.base.gate_angle
    return dataclasses.replace(self.base, gate_angle=(max(low, -self.bound),
                                                      min(high, self.bound)))

  def update(self, successes, episodes):
    """Counts one iteration's ended episodes; True when it promoted."""
    if self.done:
      return False
    self._successes = (self._successes + [int(successes)])[-self.window:]
    self._episodes = (self._episodes + [int(episodes)])[-self.window:]
    total = sum(self._episodes)
    if total < self.min_episodes or sum(self._successes) < self.promote_at * total:
      return False
    self.bound = min(self.final, self.bound + self.step)
    self._successes, self._episodes = [], []  # measure the new level afresh
    return True

  def state_dict(self):
    return {"bound": self.bound, "successes": list(self._successes),
            "episodes": list(self._episodes)}

  def load_state_dict(self, state):
    self.bound = float(state["bound"])
    self._successes = list(state["successes"])
    self._episodes = list(state["episodes"])

