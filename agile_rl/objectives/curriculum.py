"""Curricula over the start states: widen them as the policy succeeds.

Beyond the thesis (it trains on the full ranges from the start). Both
curricula share one promotion rule (`_SuccessCurriculum`): a level is kept
until the training episodes that ended over the last `window` updates (at
least `min_episodes` of them; with `judge_from`, only those that started on
the level's faster swings) succeed at the rate `promote_at`, or, with a
`patience`, for at most that many collected batches; with a `min_stay`, the
levels in `min_stay_levels` are kept for at least that many.

- `GateAngleCurriculum`: only the gate's start angle widens; a gate released
  near the bottom barely swings.
- `StartCurriculum`: the gate's start angle and the drone's y and z offsets
  widen together from zero. At level 0 the gate hangs still and the drone
  starts on the gate's axis (y = 0, z = 3 m), so the straight flight to the
  target passes the ring centre and earns the bonus; each level asks for a
  faster swing and a start further off the axis. Optionally (`widen_to`)
  the ranges then widen on to a wider preset's.
"""

import dataclasses

from agile_rl.envs.initial_state import start_ranges


class _SuccessCurriculum:
  """The promotion (and demotion) rule; subclasses define `final`, `ranges`
  and the level's units."""

  final = 1.0
  gate_solid_fraction = 1.0
  """Share of the simulations in which the drone collides with the gate."""

  def __init__(self, start, step, promote_at, window, min_episodes, settle,
               demote_at=0.0, patience=0, judge_from=0.0, min_stay=0,
               min_stay_levels=(0.0, float("inf"))):
    if not 0 <= start <= self.final:
      raise ValueError(f"curriculum_start={start!r}; allowed values: "
                       f"[0, {self.final:.4f}]")
    if not step > 0:
      raise ValueError(f"curriculum_step={step!r}; allowed values: > 0")
    if not 0 < promote_at <= 1:
      raise ValueError(f"curriculum_promote_at={promote_at!r}; allowed values: (0, 1]")
    if not 0 <= demote_at < promote_at:
      raise ValueError(f"curriculum_demote_at={demote_at!r}; allowed values: "
                       f"[0, curriculum_promote_at={promote_at!r})")
    if not (isinstance(patience, int) and patience >= 0):
      raise ValueError(f"patience={patience!r}; allowed values: integers "
                       ">= 0 (collected batches; 0: never)")
    if not 0 <= judge_from < 1:
      raise ValueError(f"curriculum_judge_from={judge_from!r}; allowed values: [0, 1)")
    if not (isinstance(min_stay, int) and min_stay >= 0):
      raise ValueError(f"min_stay={min_stay!r}; allowed values: integers "
                       ">= 0 (collected batches; 0: off)")
    if patience and min_stay > patience:
      raise ValueError(f"min_stay={min_stay!r}; allowed values: at most "
                       f"patience={patience!r} (the patience promotes first)")
    if len(min_stay_levels) != 2 or not min_stay_levels[0] <= min_stay_levels[1]:
      raise ValueError(f"curriculum_min_stay_levels={tuple(min_stay_levels)!r}; "
                       "allowed values: two levels (lowest, highest), lowest <= highest")
    self.min_stay = min_stay
    self.min_stay_levels = (float(min_stay_levels[0]), float(min_stay_levels[1]))
    self.level = self.first_level = float(start)
    self.judge_from = float(judge_from)
    self.patience = patience
    self.demote_at = float(demote_at)
    self.step, self.promote_at = float(step), float(promote_at)
    self.window, self.min_episodes = int(window), int(min_episodes)
    self.settle = int(settle)
    self._successes, self._episodes = [], []
    self._settling = 0
    self._batches_at_level = 0

  @property
  def done(self):
    return self.level >= self.final

  @property
  def progress(self):
    """How far the levels have come, 0 at the first level to 1 at the last."""
    span = self.final - self.first_level
    return 1.0 if span <= 0 else (self.level - self.first_level) / span

  @property
  def batches_at_level(self):
    """Collected batches since the level was last changed (joined ones
    counted one by one)."""
    return self._batches_at_level

  @property
  def gate_collides(self):
    """Whether the drone collides with the gate in every simulation."""
    return self.gate_solid_fraction == 1.0

  @property
  def window_rate(self):
    """Success rate of the judging window's episodes; None while settling
    or under `min_episodes` of them."""
    total = sum(self._episodes)
    if self._settling > 0 or total < self.min_episodes:
      return None
    return sum(self._successes) / total

  @property
  def window_full(self):
    """Whether the judging window spans its `window` updates."""
    return len(self._episodes) == self.window

  def judges(self, start_gate_angle):
    """Which ended episodes judge the level, from their gate start angles
    theta0 [rad] (any shape): |theta0| >= judge_from x the level's bound.
    With judge_from = 0 all of them; with 0.5 the faster-swinging half, so
    that the easy swings, most of a level's episodes, do not carry a
    promotion that its new, faster swings would not earn."""
    return abs(start_gate_angle) >= self.judge_from * self.gate_angle_bound

  def update(self, successes, episodes, batches=1):
    """Counts one update's ended episodes; True when the level changed:
    up when the window's success rate reaches `promote_at` or the level has
    been kept for `patience` collected batches (a plateau below `promote_at`
    would otherwise hold the run there to the end of its budget: run 7b),
    down (not below the first level) when it falls under `demote_at`, so a
    level that the policy has forgotten is practised again. `batches`: the
    collected batches the update trained on (`--full-ranges-batches` joins
    several); the patience and the settling count batches, so that a level
    is kept, and its first episodes skipped, for the same env steps whether
    or not they are joined (before session 23 they counted updates: twice
    the steps with two batches joined)."""
    if self.done:
      return False
    self._batches_at_level += batches
    if self.patience and self._batches_at_level >= self.patience:
      return self._change_level(self.level + self.step)
    if self._settling > 0:  # episodes begun at the last level still end
      self._settling -= batches
      return False
    self._successes = (self._successes + [int(successes)])[-self.window:]
    self._episodes = (self._episodes + [int(episodes)])[-self.window:]
    total, succeeded = sum(self._episodes), sum(self._successes)
    if total < self.min_episodes:
      return False
    if succeeded >= self.promote_at * total and self._stayed_long_enough:
      return self._change_level(self.level + self.step)
    if (succeeded < self.demote_at * total and self.level > self.first_level
        and len(self._episodes) == self.window):  # a whole window to demote
      return self._change_level(self.level - self.step)
    return False

  @property
  def _stayed_long_enough(self):
    """Whether the level may promote by success: always, unless it is one of
    `min_stay_levels` and has been kept for fewer than `min_stay` batches.
    Why: a run that passed levels 0.7-1.0 in 4.2 M steps on 10-update
    windows that touched the rate (64a) never learned the traversal at the
    wider ranges; the four other whole runs of today's defaults spent
    23-32 M steps on levels 0.7-1.1 (docs/learning.md, session 64)."""
    low, high = self.min_stay_levels
    # levels are sums of float steps (0.1 * 7 != 0.7): compare with a margin
    if not self.min_stay or not low - 1e-9 <= self.level <= high + 1e-9:
      return True
    return self._batches_at_level >= self.min_stay

  def restart_window(self):
    """Forgets the window's episodes and skips the next `settle` batches:
    a resumed run's first episodes are cut short by the interrupted run's
    clocks (`BatchedGateEnv.load_start_state_dict`), and after a rollback
    (`LevelRollback`) the episodes in flight began with the policy left
    behind; neither judges."""
    self._successes, self._episodes = [], []
    self._settling = self.settle

  def _change_level(self, level):
    level = min(self.final, max(self.first_level, level))
    self.level = round(level, 9)  # ten steps of 0.1 make 1.0, not 0.9999...
    self._successes, self._episodes = [], []  # measure the new level afresh
    self._settling = self.settle
    self._batches_at_level = 0
    return True

  def state_dict(self):
    return {"level": self.level, "successes": list(self._successes),
            "episodes": list(self._episodes), "settling": self._settling,
            "batches_at_level": self._batches_at_level}

  def load_state_dict(self, state):
    # "bound": checkpoints written before the level was named so
    self.level = float(state["level"] if "level" in state else state["bound"])
    self._successes = list(state["successes"])
    self._episodes = list(state["episodes"])
    self._settling = int(state.get("settling", 0))
    # "iterations_at_level": checkpoints before session 23 counted updates
    self._batches_at_level = int(state.get("batches_at_level",
                                           state.get("iterations_at_level", 0)))


class GateAngleCurriculum(_SuccessCurriculum):
  """Start angles theta0 in [-a, a] rad with a = `start`, raised by `step`
  (capped at the preset's own bound) at each promotion; the drone's ranges
  are the preset's throughout.

  Args:
    ranges: the preset ("train", "test" or a `StartRanges`) whose drone
      ranges are kept and whose gate range is the last level.
    start, step: first bound and its increment [rad].
    promote_at: success rate in (0, 1] that promotes.
    window, min_episodes: updates and episodes the rate is measured over.
    settle: collected batches after a promotion that are not counted: the
      episodes that end then began at the previous level (one episode's
      length in batches, 700 / horizon, counts only the new level's).
    demote_at: success rate below which a whole window demotes by `step`
      (not below `start`); 0: never.
    patience: collected batches after which a level promotes whatever its
      success rate (counted from the promotion, settling included); 0: never.
    judge_from: the episodes that judge the level (`judges`): those whose
      |theta0| is at least this fraction of the level's bound; 0: all.
    min_stay: collected batches for which a level in `min_stay_levels`
      (lowest, highest; in the level's units, both included) is kept even
      when its success rate reaches `promote_at`; 0: off.
  """

  def __init__(self, ranges="train", start=0.1, step=0.15, promote_at=0.8,
               window=10, min_episodes=200, settle=0, demote_at=0.0,
               patience=0, judge_from=0.0, min_stay=0,
               min_stay_levels=(0.0, float("inf"))):
    self.base = start_ranges(ranges)
    self.final = float(self.base.gate_angle[1])
    if start == 0:
      raise ValueError(f"curriculum_start={start!r}; allowed values: "
                       f"(0, {self.final:.4f}]")
    super().__init__(start, step, promote_at, window, min_episodes, settle,
                     demote_at, patience, judge_from, min_stay, min_stay_levels)

  @property
  def gate_angle_bound(self):
    """The current gate start-angle bound [rad]: the level itself."""
    return self.level

  bound = gate_angle_bound  # its name before StartCurriculum came

  @property
  def ranges(self):
    """The current level's `StartRanges`."""
    low, high = self.base.gate_angle
    return dataclasses.replace(self.base, gate_angle=(max(low, -self.level),
                                                      min(high, self.level)))


class StartCurriculum(_SuccessCurriculum):
  """Level l in [0, 1] scales the preset's gate start-angle range and the
  drone's y and z offset ranges (l = 0: gate at rest, drone on the gate's
  axis); the drone's x range is the preset's at every level, so the distance
  to the gate, and the time to meet it, vary from the start.

  Args:
    ranges: the preset ("train", "test" or a `StartRanges`) of level 1.
    start, step: first level and its increment (fractions of the preset).
    promote_at, window, min_episodes, settle, demote_at, patience,
      judge_from, min_stay, min_stay_levels: as `GateAngleCurriculum`.
    ghost_gate: at the first level the gate does not collide with the drone
      (`BatchedGateEnv.set_gate_collisions`): the straight flight through the
      ring is learned before a wobbly policy can learn that the ring's
      surroundings end episodes; from the first promotion on it is solid.
    ghost_widening: instead, the gate is a ghost at every level from the
      first to 1 (the full ranges), and a second phase, levels 1 to 2, makes
      it solid in a growing share of the simulations, l - 1, by `step` at each
      promotion: the traversal is learned at every swing without risk, and the
      risk comes by degrees to a policy that already earns the bonus.
    widen_to: a wider preset ("test" or a `StartRanges`) or None. With one,
      a second phase of levels, 1 to 2, moves every range (the drone's x
      included) from the preset's to this one's, a tenth of the way at a
      step of 0.1: the swing is learned on the preset's starts first, and
      the wider starts come by degrees to a policy that already passes
      the ring. `progress` is 1 from level 1 on (the preset's own levels
      are done there).
  """

  def __init__(self, ranges="train", start=0.0, step=0.1, promote_at=0.6,
               window=10, min_episodes=200, settle=0, ghost_gate=False,
               ghost_widening=False, demote_at=0.0, patience=0, judge_from=0.0,
               widen_to=None, min_stay=0, min_stay_levels=(0.0, float("inf"))):
    if ghost_gate and ghost_widening:
      raise ValueError("curriculum_ghost_gate and curriculum_ghost_widening "
                       "exclude each other; allowed: one of them")
    if ghost_widening and widen_to is not None:
      raise ValueError("curriculum_ghost_widening and curriculum_widen_to "
                       "exclude each other (both use levels 1 to 2); allowed: "
                       "one of them")
    self.base = start_ranges(ranges)
    self.widen_to = None if widen_to is None else start_ranges(widen_to)
    self.ghost_gate = bool(ghost_gate)
    self.ghost_widening = bool(ghost_widening)
    self.final = 2.0 if self.ghost_widening or self.widen_to is not None else 1.0
    super().__init__(start, step, promote_at, window, min_episodes, settle,
                     demote_at, patience, judge_from, min_stay, min_stay_levels)

  @property
  def _second_phase(self):
    """How far levels 1 to 2 have come (ghost_widening, widen_to): 0 to 1."""
    return min(1.0, max(0.0, round(self.level - 1.0, 9)))

  @property
  def gate_solid_fraction(self):
    if self.ghost_widening:
      return self._second_phase
    return 0.0 if self.ghost_gate and self.level <= self.first_level else 1.0

  @property
  def progress(self):
    if self.widen_to is None:
      return super().progress
    span = 1.0 - self.first_level  # the preset's own levels end at 1
    return 1.0 if span <= 0 else min(1.0, (self.level - self.first_level) / span)

  @property
  def range_scale(self):
    """The fraction of the preset's gate-angle and drone y, z ranges in use."""
    return min(1.0, self.level)

  @property
  def widening(self):
    """With widen_to: how far the ranges have moved from the preset's
    towards widen_to's, 0 up to level 1, 1 at level 2."""
    return 0.0 if self.widen_to is None else self._second_phase

  @property
  def gate_angle_bound(self):
    """The current gate start-angle bound [rad]."""
    return float(self.ranges.gate_angle[1])

  @property
  def ranges(self):
    """The current level's `StartRanges`."""
    if self.widening > 0:
      w = self.widening
      def between(preset, wider):
        return (preset[0] + w * (wider[0] - preset[0]),
                preset[1] + w * (wider[1] - preset[1]))
      return dataclasses.replace(
          self.base, **{name: between(getattr(self.base, name),
                                      getattr(self.widen_to, name))
                        for name in ("gate_angle", "drone_x", "drone_y", "drone_z")})
    scale = self.range_scale
    def scaled(interval):
      return (scale * interval[0], scale * interval[1])
    return dataclasses.replace(self.base, gate_angle=scaled(self.base.gate_angle),
                               drone_y=scaled(self.base.drone_y),
                               drone_z=scaled(self.base.drone_z))


CURRICULA = {"gate_angle": GateAngleCurriculum, "start_state": StartCurriculum}
"""The curricula `PPOConfig.curriculum` names."""
