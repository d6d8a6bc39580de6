"""Going back to a curriculum level's best policy when its training collapses.

Beyond the thesis (it has no curriculum). Run 36b (seed 1, docs/learning.md)
passed level 0.3's swings in 38 % of its judged training episodes by 4.8 M
steps; at 5.77-5.93 M 88-100 % of its ended episodes crashed, and the policy
that recovered averaged 4 % (judging windows) for the rest of the level's
8 M patience, and every level after it held the patience too. `LevelRollback` keeps a
copy of the training state (networks, optimiser, learning rate) taken when
the level's judging window was at its best, and hands it back when a whole
window falls below a fraction of that best: the level is practised again
from the policy that did best at it, on fresh samples, instead of from the
collapsed one. The level's patience keeps counting, so a level that
collapses again and again still promotes when it runs out.

With `keep="promotion"` the kept state is the one at the level's
promotion instead (run 39b, docs/learning.md): the best window's episodes
began up to an episode earlier, under the stochastic policy, so the state
taken when they are counted can already be falling (run 38c: 28.9 % of
level 0.4's faster swings passed deterministically at the promotion, 3.7 %
at the kept best window).
"""

import copy


class LevelRollback:
  """Keeps the state of a level's best training window; says when to go back.

  below: a full window whose success rate falls under `below` x the level's
    best window rate triggers a rollback, in (0, 1).
  min_best: the best rate at the level from which a rollback can trigger
    (a level never passed at a rate worth going back to has nothing to
    restore), in (0, 1].
  keep: which state a rollback restores: "best", the state when the
    level's best window was counted, or "promotion", the state after the
    update that promoted the level.
  """

  KEEP = ("best", "promotion")

  def __init__(self, below, min_best, keep="best"):
    if not 0 < below < 1:
      raise ValueError(f"below={below!r}; allowed values: (0, 1)")
    if not 0 < min_best <= 1:
      raise ValueError(f"min_best={min_best!r}; allowed values: (0, 1]")
    if keep not in self.KEEP:
      raise ValueError(f"keep={keep!r}; allowed values: {', '.join(self.KEEP)}")
    self.below, self.min_best, self.keep = float(below), float(min_best), keep
    self.level = None
    self.best_rate = -1.0
    self.best_state = None
    self.rollbacks = 0  # over the run

  def observe(self, level, rate, full_window, training_state):
    """One update's judging window at `level`.

    rate: the window's success rate, None while it is not measured
      (settling, or under its minimum of episodes).
    full_window: whether the window spans all its updates (a rollback asks
      for a whole window below, not one bad update).
    training_state: a callable returning the state to keep (copied here).
    Returns the kept state to restore, or None.
    """
    if level != self.level:  # a new level has its own best
      self.level, self.best_rate, self.best_state = level, -1.0, None
      if self.keep == "promotion":
        self.best_state = copy.deepcopy(training_state())
    if rate is None:
      return None
    if rate > self.best_rate:
      self.best_rate = float(rate)
      if self.keep == "best":
        self.best_state = copy.deepcopy(training_state())
      return None
    if (full_window and self.best_rate >= self.min_best
        and rate < self.below * self.best_rate):
      self.rollbacks += 1
      return self.best_state
    return None

  def state_dict(self):
    return {"level": self.level, "best_rate": self.best_rate,
            "best_state": self.best_state, "rollbacks": self.rollbacks}

  def load_state_dict(self, state):
    self.level = state["level"]
    self.best_rate = float(state["best_rate"])
    self.best_state = state["best_state"]
    self.rollbacks = int(state["rollbacks"])


def training_state(actor, critic, optimizer, lr):
  """What a rollback keeps and restores: the networks' and the optimiser's
  state dicts (not copies: `LevelRollback.observe` copies them) and the
  learning rate."""
  return {"actor": actor.state_dict(), "critic": critic.state_dict(),
          "optimizer": optimizer.state_dict(), "lr": lr}


def restore_training_state(state, actor, critic, optimizer):
  """Loads a kept `training_state` into the live modules; returns its
  learning rate. Loads a copy: the optimiser would otherwise take the kept
  moment tensors as its own and update them in place, changing the state
  that a later rollback goes back to."""
  state = copy.deepcopy(state)
  actor.load_state_dict(state["actor"])
  critic.load_state_dict(state["critic"])
  optimizer.load_state_dict(state["optimizer"])
  return state["lr"]
